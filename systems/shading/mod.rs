//! The shading family: the BVH, the primary hits, and per-frame direct lighting.
//!
//! | RON | system | file |
//! |---|---|---|
//! | (always, with geometry) | `build_bvh` | `bvh.rs` |
//! | (always) | `trace_primary` | `primary.rs` |
//! | `Tiles(tile_size: 16, shadows: true, masks: OnBirth)` | `shade_tiles` (+ `trace_masks` with `masks: UpFront`) | `tiles.rs`, `accumulate.rs`, `prepare.rs` |
//! | `Reference(spp: 1024, mis: true, points: Sobol, same_every_frame: true, shadows: true)` | `shade_reference` | `reference.rs` |
//!
//! `Reference` is ground truth (per-pixel sampling of the frame's environment and the
//! cosine lobe, MIS-combined, on stratified sample sets) and, with a small `spp` and fresh
//! random numbers, the per-pixel Monte Carlo method. It needs no lights: a schedule with it skips sampling, clustering and
//! activation ([`ShadingConfig::uses_lights`]).

pub mod accumulate;
mod bvh;
mod prepare;
mod primary;
mod reference;
mod tiles;
mod visibility;

pub use bvh::BuildBvh;
pub use prepare::TraceMasks;
pub use primary::TracePrimary;
pub use reference::{render_reference, PixelPoints, Reference, ReferenceImage, ReferenceParams, ShadeReference};
pub use tiles::{shade_frame, shade_frame_with, LightSum, Masks, ShadeTiles, Tiles};
pub use visibility::{trace_masks, CacheVisibility};

use crate::envmap::EnvMap;
use crate::scene::validate::{count, Invalid};
use crate::schedule::System;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The environment of frame `t`, made on demand (`res.vem`), or an error naming the
/// `system` that needed it.
fn frame_env(res: &crate::resources::Resources, t: u32, system: &'static str) -> Result<Arc<EnvMap>> {
    if t >= res.frame_count {
        return Err(Error::System { system, message: format!("no environment frame {t}") });
    }
    res.vem.frame(t)
}

/// Serde default of the shaders' `true` flags.
fn yes() -> bool {
    true
}

/// Which shader runs per frame, with its parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ShadingConfig {
    /// Tile-based direct lighting from the active lights, Lambertian, with shadow rays.
    Tiles(Tiles),
    /// Per-pixel Monte Carlo (MIS of the frame's environment and the cosine lobe, Sobol
    /// sets) with `spp` samples per
    /// pixel: ground truth at high `spp` (see `reference.rs` for the parameter table).
    Reference(Reference),
}

impl Default for ShadingConfig {
    fn default() -> Self {
        ShadingConfig::Tiles(Tiles::default())
    }
}

impl ShadingConfig {
    /// Range checks, naming `field` on failure.
    pub fn validate(&self, field: &str) -> Result<(), Invalid> {
        match self {
            ShadingConfig::Tiles(p) => count(&format!("{field}.tile_size"), p.tile_size as u64, 1, 4096),
            ShadingConfig::Reference(p) => {
                count(&format!("{field}.spp"), p.spp as u64, 1, 1 << 24)?;
                match p.noise {
                    Some(x) if !(x.is_finite() && x > 0.0) => {
                        Err((format!("{field}.noise"), format!("must be a finite relative noise > 0 (e.g. 0.002), got {x}")))
                    }
                    _ => Ok(()),
                }
            }
        }
    }

    /// True when the shader lights the frame from the active lights (so the schedule needs
    /// sampling, clustering and activation); false for `Reference`, which samples the
    /// environment per pixel itself.
    pub fn uses_lights(&self) -> bool {
        match self {
            ShadingConfig::Tiles(_) => true,
            ShadingConfig::Reference(_) => false,
        }
    }

    /// True when the frames depend on the schedule's seed, beyond the lights they are lit
    /// by: `Tiles` draws nothing (every active light, every pixel); `Reference` draws each
    /// surface pixel's directions from the seed (with `same_every_frame` too: the frames
    /// then share them). No shader draws for a pixel that sees no geometry: it shows the
    /// environment.
    pub fn uses_seed(&self) -> bool {
        match self {
            ShadingConfig::Tiles(_) => false,
            ShadingConfig::Reference(_) => true,
        }
    }

