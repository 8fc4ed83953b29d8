//! `shade_reference` — ground truth: per-pixel Monte Carlo of the frame's environment,
//! with shadow rays (paper §4 uses 1024 independent importance samples per pixel).
//!
//! | parameter | type | default | effect |
//! |---|---|---|---|
//! | `spp` | u32 | 1024 | M, samples per pixel (with `noise`, the most a frame may use) |
//! | `mis` | bool | `true` | half the samples from the environment, half from the cosine lobe, combined by the balance heuristic |
//! | `points` | `Sobol` \| `Independent` | `Sobol` | each pixel's sample sets: Owen-scrambled Sobol (stratified in 2-D) or independent uniform points |
//! | `noise` | `Some(f32)` \| `None` | `None` | target relative noise (e.g. `Some(0.002)`): keep doubling the samples per primary sample (from 16 with MIS, 8 without) until the frame's own RMSE estimate ÷ its mean surface luminance is at most this, or `spp` is reached |
//! | `same_every_frame` | bool | `true` | the same sample sets in every frame (per pixel) |
//! | `shadows` | bool | `true` | trace an any-hit shadow ray per sample with `n·ω > 0` |
//!
//! `dibl-ecs compare` renders its ground truth with this system, caching each frame on
//! disk ([`ReferenceCache`](crate::resources::ReferenceCache)): a cached frame is read
//! instead of rendered, with the time and rays recorded when it was rendered.
//!
//! ```ron
//! shading: Reference(spp: 1024, mis: true, points: Sobol, same_every_frame: true),
//! ```
//!
//! A surface sample gets `Lo = (1/M) Σ_k f · L(ω_k, t) · max(0, n·ω_k) · V(x, ω_k) / q(ω_k)`
//! with `f = albedo/π` and, without MIS, `q = p(ω, t)`, the frame's solid-angle pdf (the
//! lat-long convention, built here from the frame's map (`res.vem`), the
//! same function of the map the sampler draws from). With MIS, half the samples draw from
//! `p` and half from `cos θ/π`, and `q = (p + cos θ/π) / 2` (the balance heuristic with
//! equal counts). A miss shows `L(d, t)`.
//!
//! **Sample sets and the own-noise estimate.** Each primary sample (pixel, or sub-pixel
//! sample with `camera.pixel_samples`) has two *halves*, and each half one set per technique
//! (environment, and with MIS cosine) of `c` points; every set is scrambled with its own
//! seed, so the halves' estimates `A` and `B` are independent and each unbiased, however
//! stratified the points within a set are. `F = (A + B)/2` and `D = (A − B)/2` has the
//! variance of `F`'s error, so the RMS of `D` over pixels estimates the reference's RMSE
//! (halves of one stratified set would not be independent, and would understate it).
//! `c = ⌈M / (s² · sets)⌉`, so M is rounded up to a multiple of `s² · sets` (4 sets with
//! MIS, 2 without); the report gives the samples a frame used.
//!
//! **A noise target and `same_every_frame`:** each frame stops at its own count, so two
//! frames may use different numbers of points of the same sets; the reference's error then
//! cancels less in E(t) between them (the E floor the report gives is computed from the
//! actual half differences, so it stays honest). Frames never depend on other frames, so
//! shards render the same bytes.
//!
//! **Random numbers:** the scrambles of set `(half, technique)` of sample `k` of frame `t`
//! are a hash of `(seed, t, k, half, technique)` — `t = 0` for every frame with
//! `same_every_frame` — where `seed` is the schedule's. With the same sets every frame the
//! reference's own error moves smoothly with the map, so it largely cancels in the temporal
//! differences of E(t); a different `seed` gives an independent estimate.
//!
//! **Pixel filter:** the G-buffer of `trace_primary` (one ray through each pixel centre, or
//! `camera.pixel_samples` jittered ones averaged by a box filter), the same as
//! `shade_tiles`, so a method and the reference differ only by lighting.
//!
//! Rows of samples are rendered in parallel; each sample sums its sets in order, so the
//! image does not depend on threads.

use crate::accel::Accel;
use crate::color::luminance;
use crate::envmap::{Distribution2D, EnvMap};
use crate::resources::{GBuffer, PrimaryHit, Resources};
use crate::rng::hash_key;
use crate::schedule::{params_of, Role, System};
use crate::sobol::scrambled_sobol_2d;
use crate::{Error, Result};
use glam::{DVec3, Vec3, Vec3A};
use hecs::World;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Stream tag of the reference, so it draws numbers unrelated to the samplers'.
const TAG: u64 = 0x7ef5_ce01;

