//! The one random-number generator of stance: xoshiro256 (Blackman & Vigna 2018) seeded
//! through SplitMix64, with the uniform and normal deviates that fits, Monte Carlo runs and
//! synthetic data draw from.
//!
//! It is written here rather than taken from rand, whose `StdRng` may change algorithm
//! between versions: a seed recorded with results, or a saved optimiser state, must
//! reproduce the run for good. Every stream is seeded from numbers alone (a run seed plus
//! a stream and a counter, or a sample index), never from the thread or the order in which
//! work is done, so results do not depend on the thread count.
//!
//! Two output scramblers of the same state transition are kept, because results recorded
//! with seeds already depend on them: `++` for the optimisers ([`Stream`]), `**` for the
//! Monte Carlo samples and synthetic trials ([`SampleRng`]).

use std::f64::consts::TAU;
use std::marker::PhantomData;

const GOLDEN_GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// One step of SplitMix64 (Steele, Lea & Flood 2014): advances `state` and returns the
/// next output.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(GOLDEN_GAMMA);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// SplitMix64's output for the state `x`: a bijective mix of 64 bits.
pub fn mix64(x: u64) -> u64 {
    let mut s = x;
    splitmix64(&mut s)
}

/// How a xoshiro256 state word becomes an output.
pub trait Scrambler {
    fn scramble(s: &[u64; 4]) -> u64;
}

/// xoshiro256++ output.
#[derive(Debug, Clone, Copy)]
pub struct PlusPlus;

/// xoshiro256** output.
#[derive(Debug, Clone, Copy)]
pub struct StarStar;

impl Scrambler for PlusPlus {
    #[inline]
    fn scramble(s: &[u64; 4]) -> u64 {
        s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0])
    }
}

impl Scrambler for StarStar {
    #[inline]
    fn scramble(s: &[u64; 4]) -> u64 {
        s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9)
    }
}

/// A xoshiro256 generator with output scrambler `S` and a cache for the second deviate of
/// each Box-Muller pair.
#[derive(Debug, Clone)]
pub struct Xoshiro256<S: Scrambler> {
    s: [u64; 4],
    spare: Option<f64>,
    scrambler: PhantomData<S>,
}

/// The generator of one annealing move or one CMA-ES generation (xoshiro256++).
pub type Stream = Xoshiro256<PlusPlus>;

/// The generator of one Monte Carlo sample or one synthetic trial (xoshiro256**).
pub type SampleRng = Xoshiro256<StarStar>;

impl<S: Scrambler> Xoshiro256<S> {
    /// A generator with this raw state (not all zero).
    pub fn from_state(s: [u64; 4]) -> Self {
        Xoshiro256 {
            s,
            spare: None,
            scrambler: PhantomData,
        }
    }

    pub fn next_u64(&mut self) -> u64 {
        let out = S::scramble(&self.s);
        let s = &mut self.s;
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        out
    }

    /// Uniform on [0, 1): 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform on (0, 1]: 53 random bits, never zero (so its logarithm is finite).
    pub fn uniform_open0(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal deviate (Box-Muller with both uniforms on (0, 1]; the second
    /// deviate of each pair is kept for the next call).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let (first, second) = box_muller(self.uniform_open0(), self.uniform_open0());
        self.spare = Some(second);
        first
    }
}

impl Stream {
    /// The generator of counter `counter` of stream `stream` of a run with seed `seed`.
    pub fn new(seed: u64, stream: u64, counter: u64) -> Self {
        let mut z = mix64(mix64(mix64(seed) ^ stream) ^ counter);
        let mut s = [0; 4];
        for word in &mut s {
            z = z.wrapping_add(GOLDEN_GAMMA);
            *word = mix64(z);
        }
        Stream::from_state(s)
    }

    /// `n` standard normal numbers: Box-Muller pairs from 1 - [`Self::uniform`] and
    /// [`Self::uniform`], in pair order.
    pub fn normals(&mut self, n: usize) -> Vec<f64> {
        let mut out = Vec::with_capacity(n + 1);
        while out.len() < n {
            let u1 = 1.0 - self.uniform(); // (0, 1]
            let u2 = self.uniform();
            let (a, b) = box_muller(u1, u2);
            out.push(a);
            out.push(b);
        }
        out.truncate(n);
        out
    }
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
        SampleRng::from_state(s)
    }
}

/// The Box-Muller pair of uniforms `u1` in (0, 1] and `u2`: (r cos, r sin) of angle 2 pi u2.
fn box_muller(u1: f64, u2: f64) -> (f64, f64) {
    let r = (-2.0 * u1.ln()).sqrt();
    let theta = TAU * u2;
    (r * theta.cos(), r * theta.sin())
}

impl<S: Scrambler> rand::RngCore for Xoshiro256<S> {
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }
    fn next_u64(&mut self) -> u64 {
        Xoshiro256::next_u64(self)
    }
    fn fill_bytes(&mut self, dest: &mut [u8]) {
        for chunk in dest.chunks_mut(8) {
            let bytes = Xoshiro256::next_u64(self).to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
    }
    fn try_fill_bytes(&mut self, dest: &mut [u8]) -> Result<(), rand::Error> {
        self.fill_bytes(dest);
        Ok(())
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
    fn plusplus_matches_the_reference_sequence() {
        // xoshiro256++ from state [1, 2, 3, 4] (Blackman & Vigna's reference code).
        let mut s = Stream::from_state([1, 2, 3, 4]);
        assert_eq!(s.next_u64(), 41_943_041);
        assert_eq!(s.next_u64(), 58_720_359);
    }

    #[test]
    fn starstar_matches_the_reference_sequence() {
        // xoshiro256** from state [1, 2, 3, 4] (Blackman & Vigna's reference code).
        let mut s = SampleRng::from_state([1, 2, 3, 4]);
        assert_eq!(s.next_u64(), 11_520);
        assert_eq!(s.next_u64(), 0);
        assert_eq!(s.next_u64(), 1_509_978_240);
    }

    #[test]
    fn streams_depend_on_seed_and_index_only() {
        let draw = |seed, index| {
            let mut r = SampleRng::for_sample(seed, index);
            (0..8).map(|_| r.next_u64()).collect::<Vec<u64>>()
        };
        assert_eq!(draw(7, 42), draw(7, 42));
        assert_ne!(draw(7, 42)[0], draw(7, 43)[0]);
        assert_ne!(draw(7, 42)[0], draw(8, 42)[0]);
        let (mut a, mut b, mut c) = (
            Stream::new(7, 2, 3),
            Stream::new(7, 2, 3),
            Stream::new(7, 2, 4),
        );
        let (x, y, z) = (a.uniform(), b.uniform(), c.uniform());
        assert_eq!(x.to_bits(), y.to_bits());
        assert_ne!(x.to_bits(), z.to_bits());
        assert!((0.0..1.0).contains(&x));
    }

    #[test]
    fn normals_have_unit_variance() {
        let mut r = SampleRng::for_sample(1, 2);
        let n = 200_000;
        let v: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        // Standard errors: 1/sqrt(n) = 0.0022 for the mean, sqrt(2/n) = 0.0032 for the variance.
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.015, "variance {var}");
        let w = Stream::new(3, 1, 0).normals(100_001);
        assert_eq!(w.len(), 100_001);
        let var_w = w.iter().map(|x| x * x).sum::<f64>() / w.len() as f64;
        assert!((var_w - 1.0).abs() < 0.02, "variance {var_w}");
    }
}
