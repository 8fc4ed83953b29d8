//! The clustering family: turns samples into lights ([`Light`](crate::components::Light),
//! [`Lifetime`](crate::components::Lifetime)). Activation and shading do not know which
//! clusterer made the lights.
//!
//! | RON | system | file |
//! |---|---|---|
//! | `PerFrame` | `cluster_per_frame` | `per_frame.rs` |

mod per_frame;

pub use per_frame::ClusterPerFrame;

use crate::scene::validate::Invalid;
use crate::schedule::System;
use serde::{Deserialize, Serialize};

/// Which clusterer runs, with its parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ClustererConfig {
    /// The paper's baseline: every sample is a light for its own frame only.
    PerFrame,
}

impl ClustererConfig {
    /// Range checks, naming `field` on failure.
    pub fn validate(&self, _field: &str) -> Result<(), Invalid> {
        match self {
            ClustererConfig::PerFrame => Ok(()),
        }
    }
}

/// The system for a clusterer config.
pub fn build(cfg: &ClustererConfig, _seed: u64) -> Box<dyn System> {
    match cfg {
        ClustererConfig::PerFrame => Box::new(ClusterPerFrame),
    }
}