/// Points per set of the first round when a noise target is set (16 samples per pixel with
/// MIS): enough for the half difference to be a usable estimate of the noise.
const FIRST_ROUND: u32 = 4;

/// How the points of a pixel's sample sets are generated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PixelPoints {
    /// Owen-scrambled Sobol (0, 2)-sequence: stratified in every 2^a × 2^b grid.
    #[default]
    Sobol,
    /// Independent uniform points.
    Independent,
}

/// The parameters of `shade_reference`, as written in RON (the table above).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reference {
    /// Samples per pixel, M ≥ 1 (the cap when `noise` is set).
    #[serde(default = "reference_spp")]
    pub spp: u32,
    /// Combine environment and cosine sampling by the balance heuristic.
    #[serde(default = "super::yes")]
    pub mis: bool,
    /// How each set's points are generated.
    #[serde(default)]
    pub points: PixelPoints,
    /// Target relative noise of a frame (its own RMSE estimate ÷ its mean surface
    /// luminance); `None`: always `spp` samples.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<f32>,
    /// The same sample sets in every frame (per pixel), so the reference's own noise
    /// largely cancels in temporal differences.
    #[serde(default = "super::yes")]
    pub same_every_frame: bool,
    /// Trace shadow rays.
    #[serde(default = "super::yes")]
    pub shadows: bool,
}

fn reference_spp() -> u32 {
    1024
}

impl Reference {
    /// Techniques per half: environment, and with MIS the cosine lobe.
    fn techniques(&self) -> u32 {
        if self.mis {
            2
        } else {
            1
        }
    }

    /// Points per set at most, `c = ⌈M / (s² · sets)⌉` for `pixel_samples = s²` primary
    /// samples per pixel.
    pub fn points_per_set(&self, pixel_samples: u32) -> u32 {
        self.spp.max(1).div_ceil(pixel_samples.max(1) * 2 * self.techniques()).max(1)
    }

    /// `(environment samples, cosine samples)` per primary sample at most: `2c` of each with
    /// MIS, `2c` environment samples without.
    pub fn split(&self, pixel_samples: u32) -> (u32, u32) {
        let c = 2 * self.points_per_set(pixel_samples);
        if self.mis {
            (c, c)
        } else {
            (c, 0)
        }
    }
}

impl Default for Reference {
    fn default() -> Self {
        Reference { spp: reference_spp(), mis: true, points: PixelPoints::Sobol, noise: None, same_every_frame: true, shadows: true }
    }
}

/// What a reference frame is rendered with: the parameters and the schedule's seed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceParams {
    /// The parameters.
    #[serde(flatten)]
    pub config: Reference,
    /// Seed of the random streams.
    pub seed: u64,
}

/// A rendered reference frame and its own noise, row-major over the image's pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceImage {
    /// The estimate `F` (linear RGB).
    pub mean: Vec<Vec3>,
    /// `D = (A − B)/2` of the two halves' estimates; 0 on misses.
    pub half_diff: Vec<Vec3>,
    /// Samples per pixel used (all of the frame's pixels use the same number).
    pub spp: u32,
    /// The frame's relative noise: RMS of the luminance of `D` over surface pixels ÷ their
    /// mean luminance of `F` (0 without surface pixels).
    pub noise: f64,
    /// Shadow rays traced.
    pub shadow_rays: u64,
}

