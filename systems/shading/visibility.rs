//! `cache_visibility` — frame-to-frame reuse of shadow tests for persistent lights.
//!
//! With a static camera and static geometry, the visibility of a directional light from a
//! pixel's surface point does not change while the light lives. Per frame this system
//! drops the masks of lights that died, and traces one mask (a bit per pixel) for each light
//! that became active; `shade_tiles` then reads the bits instead of tracing. A frame costs
//! only its new lights' shadow rays plus the weighted sum, and the image is bit-for-bit the
//! one the direct path computes (the same `n·ω` and the same ray decide each bit).
//!
//! A light whose direction changes during its life (a direction track) is traced again in
//! the frame its direction changes: a mask is reused only while the direction is
//! bit-identical to the one it was traced towards, so reuse stays exact for any lights.
//!
//! Scheduled by the schedule builder when shadows are on and lights can outlive a frame
//! (any clusterer but `PerFrame`, or lights from a file): per-frame lights would only pay
//! for masks they use once. Memory: `⌈W/8⌉·⌈H/8⌉ · 8` bytes per live light (32 KiB at
//! 512×512), in 8×8-pixel blocks of one word (see [`VisibilityCache`]).

use super::accumulate::cos_theta;
use crate::accel::Accel;
use crate::resources::{GBuffer, PrimaryHit, Resources, VisibilityCache};
use crate::schedule::{Role, System};
use crate::{Error, Result};
use glam::Vec3A;
use hecs::World;
use rayon::prelude::*;
use std::sync::Arc;

/// Keeps one visibility mask per live light.
pub struct CacheVisibility;

impl System for CacheVisibility {
    fn name(&self) -> &'static str {
        "cache_visibility"
    }

    fn role(&self) -> Role {
        Role::Visibility
    }

    fn params(&self) -> serde_json::Value {
        "1 bit per primary sample per live light, static camera and geometry".into()
    }

    fn run(&mut self, _world: &mut World, res: &mut Resources) -> Result<()> {
        let (Some(accel), Some(gbuffer)) = (res.accel.as_ref(), res.gbuffer.as_ref()) else { return Ok(()) };
        let cache = res.visibility.get_or_insert_with(VisibilityCache::default);
        let live: std::collections::HashSet<u32> = res.active.ids.iter().copied().collect();
        cache.masks.retain(|id, _| live.contains(id));
        cache.mask_rays.retain(|id, _| live.contains(id));
        cache.mask_dirs.retain(|id, _| live.contains(id));
        // New lights, and lights that moved since their mask was traced (compared bit for
        // bit: any change re-traces, so the image stays that of tracing every ray).
        let new: Vec<usize> = (0..res.active.len())
            .filter(|&j| {
                let id = res.active.ids[j];
                cache.mask_dirs.get(&id).is_none_or(|&d| !same_dir(d, res.active.dirs[j]))
            })
            .collect();
        for &j in &new {
            cache.mask_rays.remove(&res.active.ids[j]);
        }
        // The lights alive before this frame reuse their masks: the rays a fresh trace of
        // them would cost (the same cull applies) are avoided.
        let reused: u64 = cache.mask_rays.values().sum();
        // Masks traced up front (`trace_masks`) are taken where they were traced towards
        // the light's direction now; the others are traced here.
        let mut taken: Vec<(usize, Arc<Vec<u64>>, u64)> = Vec::new();
        let mut to_trace: Vec<usize> = Vec::new();
        for &j in &new {
            let id = res.active.ids[j];
            match cache.prepared.remove(&id) {
                Some((d, m, r)) if same_dir(d, res.active.dirs[j]) => taken.push((j, m, r)),
                _ => to_trace.push(j),
            }
        }
        let dirs: Vec<Vec3A> = to_trace.iter().map(|&j| res.active.dirs[j]).collect();
        let traced = trace_masks(accel, gbuffer, &dirs)?;
        cache.rays_this_frame = traced.iter().map(|t| t.1).sum();
        for (j, mask, rays) in to_trace.into_iter().zip(traced).map(|(j, (m, r))| (j, Arc::new(m), r)).chain(taken) {
            let id = res.active.ids[j];
            cache.masks.insert(id, mask);
            cache.mask_dirs.insert(id, res.active.dirs[j]);
            cache.mask_rays.insert(id, rays);
        }
        let words = VisibilityCache::words(gbuffer.width, gbuffer.height);
        res.stats.shadow_rays_reused.push(reused);
        cache.peak_masks = cache.peak_masks.max(cache.masks.len());
        let peak_bytes = cache.peak_masks * words * 8;
        res.reports.insert(self.name().into(), serde_json::json!({ "peak_live_masks": cache.peak_masks, "peak_mask_bytes": peak_bytes }));
        Ok(())
    }
}

