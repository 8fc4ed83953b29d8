//! Lat-long environment maps: the mapping between directions and texels, lookup, and the
//! sampling distribution, plus the sources a video environment map (VEM) is made from.
//!
//! Convention (Mitsuba 3's `envmap` with identity transform): a unit direction
//! `d = (x, y, z)` maps to `u = fract(atan2(x, −z) / 2π)`, `v = acos(y) / π`; texel
//! `(i, j) = (⌊u·W⌋, ⌊v·H⌋)`, row 0 at the zenith.
//!
//! How the texels make a function of direction is the map's [`Interpolation`]:
//! - `Nearest`: each texel is constant over its cell `[i/W, (i+1)/W) × [j/H, (j+1)/H)`;
//!   sampled by the piecewise-constant [`PiecewiseConstant2D`].
//! - `Bilinear`: the texels are the nodes of a bilinear interpolant, with Mitsuba 3's
//!   placement for lat-long maps: column `i` at `u = (i + ½)/W` (periodic in u, so the
//!   seam interpolates between columns W−1 and 0), row `j` at `v = j/(H − 1)` (rows 0 and
//!   H−1 on the poles; a single row is constant in v); sampled by the continuous
//!   [`PiecewiseBilinear2D`] ([`bilinear`]).
//!
//! Lookup ([`EnvMap::lookup`]), the radiance of a drawn sample ([`EnvMap::sample_radiance`])
//! and the sampling distribution ([`Distribution2D::new`]) all dispatch on the map's mode, so
//! the background, the lights and the reference see one function.

pub mod bilinear;
pub mod distribution;
pub mod io;
pub mod rotate;
pub mod sky;
pub mod source;
pub mod stream;

use glam::{DVec3, Vec2, Vec3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

pub use bilinear::PiecewiseBilinear2D;
pub use distribution::{Distribution2D, EnvSample, PiecewiseConstant2D};
pub use stream::Vem;

/// How a lat-long map's texels become radiance between texel centres (the scene file's
/// `interpolation` of every environment source).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Interpolation {
    /// Each texel is constant over its cell (no filtering). The default: the renderer's
    /// original behaviour, bit for bit.
    #[default]
    Nearest,
    /// Bilinear between texel centres (Mitsuba 3's `filter_type = bilinear` placement):
    /// continuous everywhere, also across the u = 0/1 seam.
    Bilinear,
}

impl Interpolation {
    /// True for the default, [`Interpolation::Nearest`] (left out when a scene is written,
    /// so the reference cache keys of scenes that do not set it stay what they were).
    pub fn is_nearest(&self) -> bool {
        *self == Interpolation::Nearest
    }
}

/// One lat-long HDR frame: `width × height` linear RGB texels, row-major, row 0 at the zenith.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvMap {
    /// Texels per row (azimuth), ≥ 1.
    pub width: usize,
    /// Rows (polar angle), ≥ 1.
    pub height: usize,
    /// Linear RGB radiance, `texels[j * width + i]`.
    pub texels: Vec<Vec3>,
    /// How the texels are interpolated, for lookup and sampling alike.
    pub interpolation: Interpolation,
}

impl EnvMap {
    /// A map of the given texels (row-major, `width · height` of them), nearest-texel.
    pub fn new(width: usize, height: usize, texels: Vec<Vec3>) -> Self {
        debug_assert_eq!(texels.len(), width * height);
        EnvMap { width, height, texels, interpolation: Interpolation::Nearest }
    }

    /// A map of constant radiance `c`, nearest-texel.
    pub fn constant(width: usize, height: usize, c: Vec3) -> Self {
        EnvMap::new(width, height, vec![c; width * height])
    }

    /// The same texels under `interpolation`.
    pub fn with_interpolation(mut self, interpolation: Interpolation) -> Self {
        self.interpolation = interpolation;
        self
    }

    /// Radiance of texel `(i, j)`.
    #[inline]
    pub fn texel(&self, i: usize, j: usize) -> Vec3 {
        self.texels[j * self.width + i]
    }

    /// Radiance `L(d)` seen along unit direction `d`, under the map's interpolation.
    #[inline]
    pub fn lookup(&self, d: Vec3) -> Vec3 {
        match self.interpolation {
            Interpolation::Nearest => {
                let (i, j) = texel_of(dir_to_uv(d), self.width, self.height);
                self.texel(i, j)
            }
            // f64 (u, v): an f32 u resolves only ~10⁻⁷ of a turn, coarse for the lerp
            // weights of wide maps.
            Interpolation::Bilinear => bilinear::eval(self, dir_to_uv_f64(d.as_dvec3())),
        }
    }

    /// [`EnvMap::lookup`] of `d` with `uv = dir_to_uv_f64(d)` computed once by the caller
    /// (a static camera's miss pixels look up the same directions in every frame): the
    /// same value, without the trigonometry.
    #[inline]
    pub fn lookup_with_uv(&self, d: Vec3, uv: (f64, f64)) -> Vec3 {
        match self.interpolation {
            Interpolation::Nearest => self.lookup(d),
            Interpolation::Bilinear => bilinear::eval(self, uv),
        }
    }

