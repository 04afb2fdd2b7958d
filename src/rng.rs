//! The crate's one deterministic pseudo-random generator, and a per-index hash.
//!
//! [`Rng`] is a 64-bit linear congruential generator with Knuth's MMIX
//! constants (x <- 6364136223846793005 x + 1442695040888963407 mod 2^64). Its
//! period is 2^64 (the increment is odd and the multiplier is 1 mod 4, the
//! Hull-Dobell conditions). Its low bits are weak (bit k repeats with period
//! 2^(k+1)), so every derived value here is taken from the high bits: the
//! uniform deviate from the top 53, integers below n by a 128-bit
//! multiply-high. That is ample for the uses in this crate (random specimens
//! and packings, insertion orders, test inputs); it is not a cryptographic
//! generator. The sequence depends only on the seed, never on the platform or
//! the thread count, so specimens, packings and tests are reproducible.
//!
//! [`hash`] maps (seed, index) to 64 well-mixed bits without any state
//! (SplitMix64's finaliser), for values that must not depend on the order in
//! which indices are visited, e.g. the perturbation of mesh node `i`.
//!
//! This module depends on nothing else in the crate.

/// Knuth's MMIX multiplier.
const MULTIPLIER: u64 = 6364136223846793005;
/// Knuth's MMIX increment.
const INCREMENT: u64 = 1442695040888963407;
/// 2^64 / golden ratio, used to spread seeds over the state.
const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

/// Seeded 64-bit linear congruential generator (see the module docs).
///
/// ```
/// use seepage::rng::Rng;
/// let mut a = Rng::new(42);
/// let mut b = Rng::new(42);
/// let u = a.uniform();
/// assert!((0.0..1.0).contains(&u));
/// assert_eq!(u.to_bits(), b.uniform().to_bits());
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rng {
    state: u64,
}

impl Rng {
    /// A generator whose sequence is determined by `seed`: the seed is spread
    /// over the state by a multiplication with 2^64 / golden ratio (and the
    /// state kept odd), so that nearby seeds start far apart.
    pub fn new(seed: u64) -> Rng {
        Rng {
            state: seed.wrapping_mul(GOLDEN) | 1,
        }
    }

    /// Advances the state and returns it. Only the high bits are of good
    /// quality; prefer [`Rng::uniform`], [`Rng::below`] or [`Rng::range`].
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_mul(MULTIPLIER).wrapping_add(INCREMENT);
        self.state
    }

    /// Uniform deviate in [0, 1), from the top 53 bits of the next state.
    pub fn uniform(&mut self) -> f64 {
        unit(self.next_u64())
    }

    /// Uniform deviate in [lo, hi): `lo + (hi - lo) * uniform()`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Integer in [0, n) from the high bits (multiply-high; the bias is below
    /// n / 2^64). Returns 0 for n = 0.
    pub fn below(&mut self, n: u64) -> u64 {
        ((u128::from(self.next_u64()) * u128::from(n)) >> 64) as u64
    }

    /// Shuffles `v` in place (Fisher-Yates, from the last element down).
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            let j = self.below(i as u64 + 1) as usize;
            v.swap(i, j);
        }
    }
}

/// The top 53 bits of `bits` as a number in [0, 1).
pub fn unit(bits: u64) -> f64 {
    (bits >> 11) as f64 / (1u64 << 53) as f64
}

/// 64 well-mixed bits from (`seed`, `index`) without state: SplitMix64's
/// finaliser applied to seed + 2^64 / golden ratio + index x 0xBF58476D1CE4E5B9.
/// The same arguments always give the same bits.
pub fn hash(seed: u64, index: u64) -> u64 {
    let mut z = seed
        .wrapping_add(GOLDEN)
        .wrapping_add(index.wrapping_mul(0xBF58_476D_1CE4_E5B9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sequence_is_the_mmix_recurrence_from_the_spread_seed() {
        // Fixed by hand from the definition: the specimen generator's sequence.
        let mut r = Rng::new(1);
        let s0 = GOLDEN | 1;
        let s1 = s0.wrapping_mul(MULTIPLIER).wrapping_add(INCREMENT);
        let s2 = s1.wrapping_mul(MULTIPLIER).wrapping_add(INCREMENT);
        assert_eq!(r.next_u64(), s1);
        assert_eq!(r.uniform(), (s2 >> 11) as f64 / 9007199254740992.0);
        // Seed 0 is a valid seed (the state is kept odd).
        assert_eq!(Rng::new(0).next_u64(), MULTIPLIER.wrapping_add(INCREMENT));
    }

    #[test]
    fn deviates_are_in_range_and_roughly_uniform() {
        let mut r = Rng::new(9);
        let n = 100_000;
        let mut bins = [0usize; 10];
        let mut sum = 0.0;
        for _ in 0..n {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
            sum += u;
            bins[(u * 10.0) as usize] += 1;
        }
        // Mean within 5 standard errors (sd of U(0,1) = 0.2887).
        assert!((sum / n as f64 - 0.5).abs() < 5.0 * 0.2887 / (n as f64).sqrt());
        // Each decile within 5 binomial standard deviations (sd = 94.9).
        for b in bins {
            assert!((b as f64 - 10_000.0).abs() < 5.0 * 94.9, "{bins:?}");
        }
        for _ in 0..1000 {
            let x = r.range(-2.0, 3.0);
            assert!((-2.0..3.0).contains(&x));
        }
    }

    #[test]
    fn below_covers_all_values_and_uses_the_high_bits() {
        let mut r = Rng::new(3);
        let mut seen = [0usize; 4];
        for _ in 0..4000 {
            seen[r.below(4) as usize] += 1;
        }
        // The low two bits of an LCG cycle with period 4; the high bits must not.
        let mut r = Rng::new(3);
        let seq: Vec<u64> = (0..16).map(|_| r.below(4)).collect();
        assert!(seq.chunks(4).any(|c| c != &seq[0..4]), "{seq:?}");
        assert!(seen.iter().all(|&c| c > 850), "{seen:?}");
        assert_eq!(Rng::new(5).below(0), 0);
        assert!((0..1000).all(|_| r.below(7) < 7));
    }

    #[test]
    fn shuffle_is_a_deterministic_permutation() {
        let mut v: Vec<u32> = (0..100).collect();
        Rng::new(11).shuffle(&mut v);
        let mut w: Vec<u32> = (0..100).collect();
        Rng::new(11).shuffle(&mut w);
        assert_eq!(v, w);
        assert_ne!(v, (0..100).collect::<Vec<u32>>());
        v.sort_unstable();
        assert_eq!(v, (0..100).collect::<Vec<u32>>());
    }

    #[test]
    fn hash_depends_on_seed_and_index_only() {
        assert_eq!(hash(7, 12), hash(7, 12));
        assert_ne!(hash(7, 12), hash(7, 13));
        assert_ne!(hash(7, 12), hash(8, 12));
        // Each output bit is set about half the time over consecutive indices.
        let ones: u32 = (0..1000).map(|i| hash(1, i).count_ones()).sum();
        assert!((ones as f64 / 1000.0 - 32.0).abs() < 1.0, "{ones}");
    }
}
