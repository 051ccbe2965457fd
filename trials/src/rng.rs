//! The project's one seeded generator (SplitMix64): every random choice of the simulator
//! (terrain, IMU noise; through `tipguard_rover_sim::Rng`) and of training (initial weights,
//! shuffles, dropout masks, trial splits) comes from it, so a seed fixes the result on every
//! platform, with no dependency whose stream could change between versions. It lives here
//! because the trial crate is the one both the simulator and the trainer stand on.

/// SplitMix64 (Steele, Lea and Flood 2014): 64 bits of state, passes BigCrush, and a stream
/// can be derived from any tuple of integers by mixing them into the seed.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64 { state: seed }
    }

    /// A generator for the stream `(seed, a, b)`: independent of the order anything else
    /// was drawn in (dropout masks per epoch and window, whichever thread draws them).
    pub fn stream(seed: u64, a: u64, b: u64) -> SplitMix64 {
        let mut g = SplitMix64::new(seed ^ 0x9e37_79b9_7f4a_7c15);
        let s1 = g.next_u64() ^ a;
        let mut g = SplitMix64::new(s1);
        let s2 = g.next_u64() ^ b;
        SplitMix64::new(s2)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// Uniform in 0..n (n > 0), by Lemire's multiply-shift (bias below 2^-64 n).
    pub fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }

    /// Fisher-Yates shuffle.
    pub fn shuffle<T>(&mut self, xs: &mut [T]) {
        for i in (1..xs.len()).rev() {
            xs.swap(i, self.below(i + 1));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_streams_differ() {
        let a: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(SplitMix64::new(7), |g, _: u64| Some(g.next_u64()))
            .collect();
        let b: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(SplitMix64::new(7), |g, _: u64| Some(g.next_u64()))
            .collect();
        assert_eq!(a, b);
        assert_ne!(
            SplitMix64::stream(1, 2, 3).next_u64(),
            SplitMix64::stream(1, 3, 2).next_u64()
        );
        let mut g = SplitMix64::new(1);
        for _ in 0..1000 {
            let x = g.next_f64();
            assert!((0.0..1.0).contains(&x));
            assert!(g.below(3) < 3);
        }
    }

    #[test]
    fn shuffle_is_a_permutation() {
        let mut v: Vec<usize> = (0..50).collect();
        SplitMix64::new(3).shuffle(&mut v);
        let mut s = v.clone();
        s.sort_unstable();
        assert_eq!(s, (0..50).collect::<Vec<_>>());
        assert_ne!(v, s);
    }
}