    /// Radiance at `(u, v)` ∈ [0, 1]², under the map's interpolation.
    #[inline]
    pub fn eval_uv(&self, uv: (f64, f64)) -> Vec3 {
        match self.interpolation {
            Interpolation::Nearest => {
                let (i, j) = texel_of_f64(uv, self.width, self.height);
                self.texel(i, j)
            }
            Interpolation::Bilinear => bilinear::eval(self, uv),
        }
    }

    /// Radiance at the direction of a sample drawn from this map's [`Distribution2D`]: the
    /// value the sampler's pdf was built for (the sample's own texel, or the interpolant at
    /// its own `(u, v)`, not at its f32 direction, which may round across a texel edge).
    #[inline]
    pub fn sample_radiance(&self, s: &EnvSample) -> Vec3 {
        match self.interpolation {
            Interpolation::Nearest => self.texel(s.texel.0, s.texel.1),
            Interpolation::Bilinear => bilinear::eval(self, s.uv),
        }
    }

    /// The map's power `∫ L(ω) dω` (linear RGB × sr) under its interpolation, exact for the
    /// function [`EnvMap::lookup`] evaluates.
    pub fn power(&self) -> DVec3 {
        let (w, h) = (self.width, self.height);
        match self.interpolation {
            Interpolation::Nearest => (0..w * h).map(|k| self.texels[k].as_dvec3() * texel_solid_angle(k / w, w, h)).sum(),
            Interpolation::Bilinear => bilinear::power(self),
        }
    }

    /// The exact `∫ L(ω) dω` (RGB × sr) over each cell of [`EnvMap::cells`], at
    /// `j · columns + i`: texel × solid angle for `Nearest`, the bilinear interpolant's
    /// closed-form cell integral for `Bilinear` ([`bilinear::cell_powers`]). They add up to
    /// [`EnvMap::power`] up to rounding.
    pub fn cell_powers(&self) -> Vec<DVec3> {
        let (w, h) = (self.width, self.height);
        match self.interpolation {
            Interpolation::Nearest => (0..w * h).map(|k| self.texels[k].as_dvec3() * texel_solid_angle(k / w, w, h)).collect(),
            Interpolation::Bilinear => bilinear::cell_powers(self),
        }
    }

    /// The cells the map's radiance and sampling density are smooth inside: the texels for
    /// `Nearest`, the cells between texel centres for `Bilinear`. Samplers state their bin
    /// probabilities over these cells.
    pub fn cells(&self) -> CellGrid {
        match self.interpolation {
            Interpolation::Nearest => CellGrid { columns: self.width, rows: self.height, u_offset: 0.0 },
            Interpolation::Bilinear => bilinear::cells(self.width, self.height),
        }
    }

    /// The texels the radiance inside cell `(i, j)` of [`EnvMap::cells`] is made of: the
    /// texel itself (four times) for `Nearest`, the cell's four corners for `Bilinear`.
    pub fn cell_texels(&self, i: usize, j: usize) -> [(usize, usize); 4] {
        match self.interpolation {
            Interpolation::Nearest => [(i, j); 4],
            Interpolation::Bilinear => bilinear::cell_corners(self.width, self.height, i, j),
        }
    }

    /// The index of the first texel that is NaN, infinite or negative, if any.
    pub fn first_invalid(&self) -> Option<usize> {
        self.texels.iter().position(|c| !(c.is_finite() && c.min_element() >= 0.0))
    }
}

/// A lat-long grid of cells: `columns × rows` equal steps of `(u − u_offset) mod 1` and of
/// `v`, cell `(i, j)` at index `j · columns + i`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellGrid {
    /// Cells per row (in u), ≥ 1.
    pub columns: usize,
    /// Rows of cells (in v), ≥ 1.
    pub rows: usize,
    /// Where column 0 starts, in u (0 for texels; ½/W for the cells between texel centres).
    pub u_offset: f64,
}

impl CellGrid {
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.columns * self.rows
    }

    /// True for a grid without cells (never for a map's grid).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Cell `(i, j)` holding `(u, v)`, clamped into the grid.
    pub fn cell_of_uv(&self, (u, v): (f64, f64)) -> (usize, usize) {
        let mut x = u - self.u_offset;
        x -= x.floor();
        (((x * self.columns as f64) as usize).min(self.columns - 1), ((v * self.rows as f64) as usize).min(self.rows - 1))
    }

    /// Cell `(i, j)` holding direction `d` (f64 mapping).
    pub fn cell_of(&self, d: Vec3) -> (usize, usize) {
        self.cell_of_uv(dir_to_uv_f64(d.as_dvec3()))
    }

    /// The unit direction through the centre of cell `(i, j)`.
    pub fn center(&self, i: usize, j: usize) -> Vec3 {
        uv_to_dir(self.u_offset + (i as f64 + 0.5) / self.columns as f64, (j as f64 + 0.5) / self.rows as f64)
    }

    /// Solid angle (sr) of a cell in row `j` (every cell of a row has the same).
    pub fn solid_angle(&self, j: usize) -> f64 {
        texel_solid_angle(j, self.columns, self.rows)
    }
}

