//! Seeded, reproducible random numbers.
//!
//! Every random stream is keyed by integers such as (scene seed, frame, sample index), so a
//! result never depends on the order work is done in or on the number of threads.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg32;

/// SplitMix64 finaliser: a bijective 64-bit mix with good avalanche.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Hash of a key of up to four integers; distinct keys give unrelated values.
#[inline]
pub fn hash_key(key: [u64; 4]) -> u64 {
    key.iter().fold(0x9e37_79b9_7f4a_7c15, |h, &k| mix64(h ^ mix64(k.wrapping_add(0x632b_e59b_d9b4_e019))))
}

/// A PCG32 stream for `key`.
pub fn stream(key: [u64; 4]) -> Pcg32 {
    Pcg32::seed_from_u64(hash_key(key))
}

/// A uniform f64 in [0, 1) from the stream (53 random bits).
#[inline]
pub fn uniform_f64(rng: &mut Pcg32) -> f64 {
    (rng.random::<u64>() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A uniform f64 in [0, 1) from a hash value (53 of its bits).
#[inline]
pub fn unit_from_hash(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Radical inverse of `i` in base `b` (van der Corput), for Halton points.
pub fn radical_inverse(mut i: u64, b: u64) -> f64 {
    let inv = 1.0 / b as f64;
    let (mut f, mut r) = (inv, 0.0);
    while i > 0 {
        r += (i % b) as f64 * f;
        i /= b;
        f *= inv;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let mut s1 = stream([1, 2, 3, 0]);
        let mut s2 = stream([1, 2, 3, 0]);
        let mut s3 = stream([1, 2, 4, 0]);
        let x1 = uniform_f64(&mut s1);
        assert_eq!(x1, uniform_f64(&mut s2));
        assert_ne!(x1, uniform_f64(&mut s3));
        assert!((0.0..1.0).contains(&x1));
    }

    #[test]
    fn radical_inverse_base2() {
        assert_eq!(radical_inverse(1, 2), 0.5);
        assert_eq!(radical_inverse(2, 2), 0.25);
        assert_eq!(radical_inverse(3, 2), 0.75);
        assert!((radical_inverse(1, 3) - 1.0 / 3.0).abs() < 1e-15);
    }
}
