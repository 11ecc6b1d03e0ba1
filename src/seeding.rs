//! Deterministic seed derivation: every random stream (episode, trial, round, noise source)
//! gets its own seed derived from the run seed and a path of indices, so results do not
//! depend on the thread count or on the order work is scheduled in.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The generator used for every random draw in naohrl.
pub type Rng = ChaCha8Rng;

/// SplitMix64 finaliser: a well-mixed bijection on u64.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Seed of the stream named by `path` under `root` (e.g. `[STREAM_COLLECT, episode]`).
pub fn derive_seed(root: u64, path: &[u64]) -> u64 {
    path.iter().fold(mix(root), |acc, &p| mix(acc ^ mix(p)))
}

/// A generator for the stream named by `path` under `root`.
pub fn rng_for(root: u64, path: &[u64]) -> Rng {
    Rng::seed_from_u64(derive_seed(root, path))
}

/// Stream labels, so that two stages never share a stream by accident.
pub mod stream {
    pub const COLLECT: u64 = 1;
    pub const FIT_HGP: u64 = 2;
    pub const PRETRAIN: u64 = 3;
    pub const TRAIN: u64 = 4;
    pub const ROBUSTNESS: u64 = 5;
    pub const ROLLOUT: u64 = 6;
    pub const BENCH: u64 = 7;
    /// Greedy evaluation episodes of `train` (shared by every method).
    pub const EVAL: u64 = 8;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_seeds_differ_by_path_and_are_stable() {
        assert_ne!(derive_seed(1, &[1, 0]), derive_seed(1, &[1, 1]));
        assert_ne!(derive_seed(1, &[1, 0]), derive_seed(2, &[1, 0]));
        assert_ne!(derive_seed(1, &[0, 1]), derive_seed(1, &[1, 0]));
        assert_eq!(derive_seed(7, &[3, 4]), derive_seed(7, &[3, 4]));
    }
}
