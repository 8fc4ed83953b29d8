//! How many shadow rays a run will trace, estimated without tracing them.
//!
//! A probe runs the cheap part of the preprocess — the VEM, the meshes, the BVH, the primary
//! hits, and the scene's own sampler at a small budget (the same pdf) — then counts, for
//! sampled light directions, the rays the shaders' bundle culls would let through: per
//! 8×8-pixel block, the lit pixels (`n·ω > 0`) whose block bundle can reach a mesh. No ray
//! is traced. The count per light direction is averaged over the probe's directions and
//! scaled by the number of lights the schedule traces:
//! - lights that live one frame: each frame's lights, every frame (`shade_tiles`);
//! - lights kept with shadow reuse: each light once, at birth (`cache_visibility`), for
//!   every light the clusterer makes;
//! - per-pixel shading: one ray per sample with `n·ω > 0`, from the frame's own pdf.
//!
//! Persistent lights without reuse trace every alive light every frame, and how many are
//! alive depends on the lifetimes the clustering finds in the VEM's motion: that count is
//! reported as unknown rather than guessed.

use crate::accel::Accel;
use crate::components::Sample;
use crate::resources::{GBuffer, PrimaryHit, Resources};
use crate::scene::Scene;
use crate::schedule::System;
use crate::systems::{environment::LoadEnvironment, geometry::LoadGeometry, shading};
use crate::Result;
use glam::Vec3A;
use hecs::World;
use std::sync::Arc;

/// Samples per frame the probe draws (the sampler's pdf, at this budget).
const PROBE_SAMPLES: u32 = 64;

/// Light directions the probe counts rays for, at most, spread over the sequence.
const PROBE_DIRECTIONS: usize = 1024;

/// The estimate of a run's shadow rays.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RayEstimate {
    /// Shadow rays over the rendered frames, when they can be told before the run.
    pub rays: Option<u64>,
    /// How the number was made, or why it is unknown.
    pub how: String,
}

impl RayEstimate {
    fn known(rays: f64, how: String) -> RayEstimate {
        RayEstimate { rays: Some(rays.round() as u64), how }
    }

    /// Says that the probe saw the first rendered frame only, when the scene moves (later
    /// frames' poses see other surfaces).
    fn probed(mut self, scene: &Scene) -> RayEstimate {
        if !scene.holds_still() {
            self.how.push_str("; probed at the first rendered frame's camera and poses only");
        }
        self
    }

    /// One line for the plan.
    pub fn describe(&self) -> String {
        match self.rays {
            Some(r) => format!("estimated shadow rays: {r} ({})\n", self.how),
            None => format!("estimated shadow rays: unknown ({})\n", self.how),
        }
    }
}

/// A surface point of the G-buffer, grouped by 8×8 block.
struct Block {
    /// `(origin, normal)` of each surface pixel.
    points: Vec<(Vec3A, Vec3A)>,
    /// Bounding box of the origins.
    lo: Vec3A,
    hi: Vec3A,
}

fn blocks(g: &GBuffer, width: usize) -> Vec<Block> {
    let height = g.pixels.len() / width.max(1);
    let (bx, by) = (width.div_ceil(8), height.div_ceil(8));
    let mut out: Vec<Block> =
        (0..bx * by).map(|_| Block { points: Vec::new(), lo: Vec3A::splat(f32::MAX), hi: Vec3A::splat(f32::MIN) }).collect();
    for (k, p) in g.pixels.iter().enumerate() {
        if let PrimaryHit::Hit { origin, normal, .. } = p {
            let b = &mut out[(k / width / 8) * bx + (k % width) / 8];
            b.points.push((*origin, *normal));
            (b.lo, b.hi) = (b.lo.min(*origin), b.hi.max(*origin));
        }
    }
    out.retain(|b| !b.points.is_empty());
    out
}

/// Rays traced towards `dir`: the lit pixels of every block whose bundle can reach a mesh.
/// `lit_box`: the bundle spans the block's lit pixels (`cache_visibility`), else all its
/// surface pixels (`shade_tiles`).
fn cost(blocks: &[Block], accel: &Accel, dir: Vec3A, lit_box: bool) -> u64 {
    let mut rays = 0;
    for b in blocks {
        let (mut lo, mut hi, mut lit) = (Vec3A::splat(f32::MAX), Vec3A::splat(f32::MIN), 0u64);
        for (o, n) in &b.points {
            if n.dot(dir) > 0.0 {
                lit += 1;
                (lo, hi) = (lo.min(*o), hi.max(*o));
            }
        }
        let (lo, hi) = if lit_box { (lo, hi) } else { (b.lo, b.hi) };
        if lit > 0 && !accel.beam_clear(lo, hi, dir) {
            rays += lit;
        }
    }
    rays
}