/// Render one frame of the reference from the G-buffer, the frame's map and distribution,
/// and the BVH for shadow rays (`None`: no shadows).
pub fn render_reference(
    gbuffer: &GBuffer,
    env: &EnvMap,
    dist: &Distribution2D,
    accel: Option<&Accel>,
    p: &ReferenceParams,
    frame: u32,
) -> Result<ReferenceImage> {
    let n = gbuffer.pixels.len();
    let accel = if p.config.shadows { accel } else { None };
    let key_t = if p.config.same_every_frame { 0 } else { frame as u64 };
    let width = gbuffer.width.max(1);
    let per_sample = (gbuffer.sub * gbuffer.sub).max(1) as u32;
    let cap = p.config.points_per_set(per_sample);
    let surface = gbuffer.surface_pixels();
    // Per primary sample: the sums of its two halves (f64, so rounds add without loss).
    let mut sums = crate::budget::try_vec(n, [DVec3::ZERO; 2], "the reference's half-sample sums")?;
    let (mut done, mut rays) = (0u32, 0u64);
    let mut next = match p.config.noise {
        Some(_) => FIRST_ROUND.min(cap),
        None => cap,
    };
    loop {
        // One round: points [done, next) of every set, rows in parallel.
        rays += sums
            .par_chunks_mut(width)
            .zip(gbuffer.pixels.par_chunks(width))
            .enumerate()
            .map(|(y, (s, row))| {
                let mut r = 0;
                for (x, hit) in row.iter().enumerate() {
                    r += add_points(&mut s[x], hit, env, dist, accel, p, key_t, (y * width + x) as u64, done..next);
                }
                r
            })
            .sum::<u64>();
        done = next;
        let img = estimate(gbuffer, env, &sums, done * p.config.techniques(), &surface)?;
        let target = p.config.noise.map(f64::from);
        if done >= cap || target.is_none_or(|t| img.2 <= t) {
            let (mean, half_diff, noise) = img;
            return Ok(ReferenceImage { mean, half_diff, spp: 2 * done * p.config.techniques() * per_sample, noise, shadow_rays: rays });
        }
        next = (2 * done).min(cap);
    }
}

/// `(F, D, relative noise)` of the image from the half sums, `n_half` samples per half.
fn estimate(gbuffer: &GBuffer, env: &EnvMap, sums: &[[DVec3; 2]], n_half: u32, surface: &[bool]) -> Result<(Vec<Vec3>, Vec<Vec3>, f64)> {
    let inv = 1.0 / (2.0 * n_half.max(1) as f64);
    let mut f = crate::budget::try_vec(sums.len(), Vec3::ZERO, "the reference's estimate")?;
    let mut d = crate::budget::try_vec(sums.len(), Vec3::ZERO, "the reference's half-sample difference")?;
    f.par_iter_mut().zip(d.par_iter_mut()).zip(sums.par_iter().zip(gbuffer.pixels.par_iter())).for_each(|((f, d), (s, hit))| match *hit {
        PrimaryHit::Miss { dir } => *f = env.lookup(dir),
        PrimaryHit::Hit { .. } => {
            *f = ((s[0] + s[1]) * inv).as_vec3();
            *d = ((s[0] - s[1]) * inv).as_vec3();
        }
    });
    let (f, d) = (gbuffer.resolve(f)?, gbuffer.resolve(d)?);
    let (mut sum_f, mut sum_d2, mut m) = (0.0f64, 0.0f64, 0usize);
    for ((f, d), _) in f.iter().zip(&d).zip(surface).filter(|(_, &s)| s) {
        sum_f += luminance(*f) as f64;
        sum_d2 += (luminance(*d) as f64).powi(2);
        m += 1;
    }
    let noise = if m > 0 && sum_f > 0.0 { (sum_d2 / m as f64).sqrt() / (sum_f / m as f64) } else { 0.0 };
    Ok((f, d, noise))
}

/// Add points `range` of every set of one primary sample to its half sums; returns the
/// shadow rays traced.
#[allow(clippy::too_many_arguments)]
fn add_points(
    sums: &mut [DVec3; 2],
    hit: &PrimaryHit,
    env: &EnvMap,
    dist: &Distribution2D,
    accel: Option<&Accel>,
    p: &ReferenceParams,
    key_t: u64,
    sample: u64,
    range: std::ops::Range<u32>,
) -> u64 {
    let PrimaryHit::Hit { origin, normal, brdf } = *hit else { return 0 };
    let brdf = brdf.as_dvec3();
    let mis = p.config.mis;
    let basis = onb(normal);
    let mut rays = 0u64;
    for (half, sum) in sums.iter_mut().enumerate() {
        for technique in 0..p.config.techniques() {
            let set = (half as u64) << 1 | technique as u64;
            let scramble = hash_key([TAG ^ set << 32, p.seed, key_t, sample]);
            for i in range.clone() {
                let xi = match p.config.points {
                    PixelPoints::Sobol => scrambled_sobol_2d(i, ((scramble >> 32) as u32, scramble as u32)),
                    PixelPoints::Independent => {
                        let h = hash_key([TAG ^ set << 32 ^ i as u64, p.seed, key_t, sample]);
                        ((h >> 32) as f64 / 4_294_967_296.0, (h & 0xffff_ffff) as f64 / 4_294_967_296.0)
                    }
                };
                let drawn = if technique == 1 {
                    let d = cosine_dir(basis, xi);
                    Some((d, env.lookup(d), dist.pdf(d)))
                } else {
                    dist.sample(xi).map(|s| (s.dir, env.sample_radiance(&s), s.pdf))
                };
                let Some((dir, radiance, pdf_env)) = drawn else { continue };
                let d = Vec3A::from(dir);
                let cos = normal.dot(d);
                if cos <= 0.0 {
                    continue;
                }
                let q = if mis { 0.5 * (pdf_env + cos as f64 / PI) } else { pdf_env };
                let visible = match accel {
                    Some(a) => {
                        rays += 1;
                        !a.occluded(origin, d)
                    }
                    None => true,
                };
                if visible && q > 0.0 {
                    *sum += brdf * radiance.as_dvec3() * (cos as f64 / q);
                }
            }
        }
    }
    rays
}