/// `(u, v)` in [0, 1)² of a unit direction.
#[inline]
pub fn dir_to_uv(d: Vec3) -> Vec2 {
    let (x, y, z) = (d.x as f64, d.y as f64, d.z as f64);
    let mut u = x.atan2(-z) / (2.0 * PI);
    u -= u.floor();
    let v = y.clamp(-1.0, 1.0).acos() / PI;
    Vec2::new(u as f32, v as f32)
}

/// `(u, v)` in [0, 1)² of a direction in f64 (normalised here), for code that must not
/// round across texel edges: the sampler's pdf and the sun splat.
#[inline]
pub fn dir_to_uv_f64(d: DVec3) -> (f64, f64) {
    let n = d.length();
    let mut u = d.x.atan2(-d.z) / (2.0 * PI);
    u -= u.floor();
    (u, (d.y / n).clamp(-1.0, 1.0).acos() / PI)
}

/// Texel `(i, j)` holding the f64 `(u, v)`, clamped into the map (u may round to 1.0).
#[inline]
pub fn texel_of_f64((u, v): (f64, f64), width: usize, height: usize) -> (usize, usize) {
    (((u * width as f64) as usize).min(width - 1), ((v * height as f64) as usize).min(height - 1))
}

/// Unit direction of `(u, v)`: `θ = vπ`, `φ = 2πu`, `d = (sinθ sinφ, cosθ, −sinθ cosφ)`.
#[inline]
pub fn uv_to_dir(u: f64, v: f64) -> Vec3 {
    let (st, ct) = (v * PI).sin_cos();
    let (sp, cp) = (u * 2.0 * PI).sin_cos();
    Vec3::new((st * sp) as f32, ct as f32, (-st * cp) as f32)
}

/// Texel `(i, j)` holding `uv`, clamped into the map.
#[inline]
pub fn texel_of(uv: Vec2, width: usize, height: usize) -> (usize, usize) {
    let i = ((uv.x * width as f32) as usize).min(width - 1);
    let j = ((uv.y * height as f32) as usize).min(height - 1);
    (i, j)
}

/// Direction through the centre of texel `(i, j)`.
#[inline]
pub fn texel_center_dir(i: usize, j: usize, width: usize, height: usize) -> Vec3 {
    uv_to_dir((i as f64 + 0.5) / width as f64, (j as f64 + 0.5) / height as f64)
}

/// Solid angle (sr) of a texel in row `j`: `(2π/W)(cos θ_top − cos θ_bottom)`, evaluated as
/// `(2π/W) · 2 sin(θ_mid) sin(Δθ/2)`, which does not cancel for thin rows of tall maps.
#[inline]
pub fn texel_solid_angle(j: usize, width: usize, height: usize) -> f64 {
    let (t0, t1) = (PI * j as f64 / height as f64, PI * (j + 1) as f64 / height as f64);
    2.0 * PI / width as f64 * 2.0 * (0.5 * (t0 + t1)).sin() * (0.5 * (t1 - t0)).sin()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_directions_map_as_documented() {
        // −Z is the centre column's left edge: u = 0; +X at u = 1/4; +Z at u = 1/2; −X at 3/4.
        let close = |a: Vec2, b: (f32, f32)| (a.x - b.0).abs() < 1e-6 && (a.y - b.1).abs() < 1e-6;
        assert!(close(dir_to_uv(Vec3::new(0.0, 0.0, -1.0)), (0.0, 0.5)));
        assert!(close(dir_to_uv(Vec3::X), (0.25, 0.5)));
        assert!(close(dir_to_uv(Vec3::Z), (0.5, 0.5)));
        assert!(close(dir_to_uv(-Vec3::X), (0.75, 0.5)));
        assert!(dir_to_uv(Vec3::Y).y.abs() < 1e-6);
        assert!((dir_to_uv(-Vec3::Y).y - 1.0).abs() < 1e-6);
    }

    #[test]
    fn uv_round_trip() {
        for k in 0..200 {
            let u = (k as f64 * 0.618_033_988_7).fract();
            let v = 0.01 + 0.98 * (k as f64 * 0.414_213_562).fract();
            let uv = dir_to_uv(uv_to_dir(u, v));
            assert!((uv.x as f64 - u).abs() < 1e-5 || (uv.x as f64 - u).abs() > 1.0 - 1e-5);
            assert!((uv.y as f64 - v).abs() < 1e-5);
        }
    }

    #[test]
    fn texel_solid_angles_sum_to_sphere() {
        let (w, h) = (7, 5);
        let total: f64 = (0..h).map(|j| w as f64 * texel_solid_angle(j, w, h)).sum();
        assert!((total - 4.0 * PI).abs() < 1e-12);
    }
}
