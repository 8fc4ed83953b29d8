//! The weighted sum over the live lights, `E(x) = Σ_j c_j · max(0, n·ω_j) · V(x, ω_j)` (the
//! irradiance term of paper Eq. 2), on 8×8-pixel blocks of the sample grid: the blocks of
//! the visibility masks ([`VisibilityCache::index`]), so a light's shadow tests for a block
//! are one 64-bit word.
//!
//! The sum has two parts, each defined so that the order the lights are added in cannot
//! change a bit:
//! - **lights of constant radiance** (no radiance track) are summed exactly: each term is
//!   rounded to a multiple of a quantum `q` (a power of two chosen from the lights, see
//!   [`ActiveLights::quantum_for`](crate::resources::ActiveLights::quantum_for)) and accumulated in `f64`, where sums of such multiples below `2^53 · q`
//!   are exact integers. Integer addition is associative, so a frame's image can be kept
//!   incrementally (add the lights born, subtract the lights that died) and still be the
//!   one a sum from zero gives: in any shard, on any thread count;
//! - **lights whose radiance changes every frame** (a radiance track) are summed from zero
//!   in every frame in `f32`, in light-id order, with the same operations whatever path
//!   asks.
//!
//! A pixel's irradiance is `f32(Σ_fixed · q) + Σ_f32`. The kernels are written as straight
//! loops over 64 lanes that the compiler vectorises; on x86-64 with AVX2 the same loops are
//! compiled for it too and picked at run time (IEEE operations, no contraction into FMAs:
//! the same bits either way).

use crate::envmap::dir_to_uv_f64;
use crate::resources::{GBuffer, PrimaryHit, VisibilityCache};
use glam::{Vec3, Vec3A};

/// Lanes per block (8×8 samples).
pub const LANES: usize = 64;

/// `1.5 · 2^52`: adding and subtracting it rounds an `f64` below `2^51` in magnitude to the
/// nearest integer (ties to even) with plain additions, which vectorise.
const ROUND: f64 = 6755399441055744.0;

/// Surface normals of a block's samples, one array per axis (zero for samples that miss
/// or lie outside the image: their cosine is 0, so no light adds to them).
#[derive(Clone, Debug)]
pub struct BlockNormals(pub [[f32; LANES]; 3]);

/// The static part of the sum: every block's normals, from the G-buffer.
#[derive(Clone, Debug)]
pub struct BlockGeometry {
    /// Blocks per row, `⌈W/8⌉`.
    pub blocks_x: usize,
    /// Per block (row-major), the normals of its samples.
    pub normals: Vec<BlockNormals>,
    /// Per block, the `(u, v)` of each miss sample's direction (`dir_to_uv_f64`), computed
    /// once: the environment look-up of every frame needs no trigonometry.
    pub miss_uv: Vec<[(f64, f64); LANES]>,
}

impl BlockGeometry {
    /// The blocks of a G-buffer's sample grid.
    pub fn of(gbuffer: &GBuffer) -> BlockGeometry {
        let (w, h) = (gbuffer.width, gbuffer.height);
        let blocks_x = w.div_ceil(8);
        let mut normals = vec![BlockNormals([[0.0; LANES]; 3]); VisibilityCache::words(w, h)];
        let mut miss_uv = vec![[(0.0, 0.0); LANES]; normals.len()];
        for y in 0..h {
            for x in 0..w {
                let k = VisibilityCache::index(x, y, w);
                match gbuffer.pixels[y * w + x] {
                    PrimaryHit::Hit { normal, .. } => {
                        let n = &mut normals[k / LANES].0;
                        (n[0][k % LANES], n[1][k % LANES], n[2][k % LANES]) = (normal.x, normal.y, normal.z);
                    }
                    PrimaryHit::Miss { dir } => miss_uv[k / LANES][k % LANES] = dir_to_uv_f64(dir.as_dvec3()),
                }
            }
        }
        BlockGeometry { blocks_x, normals, miss_uv }
    }
}

