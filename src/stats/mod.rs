//! Summary statistics, each named for what it is: over trials (population), over seeds
//! (sample standard deviation and a Student-t 95% confidence interval of the mean), of two
//! sets of seeds (Welch's and the paired t interval of a difference), and across tasks
//! ([`rliable`]: interquartile mean, probability of improvement, stratified bootstrap).

pub mod rliable;

use serde::{Deserialize, Serialize};

/// Mean and *population* standard deviation (over the trials of one evaluation); `NaN`s for
/// no values.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The median, or `None` for no values.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => None,
        n if n % 2 == 1 => Some(v[n / 2]),
        n => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
    }
}

/// Two-sided 95% Student-t quantile for `df ≥ 1` degrees of freedom.
pub fn t95(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        d if d <= 30 => T[d - 1],
        // Between tabulated values, the quantile at the band's lower end (the wider interval).
        d if d <= 40 => 2.042,
        d if d <= 60 => 2.021,
        d if d <= 120 => 2.000,
        _ => 1.980,
    }
}

/// A quantity measured once per seed, summarised over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OverSeeds {
    pub n_seeds: usize,
    pub mean: f64,
    /// Sample standard deviation of the per-seed values (`n − 1`); `None` for one seed.
    pub sd: Option<f64>,
    /// Half-width of the 95% confidence interval of the mean, `t₀.₉₇₅(n−1) · sd / √n`;
    /// `None` for one seed.
    pub ci95: Option<f64>,
    pub min: f64,
    pub max: f64,
}

