//! Importance sampling of a lat-long map: [`Distribution2D`] picks the distribution of the
//! map's [`Interpolation`]. This file holds the nearest-texel one, a piecewise-constant 2-D
//! distribution over the image, `p(u, v) ∝ luminance · sin θ`, turned into a solid-angle
//! pdf `p(ω) = p(u, v) / (2π² sin θ)`; the bilinear one is in [`super::bilinear`].
//!
//! CDFs are f64: with f32 a texel 10⁹ times brighter than the rest leaves the dim texels'
//! CDF steps below the f32 resolution of the running sum, and they are never drawn.

use super::bilinear::PiecewiseBilinear2D;
use super::{CellGrid, EnvMap, Interpolation};
use crate::color::luminance_f64;
use glam::Vec3;
use std::f64::consts::PI;

/// Piecewise-constant 1-D distribution over `n` equal bins of [0, 1).
#[derive(Clone, Debug, PartialEq)]
pub struct Distribution1D {
    /// Non-negative bin weights.
    pub func: Vec<f64>,
    /// `cdf[0] = 0`, `cdf[n] = 1`, non-decreasing; empty weights give a zero `integral`.
    pub cdf: Vec<f64>,
    /// `Σ func / n`: the integral of the step function over [0, 1).
    pub integral: f64,
}

impl Distribution1D {
    /// Build from weights (negative or non-finite weights are treated as 0).
    pub fn new(weights: impl IntoIterator<Item = f64>) -> Self {
        let func: Vec<f64> = weights.into_iter().map(|w| if w.is_finite() && w > 0.0 { w } else { 0.0 }).collect();
        let n = func.len();
        let mut cdf = Vec::with_capacity(n + 1);
        cdf.push(0.0);
        let mut acc = 0.0;
        for &f in &func {
            acc += f;
            cdf.push(acc);
        }
        let sum = acc;
        if sum > 0.0 {
            for c in &mut cdf {
                *c /= sum;
            }
            cdf[n] = 1.0;
        }
        Distribution1D { func, cdf, integral: sum / n.max(1) as f64 }
    }

    /// Number of bins.
    pub fn len(&self) -> usize {
        self.func.len()
    }

    /// True when there are no bins.
    pub fn is_empty(&self) -> bool {
        self.func.is_empty()
    }

    /// Draw `x ∈ [0, 1)` from `ξ ∈ [0, 1)`: returns `(x, pdf(x), bin)`. Bins of zero weight are
    /// never returned. Requires `integral > 0`.
    pub fn sample(&self, xi: f64) -> (f64, f64, usize) {
        let n = self.func.len();
        let xi = xi.clamp(0.0, 1.0);
        // Largest bin b with cdf[b] <= xi, skipping zero-width bins (cdf[b] == cdf[b+1]).
        let mut b = self.cdf.partition_point(|&c| c <= xi).saturating_sub(1).min(n - 1);
        while self.func[b] == 0.0 && b > 0 {
            b -= 1; // only reachable at xi == 1 where the last bins are empty
        }
        while self.func[b] == 0.0 && b + 1 < n {
            b += 1;
        }
        let width = self.cdf[b + 1] - self.cdf[b];
        let t = if width > 0.0 { ((xi - self.cdf[b]) / width).clamp(0.0, 1.0) } else { 0.5 };
        // Keep x inside the bin even when t rounds to 1.
        let x = ((b as f64 + t) / n as f64).min((b as f64 + 1.0 - 1e-12) / n as f64).max(b as f64 / n as f64);
        (x, self.func[b] / self.integral, b)
    }

    /// Density at `x ∈ [0, 1)` with respect to `dx`.
    pub fn pdf(&self, x: f64) -> f64 {
        if self.integral <= 0.0 {
            return 0.0;
        }
        let n = self.func.len();
        let b = ((x * n as f64) as usize).min(n - 1);
        self.func[b] / self.integral
    }
}

/// A directional sample drawn from an environment map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvSample {
    /// Unit direction ω.
    pub dir: Vec3,
    /// Solid-angle pdf `p(ω)` (1/sr).
    pub pdf: f64,
    /// Texel `(i, j)` the direction lies in.
    pub texel: (usize, usize),
    /// The `(u, v)` drawn (v kept off the poles), in f64: where the sample's radiance is
    /// evaluated ([`EnvMap::sample_radiance`]), as the f32 `dir` may round across an edge.
    pub uv: (f64, f64),
}

