//! Resources: typed singletons beside the [`hecs::World`] (hecs has none built in).
//!
//! A system reads and writes the `World` and one `Resources`; systems never call each other.

use crate::accel::Accel;
use crate::camera::Camera;
use crate::scene::Scene;
use crate::schedule::Role;
pub use crate::scoring::{FrameScore, GroundTruth, ReferenceCache};
use glam::{Vec3, Vec3A};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

/// Everything the systems share that is not a component.
pub struct Resources {
    /// The validated scene, with its selected schedule.
    pub scene: Arc<Scene>,
    /// The camera of the current frame (`pose_camera` sets it when the camera moves).
    pub camera: Camera,
    /// Number of frames of the VEM.
    pub frame_count: u32,
    /// Frames the per-frame stage renders (a shard may render a sub-range).
    pub frames: std::ops::Range<u32>,
    /// The frame the per-frame stage is at.
    pub frame: u32,
    /// Output folder.
    pub out_dir: PathBuf,
    /// Ray-tracing acceleration structure, present only when the scene has geometry.
    pub accel: Option<Accel>,
    /// Primary hits: computed once for a static scene, every frame when the camera or
    /// geometry moves.
    pub gbuffer: Option<GBuffer>,
    /// Shadow-test results of the live lights, when the schedule reuses them across frames.
    pub visibility: Option<VisibilityCache>,
    /// The lights alive in the current frame, in id order.
    pub active: ActiveLights,
    /// The current frame's linear RGB image, row-major.
    pub framebuffer: Vec<Vec3>,
    /// 8-bit RGBA previews of the frames rendered so far, for the GIF.
    pub previews: Vec<Vec<u8>>,
    /// Counters and per-frame statistics.
    pub stats: Stats,
    /// Wall time of every system run.
    pub timings: Timings,
    /// Free-form per-system reports (e.g. clustering iterations), copied into `run.json`.
    pub reports: BTreeMap<String, serde_json::Value>,
    /// Files written, in order.
    pub written: Vec<PathBuf>,
    /// Where `shade_reference` reads and writes cached frames (`compare` sets it).
    pub reference_cache: Option<ReferenceCache>,
    /// Half the difference of the current frame's two half-sample estimates, from shaders
    /// that estimate their own noise (`shade_reference`).
    pub half_diff: Option<Vec<Vec3>>,
    /// The reference: kept by `record_reference`, or given for `measure` to score against.
    pub truth: Option<Arc<GroundTruth>>,
    /// Scores of the frames rendered so far (`measure`).
    pub scores: Vec<FrameScore>,
    /// `(frame, linear RGB)` of the rendered preview frames (`measure`).
    pub score_previews: Vec<(u32, Vec<Vec3>)>,
    /// Every rendered frame shrunk, in frame order (`measure`), for `compare`'s animation.
    pub score_thumbs: Vec<crate::scoring::Thumb>,
    /// Where long systems report what they are doing (a progress line), when someone shows it.
    pub progress: Option<Progress>,
    /// The VEM's frames, made on demand ([`Vem::frame`](crate::envmap::Vem::frame) keeps the
    /// last one): no system holds more than the frames it works on.
    pub vem: Arc<crate::envmap::Vem>,
    /// The fingerprint of the scene's environment, when the caller computed it (`play`
    /// does, once); `lights.ron` records it and `load_lights` checks it.
    pub environment: Option<crate::fingerprint::EnvFingerprint>,
}

/// A progress sink: takes one short line at a time (the latest replaces the previous).
pub type Progress = Arc<dyn Fn(&str) + Send + Sync>;

impl Resources {
    /// Resources for `scene`, writing to `out_dir`, rendering the scene's frames.
    pub fn new(scene: Arc<Scene>, out_dir: PathBuf) -> Resources {
        // A moving camera starts at the first rendered frame (`pose_camera` moves it on); one
        // whose keys are all equal is posed at frame 0, the same in every shard.
        let t = if scene.camera_moves() { scene.run.frames.start } else { 0 };
        let camera = Camera::new(&scene.camera.at(t));
        Resources {
            camera,
            frame_count: scene.frame_count,
            frames: scene.run.frames.clone(),
            frame: 0,
            out_dir,
            accel: None,
            gbuffer: None,
            visibility: None,
            active: ActiveLights::default(),
            // Allocated (fallibly) by the shader that first fills it.
            framebuffer: Vec::new(),
            previews: Vec::new(),
            stats: Stats::default(),
            timings: Timings::default(),
            reports: BTreeMap::new(),
            written: Vec::new(),
            reference_cache: None,
            half_diff: None,
            truth: None,
            scores: Vec::new(),
            score_previews: Vec::new(),
            score_thumbs: Vec::new(),
            progress: None,
            environment: None,
            vem: Arc::new(crate::envmap::Vem::new(scene.environment.clone(), scene.input.clone(), scene.assets.clone())),
            scene,
        }
    }
}

