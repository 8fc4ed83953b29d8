//! The clustering family: turns samples into lights ([`Light`](crate::components::Light),
//! [`Lifetime`](crate::components::Lifetime)). Activation and shading do not know which
//! clusterer made the lights.
//!
//! | RON | system | file |
//! |---|---|---|
//! | `PerFrame` | `cluster_per_frame` | `per_frame.rs` |
//! | `KMeans(k: 512, alpha: 3.0, beta: 3.0, gamma: 1.0, ..)` | `cluster_kmeans` | `kmeans/` |

pub mod kmeans;
mod per_frame;

pub use kmeans::{Assignment, ClusterKMeans, KMeansInit, KMeansParams, LuminanceScale, Metric, RadianceMode};
pub use per_frame::ClusterPerFrame;

use crate::scene::validate::{count, non_negative, Invalid};
use crate::schedule::System;
use serde::{Deserialize, Serialize};

/// Which clusterer runs, with its parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ClustererConfig {
    /// The paper's baseline: every sample is a light for its own frame only.
    PerFrame,
    /// The paper's method: k-means over direction, luminance and time of all samples of all
    /// frames (see [`kmeans`] for the parameter table).
    KMeans {
        /// Number of clusters (= lights).
        k: u32,
        /// Weight α of the position term.
        #[serde(default = "kmeans::default_alpha")]
        alpha: f32,
        /// Weight β of the luminance term.
        #[serde(default = "kmeans::default_beta")]
        beta: f32,
        /// Weight γ of the time term.
        #[serde(default = "kmeans::default_gamma")]
        gamma: f32,
        /// Cap on assignment steps.
        #[serde(default = "kmeans::default_max_iterations")]
        max_iterations: u32,
        /// Seed of the initial centres; `None` uses the schedule's seed.
        #[serde(default)]
        seed: Option<u64>,
        /// How the first centres are chosen.
        #[serde(default)]
        init: KMeansInit,
        /// Linear or log luminance in the metric.
        #[serde(default)]
        luminance: LuminanceScale,
        /// Eq. 8 span average, or per-frame sums.
        #[serde(default)]
        radiance: RadianceMode,
        /// Hamerly's bounds (`true`) or brute force; the result is the same.
        #[serde(default = "kmeans::default_accelerate")]
        accelerate: bool,
    },
}

impl ClustererConfig {
    /// Range checks, naming `field` on failure.
    pub fn validate(&self, field: &str) -> Result<(), Invalid> {
        match self {
            ClustererConfig::PerFrame => Ok(()),
            ClustererConfig::KMeans { k, alpha, beta, gamma, max_iterations, .. } => {
                count(&format!("{field}.k"), *k as u64, 1, 1 << 26)?;
                non_negative(&format!("{field}.alpha"), *alpha)?;
                non_negative(&format!("{field}.beta"), *beta)?;
                non_negative(&format!("{field}.gamma"), *gamma)?;
                if alpha + beta + gamma <= 0.0 {
                    return Err((format!("{field}.alpha"), "at least one of alpha, beta, gamma must be > 0".into()));
                }
                count(&format!("{field}.max_iterations"), *max_iterations as u64, 1, 1_000_000)
            }
        }
    }
}

/// The system for a clusterer config; `seed` is the schedule's.
pub fn build(cfg: &ClustererConfig, seed: u64) -> Box<dyn System> {
    match *cfg {
        ClustererConfig::PerFrame => Box::new(ClusterPerFrame),
        ClustererConfig::KMeans { k, alpha, beta, gamma, max_iterations, seed: own, init, luminance, radiance, accelerate } => {
            Box::new(ClusterKMeans {
                params: KMeansParams {
                    k,
                    metric: Metric { alpha: alpha as f64, beta: beta as f64, gamma: gamma as f64 },
                    max_iterations,
                    seed: own.unwrap_or(seed),
                    init,
                    luminance,
                    radiance,
                    assignment: if accelerate { Assignment::Hamerly } else { Assignment::BruteForce },
                },
            })
        }
    }
}
