//! The metrics family: how far a rendered sequence is from ground truth and how much more
//! it flickers. Pure functions over images (`&[Vec3]` linear RGB, or `&[f32]` intensities),
//! and the two per-frame systems `compare` schedules with them:
//!
//! | system | file | scheduled when |
//! |---|---|---|
//! | `record_reference` | `record.rs` | the run is `compare`'s ground truth |
//! | `measure` | `measure.rs` | the run is a method `compare` scores |
//!
//! ## Definitions
//!
//! Every metric is computed on a per-pixel **intensity** `X`, in two ways, always both
//! reported and labelled ([`Intensity`]):
//! - `linear`: `X = 2^exposure · Y(rgb)`, the Rec. 709 luminance `Y` of the linear image
//!   scaled by the scene's `output.exposure` (so 1 is "white" in the scene's own units);
//! - `display`: `X = Y(tonemap(2^exposure · rgb))`, the luminance of the display-referred
//!   [0, 1] image after the scene's exposure and tone map, before sRGB encoding.
//!
//! With `X` a rendered frame, `X̂` the reference, `N` the number of pixels (all of them,
//! background included, as in the paper), per frame `t`:
//! - `RMSE(t) = √((1/N) Σ_i (X_i − X̂_i)²)`;
//! - `relMSE(t) = (1/N) Σ_i (X_i − X̂_i)² / (X̂_i² + ε)`, `ε = 10⁻²` ([`REL_MSE_EPSILON`]);
//! - temporal inconsistency (Wan et al. 2011; paper Eq. 9), for `t = 0 … F−2`:
//!   `E(t) = (1/N) Σ_i w_i |ΔX_i(t) − ΔX̂_i(t)|`, `ΔX(t) = X(t) − X(t+1)`,
//!   `w_i = |X_i(t) − X̂_i(t)| + 1`;
//! - brightness `b(t) = Σ_{i∈S} Y_i / Σ_{i∈S} Ŷ_i`, the linear luminance summed over the
//!   pixels `S` that see geometry (all pixels if none do): 1 means the frame carries the
//!   reference's total light, whatever its noise.
//!
//! The means over a sequence are plain means of the per-frame values (`F` values for RMSE
//! and relMSE, `F − 1` for E).

mod error;
mod inconsistency;
mod measure;
mod record;

pub use error::{brightness, rel_mse, rmse, REL_MSE_EPSILON};
pub use inconsistency::{inconsistency, inconsistency_series};
pub use measure::Measure;
pub use record::RecordReference;

use crate::color::{display, luminance, ToneMap};
use crate::scene::Scene;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Which per-pixel intensity a metric is computed on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Intensity {
    /// `2^exposure · luminance(rgb)`.
    Linear,
    /// `luminance(tonemap(2^exposure · rgb))` ∈ [0, 1].
    Display,
}

impl Intensity {
    /// Both intensities, in report order.
    pub const BOTH: [Intensity; 2] = [Intensity::Linear, Intensity::Display];

    /// Short label used in reports (`lin`, `disp`).
    pub fn label(self) -> &'static str {
        match self {
            Intensity::Linear => "lin",
            Intensity::Display => "disp",
        }
    }

    /// Intensity of one linear RGB pixel.
    #[inline]
    pub fn of(self, c: Vec3, exposure: f32, tone_map: ToneMap) -> f32 {
        match self {
            Intensity::Linear => exposure.exp2() * luminance(c),
            Intensity::Display => luminance(display(c, exposure, tone_map)),
        }
    }
}

/// The intensity image of a linear RGB image.
pub fn intensity(img: &[Vec3], which: Intensity, exposure: f32, tone_map: ToneMap) -> Vec<f32> {
    img.iter().map(|&c| which.of(c, exposure, tone_map)).collect()
}

/// The per-frame errors of one frame against its reference, on one intensity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameError {
    /// Root-mean-square error.
    pub rmse: f64,
    /// Relative mean squared error with [`REL_MSE_EPSILON`].
    pub rel_mse: f64,
}

impl FrameError {
    /// Errors of intensities `x` against `reference`.
    pub fn of(x: &[f32], reference: &[f32]) -> FrameError {
        FrameError { rmse: rmse(x, reference), rel_mse: rel_mse(x, reference, REL_MSE_EPSILON) }
    }
}

/// How intensities are made from linear RGB: the scene's exposure and tone map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Look {
    /// Exposure, stops.
    pub exposure: f32,
    /// Tone map.
    pub tone_map: ToneMap,
}

impl Look {
    /// The look of a scene's previews.
    pub fn of(scene: &Scene) -> Look {
        Look { exposure: scene.output.exposure, tone_map: scene.output.tone_map }
    }

    /// `[linear, display]` intensities of a linear RGB image.
    pub fn both(self, img: &[Vec3]) -> [Vec<f32>; 2] {
        Intensity::BOTH.map(|i| intensity(img, i, self.exposure, self.tone_map))
    }
}
