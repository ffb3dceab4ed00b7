//! The SIMD level the kernels run at: the best this CPU has, capped by `METARL_SIMD`.
//!
//! Every level computes the same operations in the same order (the matrix product's sums,
//! [`super::kernel`]; the element-wise loops, [`super::wide`]); only how many elements share a
//! vector register differs, and that changes no bit. So a level is a speed, never a result:
//! training gives the same bytes on each (tested by forcing every level the CPU has).

use std::sync::OnceLock;

/// A kernel level, from the widest vectors down.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// No target features beyond the compile target's baseline (x86-64: SSE2; aarch64: NEON,
    /// through the compiler's vectoriser). Fused multiply-adds are `f64::mul_add`: a hardware
    /// instruction on aarch64, a call to libm's correctly rounded `fma` on baseline x86-64.
    Portable,
    /// x86-64 with AVX2 and FMA: 4 lanes of `f64`.
    Avx2,
    /// x86-64 with AVX-512F (and AVX2 and FMA): 8 lanes of `f64`.
    Avx512,
}

/// The environment variable that caps the level.
pub const ENV_VAR: &str = "METARL_SIMD";

impl Level {
    /// Every level, in the order of [`Level`].
    pub const ALL: [Level; 3] = [Level::Portable, Level::Avx2, Level::Avx512];

    /// The name in `METARL_SIMD` and in `run.json`'s `host.simd`.
    pub fn name(self) -> &'static str {
        match self {
            Level::Portable => "portable",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    /// Whether this CPU can run the level.
    pub fn supported(self) -> bool {
        match self {
            Level::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            // FMA is its own CPUID bit: a hypervisor may hide it while showing AVX-512F.
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f") && Level::Avx2.supported()
            }
            #[cfg(not(target_arch = "x86_64"))]
            Level::Avx2 | Level::Avx512 => false,
        }
    }

    /// The levels this CPU can run, from [`Level::Portable`] up.
    pub fn supported_levels() -> Vec<Level> {
        Level::ALL.into_iter().filter(|l| l.supported()).collect()
    }

    /// The widest level this CPU has.
    pub fn best() -> Level {
        Level::ALL
            .into_iter()
            .rev()
            .find(|l| l.supported())
            .unwrap_or(Level::Portable)
    }

    /// The level for a value of `METARL_SIMD`: that level, if the CPU has it; an error naming
    /// the variable, the value and the levels this CPU runs otherwise. Names are read ignoring
    /// ASCII case and surrounding spaces (`AVX2`, ` Avx512 `); `None`, the empty string and
    /// spaces alone are unset (`METARL_SIMD= metarl …` runs the best level, as a shell's
    /// `export METARL_SIMD=` would otherwise turn every command into an error).
    pub fn from_setting(value: Option<&str>) -> Result<Level, String> {
        let Some(value) = value.map(str::trim).filter(|v| !v.is_empty()) else {
            return Ok(Level::best());
        };
        let have = Level::supported_levels()
            .iter()
            .map(|l| l.name())
            .collect::<Vec<_>>()
            .join(", ");
        let Some(level) = Level::ALL
            .into_iter()
            .find(|l| l.name().eq_ignore_ascii_case(value))
        else {
            return Err(format!(
                "{ENV_VAR}={value:?} is not a level: use avx512, avx2 or portable (any case; this \
                 CPU runs {have}), or leave it unset or empty for the best one"
            ));
        };
        if !level.supported() {
            return Err(format!(
                "{ENV_VAR}={value}: this CPU lacks {} (it runs {have})",
                match level {
                    Level::Avx512 => "AVX-512F with AVX2 and FMA",
                    _ => "AVX2 with FMA",
                }
            ));
        }
        Ok(level)
    }
}

impl std::fmt::Display for Level {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `METARL_SIMD` read once: the level, or why the value was refused.
fn setting() -> &'static Result<Level, String> {
    static SETTING: OnceLock<Result<Level, String>> = OnceLock::new();
    SETTING.get_or_init(|| {
        let value = std::env::var_os(ENV_VAR).map(|v| v.to_string_lossy().into_owned());
        Level::from_setting(value.as_deref())
    })
}

/// Check `METARL_SIMD` (the binary calls this first, so a bad value is an error before any
/// work): the level every kernel of this process runs at.
pub fn init() -> Result<Level, String> {
    setting().clone()
}

/// The level the kernels run at. A refused `METARL_SIMD` ([`init`] reports it) leaves the
/// best level: the results are the same bytes either way.
#[inline]
pub fn level() -> Level {
    match setting() {
        Ok(level) => *level,
        Err(_) => Level::best(),
    }
}

/// Test support: run one `#[ignore]`d test of the calling test binary once per level this CPU
/// runs, each in a child process with `METARL_SIMD` set to it (the level is read once per
/// process, so a level is forced only in a process of its own).
#[doc(hidden)]
pub mod testing {
    use super::{Level, ENV_VAR};

    /// Panics with the child's output unless, at every level, it ran the test `name` (its full
    /// path in the test binary) and the test passed.
    pub fn at_every_level(name: &str) {
        let levels = Level::supported_levels();
        for level in &levels {
            let exe = std::env::current_exe().expect("the test binary");
            let out = std::process::Command::new(exe)
                .args([
                    name,
                    "--exact",
                    "--ignored",
                    "--nocapture",
                    "--test-threads",
                    "1",
                ])
                .env(ENV_VAR, level.name())
                .output()
                .expect("run the test binary");
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(
                out.status.success() && stdout.contains("1 passed"),
                "{name} at {ENV_VAR}={level}:\n{stdout}\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        eprintln!("{name} passed at every level this CPU runs: {levels:?}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_parse_and_cap() {
        assert_eq!(Level::from_setting(None), Ok(Level::best()));
        // Empty or spaces alone: unset, the best level.
        assert_eq!(Level::from_setting(Some("")), Ok(Level::best()));
        assert_eq!(Level::from_setting(Some(" ")), Ok(Level::best()));
        assert_eq!(Level::from_setting(Some("portable")), Ok(Level::Portable));
        // Names in any ASCII case, spaces around them ignored.
        assert_eq!(Level::from_setting(Some("PORTABLE")), Ok(Level::Portable));
        assert_eq!(Level::from_setting(Some(" Portable ")), Ok(Level::Portable));
        for level in Level::ALL {
            let upper = level.name().to_ascii_uppercase();
            let mixed = format!("{}{}", &upper[..1], &level.name()[1..]); // `Avx512`
            for name in [level.name(), upper.as_str(), mixed.as_str()] {
                let got = Level::from_setting(Some(name));
                if level.supported() {
                    assert_eq!(got, Ok(level), "{name}");
                } else {
                    let err = got.unwrap_err();
                    assert!(err.contains("this CPU lacks"), "{name}: {err}");
                }
            }
        }
        let err = Level::from_setting(Some("avx-512")).unwrap_err();
        assert!(
            err.contains("METARL_SIMD=\"avx-512\" is not a level")
                && err.contains("avx512, avx2 or portable (any case;")
                && err.contains("leave it unset or empty"),
            "{err}"
        );
        assert!(Level::supported_levels().contains(&Level::Portable));
        assert!(Level::best().supported());
    }
}
