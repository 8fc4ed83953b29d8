//! The clustering metric `D(u,v) = α·P + β·L + γ·T` (paper Eq. 3–6) and the
//! points it measures.
//!
//! Samples are mapped once to [`Point`]s whose luminance and time coordinates are already
//! divided by their normalisers (`max Lum` and `F`), so `L = |u.lum − v.lum|` and
//! `T = |u.time − v.time|` are plain differences and a centroid is a plain mean. Each term
//! is a (pseudo-)metric — the great-circle angle on the sphere, absolute differences on the
//! line — so any non-negative weighted sum is one too, which is what lets the Hamerly bounds
//! in `lloyd.rs` skip distance evaluations without changing a single assignment.

use super::LuminanceScale;
use crate::components::Sample;
use crate::{Error, Result};
use glam::DVec3;

/// A sample or a centroid in the space the metric measures: S² × ℝ × ℝ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Direction. Unit for samples and centroids; the angle term does not depend on length.
    pub dir: DVec3,
    /// Luminance coordinate in [0, 1]: see [`LuminanceNorm`].
    pub lum: f64,
    /// Time coordinate: frame / F, in [0, 1).
    pub time: f64,
}

/// The three terms of the metric for one pair, each in [0, 1], before weighting.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Terms {
    /// Position: angle between the directions / π.
    pub p: f64,
    /// Luminance: |Lum_u − Lum_v| / max Lum (or the log form).
    pub l: f64,
    /// Time: |fr_u − fr_v| / F.
    pub t: f64,
}

/// The weights of `D = α·P + β·L + γ·T`. All ≥ 0 and finite, not all 0 (the scene
/// validator checks this).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metric {
    /// Weight α of the position term.
    pub alpha: f64,
    /// Weight β of the luminance term.
    pub beta: f64,
    /// Weight γ of the time term.
    pub gamma: f64,
}

/// `P = arccos(clamp(u·v, −1, 1)) / π`, evaluated as `atan2(|u×v|, u·v) / π`.
///
/// The two are equal for unit vectors, but `acos` loses half the digits near 0 and π
/// (an error of 1e-16 in `u·v` becomes ~1e-8 in the angle), which would break the
/// triangle inequality at the level the accelerated assignment relies on; `atan2` keeps
/// full relative precision everywhere and does not need the inputs to be exactly unit.
#[inline]
pub fn angle_term(u: DVec3, v: DVec3) -> f64 {
    u.cross(v).length().atan2(u.dot(v)) * std::f64::consts::FRAC_1_PI
}

impl Metric {
    /// The paper's weights: α = 3, β = 3, γ = 1.
    pub const PAPER: Metric = Metric { alpha: 3.0, beta: 3.0, gamma: 1.0 };

    /// The unweighted terms of `D(u, v)`.
    #[inline]
    pub fn terms(&self, u: &Point, v: &Point) -> Terms {
        Terms { p: angle_term(u.dir, v.dir), l: (u.lum - v.lum).abs(), t: (u.time - v.time).abs() }
    }

    /// `D(u, v) = α·P + β·L + γ·T`.
    #[inline]
    pub fn distance(&self, u: &Point, v: &Point) -> f64 {
        self.alpha * angle_term(u.dir, v.dir) + self.beta * (u.lum - v.lum).abs() + self.gamma * (u.time - v.time).abs()
    }

    /// `α + β + γ`: no two points made by [`points`] are farther apart than this. Used
    /// as the scale of the safety margin of the bound tests.
    pub fn scale(&self) -> f64 {
        self.alpha + self.beta + self.gamma
    }
}

/// How environment luminance maps to the luminance coordinate of a [`Point`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LuminanceNorm {
    /// Linear or log.
    pub scale: LuminanceScale,
    /// Largest `env_luminance` over all samples (0 when there are none).
    pub max: f64,
    /// Log mode's reference luminance: the smallest positive sample luminance (0 when none).
    pub reference: f64,
}

impl LuminanceNorm {
    /// The normaliser for `samples` (any order).
    pub fn new(samples: &[Sample], scale: LuminanceScale) -> LuminanceNorm {
        let max = samples.iter().map(|s| s.env_luminance as f64).fold(0.0, f64::max);
        // Not the median: on a sun-sky map most samples are on the sun, and a reference that
        // bright would leave the whole sky in the linear regime, near 0.
        let reference = samples.iter().map(|s| s.env_luminance as f64).filter(|&l| l > 0.0).fold(f64::INFINITY, f64::min);
        let reference = if reference.is_finite() { reference } else { 0.0 };
        LuminanceNorm { scale, max, reference }
    }

    /// The coordinate of luminance `lum`, in [0, 1]. With a maximum of 0 every coordinate
    /// is 0, so the luminance term vanishes instead of dividing by zero.
    ///
    /// - `Linear`: `lum / max` (paper Eq. 5);
    /// - `Log`: `ln(1 + lum/ref) / ln(1 + max/ref)`, `ref` = the smallest positive sample
    ///   luminance, so the whole sampled range is logarithmic (a factor 2 anywhere weighs
    ///   about the same) and a sun 10⁵× brighter than the sky no longer squeezes all sky
    ///   differences towards 0. Scale-invariant, and 0 stays 0.
    pub fn coord(&self, lum: f64) -> f64 {
        if self.max <= 0.0 {
            return 0.0;
        }
        match self.scale {
            LuminanceScale::Linear => lum / self.max,
            LuminanceScale::Log => (lum / self.reference).ln_1p() / (self.max / self.reference).ln_1p(),
        }
    }

    /// The luminance whose coordinate is `c` (inverse of [`LuminanceNorm::coord`]), for the
    /// centroid luminance of a [`Cluster`](crate::components::Cluster).
    pub fn luminance(&self, c: f64) -> f64 {
        if self.max <= 0.0 {
            return 0.0;
        }
        match self.scale {
            LuminanceScale::Linear => c * self.max,
            LuminanceScale::Log => self.reference * (c * (self.max / self.reference).ln_1p()).exp_m1(),
        }
    }
}

/// Map samples (in the order given) to points; `frame_count` is F (values < 1 count as 1).
/// Fails on a sample with a non-finite or zero direction, or a non-finite or negative
/// luminance, or a non-finite weight: those would turn into NaN lights.
pub fn points(samples: &[Sample], frame_count: u32, norm: &LuminanceNorm) -> Result<Vec<Point>> {
    let f = frame_count.max(1) as f64;
    samples
        .iter()
        .map(|s| {
            let dir = s.dir.as_dvec3();
            let len = dir.length();
            if !(len.is_finite() && len > 0.0) || !s.weight.is_finite() || !(s.env_luminance.is_finite() && s.env_luminance >= 0.0) {
                return Err(Error::NonFinite {
                    what: format!("clustering: sample {} (dir {}, weight {}, luminance {})", s.id, s.dir, s.weight, s.env_luminance),
                });
            }
            Ok(Point { dir: dir / len, lum: norm.coord(s.env_luminance as f64), time: s.frame as f64 / f })
        })
        .collect()
}
