//! `trace_masks` — every light's shadow mask traced up front, before the first frame, so
//! that the frames are pure accumulation (playback).
//!
//! Selected by `Tiles(masks: UpFront)`. For every light alive in the rendered frames it
//! traces the mask towards the light's direction in the first rendered frame of its life,
//! all lights at once in parallel (work items of (light, run of mask words)), into
//! [`VisibilityCache::prepared`]; `cache_visibility` takes a light's mask in the frame it is
//! born instead of tracing it, so the bits are those of tracing on birth. A tracked light
//! that later changes direction is traced again then, as on birth.
//!
//! Memory: one bit per primary sample per light of the rendered frames, in whole 8×8
//! blocks (`⌈W/8⌉·⌈H/8⌉ · 8` bytes a light: exactly 1 bit per sample when W and H are
//! multiples of 8), recorded in `run.json` under `trace_masks`.

use super::visibility::trace_masks;
use crate::components::{DirectionTrack, Lifetime, Light};
use crate::resources::{Resources, VisibilityCache};
use crate::schedule::{Role, System};
use crate::Result;
use glam::Vec3A;
use hecs::World;
use std::sync::Arc;

/// Traces every light's mask before the first frame.
pub struct TraceMasks;

impl System for TraceMasks {
    fn name(&self) -> &'static str {
        "trace_masks"
    }

    fn role(&self) -> Role {
        Role::Visibility
    }

    fn params(&self) -> serde_json::Value {
        "every light of the rendered frames, 1 bit per primary sample, static camera and geometry".into()
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let (Some(accel), Some(gbuffer)) = (res.accel.as_ref(), res.gbuffer.as_ref()) else { return Ok(()) };
        let started = std::time::Instant::now();
        let frames = res.frames.clone();
        let mut lights: Vec<(u32, Vec3A)> = world
            .query::<(&Light, &Lifetime, Option<&DirectionTrack>)>()
            .iter()
            .filter(|(_, life, _)| life.start < frames.end && life.end >= frames.start)
            .map(|(l, life, track)| {
                let first = life.start.max(frames.start);
                let dir = track.and_then(|d| d.0.get((first - life.start) as usize).copied()).unwrap_or(l.dir);
                (l.id, Vec3A::from(dir))
            })
            .collect();
        lights.sort_unstable_by_key(|l| l.0);
        let dirs: Vec<Vec3A> = lights.iter().map(|l| l.1).collect();
        let traced = trace_masks(accel, gbuffer, &dirs)?;
        let rays: u64 = traced.iter().map(|t| t.1).sum();
        let cache = res.visibility.get_or_insert_with(VisibilityCache::default);
        for ((id, dir), (mask, r)) in lights.iter().zip(traced) {
            cache.prepared.insert(*id, (*dir, Arc::new(mask), r));
        }
        let (w, h) = (gbuffer.width, gbuffer.height);
        let bytes = lights.len() * VisibilityCache::words(w, h) * 8;
        res.reports.insert(
            self.name().into(),
            serde_json::json!({
                "masks": lights.len(),
                "mask_bytes": bytes,
                "bits_per_sample_per_light": (VisibilityCache::words(w, h) * 64) as f64 / (w * h) as f64,
                "shadow_rays": rays,
                "seconds": started.elapsed().as_secs_f64(),
            }),
        );
        Ok(())
    }
}