/// Estimate the shadow rays `scene` will trace over its rendered frames.
pub fn estimate_rays(scene: &Scene) -> Result<RayEstimate> {
    let shading = &scene.schedule.shading;
    if scene.geometry.is_empty() || !shading.traces_shadows() {
        return Ok(RayEstimate::known(0.0, "no shadow rays: no geometry, or shadows off".into()));
    }
    let frames = scene.run.frames.clone();
    let rendered = (frames.end - frames.start) as f64;
    let persistent =
        scene.run.lights.is_some() || (scene.schedule.clusterer().lights_persist() && !scene.schedule.clusterer().lights_move());
    // Motion leaves the reuse out (see `build_schedule`): every frame traces its own rays.
    let reuse = shading.reads_visibility_masks() && persistent && scene.run.reuse_visibility && scene.holds_still();
    if shading.uses_lights() {
        if scene.run.lights.is_some() {
            return Ok(RayEstimate { rays: None, how: "lights from a file: counted when it is read".into() });
        }
        if persistent && !reuse {
            return Ok(RayEstimate {
                rays: None,
                how: "persistent lights without shadow reuse: how many are alive per frame depends on the lifetimes the clustering finds"
                    .into(),
            });
        }
        if reuse && scene.schedule.clusterer().lights_jump() {
            return Ok(RayEstimate {
                rays: None,
                how: "tracked lights are traced again at each jump of their direction: how often depends on the clustering".into(),
            });
        }
        if reuse && frames != (0..scene.frame_count) {
            return Ok(RayEstimate {
                rays: None,
                how: "a shard of persistent lights: which lights are born in it depends on the clustering".into(),
            });
        }
    }
    // The probe: environment, meshes, BVH, primary hits and the sampler at a small budget.
    let mut probe = scene.clone();
    probe.schedule.sampler_config =
        Some(scene.schedule.sampler().with_samples_per_frame(PROBE_SAMPLES.min(scene.schedule.sampler().samples_per_frame())));
    let mut world = World::new();
    let mut res = Resources::new(Arc::new(probe.clone()), std::env::temp_dir());
    let mut systems: Vec<Box<dyn System>> = vec![Box::new(LoadEnvironment { all_frames: true }), Box::new(LoadGeometry)];
    systems.push(probe.schedule.sampler().build(probe.schedule.seed));
    systems.push(Box::new(shading::BuildBvh));
    systems.push(Box::new(shading::TracePrimary));
    for s in &mut systems {
        s.run(&mut world, &mut res)?;
    }
    let (Some(accel), Some(gbuffer)) = (res.accel.as_ref(), res.gbuffer.as_ref()) else {
        return Ok(RayEstimate::known(0.0, "nothing to shadow".into()));
    };
    let blocks = blocks(gbuffer, gbuffer.width);
    let mut samples: Vec<Sample> = world.query::<&Sample>().iter().copied().filter(|s| frames.contains(&s.frame) || reuse).collect();
    samples.sort_by_key(|s| s.id);
    let n = samples.len();
    if n == 0 {
        return Ok(RayEstimate::known(0.0, "the environment has no light to sample".into()));
    }
    let step = n.div_ceil(PROBE_DIRECTIONS);
    if let Some((env, cos)) = shading.environment_and_cosine_samples(scene.camera.pixel_samples) {
        // Per pixel and frame: a ray for each environment sample with n·ω > 0 (the share
        // from the frames' pdfs, pooled over the rendered frames) and for each cosine sample.
        let dirs: Vec<Vec3A> = samples.iter().step_by(n.div_ceil(PROBE_DIRECTIONS / 4)).map(|s| Vec3A::from(s.dir)).collect();
        let points = blocks.iter().flat_map(|b| &b.points);
        let share: f64 = points.clone().map(|(_, nrm)| dirs.iter().filter(|d| nrm.dot(**d) > 0.0).count() as f64 / dirs.len() as f64).sum();
        let hits = points.count() as f64;
        let rays = rendered * (env as f64 * share + cos as f64 * hits);
        return Ok(RayEstimate::known(
            rays,
            format!(
                "{} samples per primary sample (at most, with a noise target) over {hits} surface samples; the share with n·ω > 0 from {} directions of the frames' pdfs",
                env + cos,
                dirs.len()
            ),
        )
        .probed(scene));
    }
    let probe_dirs: Vec<Vec3A> = samples.iter().step_by(step).map(|s| Vec3A::from(s.dir)).collect();
    let mean = |lit_box: bool| probe_dirs.iter().map(|&d| cost(&blocks, accel, d, lit_box) as f64).sum::<f64>() / probe_dirs.len() as f64;
    let sampler_n = scene.schedule.sampler().samples_per_frame();
    let kept = n as f64 / (PROBE_SAMPLES.min(sampler_n) as f64 * if reuse { scene.frame_count } else { frames.end - frames.start } as f64);
    if reuse {
        let lights = scene.schedule.clusterer().lights_made(scene.frame_count, sampler_n, kept);
        return Ok(RayEstimate::known(
            lights * mean(true),
            format!("{lights:.0} lights, each traced once at birth; rays per light from {} sampled directions", probe_dirs.len()),
        )
        .probed(scene));
    }
    let per_frame = scene.schedule.clusterer().lights_made(1, sampler_n, kept);
    Ok(RayEstimate::known(
        per_frame * rendered * mean(false),
        format!("{per_frame:.1} lights per frame over {rendered} frames; rays per light from {} sampled directions", probe_dirs.len()),
    )
    .probed(scene))
}