impl Resources {
    /// The name of a whole-run output file (`run.json`, `preview.gif`, `lights.png`): the
    /// plain name for a run of every frame, `stem-AAAA-BBBB.ext` for a shard of frames
    /// `AAAA..BBBB`, so shards writing into one folder do not overwrite each other's.
    pub fn run_file(&self, stem: &str, ext: &str) -> PathBuf {
        if self.frames == (0..self.frame_count) {
            self.out_dir.join(format!("{stem}.{ext}"))
        } else {
            self.out_dir.join(format!("{stem}-{:04}-{:04}.{ext}", self.frames.start, self.frames.end))
        }
    }
}

/// The lights alive in the current frame as parallel arrays, sorted by light id, with the
/// radiance that applies in this frame. Written by activation, read by shading.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ActiveLights {
    /// Light ids, ascending.
    pub ids: Vec<u32>,
    /// Unit directions towards the lights.
    pub dirs: Vec<Vec3A>,
    /// Radiance weights this frame (see [`crate::components::Sample::weight`]).
    pub radiance: Vec<Vec3>,
    /// Per light, true when its radiance comes from a track (changes from frame to frame):
    /// the shader then sums it from zero every frame; lights of constant radiance are kept
    /// in an exact incremental sum.
    pub tracked: Vec<bool>,
    /// The quantum of the shader's exact sum of constant-radiance lights (a power of two,
    /// from all the run's lights: the same in every frame and every shard; see
    /// `systems/shading/accumulate.rs`).
    pub quantum: f64,
}

impl ActiveLights {
    /// Number of active lights.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// True when no light is alive.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// The quantum of the exact sum for constant-radiance lights whose largest channel
    /// values add up to `bound`: the power of two `q` with `bound / q ≤ 2^50`, so every
    /// partial sum of their terms (each at most its light's radiance, `cos ≤ 1`) is an
    /// integer multiple of `q` below `2^51 · q` and exact in `f64`. 1 without such lights.
    pub fn quantum_for(bound: f64) -> f64 {
        if !(bound.is_finite() && bound > 0.0) {
            return 1.0;
        }
        2f64.powi(bound.log2().ceil() as i32 - 50)
    }

    /// Remove every light.
    pub fn clear(&mut self) {
        self.ids.clear();
        self.dirs.clear();
        self.radiance.clear();
        self.tracked.clear();
    }
}

/// Primary-ray hits of every pixel, for a static camera.
#[derive(Clone, Debug, Default)]
pub struct GBuffer {
    /// One entry per primary sample, row-major over the sample grid: sample `(a, b)` of
    /// pixel `(i, j)` is at `(i·s + a, j·s + b)`. With one sample per pixel, the pixels.
    pub pixels: Vec<PrimaryHit>,
    /// Number of samples that hit geometry.
    pub hits: usize,
    /// Sample grid width, `s ×` the image width.
    pub width: usize,
    /// Sample grid height, `s ×` the image height.
    pub height: usize,
    /// Samples per pixel side, s (`camera.pixel_samples = s²`).
    pub sub: usize,
    /// How many times the primary hits were traced before these in this run (0 for the
    /// first): what a shader keeps per sample is valid for one generation, since a moving
    /// camera or mesh re-traces the hits every frame.
    pub generation: u64,
}

impl GBuffer {
    /// The image of a sample-grid buffer: each pixel the mean of its `s²` samples (a box
    /// filter), summed in a fixed order; with one sample per pixel, the buffer itself.
    pub fn resolve(&self, grid: Vec<Vec3>) -> crate::Result<Vec<Vec3>> {
        if self.sub <= 1 {
            return Ok(grid);
        }
        let mut out = Vec::new();
        self.resolve_into(&grid, &mut out)?;
        Ok(out)
    }

