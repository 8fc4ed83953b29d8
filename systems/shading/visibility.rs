//! `cache_visibility` — frame-to-frame reuse of shadow tests for persistent lights.
//!
//! With a static camera and static geometry, the visibility of a directional light from a
//! pixel's surface point does not change while the light lives. Per frame this system
//! drops the masks of lights that died, and traces one mask (a bit per pixel) for each light
//! that became active; `shade_tiles` then reads the bits instead of tracing. A frame costs
//! only its new lights' shadow rays plus the weighted sum, and the image is bit-for-bit the
//! one the direct path computes (the same `n·ω` and the same ray decide each bit).
//!
//! Scheduled by the schedule builder when shadows are on and lights can outlive a frame
//! (any clusterer but `PerFrame`, or lights from a file): per-frame lights would only pay
//! for masks they use once. Memory: `⌈W·H/64⌉ · 8` bytes per live light (32 KiB at 512×512).

use crate::resources::{PrimaryHit, Resources, VisibilityCache};
use crate::schedule::System;
use crate::Result;
use hecs::World;
use rayon::prelude::*;

/// Keeps one visibility mask per live light.
pub struct CacheVisibility;

impl System for CacheVisibility {
    fn name(&self) -> &'static str {
        "cache_visibility"
    }

    fn params(&self) -> String {
        "1 bit/pixel/live light, static camera and geometry".into()
    }

    fn run(&mut self, _world: &mut World, res: &mut Resources) -> Result<()> {
        let (Some(accel), Some(gbuffer)) = (res.accel.as_ref(), res.gbuffer.as_ref()) else { return Ok(()) };
        let cache = res.visibility.get_or_insert_with(VisibilityCache::default);
        let live: std::collections::HashSet<u32> = res.active.ids.iter().copied().collect();
        cache.masks.retain(|id, _| live.contains(id));
        let new: Vec<usize> = (0..res.active.len()).filter(|&j| !cache.masks.contains_key(&res.active.ids[j])).collect();
        let words = gbuffer.pixels.len().div_ceil(64);
        let traced: Vec<(u32, Vec<u64>, u64)> = new
            .par_iter()
            .map(|&j| {
                let dir = res.active.dirs[j];
                let mut mask = vec![0u64; words];
                let mut rays = 0;
                for (k, p) in gbuffer.pixels.iter().enumerate() {
                    if let PrimaryHit::Hit { origin, normal, .. } = p {
                        if normal.dot(dir) > 0.0 {
                            rays += 1;
                            if !accel.occluded(*origin, dir) {
                                mask[k >> 6] |= 1 << (k & 63);
                            }
                        }
                    }
                }
                (res.active.ids[j], mask, rays)
            })
            .collect();
        cache.rays_this_frame = traced.iter().map(|t| t.2).sum();
        for (id, mask, _) in traced {
            cache.masks.insert(id, mask);
        }
        cache.peak_masks = cache.peak_masks.max(cache.masks.len());
        let peak_bytes = cache.peak_masks * words * 8;
        res.reports.insert(self.name().into(), serde_json::json!({ "peak_live_masks": cache.peak_masks, "peak_mask_bytes": peak_bytes }));
        Ok(())
    }
}
