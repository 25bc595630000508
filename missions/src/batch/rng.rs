//! A portable, seedable random stream for campaign draws: SplitMix64.
//!
//! Every draw of a campaign (run k's airframe parameters and its sensor-noise seed) comes from
//! a stream keyed by (campaign seed, run index, stream id), so run k is the same on any machine,
//! with any number of threads and in any shard. SplitMix64 is specified bit for bit by its
//! integer operations (Steele, Lea & Flood, "Fast splittable pseudorandom number generators",
//! OOPSLA 2014; the finaliser constants of Vigna's `splitmix64.c`), unlike `rand`'s `SmallRng`,
//! whose algorithm may change between versions and differs between 32- and 64-bit targets.

/// The golden-ratio increment of SplitMix64.
const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// The SplitMix64 output function (a bijective 64-bit mixer).
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// SplitMix64 stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A stream starting from `seed`.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The stream of `(campaign seed, run, stream id)`: each key is mixed in turn, so nearby
    /// runs and streams give unrelated sequences.
    pub fn keyed(seed: u64, run: u64, stream: u64) -> Self {
        let a = mix64(seed.wrapping_add(GOLDEN_GAMMA));
        let b = mix64(a ^ run.wrapping_mul(GOLDEN_GAMMA));
        Self::new(mix64(b ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03)))
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN_GAMMA);
        mix64(self.state)
    }

    /// Uniform in [0, 1) with 53 random bits (exactly representable, no rounding to 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_reference_splitmix64_sequence() {
        // First outputs of Vigna's splitmix64.c seeded with 1234567.
        let mut r = SplitMix64::new(1_234_567);
        assert_eq!(r.next_u64(), 6_457_827_717_110_365_317);
        assert_eq!(r.next_u64(), 3_203_168_211_198_807_973);
        assert_eq!(r.next_u64(), 9_817_491_932_198_370_423);
    }

    #[test]
    fn keyed_streams_differ_and_repeat() {
        let a = SplitMix64::keyed(1, 0, 0).next_u64();
        assert_eq!(a, SplitMix64::keyed(1, 0, 0).next_u64());
        assert_ne!(a, SplitMix64::keyed(1, 1, 0).next_u64());
        assert_ne!(a, SplitMix64::keyed(1, 0, 1).next_u64());
        assert_ne!(a, SplitMix64::keyed(2, 0, 0).next_u64());
        let mut r = SplitMix64::new(9);
        for _ in 0..10_000 {
            let u = r.next_f64();
            assert!((0.0..1.0).contains(&u));
        }
    }
}