    /// [`GBuffer::resolve`] into `out`, reusing its allocation (grown fallibly).
    pub fn resolve_into(&self, grid: &[Vec3], out: &mut Vec<Vec3>) -> crate::Result<()> {
        let s = self.sub.max(1);
        let (w, h) = (self.width / s, self.height / s);
        if out.len() != w * h {
            *out = crate::budget::try_vec(w * h, Vec3::ZERO, "the framebuffer")?;
        }
        let inv = 1.0 / (s * s) as f32;
        for (k, px) in out.iter_mut().enumerate() {
            let (i, j) = (k % w, k / w);
            let mut sum = Vec3::ZERO;
            for b in 0..s {
                let row = (j * s + b) * self.width + i * s;
                for c in &grid[row..row + s] {
                    sum += *c;
                }
            }
            *px = sum * inv;
        }
        Ok(())
    }

    /// Per image pixel: true when any of its samples hit geometry (a surface pixel).
    pub fn surface_pixels(&self) -> Vec<bool> {
        let s = self.sub.max(1);
        let (w, h) = (self.width / s, self.height / s);
        (0..w * h)
            .map(|k| {
                let (i, j) = (k % w, k / w);
                (0..s).any(|b| {
                    let row = (j * s + b) * self.width + i * s;
                    self.pixels[row..row + s].iter().any(|p| matches!(p, PrimaryHit::Hit { .. }))
                })
            })
            .collect()
    }
}

/// What the ray through a pixel centre sees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PrimaryHit {
    /// The ray left the scene: the pixel shows the environment in `dir`.
    Miss {
        /// Unit ray direction.
        dir: Vec3,
    },
    /// The ray hit a surface.
    Hit {
        /// Shadow-ray origin: the hit point moved off the surface along `normal`.
        origin: Vec3A,
        /// Unit shading normal, facing the viewer.
        normal: Vec3A,
        /// `albedo / π`: the Lambertian BRDF.
        brdf: Vec3,
    },
}

/// One bit per pixel per live light: set when the pixel is a surface point that the light
/// lights (`n·ω > 0`) and sees (its shadow ray escapes). With a static camera and static
/// geometry a light's visibility does not change while it lives, so it is traced once when
/// the light becomes active and reused for the rest of its lifetime.
///
/// A mask is laid out in 8×8-pixel blocks, one 64-bit word each (blocks in row-major order,
/// pixels row-major within a block; see [`VisibilityCache::index`]), so a word's pixels are
/// neighbours on screen: their parallel shadow rays take nearly the same path through the
/// BVH, and the bundle cull of `cache_visibility` sees a compact footprint.
#[derive(Clone, Debug, Default)]
pub struct VisibilityCache {
    /// Per light id, `⌈W/8⌉·⌈H/8⌉` words (shared: the shader keeps the masks of the lights
    /// its incremental image holds until it has subtracted them).
    pub masks: std::collections::HashMap<u32, Arc<Vec<u64>>>,
    /// Masks traced ahead of the frames (`trace_masks`), per light id with the direction
    /// each was traced towards and its shadow rays: taken by `cache_visibility` in the
    /// frame the light is born (or reaches that direction) instead of tracing.
    pub prepared: std::collections::HashMap<u32, (Vec3A, Arc<Vec<u64>>, u64)>,
    /// Shadow rays traced for the current frame's new lights.
    pub rays_this_frame: u64,
    /// Per light id, the direction its mask was traced towards: a light whose direction
    /// changes (a [`DirectionTrack`](crate::components::DirectionTrack)) is traced again.
    pub mask_dirs: std::collections::HashMap<u32, Vec3A>,
    /// Per light id, the shadow rays its mask cost when it was traced: what each later
    /// frame of its life would trace without the reuse.
    pub mask_rays: std::collections::HashMap<u32, u64>,
    /// Most masks alive at once over the run.
    pub peak_masks: usize,
}