/// `n·ω` as every path computes it, `(n.x·ω.x + n.y·ω.y) + n.z·ω.z` in `f32`: whether a
/// sample is lit (`> 0`) must be decided the same way by the mask tracer and the sum.
#[inline(always)]
pub fn cos_theta(n: Vec3A, d: Vec3A) -> f32 {
    n.x * d.x + n.y * d.y + n.z * d.z
}

/// One light's term of the sum: its direction, radiance this frame and shadow-test words
/// (one per block; `None`: every sample sees it).
#[derive(Clone, Copy, Debug)]
pub struct Term<'a> {
    /// Unit direction towards the light.
    pub dir: Vec3A,
    /// Radiance weight.
    pub radiance: Vec3,
    /// Shadow-test words, or `None` without shadows.
    pub mask: Option<&'a [u64]>,
}

impl Term<'_> {
    #[inline(always)]
    fn word(&self, block: usize) -> u64 {
        self.mask.map_or(u64::MAX, |m| m[block])
    }
}

/// `max(0, n·ω) · V` per lane: the cosine where the sample is lit and its bit is set, else 0.
#[inline(always)]
fn weights(n: &BlockNormals, word: u64, d: Vec3A) -> [f32; LANES] {
    let mut w = [0.0f32; LANES];
    for half in 0..2 {
        let bits = (word >> (32 * half)) as u32;
        for i in 0..32 {
            let k = 32 * half + i;
            let cos = n.0[0][k] * d.x + n.0[1][k] * d.y + n.0[2][k] * d.z;
            w[k] = if bits & (1u32 << i) != 0 && cos > 0.0 { cos } else { 0.0 };
        }
    }
    w
}

/// Adds (`sign = 1`) or subtracts (`sign = −1`) terms to a block's exact sums `acc`
/// (per channel, in units of `q`; `inv_q = 1/q`).
#[inline(always)]
fn fixed_body(acc: &mut [[f64; LANES]; 3], n: &BlockNormals, block: usize, terms: &[(Term, f64)], inv_q: f64) {
    for (t, sign) in terms {
        let word = t.word(block);
        if word == 0 {
            continue;
        }
        let w = weights(n, word, t.dir);
        let s = sign * inv_q;
        for (c, a) in t.radiance.to_array().into_iter().zip(acc.iter_mut()) {
            for k in 0..LANES {
                a[k] += ((c * w[k]) as f64 * s + ROUND) - ROUND;
            }
        }
    }
}

/// Adds terms in their order to a block's `f32` sums.
#[inline(always)]
fn float_body(acc: &mut [[f32; LANES]; 3], n: &BlockNormals, block: usize, terms: &[Term]) {
    for t in terms {
        let word = t.word(block);
        if word == 0 {
            continue;
        }
        let w = weights(n, word, t.dir);
        for (c, a) in t.radiance.to_array().into_iter().zip(acc.iter_mut()) {
            for k in 0..LANES {
                a[k] += c * w[k];
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)] // compiled for AVX2, called only after the run-time check
unsafe fn fixed_avx2(acc: &mut [[f64; LANES]; 3], n: &BlockNormals, block: usize, terms: &[(Term, f64)], inv_q: f64) {
    fixed_body(acc, n, block, terms, inv_q)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)] // compiled for AVX2, called only after the run-time check
unsafe fn float_avx2(acc: &mut [[f32; LANES]; 3], n: &BlockNormals, block: usize, terms: &[Term]) {
    float_body(acc, n, block, terms)
}

fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static HAS: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *HAS.get_or_init(|| std::arch::is_x86_feature_detected!("avx2"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// Adds each `(term, sign)` (sign ±1) to block `block`'s exact sums, in units of `q`.
pub fn add_fixed(acc: &mut [[f64; LANES]; 3], n: &BlockNormals, block: usize, terms: &[(Term, f64)], q: f64) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        #[allow(unsafe_code)]
        // SAFETY: the CPU has AVX2 (checked at run time).
        return unsafe { fixed_avx2(acc, n, block, terms, 1.0 / q) };
    }
    fixed_body(acc, n, block, terms, 1.0 / q)
}

/// Adds the terms, in their order, to block `block`'s `f32` sums.
pub fn add_float(acc: &mut [[f32; LANES]; 3], n: &BlockNormals, block: usize, terms: &[Term]) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        #[allow(unsafe_code)]
        // SAFETY: the CPU has AVX2 (checked at run time).
        return unsafe { float_avx2(acc, n, block, terms) };
    }
    float_body(acc, n, block, terms)
}

