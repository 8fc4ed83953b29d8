//! Owen-scrambled Sobol points in two dimensions: the per-pixel sample sets of the
//! reference.
//!
//! The first two Sobol dimensions form a (0, 2)-sequence in base 2: every prefix of 2^m
//! points puts exactly one point in each of the 2^m elementary intervals of any shape
//! (2^a × 2^b cells, a + b = m). Nested uniform (Owen) scrambling keeps that structure and
//! makes every point uniform on [0, 1)², so an estimate over a scrambled set is unbiased
//! and two sets scrambled with independent seeds are independent estimates, which is what
//! an honest error estimate of a stratified estimator needs. For integrands with
//! discontinuities (shadow edges) the variance of a scrambled net falls as `O(N^-3/2)`
//! rather than the `O(N^-1)` of independent points.
//!
//! The scramble is the hash-based nested uniform scramble (Laine and Karras 2011, with
//! the constants of Vegdahl's improved hash as used by Burley 2020, "Practical Hash-based
//! Owen Scrambling"): a seeded hash applied to the bit-reversed value, whose bit `b`
//! depends only on the seed and the bits above `b`, which is what makes it an Owen
//! scramble.

/// Sobol dimension 1 generator: direction numbers of the primitive polynomial `x + 1`,
/// `v₀ = 2³¹`, `v_k = v_{k−1} ⊕ (v_{k−1} >> 1)` (the Pascal matrix mod 2).
const SOBOL_DIM1: [u32; 32] = {
    let mut v = [0u32; 32];
    v[0] = 1 << 31;
    let mut k = 1;
    while k < 32 {
        v[k] = v[k - 1] ^ (v[k - 1] >> 1);
        k += 1;
    }
    v
};

/// The unscrambled point `i` of the 2-D Sobol sequence as 32-bit fixed-point fractions:
/// dimension 0 is the base-2 radical inverse (van der Corput), dimension 1 the Sobol
/// dimension with generator [`SOBOL_DIM1`].
#[inline]
pub fn sobol_2d(i: u32) -> (u32, u32) {
    let x = i.reverse_bits();
    let mut y = 0u32;
    let mut bits = i;
    let mut k = 0;
    while bits != 0 {
        if bits & 1 != 0 {
            y ^= SOBOL_DIM1[k];
        }
        bits >>= 1;
        k += 1;
    }
    (x, y)
}

/// A nested uniform (Owen) scramble of the 32-bit fraction `x` keyed by `seed`.
#[inline]
pub fn owen_scramble(x: u32, seed: u32) -> u32 {
    let mut v = x.reverse_bits();
    v = v.wrapping_add(seed);
    v ^= v.wrapping_mul(0x6c50_b47c);
    v ^= v.wrapping_mul(0xb82f_1e52);
    v ^= v.wrapping_mul(0xc7af_e638);
    v ^= v.wrapping_mul(0x8d22_f6e6);
    v.reverse_bits()
}

/// Point `i` of the Sobol sequence scrambled by the two per-dimension seeds, in [0, 1)².
#[inline]
pub fn scrambled_sobol_2d(i: u32, seeds: (u32, u32)) -> (f64, f64) {
    let (x, y) = sobol_2d(i);
    (to_unit(owen_scramble(x, seeds.0)), to_unit(owen_scramble(y, seeds.1)))
}

/// A 32-bit fraction as an f64 in [0, 1); the lowest bits are kept (f64 holds all 32).
#[inline]
fn to_unit(x: u32) -> f64 {
    x as f64 * (1.0 / 4_294_967_296.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every elementary interval of area 2^-m holds exactly one of the first 2^m points.
    fn is_net(points: &[(f64, f64)], m: u32) -> bool {
        (0..=m).all(|a| {
            let (nx, ny) = (1usize << a, 1usize << (m - a));
            let mut seen = vec![false; nx * ny];
            points.iter().all(|&(x, y)| {
                let c = ((x * nx as f64) as usize) * ny + (y * ny as f64) as usize;
                !std::mem::replace(&mut seen[c], true)
            })
        })
    }

    #[test]
    fn unscrambled_and_scrambled_prefixes_are_0_m_2_nets() {
        for m in 0..=8 {
            let raw: Vec<_> = (0..1u32 << m).map(|i| sobol_2d(i)).map(|(x, y)| (to_unit(x), to_unit(y))).collect();
            assert!(is_net(&raw, m), "raw, m = {m}");
            for seed in [(1, 2), (0xdead_beef, 0x1234_5678), (7, 7)] {
                let s: Vec<_> = (0..1u32 << m).map(|i| scrambled_sobol_2d(i, seed)).collect();
                assert!(is_net(&s, m), "scrambled {seed:?}, m = {m}");
            }
        }
    }

    #[test]
    fn scramble_is_a_permutation_that_keeps_prefix_intervals() {
        // Owen: values sharing their top b bits still share them after the scramble.
        for seed in [3u32, 0x9e37_79b9] {
            for b in 1..12 {
                for k in 0..200u32 {
                    let x = k.wrapping_mul(0x2545_f491);
                    let y = x ^ ((1u32 << (32 - b)) - 1) & k.wrapping_mul(0x68e3_1da4);
                    let (sx, sy) = (owen_scramble(x, seed), owen_scramble(y, seed));
                    assert_eq!(sx >> (32 - b), sy >> (32 - b));
                }
            }
        }
    }

    #[test]
    fn scrambled_points_are_uniform_over_seeds() {
        // One point (index 5) over many seeds: its x and y are uniform (chi-square, 16 bins,
        // 15 dof: 99.9th percentile 37.7).
        let n = 16_000;
        let mut bins = [[0u32; 16]; 2];
        for s in 0..n {
            let h = (s as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            let (x, y) = scrambled_sobol_2d(5, ((h >> 32) as u32, h as u32));
            bins[0][(x * 16.0) as usize] += 1;
            bins[1][(y * 16.0) as usize] += 1;
        }
        for b in bins {
            let e = n as f64 / 16.0;
            let chi2: f64 = b.iter().map(|&o| (o as f64 - e).powi(2) / e).sum();
            assert!(chi2 < 37.7, "chi-square {chi2}");
        }
    }
}