impl Stats {
    /// The most that reusing a light's shadow tests over its life can speed up rendering
    /// against tracing every live light in every frame: `B = Σ_t lights alive at t ÷ lights
    /// traced` (born or moved) over the rendered frames, the mean life in frames of a light
    /// direction. `None` without lights.
    pub fn reuse_bound(&self) -> Option<f64> {
        let alive: u64 = self.lights_active.iter().map(|&x| x as u64).sum();
        let new: u64 = self.lights_new.iter().map(|&x| x as u64).sum();
        (new > 0).then(|| alive as f64 / new as f64)
    }
}

impl VisibilityCache {
    /// Bit `k` of a mask (`k` from [`VisibilityCache::index`]).
    #[inline]
    pub fn bit(mask: &[u64], k: usize) -> bool {
        mask[k >> 6] >> (k & 63) & 1 == 1
    }

    /// The bit of pixel `(x, y)` in an image `width` pixels wide: word `(y/8)·⌈W/8⌉ + x/8`,
    /// bit `8·(y mod 8) + x mod 8`.
    #[inline]
    pub fn index(x: usize, y: usize, width: usize) -> usize {
        ((y / 8) * width.div_ceil(8) + x / 8) * 64 + (y % 8) * 8 + x % 8
    }

    /// Words of a mask for a `width × height` image.
    pub fn words(width: usize, height: usize) -> usize {
        width.div_ceil(8) * height.div_ceil(8)
    }
}

/// Counters and per-frame statistics for `run.json` and the summary.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Stats {
    /// Samples drawn over the sequence.
    pub samples: u64,
    /// Lights made.
    pub lights: u64,
    /// Lights alive in each rendered frame.
    pub lights_active: Vec<u32>,
    /// Lights in each rendered frame whose shadows a frame-to-frame reuse must trace: born
    /// in that frame, changed direction since the frame before, or (in a run's first frame)
    /// alive. `Σ lights_active / Σ lights_new` bounds what reusing shadow tests can save
    /// over tracing every light every frame ([`Stats::reuse_bound`]).
    pub lights_new: Vec<u32>,
    /// Shadow rays traced in each rendered frame.
    pub shadow_rays: Vec<u64>,
    /// Shadow rays not traced in each rendered frame because a persistent light's mask from
    /// an earlier frame was reused (`cache_visibility`; empty without it).
    pub shadow_rays_reused: Vec<u64>,
    /// Primary rays traced.
    pub primary_rays: u64,
    /// Triangles in the acceleration structure.
    pub triangles: u64,
}

/// Wall time of each system, seconds.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Timings {
    /// `(system, seconds)` of the preprocess stage, in run order.
    pub preprocess: Vec<(String, f64)>,
    /// Per system of the per-frame stage, the seconds of each frame.
    pub per_frame: BTreeMap<String, Vec<f64>>,
    /// `(system, seconds)` of the finish stage.
    pub finish: Vec<(String, f64)>,
    /// The role of every system that ran.
    pub roles: BTreeMap<String, Role>,
}

impl Timings {
    fn role_of(&self, system: &str) -> Option<Role> {
        self.roles.get(system).copied()
    }

    /// Seconds of the preprocess systems whose role passes `keep`.
    pub fn preprocess_seconds(&self, keep: impl Fn(Role) -> bool) -> f64 {
        self.preprocess.iter().filter(|(n, _)| self.role_of(n).is_some_and(&keep)).map(|(_, s)| s).sum()
    }

    /// Frames per second of the per-frame systems that make a frame (a method's cost:
    /// activation, visibility, shading), without file writing or scoring: the rate the
    /// frames play at once preprocessed. `None` before a frame.
    pub fn playback_frames_per_second(&self) -> Option<f64> {
        let secs = self.frame_seconds(Role::is_method_cost);
        let total: f64 = secs.iter().sum();
        (!secs.is_empty() && total > 0.0).then(|| secs.len() as f64 / total)
    }

    /// Seconds of each rendered frame (in run order) summed over the per-frame systems
    /// whose role passes `keep`.
    pub fn frame_seconds(&self, keep: impl Fn(Role) -> bool) -> Vec<f64> {
        let mut out: Vec<f64> = Vec::new();
        for (name, v) in &self.per_frame {
            if self.role_of(name).is_some_and(&keep) {
                out.resize(out.len().max(v.len()), 0.0);
                for (o, s) in out.iter_mut().zip(v) {
                    *o += s;
                }
            }
        }
        out
    }
}
