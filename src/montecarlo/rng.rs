//! Per-sample random numbers: a small generator (xoshiro256**) seeded from the run seed
//! and the sample index only, so a sample's draws do not depend on the thread that runs
//! it, on the order of the samples or on how a run is split into shards.

/// One step of SplitMix64 (Steele, Lea & Flood 2014): advances `state` and returns the
/// next output.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// SplitMix64's output for the state `x`: a bijective mix of 64 bits.
pub fn mix64(x: u64) -> u64 {
    let mut s = x;
    splitmix64(&mut s)
}

/// xoshiro256** (Blackman & Vigna 2018) with a Box-Muller normal deviate cache.
#[derive(Debug, Clone)]
pub struct SampleRng {
    s: [u64; 4],
    spare: Option<f64>,
}

impl SampleRng {
    /// The generator of sample `index` of a run with seed `seed`: its four state words
    /// are successive SplitMix64 outputs from `seed ^ mix64(index)`.
    pub fn for_sample(seed: u64, index: u64) -> SampleRng {
        let mut sm = seed ^ mix64(index);
        let s = [
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
        ];
        SampleRng { s, spare: None }
    }

    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform on (0, 1]: 53 random bits, never zero (so its logarithm is finite).
    pub fn uniform_open0(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal deviate (Box-Muller; the second deviate of each pair is kept for
    /// the next call).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let r = (-2.0 * self.uniform_open0().ln()).sqrt();
        let theta = std::f64::consts::TAU * self.uniform_open0();
        self.spare = Some(r * theta.sin());
        r * theta.cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_matches_the_reference_sequence() {
        // First outputs of the reference implementation seeded with 1234567.
        let mut s = 1234567u64;
        let first = [
            6457827717110365317u64,
            3203168211198807973,
            9817491932198370423,
            4593380528125082431,
            16408922859458223821,
        ];
        for want in first {
            assert_eq!(splitmix64(&mut s), want);
        }
    }

    #[test]
    fn streams_depend_on_seed_and_index_only() {
        let a: Vec<u64> = {
            let mut r = SampleRng::for_sample(7, 42);
            (0..8).map(|_| r.next_u64()).collect()
        };
        let b: Vec<u64> = {
            let mut r = SampleRng::for_sample(7, 42);
            (0..8).map(|_| r.next_u64()).collect()
        };
        assert_eq!(a, b);
        let mut c = SampleRng::for_sample(7, 43);
        assert_ne!(a[0], c.next_u64());
        let mut d = SampleRng::for_sample(8, 42);
        assert_ne!(a[0], d.next_u64());
    }
}