impl OverSeeds {
    /// `None` for no values.
    pub fn of(values: &[f64]) -> Option<OverSeeds> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let sd = (n > 1).then(|| {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        });
        Some(OverSeeds {
            n_seeds: n,
            mean,
            sd,
            ci95: sd.map(|s| t95(n - 1) * s / (n as f64).sqrt()),
            min: values.iter().cloned().fold(f64::INFINITY, f64::min),
            max: values.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// A difference of two means with its 95% confidence interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Difference {
    /// `mean(a) − mean(b)`.
    pub difference: f64,
    /// Half-width of the 95% CI of the difference; `None` with fewer than two values a side.
    pub ci95: Option<f64>,
    /// The degrees of freedom of the t quantile: Welch–Satterthwaite's `ν` (unrounded; the
    /// quantile is read at `⌊ν⌋`) or `n − 1` pairs; `None` without a CI, or for two samples
    /// without spread.
    pub df: Option<f64>,
}

impl Difference {
    /// Whether the CI excludes 0 (`None` without a CI).
    pub fn detectable(&self) -> Option<bool> {
        self.ci95.map(|ci| self.difference.abs() > ci)
    }
}

/// Two independent samples (e.g. per-seed means of two separately trained agents): Welch's
/// t interval, `t₀.₉₇₅(⌊ν⌋) · √(s²_a/n_a + s²_b/n_b)` with the Welch–Satterthwaite
/// `ν = (s²_a/n_a + s²_b/n_b)² / ((s²_a/n_a)²/(n_a − 1) + (s²_b/n_b)²/(n_b − 1))` (rounded
/// down: the wider interval). `None` for an empty side.
pub fn welch_difference(a: &[f64], b: &[f64]) -> Option<Difference> {
    let (sa, sb) = (OverSeeds::of(a)?, OverSeeds::of(b)?);
    let difference = sa.mean - sb.mean;
    let (ci95, df) = match (sa.sd, sb.sd) {
        (Some(da), Some(db)) => {
            let (va, vb) = (da * da / a.len() as f64, db * db / b.len() as f64);
            let se = (va + vb).sqrt();
            if se == 0.0 {
                (Some(0.0), None)
            } else {
                let df = (va + vb).powi(2)
                    / (va * va / (a.len() - 1) as f64 + vb * vb / (b.len() - 1) as f64);
                (Some(t95((df.floor() as usize).max(1)) * se), Some(df))
            }
        }
        _ => (None, None),
    };
    Some(Difference {
        difference,
        ci95,
        df,
    })
}

/// Paired samples (the same seeds and trials under two conditions): the Student t interval
/// of the mean of `a_i − b_i`, `t₀.₉₇₅(n − 1) · sd(d) / √n`. `None` for no pairs or unequal
/// lengths.
pub fn paired_difference(a: &[f64], b: &[f64]) -> Option<Difference> {
    if a.len() != b.len() {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let o = OverSeeds::of(&d)?;
    Some(Difference {
        difference: o.mean,
        ci95: o.ci95,
        df: o.ci95.map(|_| (d.len() - 1) as f64),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_match_hand_computed_values() {
        assert_eq!(mean_std(&[1.0, 3.0]), (2.0, 1.0));
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0]), Some(2.5));
        assert_eq!(median(&[]), None);
        // Values 1, 2, 3: sd 1, CI half-width 4.303 / √3.
        let s = OverSeeds::of(&[1.0, 2.0, 3.0]).unwrap();
        assert_eq!((s.mean, s.sd), (2.0, Some(1.0)));
        assert!((s.ci95.unwrap() - 4.303 / 3f64.sqrt()).abs() < 1e-12);
        let one = OverSeeds::of(&[5.0]).unwrap();
        assert_eq!((one.sd, one.ci95), (None, None));
        assert!(t95(0).is_nan() && t95(200) == 1.98 && t95(31) == t95(30));
        // Welch: a = 1, 2, 3 and b = 0, 0, 0: se = √(1/3), ν = 2, so t95(2) · √(1/3).
        let w = welch_difference(&[1.0, 2.0, 3.0], &[0.0, 0.0, 0.0]).unwrap();
        assert_eq!(w.difference, 2.0);
        assert!((w.ci95.unwrap() - 4.303 / 3f64.sqrt()).abs() < 1e-12);
        assert_eq!(w.detectable(), Some(false));
        // Equal sizes and variances: ν = 2n − 2 = 4.
        let w = welch_difference(&[1.0, 2.0, 3.0], &[11.0, 12.0, 13.0]).unwrap();
        assert!((w.ci95.unwrap() - 2.776 * (2.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!((w.difference, w.detectable()), (-10.0, Some(true)));
        assert_eq!(welch_difference(&[1.0], &[2.0, 3.0]).unwrap().ci95, None);
        // Paired: differences 1, 1, 1 have no spread.
        let p = paired_difference(&[2.0, 3.0, 4.0], &[1.0, 2.0, 3.0]).unwrap();
        assert_eq!(
            (p.difference, p.ci95, p.detectable()),
            (1.0, Some(0.0), Some(true))
        );
        assert!(paired_difference(&[1.0], &[1.0, 2.0]).is_none());
    }

    #[test]
    fn welch_uses_satterthwaite_degrees_of_freedom_not_the_pooled_variance() {
        // a = 1..=5 (s² = 5/2, n 5), b = 2, 4, 9 (s² = 13, n 3): s²/n = 1/2 and 13/3,
        // se² = 29/6, ν = (29/6)² / ((1/2)²/4 + (13/3)²/2) = 3364/1361 ≈ 2.47, read at 2.
        let w = welch_difference(&[1.0, 2.0, 3.0, 4.0, 5.0], &[2.0, 4.0, 9.0]).unwrap();
        assert_eq!(w.difference, -2.0);
        assert!((w.df.unwrap() - 3364.0 / 1361.0).abs() < 1e-12, "{w:?}");
        assert!((w.ci95.unwrap() - 4.303 * (29.0f64 / 6.0).sqrt()).abs() < 1e-12);
        // A pooled-variance interval would be t(6) · √(6 · (1/5 + 1/3)) ≈ 4.38: not this.
        assert!((w.ci95.unwrap() - 2.447 * 3.2f64.sqrt()).abs() > 1.0);
    }

    #[test]
    fn paired_is_the_t_interval_of_the_per_seed_differences() {
        // d = 1, 2, 1, 3: mean 7/4, s² = 11/12, se = √(11/48), t(3) = 3.182.
        let p = paired_difference(&[5.0, 7.0, 6.0, 9.0], &[4.0, 5.0, 5.0, 6.0]).unwrap();
        assert_eq!((p.difference, p.df), (1.75, Some(3.0)));
        assert!((p.ci95.unwrap() - 3.182 * (11.0f64 / 48.0).sqrt()).abs() < 1e-12);
        // Welch on the same values ignores the pairing: a wider interval.
        let w = welch_difference(&[5.0, 7.0, 6.0, 9.0], &[4.0, 5.0, 5.0, 6.0]).unwrap();
        assert!(w.ci95.unwrap() > p.ci95.unwrap() + 0.5);
    }
}
