//! The sampling family: draws candidate lights ([`Sample`](crate::components::Sample)
//! entities) from every frame of the VEM.
//!
//! | RON | system | file |
//! |---|---|---|
//! | `Importance(samples: N, xi: .., same_every_frame: ..)` | `sample_importance` | `importance.rs` |

mod importance;

pub use importance::{draw_frame, xi_points, SampleImportance};

use crate::scene::validate::{count, Invalid};
use crate::schedule::System;
use serde::{Deserialize, Serialize};

/// Which sampler runs, with its parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum SamplerConfig {
    /// Per-frame importance sampling of the lat-long map (DESIGN §3).
    Importance {
        /// Samples per frame, N.
        samples: u32,
        /// How the uniform numbers ξ are made.
        #[serde(default)]
        xi: XiPattern,
        /// Use the same ξ in every frame (common random numbers): samples then move with
        /// the map instead of jumping, a cheap temporally coherent baseline.
        #[serde(default)]
        same_every_frame: bool,
    },
}

/// How the 2-D uniform points ξ of a frame are generated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum XiPattern {
    /// Independent uniform points.
    #[default]
    Independent,
    /// Latin hypercube: each of the N strata of either axis holds exactly one point.
    Stratified,
    /// The Halton (2, 3) sequence with a random (Cranley–Patterson) shift per frame.
    Halton,
}

impl SamplerConfig {
    /// Range checks, naming `field` on failure.
    pub fn validate(&self, field: &str) -> Result<(), Invalid> {
        match self {
            SamplerConfig::Importance { samples, .. } => count(&format!("{field}.samples"), *samples as u64, 1, 1 << 20),
        }
    }
}

/// The system for a sampler config.
pub fn build(cfg: &SamplerConfig, seed: u64) -> Box<dyn System> {
    match *cfg {
        SamplerConfig::Importance { samples, xi, same_every_frame } => Box::new(SampleImportance { samples, xi, same_every_frame, seed }),
    }
}
