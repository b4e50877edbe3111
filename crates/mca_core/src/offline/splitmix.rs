//! SplitMix64 (Steele, Lea, Flood 2014): the offline builders' seeded generator, small and
//! the same on every machine.

/// Increment of the generator's state per draw.
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// The output function of SplitMix64 for state `z`.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// 53 random bits as a float in [0, 1).
fn unit(bits: u64) -> f64 {
    (bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A sequential SplitMix64 stream.
pub(crate) struct SplitMix64(pub(crate) u64);

impl SplitMix64 {
    pub(crate) fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GAMMA);
        mix(self.0)
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub(crate) fn uniform(&mut self) -> f64 {
        unit(self.next())
    }

    /// Uniform integer in [0, bound) (multiply-shift; the bias, < bound / 2^64, is harmless).
    pub(crate) fn below(&mut self, bound: usize) -> usize {
        ((u128::from(self.next()) * bound as u128) >> 64) as usize
    }
}

/// Draw `k` (from 0) of the stream seeded with `seed`, uniform in [0, 1): the same number
/// as the `k + 1`-th `uniform()` of `SplitMix64(seed)`, without drawing the ones before, so
/// that any split of the draws over threads gives the same numbers.
pub(crate) fn uniform_at(seed: u64, k: u64) -> f64 {
    unit(mix(seed.wrapping_add(k.wrapping_add(1).wrapping_mul(GAMMA))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_at_is_the_stream_drawn_in_order() {
        let mut s = SplitMix64(42);
        for k in 0..100 {
            assert_eq!(s.uniform().to_bits(), uniform_at(42, k).to_bits());
        }
    }

    #[test]
    fn draws_are_in_the_unit_interval_and_spread() {
        let draws: Vec<f64> = (0..10_000).map(|k| uniform_at(7, k)).collect();
        assert!(draws.iter().all(|&u| (0.0..1.0).contains(&u)));
        let mean = draws.iter().sum::<f64>() / draws.len() as f64;
        assert!((mean - 0.5).abs() < 0.02, "mean {mean}");
        let mut s = SplitMix64(1);
        assert!((0..1000).all(|_| s.below(7) < 7));
    }
}
