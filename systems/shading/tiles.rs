//! `shade_tiles` — tile-based direct lighting from the active lights.
//!
//! | parameter | type | default | effect |
//! |---|---|---|---|
//! | `tile_size` | u32 | 16 | side of a unit of parallel work in primary samples, rounded up to whole 8×8 blocks (pixels with one sample per pixel) |
//! | `shadows` | bool | `true` | trace an any-hit shadow ray per (pixel, light) with `n·ω > 0` |
//! | `masks` | `OnBirth` \| `UpFront` | `OnBirth` | when shadow masks are traced: in the frame a light is born (`cache_visibility`, persistent lights), or every light's before the first frame (`trace_masks`, then frames are only the sum over lights; 1 bit per sample per light) |
//!
//! ```ron
//! shading: Tiles(tile_size: 16, shadows: true),
//! shading: Tiles(masks: UpFront),
//! ```
//!
//! A surface pixel gets `Lo = (albedo/π) · Σ_j c_j · max(0, n·ω_j) · V(x, ω_j)` (paper Eq. 2
//! with the lights' weights); a miss shows the current frame's environment `L(d, t)`.
//!
//! A frame is shaded in two steps. First every light gets its shadow tests as a mask of one
//! bit per sample: the one `cache_visibility` kept or took from `trace_masks`, else traced
//! now (8×8-pixel blocks of parallel rays towards one light, each block culled as a bundle
//! first). Then the sum over the lights runs on the masks ([`accumulate`](super::accumulate)):
//! lights of constant radiance in an exact sum that, when masks are kept across frames, is
//! kept from frame to frame too — the lights born added, the lights that died subtracted,
//! the bits those of a sum from zero — and lights with per-frame radiance summed from zero
//! in light-id order. Neither depends on the thread count or on the frame a run starts at.

use super::accumulate::{add_fixed, add_float, irradiance, BlockGeometry, Term, LANES};
use super::visibility::{same_dir, trace_masks};
use crate::accel::Accel;
use crate::envmap::EnvMap;
use crate::resources::{ActiveLights, GBuffer, PrimaryHit, Resources, VisibilityCache};
use crate::schedule::{params_of, Role, System};
use crate::{Error, Result};
use glam::{Vec3, Vec3A};
use hecs::World;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;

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
    /// When the shadow masks of lights are traced: in the frame each light is born
    /// (`OnBirth`), or all before the first frame (`UpFront`, `trace_masks`).
    #[serde(default)]
    pub masks: Masks,
}

/// When lights' shadow masks are traced (the frames' bits are the same either way).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Masks {
    /// In the frame a light is born (or changes direction), by `cache_visibility`, for
    /// lights that persist.
    #[default]
    OnBirth,
    /// Every light's mask before the first frame (`trace_masks`, all lights in parallel);
    /// the frames are then only the sum over the lights. Memory: 1 bit per sample per light
    /// of the rendered frames.
    UpFront,
}

fn tile_size() -> u32 {
    16
}

impl Default for Tiles {
    fn default() -> Self {
        Tiles { tile_size: tile_size(), shadows: true, masks: Masks::OnBirth }
    }
}

/// Shades the current frame into the framebuffer.
pub struct ShadeTiles {
    /// The parameters.
    pub params: Tiles,
    /// The sample-grid buffer, kept between frames (used with sub-pixel samples only).
    grid: Vec<Vec3>,
    /// The sum over the lights, kept between frames.
    sum: LightSum,
}

