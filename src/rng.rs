//! Seeding: one user seed drives every random draw through ChaCha8, a portable generator whose
//! stream is fixed by its algorithm (unlike `StdRng`, which may change between rand versions).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The generator used everywhere.
pub type Rng = ChaCha8Rng;

/// What a derived generator is for; each purpose gets an independent stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    /// Network initialisation.
    Init = 1,
    /// Training rollouts (probes, actions, resets).
    Train = 2,
    /// Early-stopping evaluations during training.
    StopEval = 3,
    /// The final evaluation reported by `train`.
    FinalEval = 4,
    /// `eval` and `ablate` trials.
    Eval = 5,
    /// Random contexts in the ablation.
    Ablation = 6,
    /// Domain randomisation: the ranged parameters of an episode.
    Domain = 7,
    /// The probes after the first of an N-shot evaluation (so the episode's own draws do not
    /// depend on N).
    Shot = 8,
    /// MAML's adaptation episodes before an evaluation's trials (keyed by variant). Numbered
    /// apart from the others so that streams added in parallel branches cannot collide.
    Adapt = 21,
    /// The resamples of `metarl compare`'s stratified bootstrap (keyed by side: A 0, B 1).
    Bootstrap = 22,
    /// The posterior samples of a multi-episode evaluation (keyed by variant and trial).
    Posterior = 23,
}

/// SplitMix64 finaliser: a bijective 64-bit mix.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// An independent generator for `(seed, purpose, a, b)`: e.g. `(seed, Eval, variant, trial)`,
/// so a trial's draws do not depend on which other trials run or in what order.
pub fn derive(seed: u64, purpose: Purpose, a: u64, b: u64) -> Rng {
    let key = mix(mix(mix(seed) ^ purpose as u64) ^ a) ^ mix(b.wrapping_add(0x5851_F42D_4C95_7F2D));
    ChaCha8Rng::seed_from_u64(key)
}

/// The initialisation stream of one network, keyed by its name (`"encoder"`, `"policy"`,
/// `"value"`, …): a setting of one network never changes another's draws (a context-free run's
/// policy is the same whatever the encoder settings say).
pub fn init_stream(seed: u64, network: &str) -> Rng {
    derive(seed, Purpose::Init, name_key(network), 0)
}

/// A stable 64-bit hash of a name (FNV-1a), to key per-variant streams by name.
pub fn name_key(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01B3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    const PINNED_KEY: u64 = 14369307860947051190;
    const PINNED_DRAW: u64 = 229035974364258361;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = derive(7, Purpose::Eval, 1, 2).random();
        let b: u64 = derive(7, Purpose::Eval, 1, 2).random();
        let c: u64 = derive(7, Purpose::Eval, 2, 1).random();
        let d: u64 = derive(8, Purpose::Eval, 1, 2).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
        assert_ne!(name_key("light"), name_key("heavy"));
        // Pinned: FNV-1a and ChaCha8 are portable, so these values hold on every machine and
        // rand version; a change here silently changes every run's numbers.
        assert_eq!(name_key("medium"), PINNED_KEY);
        assert_eq!(derive(0, Purpose::Train, 0, 0).random::<u64>(), PINNED_DRAW);
    }
}
