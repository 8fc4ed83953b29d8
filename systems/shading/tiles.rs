//! `shade_tiles` — tile-based direct lighting from the active lights.
//!
//! | parameter | type | default | effect |
//! |---|---|---|---|
//! | `tile_size` | u32 | 16 | tile side in primary samples (pixels with one sample per pixel; the unit of parallel work) |
//! | `shadows` | bool | `true` | trace an any-hit shadow ray per (pixel, light) with `n·ω > 0` |
//!
//! ```ron
//! shading: Tiles(tile_size: 16, shadows: true),
//! ```
//!
//! A surface pixel gets `Lo = (albedo/π) · Σ_j c_j · max(0, n·ω_j) · V(x, ω_j)` (paper Eq. 2
//! with the lights' weights); a miss shows the current frame's environment `L(d, t)`.
//! Within a tile the loop runs light by light over the tile's pixels, so consecutive
//! shadow rays share a direction and walk the same BVH nodes; each pixel still sums its
//! lights in id order, so the image does not depend on the thread count.

use crate::accel::Accel;
use crate::envmap::EnvMap;
use crate::resources::{ActiveLights, GBuffer, PrimaryHit, Resources, VisibilityCache};
use crate::schedule::{params_of, Role, System};
use crate::{Error, Result};
use glam::{Vec3, Vec3A};
use hecs::World;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The parameters of `shade_tiles`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tiles {
    /// Tile side, pixels, in [1, 4096]: the unit of parallel work and of ray coherence.
    #[serde(default = "tile_size")]
    pub tile_size: u32,
    /// Trace shadow rays (off: every light is visible from every point).
    #[serde(default = "super::yes")]
    pub shadows: bool,
}

fn tile_size() -> u32 {
    16
}

impl Default for Tiles {
    fn default() -> Self {
        Tiles { tile_size: tile_size(), shadows: true }
    }
}

/// Shades the current frame into the framebuffer.
pub struct ShadeTiles {
    /// The parameters.
    pub params: Tiles,
    /// The sample-grid buffer, kept between frames (used with sub-pixel samples only).
    grid: Vec<Vec3>,
}

impl ShadeTiles {
    /// The system with these parameters.
    pub fn new(params: Tiles) -> Self {
        ShadeTiles { params, grid: Vec::new() }
    }
}

impl System for ShadeTiles {
    fn name(&self) -> &'static str {
        "shade_tiles"
    }

    fn role(&self) -> Role {
        Role::Shader
    }

    fn params(&self) -> serde_json::Value {
        params_of(&self.params)
    }

    fn run(&mut self, _world: &mut World, res: &mut Resources) -> Result<()> {
        let t = res.frame;
        let env = super::frame_env(res, t, "shade_tiles")?;
        let gbuffer =
            res.gbuffer.as_ref().ok_or_else(|| Error::System { system: "shade_tiles", message: "trace_primary did not run".into() })?;
        let Tiles { tile_size, shadows } = self.params;
        // With sub-pixel samples, the frame is shaded on the sample grid and box-filtered.
        let mut grid = if gbuffer.sub > 1 { std::mem::take(&mut self.grid) } else { std::mem::take(&mut res.framebuffer) };
        if grid.len() != gbuffer.pixels.len() {
            grid = crate::budget::try_vec(gbuffer.pixels.len(), Vec3::ZERO, "the framebuffer")?;
        }
        let accel = if shadows { res.accel.as_ref() } else { None };
        let (w, h) = (gbuffer.width, gbuffer.height);
        let vis = if shadows { res.visibility.as_ref() } else { None };
        let rays = shade_frame_with(gbuffer, &env, &res.active, accel, vis, w, h, tile_size as usize, &mut grid);
        if gbuffer.sub > 1 {
            gbuffer.resolve_into(&grid, &mut res.framebuffer)?;
            self.grid = grid;
        } else {
            res.framebuffer = grid;
        }
        res.stats.shadow_rays.push(rays + vis.map_or(0, |v| v.rays_this_frame));
        Ok(())
    }
}

/// Shade a `w × h` frame into `out` (row-major) from the G-buffer, the environment for
/// misses and the active lights; with `accel`, lights are shadow-tested by tracing. Returns
/// the number of shadow rays traced.
#[allow(clippy::too_many_arguments)]
pub fn shade_frame(
    gbuffer: &GBuffer,
    env: &EnvMap,
    lights: &ActiveLights,
    accel: Option<&Accel>,
    w: usize,
    h: usize,
    tile: usize,
    out: &mut [Vec3],
) -> u64 {
    shade_frame_with(gbuffer, env, lights, accel, None, w, h, tile, out)
}