/// The sampling distribution of one lat-long frame, as the frame's [`Interpolation`] asks.
#[derive(Clone, Debug, PartialEq)]
pub enum Distribution2D {
    /// For `Nearest` maps: piecewise constant per texel.
    Constant(PiecewiseConstant2D),
    /// For `Bilinear` maps: piecewise bilinear between texel centres.
    Bilinear(PiecewiseBilinear2D),
}

impl Distribution2D {
    /// Build the distribution of `map`'s interpolation. Texels of zero (or negative, or
    /// non-finite) luminance get weight 0.
    pub fn new(map: &EnvMap) -> Self {
        match map.interpolation {
            Interpolation::Nearest => Distribution2D::Constant(PiecewiseConstant2D::new(map)),
            Interpolation::Bilinear => Distribution2D::Bilinear(PiecewiseBilinear2D::new(map)),
        }
    }

    /// `∫ p̃(u, v) du dv` of the unnormalised density; 0 for an all-black frame.
    pub fn integral(&self) -> f64 {
        match self {
            Distribution2D::Constant(d) => d.integral(),
            Distribution2D::Bilinear(d) => d.integral(),
        }
    }

    /// True when the frame has no light to sample.
    pub fn is_black(&self) -> bool {
        !(self.integral() > 0.0)
    }

    /// Draw a direction from `ξ ∈ [0, 1)²`. `None` only for an all-black frame.
    #[inline]
    pub fn sample(&self, xi: (f64, f64)) -> Option<EnvSample> {
        match self {
            Distribution2D::Constant(d) => d.sample(xi),
            Distribution2D::Bilinear(d) => d.sample(xi),
        }
    }

    /// Solid-angle pdf `p(ω)` of drawing unit direction `d` (1/sr): the density
    /// [`Distribution2D::sample`] draws from.
    #[inline]
    pub fn pdf(&self, d: Vec3) -> f64 {
        match self {
            Distribution2D::Constant(dist) => dist.pdf(d),
            Distribution2D::Bilinear(dist) => dist.pdf(d),
        }
    }

    /// The cells the density is smooth inside (the map's [`EnvMap::cells`]).
    pub fn cells(&self) -> CellGrid {
        match self {
            Distribution2D::Constant(d) => CellGrid { columns: d.width, rows: d.height, u_offset: 0.0 },
            Distribution2D::Bilinear(d) => d.cells(),
        }
    }

    /// Probability that [`Distribution2D::sample`] lands in cell `(i, j)` of
    /// [`Distribution2D::cells`]; the cells' probabilities sum to 1 (0 for a black frame).
    pub fn cell_probability(&self, i: usize, j: usize) -> f64 {
        match self {
            Distribution2D::Constant(d) => d.texel_probability(i, j),
            Distribution2D::Bilinear(d) => d.cell_probability(i, j),
        }
    }
}

/// The piecewise-constant 2-D sampling distribution of one nearest-texel lat-long frame: a
/// marginal over rows and a conditional per row, weights `luminance(texel) · sin θ_centre`.
#[derive(Clone, Debug, PartialEq)]
pub struct PiecewiseConstant2D {
    /// Map width (columns, u).
    pub width: usize,
    /// Map height (rows, v).
    pub height: usize,
    /// One distribution over u per row.
    pub rows: Vec<Distribution1D>,
    /// Distribution over v of the rows' integrals.
    pub marginal: Distribution1D,
}

impl PiecewiseConstant2D {
    /// Build from a frame. Texels of zero (or negative, or non-finite) luminance get weight 0.
    pub fn new(map: &EnvMap) -> Self {
        let (w, h) = (map.width, map.height);
        let rows: Vec<Distribution1D> = (0..h)
            .map(|j| {
                let sin_t = (PI * (j as f64 + 0.5) / h as f64).sin();
                // Luminance in f64: texels near f32::MAX would overflow an f32 weight to ∞.
                Distribution1D::new((0..w).map(|i| luminance_f64(map.texel(i, j)) * sin_t))
            })
            .collect();
        let marginal = Distribution1D::new(rows.iter().map(|r| r.integral));
        PiecewiseConstant2D { width: w, height: h, rows, marginal }
    }

    /// `∫ p̃(u, v) du dv` of the unnormalised weights; 0 for an all-black frame.
    pub fn integral(&self) -> f64 {
        self.marginal.integral
    }