impl ShadeTiles {
    /// The system with these parameters.
    pub fn new(params: Tiles) -> Self {
        ShadeTiles { params, grid: Vec::new(), sum: LightSum::default() }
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
        let Tiles { tile_size, shadows, .. } = self.params;
        // With sub-pixel samples, the frame is shaded on the sample grid and box-filtered.
        let mut grid = if gbuffer.sub > 1 { std::mem::take(&mut self.grid) } else { std::mem::take(&mut res.framebuffer) };
        if grid.len() != gbuffer.pixels.len() {
            grid = crate::budget::try_vec(gbuffer.pixels.len(), Vec3::ZERO, "the framebuffer")?;
        }
        let accel = if shadows { res.accel.as_ref() } else { None };
        let vis = if shadows { res.visibility.as_ref() } else { None };
        let rays = self.sum.shade(gbuffer, &env, &res.active, accel, vis, tile_size as usize, &mut grid)?;
        if gbuffer.sub > 1 {
            gbuffer.resolve_into(&grid, &mut res.framebuffer)?;
            self.grid = grid;
        } else {
            res.framebuffer = grid;
        }
        res.stats.shadow_rays.push(rays + vis.map_or(0, |v| v.rays_this_frame));
        res.reports.insert(self.name().into(), self.sum.report());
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
/// (see `cache_visibility`), and traces the others. The sum starts from zero.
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
    debug_assert_eq!((w, h), (gbuffer.width, gbuffer.height));
    let mut sum = LightSum { keep: false, ..LightSum::default() };
    sum.shade(gbuffer, env, lights, accel, vis, tile, out).unwrap_or_else(|e| panic!("shading: {e}"))
}

/// A constant-radiance light as the exact sum holds it: what it was added with, so that it
/// can be subtracted bit for bit.
struct Held {
    dir: Vec3A,
    radiance: Vec3,
    /// Its shadow tests (`None`: no shadows).
    mask: Option<Arc<Vec<u64>>>,
}

impl Held {
    fn same(&self, dir: Vec3A, radiance: Vec3) -> bool {
        same_dir(self.dir, dir) && self.radiance.to_array().map(f32::to_bits) == radiance.to_array().map(f32::to_bits)
    }
}

/// The per-frame sum over the live lights, with the exact sum of the constant-radiance
/// lights kept from frame to frame where masks are.
pub struct LightSum {
    /// Keep the exact sum between frames (off: every frame from zero).
    keep: bool,
    geometry: Option<BlockGeometry>,
    /// The G-buffer generation `geometry` and the exact sum were made for.
    generation: u64,
    /// Per block, the exact sums (units of `quantum`) of the lights in `holds`.
    fixed: Vec<[[f64; LANES]; 3]>,
    quantum: f64,
    holds: BTreeMap<u32, Held>,
    /// Per block, the shaded samples, before they are put in row-major order.
    shaded: Vec<[Vec3; LANES]>,
    /// Frames shaded by updating the exact sum, and from zero.
    updated: u64,
    from_zero: u64,
    /// Lights added and subtracted over the run.
    terms: u64,
}

impl Default for LightSum {
    fn default() -> Self {
        LightSum {
            keep: true,
            geometry: None,
            generation: 0,
            fixed: Vec::new(),
            quantum: 0.0,
            holds: BTreeMap::new(),
            shaded: Vec::new(),
            updated: 0,
            from_zero: 0,
            terms: 0,
        }
    }
}

impl LightSum {
    /// What the sum did over the run, for `run.json`.
    pub fn report(&self) -> serde_json::Value {
        serde_json::json!({
            "frames_updated": self.updated,
            "frames_from_zero": self.from_zero,
            "light_terms": self.terms,
        })
    }