/// An orthonormal basis `(t, b, n)` around the unit normal `n` (Duff et al. 2017).
fn onb(n: Vec3A) -> [Vec3A; 3] {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    [Vec3A::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x), Vec3A::new(b, sign + n.y * n.y * a, -n.y), n]
}

/// A cosine-weighted direction about `basis[2]` from `ξ ∈ [0, 1)²` (pdf `cos θ / π`).
fn cosine_dir(basis: [Vec3A; 3], xi: (f64, f64)) -> Vec3 {
    let r = xi.0.sqrt();
    let (s, c) = (2.0 * PI * xi.1).sin_cos();
    let z = (1.0 - xi.0).max(0.0).sqrt();
    Vec3::from((basis[0] * (r * c) as f32 + basis[1] * (r * s) as f32 + basis[2] * z as f32).normalize())
}

/// Shades the current frame with the reference estimator into the framebuffer.
pub struct ShadeReference {
    /// The parameters and seed.
    pub params: ReferenceParams,
    /// Per rendered frame: `(samples per pixel, relative noise)` (`None` for a frame read
    /// from the cache).
    per_frame: Vec<Option<(u32, f64)>>,
}

impl ShadeReference {
    /// The system with these parameters.
    pub fn new(params: ReferenceParams) -> Self {
        ShadeReference { params, per_frame: Vec::new() }
    }
}

impl System for ShadeReference {
    fn name(&self) -> &'static str {
        "shade_reference"
    }

    fn role(&self) -> Role {
        Role::Shader
    }

    fn params(&self) -> serde_json::Value {
        params_of(&self.params)
    }

    fn run(&mut self, _world: &mut World, res: &mut Resources) -> Result<()> {
        let t = res.frame;
        let p = self.params;
        let (w, h) = (res.camera.width as usize, res.camera.height as usize);
        // A frame an earlier run cached under the same key is read, not rendered.
        if let Some(c) = res.reference_cache.as_mut().and_then(|c| c.read(t, w * h)) {
            self.per_frame.push(None);
            res.stats.shadow_rays.push(c.shadow_rays);
            res.framebuffer = c.mean;
            res.half_diff = Some(c.half_diff);
        } else {
            let gbuffer = res
                .gbuffer
                .as_ref()
                .ok_or_else(|| Error::System { system: "shade_reference", message: "trace_primary did not run".into() })?;
            let env = super::frame_env(res, t, "shade_reference")?;
            let t0 = std::time::Instant::now();
            let dist = Distribution2D::new(&env);
            let img = render_reference(gbuffer, &env, &dist, res.accel.as_ref(), &p, t)?;
            let seconds = t0.elapsed().as_secs_f64();
            self.per_frame.push(Some((img.spp, img.noise)));
            if let Some(c) = res.reference_cache.as_mut() {
                c.write(t, w, &img.mean, &img.half_diff, img.shadow_rays, seconds)?;
            }
            res.stats.shadow_rays.push(img.shadow_rays);
            res.framebuffer = img.mean;
            res.half_diff = Some(img.half_diff);
        }
        debug_assert_eq!(res.framebuffer.len(), w * h);
        let spp: Vec<Option<u32>> = self.per_frame.iter().map(|f| f.map(|f| f.0)).collect();
        let noise: Vec<Option<f64>> = self.per_frame.iter().map(|f| f.map(|f| f.1)).collect();
        res.reports.insert(
            self.name().into(),
            serde_json::json!({
                "params": p,
                "pixel_filter": crate::camera::PIXEL_FILTER,
                "pixel_samples": res.camera.sub * res.camera.sub,
                "spp_per_frame": spp,
                "relative_noise_per_frame": noise,
                "note": "relative noise: RMS over surface pixels of the luminance of the half difference D, over their mean luminance; null for frames read from the cache",
            }),
        );
        Ok(())
    }
}
