//! The shading family: the BVH, the primary hits, and per-frame direct lighting.
//!
//! | RON | system | file |
//! |---|---|---|
//! | (always, with geometry) | `build_bvh` | `bvh.rs` |
//! | (always) | `trace_primary` | `primary.rs` |
//! | `Tiles(tile_size: 16, shadows: true)` | `shade_tiles` | `tiles.rs` |
//! | `Reference(spp: 1024, mis: false, same_every_frame: true, shadows: true)` | `shade_reference` | `reference.rs` |
//!
//! `Reference` is ground truth (per-pixel importance sampling of the frame's environment)
//! and, with a small `spp` and fresh random numbers, the per-pixel importance-sampling
//! method. It needs no lights: a schedule with it skips sampling, clustering and
//! activation ([`ShadingConfig::uses_lights`]).

mod bvh;
mod primary;
mod reference;
mod tiles;
mod visibility;

pub use bvh::BuildBvh;
pub use primary::TracePrimary;
pub use reference::{render_reference, ReferenceImage, ReferenceParams, ShadeReference, PIXEL_FILTER};
pub use tiles::{shade_frame, shade_frame_with, ShadeTiles};
pub use visibility::CacheVisibility;

use crate::components::EnvFrame;
use crate::envmap::EnvMap;
use crate::scene::validate::{count, Invalid};
use crate::schedule::System;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The environment of frame `t`, or an error naming the `system` that needed it.
fn frame_env(world: &hecs::World, t: u32, system: &'static str) -> Result<Arc<EnvMap>> {
    world
        .query::<&EnvFrame>()
        .iter()
        .find(|f| f.index == t)
        .map(|f| f.map.clone())
        .ok_or_else(|| Error::System { system, message: format!("no environment frame {t}") })
}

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
    /// Per-pixel importance sampling of the frame's environment with `spp` samples per
    /// pixel: ground truth at high `spp` (see `reference.rs` for the parameter table).
    Reference {
        /// Samples per pixel, M.
        #[serde(default = "reference_spp")]
        spp: u32,
        /// Alternate environment and cosine-hemisphere samples, balance heuristic.
        #[serde(default)]
        mis: bool,
        /// The same random numbers in every frame (per pixel and sample index), so the
        /// reference's own noise largely cancels in temporal differences.
        #[serde(default = "yes")]
        same_every_frame: bool,
        /// Trace shadow rays.
        #[serde(default = "yes")]
        shadows: bool,
    },
}

fn reference_spp() -> u32 {
    1024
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
            ShadingConfig::Reference { spp, .. } => count(&format!("{field}.spp"), *spp as u64, 1, 1 << 24),
        }
    }

    /// True when the shader lights the frame from the active lights (so the schedule needs
    /// sampling, clustering and activation); false for `Reference`, which samples the
    /// environment per pixel itself.
    pub fn uses_lights(&self) -> bool {
        matches!(self, ShadingConfig::Tiles { .. })
    }
}

/// The per-frame system for a shading config.
pub fn build(cfg: &ShadingConfig) -> Box<dyn System> {
    match *cfg {
        ShadingConfig::Tiles { tile_size, shadows } => Box::new(ShadeTiles { tile_size, shadows }),
        ShadingConfig::Reference { spp, mis, same_every_frame, shadows } => {
            Box::new(ShadeReference::new(spp, mis, same_every_frame, shadows))
        }
    }
}