    /// True when the shader traces shadow rays (and so needs the BVH's occlusion queries,
    /// and, with persistent lights, can reuse them).
    pub fn traces_shadows(&self) -> bool {
        match self {
            ShadingConfig::Tiles(p) => p.shadows,
            ShadingConfig::Reference(p) => p.shadows,
        }
    }

    /// True when every light's shadow mask is to be traced before the first frame
    /// (`trace_masks`), so that frames are only the sum over the lights.
    pub fn masks_up_front(&self) -> bool {
        match self {
            ShadingConfig::Tiles(p) => p.shadows && p.masks == Masks::UpFront,
            ShadingConfig::Reference(_) => false,
        }
    }

    /// True when the shader reads the visibility masks of `cache_visibility` for lights
    /// that have one.
    pub fn reads_visibility_masks(&self) -> bool {
        self.uses_lights() && self.traces_shadows()
    }

    /// The per-pixel estimator's samples per pixel, for shaders that sample the
    /// environment themselves (`None` for shaders lit by the active lights).
    pub fn samples_per_pixel(&self) -> Option<u32> {
        match self {
            ShadingConfig::Tiles(_) => None,
            ShadingConfig::Reference(p) => Some(p.spp),
        }
    }

    /// For shaders that sample per pixel: how many of a primary sample's samples (at most)
    /// come from the environment's pdf and how many from the cosine lobe, with
    /// `pixel_samples` primary samples per pixel (`None` for shaders lit by lights).
    pub fn environment_and_cosine_samples(&self, pixel_samples: u32) -> Option<(u32, u32)> {
        match self {
            ShadingConfig::Tiles(_) => None,
            ShadingConfig::Reference(p) => Some(p.split(pixel_samples)),
        }
    }

    /// The ground truth `compare` uses when a scene names none: `Reference(spp: 1024)`.
    pub fn ground_truth() -> ShadingConfig {
        ShadingConfig::Reference(Reference::default())
    }

    /// True when the shader estimates its own noise (a half-sample difference in
    /// `res.half_diff`), as ground truth must.
    pub fn estimates_own_noise(&self) -> bool {
        match self {
            ShadingConfig::Tiles(_) => false,
            ShadingConfig::Reference(_) => true,
        }
    }

    /// The same shader with `spp` samples per pixel, for shaders that have a per-pixel
    /// budget (`None` otherwise).
    pub fn with_samples_per_pixel(&self, spp: u32) -> Option<ShadingConfig> {
        match self {
            ShadingConfig::Tiles(_) => None,
            ShadingConfig::Reference(p) => Some(ShadingConfig::Reference(Reference { spp, ..*p })),
        }
    }

    /// What a ground-truth shader renders with, seed included: the reference cache's key
    /// (`None` for shaders that are not ground truth).
    pub fn ground_truth_params(&self, seed: u64) -> Option<ReferenceParams> {
        match *self {
            ShadingConfig::Tiles(_) => None,
            ShadingConfig::Reference(config) => Some(ReferenceParams { config, seed }),
        }
    }

    /// One small configuration of every variant (and of its options worth testing): the
    /// contract tests run each through the user's path, with every light source.
    pub fn presets() -> Vec<(&'static str, ShadingConfig)> {
        vec![
            ("tiles", ShadingConfig::Tiles(Tiles::default())),
            ("tiles-small-no-shadows", ShadingConfig::Tiles(Tiles { tile_size: 5, shadows: false, masks: Masks::OnBirth })),
            ("tiles-up-front", ShadingConfig::Tiles(Tiles { masks: Masks::UpFront, ..Tiles::default() })),
            ("reference", ShadingConfig::Reference(Reference { spp: 64, ..Reference::default() })),
            (
                "reference-independent-fresh",
                ShadingConfig::Reference(Reference {
                    spp: 64,
                    mis: false,
                    points: PixelPoints::Independent,
                    same_every_frame: false,
                    ..Reference::default()
                }),
            ),
            ("reference-noise-target", ShadingConfig::Reference(Reference { spp: 256, noise: Some(0.05), ..Reference::default() })),
        ]
    }

    /// The per-frame system for this config; `seed` is the schedule's.
    pub fn build(&self, seed: u64) -> Box<dyn System> {
        match *self {
            ShadingConfig::Tiles(params) => Box::new(ShadeTiles::new(params)),
            ShadingConfig::Reference(config) => Box::new(ShadeReference::new(ReferenceParams { config, seed })),
        }
    }
}