/// True when two directions are bit-identical (a mask is reused only then).
pub fn same_dir(a: Vec3A, b: Vec3A) -> bool {
    a.to_array().map(f32::to_bits) == b.to_array().map(f32::to_bits)
}

/// One mask per direction in `dirs` (see [`VisibilityCache`] for the layout), with the shadow
/// rays each cost: a bit is set where the sample is a surface point with `n·ω > 0`
/// ([`cos_theta`]) whose shadow ray escapes. Work items are (light, band of two block rows),
/// so a few lights still keep every thread busy; each item fills its own words. Within a band,
/// the parallel rays of a 16×16 tile are culled as one bundle first (an exact cull, see
/// `Accel::beam_clear`), then, where that fails, each 8×8 block's.
pub fn trace_masks(accel: &Accel, gbuffer: &GBuffer, dirs: &[Vec3A]) -> Result<Vec<(Vec<u64>, u64)>> {
    let (w, h) = (gbuffer.width, gbuffer.height);
    let words = VisibilityCache::words(w, h);
    let bx = w.div_ceil(8);
    let bands = h.div_ceil(8).div_ceil(2);
    let traced: Vec<(Vec<u64>, u64)> = (0..dirs.len() * bands)
        .into_par_iter()
        .map(|item| {
            let (dir, band) = (dirs[item / bands], item % bands);
            let rows = (2 * band)..(2 * band + 2).min(h.div_ceil(8));
            let w0 = rows.start * bx;
            let mut out = vec![0u64; rows.len() * bx];
            let mut rays = 0;
            let lit = |(x, y): (usize, usize)| match &gbuffer.pixels[y * w + x] {
                PrimaryHit::Hit { origin, normal, .. } if cos_theta(*normal, dir) > 0.0 => Some(*origin),
                _ => None,
            };
            let block_pixels = |word: usize| {
                let (x0, y0) = (8 * (word % bx), 8 * (word / bx));
                (y0..(y0 + 8).min(h)).flat_map(move |y| (x0..(x0 + 8).min(w)).map(move |x| (x, y)))
            };
            let bounds = |word: usize| {
                let (mut lo, mut hi) = (Vec3A::splat(f32::MAX), Vec3A::splat(f32::MIN));
                for o in block_pixels(word).filter_map(lit) {
                    (lo, hi) = (lo.min(o), hi.max(o));
                }
                (lo, hi)
            };
            for col in (0..bx).step_by(2) {
                let tile: Vec<usize> = rows.clone().flat_map(|r| (col..(col + 2).min(bx)).map(move |c| r * bx + c)).collect();
                let boxes: Vec<(Vec3A, Vec3A)> = tile.iter().map(|&word| bounds(word)).collect();
                let (lo, hi) =
                    boxes.iter().fold((Vec3A::splat(f32::MAX), Vec3A::splat(f32::MIN)), |(lo, hi), b| (lo.min(b.0), hi.max(b.1)));
                if lo.x > hi.x {
                    continue; // no lit pixel in this tile
                }
                let tile_clear = accel.beam_clear(lo, hi, dir);
                for (&word, &(lo, hi)) in tile.iter().zip(&boxes) {
                    if lo.x > hi.x {
                        continue;
                    }
                    let clear = tile_clear || (tile.len() > 1 && accel.beam_clear(lo, hi, dir));
                    for (x, y) in block_pixels(word) {
                        let Some(origin) = lit((x, y)) else { continue };
                        if clear || {
                            rays += 1;
                            !accel.occluded(origin, dir)
                        } {
                            out[word - w0] |= 1 << (VisibilityCache::index(x, y, w) & 63);
                        }
                    }
                }
            }
            (out, rays)
        })
        .collect();
    let mut out = Vec::with_capacity(dirs.len());
    for chunk in traced.chunks(bands.max(1)) {
        let mut mask = Vec::new();
        mask.try_reserve_exact(words).map_err(|_| Error::OutOfMemory { bytes: 8 * words as u64, what: "a visibility mask".into() })?;
        mask.extend(chunk.iter().flat_map(|(band, _)| band.iter().copied()));
        out.push((mask, chunk.iter().map(|(_, r)| r).sum()));
    }
    Ok(out)
}