    /// True when the frame has no light to sample.
    pub fn is_black(&self) -> bool {
        !(self.integral() > 0.0)
    }

    /// Probability that [`PiecewiseConstant2D::sample`] lands in texel `(i, j)`; the texels'
    /// probabilities sum to 1 (0 for an all-black frame).
    pub fn texel_probability(&self, i: usize, j: usize) -> f64 {
        let bin = |d: &Distribution1D, k: usize| if d.integral > 0.0 { d.func[k] / (d.integral * d.len() as f64) } else { 0.0 };
        bin(&self.marginal, j) * bin(&self.rows[j], i)
    }

    /// Draw a direction from `ξ ∈ [0, 1)²`. `None` only for an all-black frame.
    pub fn sample(&self, xi: (f64, f64)) -> Option<EnvSample> {
        if self.is_black() {
            return None;
        }
        let (v, pdf_v, j) = self.marginal.sample(xi.1);
        let (u, pdf_u, i) = self.rows[j].sample(xi.0);
        let v = off_pole(v);
        let sin_t = (v * PI).sin();
        let pdf = pdf_u * pdf_v / (2.0 * PI * PI * sin_t);
        Some(EnvSample { dir: super::uv_to_dir(u, v), pdf, texel: (i, j), uv: (u, v) })
    }

    /// Solid-angle pdf `p(ω)` of drawing unit direction `d` (1/sr).
    pub fn pdf(&self, d: Vec3) -> f64 {
        if self.is_black() {
            return 0.0;
        }
        let (u, v) = super::dir_to_uv_f64(d.as_dvec3());
        let v = off_pole(v);
        let sin_t = (v * PI).sin();
        let j = ((v * self.height as f64) as usize).min(self.height - 1);
        let pdf_v = self.marginal.func[j] / self.marginal.integral;
        let pdf_u = self.rows[j].pdf(u);
        pdf_u * pdf_v / (2.0 * PI * PI * sin_t)
    }
}

/// `v` kept off the poles, where `sin θ = 0` would make the solid-angle pdf infinite.
/// `ξ = 0` lands exactly on the zenith; sample and pdf both use the clamped value, so they
/// agree, and the set of clamped points has measure zero.
#[inline]
pub(crate) fn off_pole(v: f64) -> f64 {
    v.clamp(f64::EPSILON, 1.0 - f64::EPSILON)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_d_sample_inverts_cdf_and_skips_empty_bins() {
        let d = Distribution1D::new([0.0, 1.0, 0.0, 3.0]);
        for k in 0..1000 {
            let xi = k as f64 / 1000.0;
            let (x, pdf, b) = d.sample(xi);
            assert!(b == 1 || b == 3, "bin {b} at xi {xi}");
            assert!((pdf - d.pdf(x)).abs() < 1e-12);
            assert_eq!(((x * 4.0) as usize), b);
        }
        let (_, _, b) = d.sample(1.0 - f64::EPSILON);
        assert_eq!(b, 3);
        let (_, _, b) = d.sample(0.0);
        assert_eq!(b, 1);
    }

    #[test]
    fn f32_cdf_loses_dim_texels_that_f64_keeps() {
        // One texel 1e9 × the others: in f32 the running sum absorbs every dim texel, so
        // their CDF steps vanish and they can never be drawn. This pins the choice of f64.
        let n = 1000;
        let weights: Vec<f64> = (0..n).map(|i| if i == 0 { 1e9 } else { 1.0 }).collect();
        let mut acc32 = 0f32;
        let cdf32: Vec<f32> = weights
            .iter()
            .map(|&w| {
                acc32 += w as f32;
                acc32
            })
            .collect();
        let dim_steps_f32 = cdf32.windows(2).filter(|p| p[1] > p[0]).count();
        assert_eq!(dim_steps_f32, 0, "f32 CDF keeps no step for the dim texels");
        let d = Distribution1D::new(weights.iter().copied());
        let dim_steps_f64 = d.cdf[1..].windows(2).filter(|p| p[1] > p[0]).count();
        assert_eq!(dim_steps_f64, n - 1);
    }

    #[test]
    fn black_map_samples_nothing() {
        let d = PiecewiseConstant2D::new(&EnvMap::constant(8, 4, Vec3::ZERO));
        assert!(d.is_black());
        assert!(d.sample((0.3, 0.7)).is_none());
        assert_eq!(d.pdf(Vec3::Y), 0.0);
    }
}