/// [`shade_frame`] that takes a light's shadow tests from its mask in `vis` when it has one
/// (see `cache_visibility`), and traces the others.
#[allow(clippy::too_many_arguments)]
pub fn shade_frame_with(
    gbuffer: &GBuffer,
    env: &EnvMap,
    lights: &ActiveLights,
    accel: Option<&Accel>,
    vis: Option<&VisibilityCache>,
    w: usize,
    h: usize,
    tile: usize,
    out: &mut [Vec3],
) -> u64 {
    let masks: Vec<Option<&[u64]>> = lights.ids.iter().map(|id| vis.and_then(|v| v.masks.get(id)).map(Vec::as_slice)).collect();
    let tile = tile.max(1);
    let (tx, ty) = (w.div_ceil(tile), h.div_ceil(tile));
    let tiles: Vec<(Vec<Vec3>, u64)> = (0..tx * ty)
        .into_par_iter()
        .map(|k| {
            let (x0, y0) = ((k % tx) * tile, (k / tx) * tile);
            let (x1, y1) = ((x0 + tile).min(w), (y0 + tile).min(h));
            shade_tile(gbuffer, env, lights, &masks, accel, w, (x0, y0, x1, y1))
        })
        .collect();
    let mut rays = 0;
    for (k, (pixels, r)) in tiles.into_iter().enumerate() {
        rays += r;
        let (x0, y0) = ((k % tx) * tile, (k / tx) * tile);
        let x1 = (x0 + tile).min(w);
        for (row, chunk) in pixels.chunks(x1 - x0).enumerate() {
            let start = (y0 + row) * w + x0;
            out[start..start + chunk.len()].copy_from_slice(chunk);
        }
    }
    rays
}

fn shade_tile(
    gbuffer: &GBuffer,
    env: &EnvMap,
    lights: &ActiveLights,
    masks: &[Option<&[u64]>],
    accel: Option<&Accel>,
    w: usize,
    (x0, y0, x1, y1): (usize, usize, usize, usize),
) -> (Vec<Vec3>, u64) {
    // The tile's surface points, gathered once so the light loop runs over a dense array,
    // and the 8×8-pixel blocks they fall in (the blocks of the visibility masks) with each
    // block's bounding box of shadow-ray origins: the sub-bundles of the cull below.
    let mut points: Vec<(usize, Vec3A, Vec3A)> = Vec::new();
    let mut pixel_index: Vec<usize> = Vec::new();
    let mut block_of: Vec<usize> = Vec::new();
    let blocks_x = (x1 - 1) / 8 - x0 / 8 + 1;
    let mut blocks = vec![(Vec3A::splat(f32::MAX), Vec3A::splat(f32::MIN)); blocks_x * ((y1 - 1) / 8 - y0 / 8 + 1)];
    let mut pixels = Vec::with_capacity((x1 - x0) * (y1 - y0));
    for y in y0..y1 {
        for x in x0..x1 {
            match gbuffer.pixels[y * w + x] {
                PrimaryHit::Miss { dir } => pixels.push(env.lookup(dir)),
                PrimaryHit::Hit { origin, normal, .. } => {
                    let b = (y / 8 - y0 / 8) * blocks_x + (x / 8 - x0 / 8);
                    blocks[b] = (blocks[b].0.min(origin), blocks[b].1.max(origin));
                    points.push((pixels.len(), origin, normal));
                    pixel_index.push(VisibilityCache::index(x, y, w));
                    block_of.push(b);
                    pixels.push(Vec3::ZERO);
                }
            }
        }
    }
    let mut clear = vec![false; blocks.len()];
    let mut irradiance = vec![Vec3::ZERO; points.len()];
    let mut rays = 0u64;
    let (lo, hi) = points.iter().fold((Vec3A::splat(f32::MAX), Vec3A::splat(f32::MIN)), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    for ((dir, radiance), mask) in lights.dirs.iter().zip(&lights.radiance).zip(masks.iter()) {
        // A tile's rays towards one light form a parallel bundle: when it misses every mesh,
        // none of them is occluded (an exact cull, see `Accel::beam_clear`).
        let accel = accel.filter(|a| mask.is_some() || points.is_empty() || !a.beam_clear(lo, hi, *dir));
        // One loop per case, so the common ones (a mask, or nothing to test) run without
        // a branch on the case per pixel; each adds the same terms in the same order.
        let lit = points.iter().map(|p| p.2.dot(*dir)).zip(pixel_index.iter()).zip(irradiance.iter_mut());
        match (accel, mask) {
            (Some(_), Some(m)) => {
                for ((cos, &px), e) in lit {
                    if cos > 0.0 && VisibilityCache::bit(m, px) {
                        *e += *radiance * cos;
                    }
                }
            }
            (Some(a), None) => {
                // The same cull per 8×8 block (boxes over the block's surface points, lit or
                // not): a block's rays that cannot reach a mesh need no tracing even when the
                // tile's as a whole can.
                // (One block is the tile itself, whose bundle just failed the test.)
                for (c, &(lo, hi)) in clear.iter_mut().zip(&blocks) {
                    *c = blocks.len() > 1 && (lo.x > hi.x || a.beam_clear(lo, hi, *dir));
                }
                for ((((cos, _), e), &(_, origin, _)), &b) in lit.zip(&points).zip(&block_of) {
                    if cos > 0.0 {
                        if !clear[b] {
                            rays += 1;
                            if a.occluded(origin, *dir) {
                                continue;
                            }
                        }
                        *e += *radiance * cos;
                    }
                }
            }
            (None, _) => {
                for ((cos, _), e) in lit {
                    if cos > 0.0 {
                        *e += *radiance * cos;
                    }
                }
            }
        }
    }
    for (k, &(p, _, _)) in points.iter().enumerate() {
        let y = y0 + p / (x1 - x0);
        let x = x0 + p % (x1 - x0);
        let PrimaryHit::Hit { brdf, .. } = gbuffer.pixels[y * w + x] else { unreachable!() };
        pixels[p] = brdf * irradiance[k];
    }
    (pixels, rays)
}