    /// Shade one frame into `out` (the sample grid, row-major); returns the shadow rays
    /// traced for lights without a mask in `vis`.
    #[allow(clippy::too_many_arguments)]
    pub fn shade(
        &mut self,
        gbuffer: &GBuffer,
        env: &EnvMap,
        lights: &ActiveLights,
        accel: Option<&Accel>,
        vis: Option<&VisibilityCache>,
        tile: usize,
        out: &mut [Vec3],
    ) -> Result<u64> {
        let (w, h) = (gbuffer.width, gbuffer.height);
        let blocks = VisibilityCache::words(w, h);
        // New primary hits (a moving camera or mesh) make the per-sample state stale.
        if self.geometry.as_ref().is_none_or(|g| g.normals.len() != blocks) || self.generation != gbuffer.generation {
            self.geometry = Some(BlockGeometry::of(gbuffer));
            self.generation = gbuffer.generation;
            self.holds.clear();
            self.fixed = try_blocks(blocks, [[0.0; LANES]; 3])?;
            self.shaded = try_blocks(blocks, [Vec3::ZERO; LANES])?;
        }
        // Every light's shadow tests: kept, or traced now.
        let kept = |j: usize| {
            vis.and_then(|v| {
                v.masks.get(&lights.ids[j]).filter(|_| v.mask_dirs.get(&lights.ids[j]).is_some_and(|&d| same_dir(d, lights.dirs[j])))
            })
        };
        let missing: Vec<usize> = (0..lights.len()).filter(|&j| accel.is_some() && kept(j).is_none()).collect();
        let (traced, rays) = match accel {
            Some(a) if !missing.is_empty() => {
                let t = trace_masks(a, gbuffer, &missing.iter().map(|&j| lights.dirs[j]).collect::<Vec<_>>())?;
                let rays = t.iter().map(|x| x.1).sum();
                (t.into_iter().map(|x| Arc::new(x.0)).collect::<Vec<_>>(), rays)
            }
            _ => (Vec::new(), 0),
        };
        let mut fresh = missing.iter().copied().zip(traced).collect::<BTreeMap<usize, Arc<Vec<u64>>>>();
        let masks: Vec<Option<Arc<Vec<u64>>>> =
            (0..lights.len()).map(|j| if accel.is_none() { None } else { kept(j).cloned().or_else(|| fresh.remove(&j)) }).collect();
        // The exact sum: updated where it holds the lights of the frame before and masks
        // are kept (so that every light it holds can be subtracted), else from zero.
        let quantum = if lights.quantum > 0.0 {
            lights.quantum
        } else {
            let bound = (0..lights.len())
                .filter(|&j| !lights.tracked.get(j).copied().unwrap_or(false))
                .map(|j| lights.radiance[j].abs().max_element() as f64)
                .sum();
            ActiveLights::quantum_for(bound)
        };
        let constant: Vec<usize> = (0..lights.len()).filter(|&j| !lights.tracked.get(j).copied().unwrap_or(false)).collect();
        let keep = self.keep && (accel.is_none() || vis.is_some()) && missing.is_empty();
        let mut removed: Vec<Held> = Vec::new();
        let mut added: Vec<usize> = Vec::new();
        if keep && quantum == self.quantum {
            let now: BTreeMap<u32, usize> = constant.iter().map(|&j| (lights.ids[j], j)).collect();
            let gone: Vec<u32> = self
                .holds
                .iter()
                .filter(|(id, held)| now.get(id).is_none_or(|&j| !held.same(lights.dirs[j], lights.radiance[j])))
                .map(|(id, _)| *id)
                .collect();
            for id in gone {
                removed.extend(self.holds.remove(&id));
            }
            added = constant.iter().copied().filter(|&j| !self.holds.contains_key(&lights.ids[j])).collect();
        }
        let update = keep && quantum == self.quantum && removed.len() + added.len() < constant.len().max(1);
        if !update {
            removed.clear();
            self.holds.clear();
            added = constant.clone();
            self.fixed.par_iter_mut().for_each(|b| *b = [[0.0; LANES]; 3]);
            self.from_zero += 1;
        } else {
            self.updated += 1;
        }
        self.quantum = quantum;
        let term = |j: usize| Term { dir: lights.dirs[j], radiance: lights.radiance[j], mask: masks[j].as_deref().map(Vec::as_slice) };
        let ops: Vec<(Term, f64)> = removed
            .iter()
            .map(|held| (Term { dir: held.dir, radiance: held.radiance, mask: held.mask.as_deref().map(Vec::as_slice) }, -1.0))
            .chain(added.iter().map(|&j| (term(j), 1.0)))
            .collect();
        let tracked: Vec<Term> = (0..lights.len()).filter(|&j| lights.tracked.get(j).copied().unwrap_or(false)).map(term).collect();
        self.terms += (ops.len() + tracked.len()) as u64;
        let geometry = self.geometry.as_ref().expect("set above");
        let per_item = tile.max(1).div_ceil(8).pow(2);
        self.fixed.par_chunks_mut(per_item).zip(self.shaded.par_chunks_mut(per_item)).enumerate().for_each(|(item, (fixed, shaded))| {
            for (i, (acc, px)) in fixed.iter_mut().zip(shaded.iter_mut()).enumerate() {
                let b = item * per_item + i;
                let n = &geometry.normals[b];
                add_fixed(acc, n, b, &ops, quantum);
                let mut float = [[0.0f32; LANES]; 3];
                if !tracked.is_empty() {
                    add_float(&mut float, n, b, &tracked);
                }
                let (x0, y0) = (8 * (b % geometry.blocks_x), 8 * (b / geometry.blocks_x));
                for (k, p) in px.iter_mut().enumerate() {
                    let (x, y) = (x0 + k % 8, y0 + k / 8);
                    if x >= w || y >= h {
                        continue;
                    }
                    *p = match gbuffer.pixels[y * w + x] {
                        PrimaryHit::Miss { dir } => env.lookup_with_uv(dir, geometry.miss_uv[b][k]),
                        PrimaryHit::Hit { brdf, .. } => brdf * irradiance(acc, &float, k, quantum),
                    };
                }
            }
        });
        if self.keep && keep {
            for &j in &added {
                let held = Held { dir: lights.dirs[j], radiance: lights.radiance[j], mask: masks[j].clone() };
                self.holds.insert(lights.ids[j], held);
            }
        } else {
            self.holds.clear();
        }
        // Blocks to rows.
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, p) in row.iter_mut().enumerate() {
                let k = VisibilityCache::index(x, y, w);
                *p = self.shaded[k / LANES][k % LANES];
            }
        });
        Ok(rays)
    }
}

/// `n` copies of `v`, allocated fallibly.
fn try_blocks<T: Clone>(n: usize, v: T) -> Result<Vec<T>> {
    let mut out = Vec::new();
    out.try_reserve_exact(n)
        .map_err(|_| Error::OutOfMemory { bytes: (n * std::mem::size_of::<T>()) as u64, what: "the shading sums".into() })?;
    out.resize(n, v);
    Ok(out)
}
