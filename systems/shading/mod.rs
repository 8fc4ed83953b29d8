//! The shading family: the BVH, the primary hits, and per-frame direct lighting.
//!
//! | RON | system | file |
//! |---|---|---|
//! | (always, with geometry) | `build_bvh` | `bvh.rs` |
//! | (always) | `trace_primary` | `primary.rs` |
//! | `Tiles(tile_size: 16, shadows: true)` | `shade_tiles` | `tiles.rs` |

mod bvh;
mod primary;
mod tiles;

pub use bvh::BuildBvh;
pub use primary::TracePrimary;
pub use tiles::{shade_frame, ShadeTiles};

use crate::scene::validate::{count, Invalid};
use crate::schedule::System;
use serde::{Deserialize, Serialize};

/// Which shader runs per frame, with its parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ShadingConfig {
    /// Tile-based direct lighting from the active lights, Lambertian, with shadow rays.
    Tiles {
        /// Tile side, pixels: the unit of parallel work and of ray coherence.
        #[serde(default = "tile_size")]
        tile_size: u32,
        /// Trace shadow rays (off: every light is visible from every point).
        #[serde(default = "yes")]
        shadows: bool,
    },
}

fn tile_size() -> u32 {
    16
}
fn yes() -> bool {
    true
}

impl Default for ShadingConfig {
    fn default() -> Self {
        ShadingConfig::Tiles { tile_size: tile_size(), shadows: true }
    }
}

impl ShadingConfig {
    /// Range checks, naming `field` on failure.
    pub fn validate(&self, field: &str) -> Result<(), Invalid> {
        match self {
            ShadingConfig::Tiles { tile_size, .. } => count(&format!("{field}.tile_size"), *tile_size as u64, 1, 4096),
        }
    }
}

/// The per-frame system for a shading config.
pub fn build(cfg: &ShadingConfig) -> Box<dyn System> {
    match *cfg {
        ShadingConfig::Tiles { tile_size, shadows } => Box::new(ShadeTiles { tile_size, shadows }),
    }
}