/// Lane `k`'s irradiance from a block's two sums: `f32(fixed · q) + float`.
#[inline]
pub fn irradiance(fixed: &[[f64; LANES]; 3], float: &[[f32; LANES]; 3], k: usize, q: f64) -> Vec3 {
    Vec3::new((fixed[0][k] * q) as f32 + float[0][k], (fixed[1][k] * q) as f32 + float[1][k], (fixed[2][k] * q) as f32 + float[2][k])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block() -> BlockNormals {
        let mut n = BlockNormals([[0.0; LANES]; 3]);
        for k in 0..LANES {
            let v = Vec3A::new((k as f32 * 0.37).sin(), 0.8, (k as f32 * 0.11).cos()).normalize();
            (n.0[0][k], n.0[1][k], n.0[2][k]) = (v.x, v.y, v.z);
        }
        n
    }

    /// Adding lights in any order, and subtracting some again, gives the bits of summing the
    /// rest from zero; and both kernels (AVX2 and baseline) agree bit for bit.
    #[test]
    fn exact_sum_is_order_independent() {
        let n = block();
        let masks: Vec<Vec<u64>> = (0..20u64).map(|j| vec![j.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1]).collect();
        let terms: Vec<Term> = (0..20)
            .map(|j| Term {
                dir: Vec3A::new((j as f32).cos(), 0.7, (j as f32).sin()).normalize(),
                radiance: Vec3::new(1.0 + j as f32 * 13.1, 0.3 / (1.0 + j as f32), 1e3 * j as f32),
                mask: Some(&masks[j][..]),
            })
            .collect();
        let q = crate::resources::ActiveLights::quantum_for(terms.iter().map(|t| t.radiance.max_element() as f64).sum());
        let fwd: Vec<(Term, f64)> = terms.iter().map(|t| (*t, 1.0)).collect();
        let mut a = [[0.0; LANES]; 3];
        add_fixed(&mut a, &n, 0, &fwd, q);
        let mut b = [[0.0; LANES]; 3];
        let rev: Vec<(Term, f64)> = fwd.iter().rev().copied().collect();
        add_fixed(&mut b, &n, 0, &rev[..5], q);
        add_fixed(&mut b, &n, 0, &[(terms[3], 1.0), (terms[7], 1.0)], q);
        add_fixed(&mut b, &n, 0, &rev[5..], q);
        add_fixed(&mut b, &n, 0, &[(terms[3], -1.0), (terms[7], -1.0)], q);
        assert_eq!(a.map(|c| c.map(f64::to_bits)), b.map(|c| c.map(f64::to_bits)));
        let mut c = [[0.0; LANES]; 3];
        fixed_body(&mut c, &n, 0, &fwd, 1.0 / q);
        assert_eq!(a.map(|c| c.map(f64::to_bits)), c.map(|c| c.map(f64::to_bits)));
        let (mut f, mut g) = ([[0.0f32; LANES]; 3], [[0.0f32; LANES]; 3]);
        add_float(&mut f, &n, 0, &terms);
        float_body(&mut g, &n, 0, &terms);
        assert_eq!(f.map(|c| c.map(f32::to_bits)), g.map(|c| c.map(f32::to_bits)));
        // The exact sum is close to the float one.
        for k in 0..LANES {
            let e = irradiance(&a, &[[0.0; LANES]; 3], k, q);
            let d = Vec3::new(f[0][k], f[1][k], f[2][k]);
            assert!((e - d).abs().max_element() <= 1e-4 * d.abs().max_element().max(1.0), "{e} vs {d}");
        }
    }
}
