//! Seed derivation: every random choice of a run flows from the run's one seed.
//!
//! Each consumer (start poses, sensor noise of robot 3, link dropout, the policy RNG of
//! robot 0, network initialisation, ...) gets its own stream, derived from the run seed and
//! a stream label with SplitMix64, so adding a consumer never shifts another one's numbers.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// One step of SplitMix64: a well-mixed 64-bit hash of `x`.
pub const fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Stream labels of the run's random consumers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// Start poses of the robots.
    StartPoses = 1,
    /// Sensor range noise (indexed by robot).
    SensorNoise = 2,
    /// Link dropout (indexed by tick and pair).
    Dropout = 3,
    /// A robot's policy choices (indexed by robot).
    Policy = 4,
    /// Network weight initialisation (indexed by network).
    NetInit = 5,
    /// Trainer sampling and Gumbel noise.
    Trainer = 6,
    /// Exploration noise of a learning robot (indexed by robot).
    Exploration = 7,
    /// Evaluation start configurations.
    Eval = 8,
    /// Choice of the training map of each episode.
    TrainMaps = 9,
}

/// The seed of stream `stream`, instance `index`, of the run seeded with `seed`.
pub fn derive_seed(seed: u64, stream: Stream, index: u64) -> u64 {
    splitmix64(splitmix64(splitmix64(seed) ^ stream as u64) ^ index)
}

/// A ChaCha8 RNG for stream `stream`, instance `index`.
pub fn rng_for(seed: u64, stream: Stream, index: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(derive_seed(seed, stream, index))
}

/// A uniform number in `[0, 1)` that depends only on `(seed, stream, a, b, c)`: for
/// decisions that must not depend on the order in which they are taken (link dropout).
pub fn hash_unit(seed: u64, stream: Stream, a: u64, b: u64, c: u64) -> f64 {
    let h = splitmix64(derive_seed(seed, stream, a) ^ splitmix64(b ^ splitmix64(c)));
    (h >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_distinct_and_repeatable() {
        let a: u64 = rng_for(7, Stream::Policy, 0).random();
        let b: u64 = rng_for(7, Stream::Policy, 1).random();
        let c: u64 = rng_for(7, Stream::SensorNoise, 0).random();
        assert_ne!(a, b);
        assert_ne!(a, c);
        assert_eq!(a, rng_for(7, Stream::Policy, 0).random::<u64>());
    }

    #[test]
    fn hash_unit_is_in_unit_interval_and_roughly_uniform() {
        let n = 10_000;
        let mean: f64 = (0..n)
            .map(|i| hash_unit(1, Stream::Dropout, i, 2, 3))
            .inspect(|u| assert!((0.0..1.0).contains(u)))
            .sum::<f64>()
            / n as f64;
        assert!((mean - 0.5).abs() < 0.02, "mean {mean}");
    }
}
