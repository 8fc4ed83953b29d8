//! `shade_reference` — ground truth: per-pixel importance sampling of the frame's
//! environment, `spp` independent samples per pixel (paper §4: 1024), with shadow rays.
//!
//! | parameter | type | default | effect |
//! |---|---|---|---|
//! | `spp` | u32 | 1024 | M, samples per pixel |
//! | `mis` | bool | `false` | alternate environment and cosine-hemisphere samples, combined by the balance heuristic |
//! | `same_every_frame` | bool | `true` | the same random numbers in every frame (per pixel and sample index) |
//! | `shadows` | bool | `true` | trace an any-hit shadow ray per sample with `n·ω > 0` |
//!
//! `dibl-ecs compare` renders its ground truth with this system, caching each frame on
//! disk ([`ReferenceCache`](crate::resources::ReferenceCache)): a cached frame is read
//! instead of rendered, with the time and rays recorded when it was rendered.
//!
//! ```ron
//! shading: Reference(spp: 1024, mis: false, same_every_frame: true),
//! ```
//!
//! A surface pixel gets `Lo = (1/M) Σ_k f · L(ω_k, t) · max(0, n·ω_k) · V(x, ω_k) / q(ω_k)`
//! with `f = albedo/π` and, without MIS, `q = p(ω, t)`, the frame's solid-angle pdf
//! (the lat-long convention, built here from the [`EnvFrame`](crate::components::EnvFrame), the same function of the map the sampler
//! draws from). With MIS, even `k` draw
//! from `p`, odd `k` from `cos θ/π`, and `q = (n_p·p + n_c·cos θ/π) / M` (balance heuristic,
//! `n_p`, `n_c` the number of samples of each kind). A miss shows `L(d, t)`.
//!
//! **Pixel filter:** one ray through each pixel centre — the G-buffer of `trace_primary`,
//! the same as `shade_tiles` — so a method and the reference differ only by lighting, not
//! by edge antialiasing (matching the preview's filter is what makes per-pixel errors
//! meaningful).
//!
//! **Random numbers:** pixel `i` of frame `t` draws its samples in order from one stream
//! keyed by `(seed, t, i, spp)` — `t = 0` for every frame with `same_every_frame` — where
//! `seed` is the schedule's. With common random numbers the reference's own error moves
//! smoothly with the map, so it largely cancels in the temporal differences of E(t);
//! different `spp` or `seed` give independent estimates.
//!
//! **Own noise:** besides the image, [`render_reference`] returns per pixel the standard
//! error of the luminance and half the difference of two half-sample estimates (samples
//! with `⌊k/2⌋` even against odd), `D = (A − B)/2`: `A = F + D`, `B = F − D`, and the RMS
//! of `D` (of any intensity of it) estimates the reference's RMSE. Rows are rendered in
//! parallel; each pixel sums its samples in order, so the image does not depend on threads.

use crate::accel::Accel;
use crate::color::luminance;
use crate::envmap::{Distribution2D, EnvMap};
use crate::resources::{GBuffer, PrimaryHit, Resources};
use crate::rng::{mix64, stream, uniform_f64};
use crate::schedule::{params_of, Role, System};
use crate::{Error, Result};
use glam::{DVec3, Vec3, Vec3A};
use hecs::World;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Stream tag of the reference, so it draws numbers unrelated to the samplers'.
const TAG: u64 = 0x7ef5_ce00;

/// The parameters of `shade_reference`, as written in RON (the table above).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reference {
    /// Samples per pixel, M ≥ 1.
    #[serde(default = "reference_spp")]
    pub spp: u32,
    /// Combine environment and cosine sampling by the balance heuristic.
    #[serde(default)]
    pub mis: bool,
    /// The same random numbers in every frame (per pixel and sample index), so the
    /// reference's own noise largely cancels in temporal differences.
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
    /// `(environment samples, cosine samples)` per pixel: all from the environment, or with
    /// MIS the even ones (⌈M/2⌉) from the environment and the odd ones from the cosine lobe.
    pub fn split(&self) -> (u32, u32) {
        let m = self.spp.max(1);
        if self.mis {
            (m.div_ceil(2), m / 2)
        } else {
            (m, 0)
        }
    }
}

impl Default for Reference {
    fn default() -> Self {
        Reference { spp: reference_spp(), mis: false, same_every_frame: true, shadows: true }
    }
}

/// What a reference frame is rendered with: the parameters and the schedule's seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ReferenceParams {
    /// The parameters.
    #[serde(flatten)]
    pub config: Reference,
    /// Seed of the random streams.
    pub seed: u64,
}

/// A rendered reference frame and its own noise, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceImage {
    /// The estimate `F` (linear RGB).
    pub mean: Vec<Vec3>,
    /// `D = (A − B)/2` of the two half-sample estimates; 0 on misses.
    pub half_diff: Vec<Vec3>,
    /// Standard error of the luminance of `F` (sample standard deviation / √M); 0 on misses.
    pub stderr: Vec<f32>,
    /// Shadow rays traced.
    pub shadow_rays: u64,
}

/// The pixel filter of the reference and of `shade_tiles`, as written into reports.
pub const PIXEL_FILTER: &str = "one ray through each pixel centre (the trace_primary G-buffer), for reference and methods alike";

/// Render one frame of the reference from the G-buffer (`width` pixels per row), the
/// frame's map and distribution, and the BVH for shadow rays (`None`: no shadows).
pub fn render_reference(
    gbuffer: &GBuffer,
    env: &EnvMap,
    dist: &Distribution2D,
    accel: Option<&Accel>,
    width: usize,
    p: &ReferenceParams,
    frame: u32,
) -> Result<ReferenceImage> {
    let n = gbuffer.pixels.len();
    let accel = if p.config.shadows { accel } else { None };
    let key_t = if p.config.same_every_frame { 0 } else { frame as u64 };
    let width = width.max(1);
    let mut mean = crate::budget::try_vec(n, Vec3::ZERO, "the reference's estimate")?;
    let mut half_diff = crate::budget::try_vec(n, Vec3::ZERO, "the reference's half-sample difference")?;
    let mut stderr = crate::budget::try_vec(n, 0.0f32, "the reference's standard errors")?;
    // Rows in parallel, each pixel written in place; the ray count is an integer sum.
    let shadow_rays = mean
        .par_chunks_mut(width)
        .zip(half_diff.par_chunks_mut(width))
        .zip(stderr.par_chunks_mut(width))
        .zip(gbuffer.pixels.par_chunks(width))
        .enumerate()
        .map(|(y, (((m, d), e), row))| {
            let mut rays = 0;
            for (x, hit) in row.iter().enumerate() {
                let ((fm, fd, fe), r) = shade_pixel(hit, env, dist, accel, p, key_t, (y * width + x) as u64);
                (m[x], d[x], e[x]) = (fm, fd, fe);
                rays += r;
            }
            rays
        })
        .sum();
    Ok(ReferenceImage { mean, half_diff, stderr, shadow_rays })
}

/// One pixel: `((F, D, stderr of luminance), shadow rays)`.
fn shade_pixel(
    hit: &PrimaryHit,
    env: &EnvMap,
    dist: &Distribution2D,
    accel: Option<&Accel>,
    p: &ReferenceParams,
    key_t: u64,
    pixel: u64,
) -> ((Vec3, Vec3, f32), u64) {
    let (origin, normal, brdf) = match *hit {
        PrimaryHit::Miss { dir } => return ((env.lookup(dir), Vec3::ZERO, 0.0), 0),
        PrimaryHit::Hit { origin, normal, brdf } => (origin, normal, brdf.as_dvec3()),
    };
    let m = p.config.spp.max(1);
    let mis = p.config.mis;
    let (n_env, n_cos) = p.config.split();
    let (r_env, r_cos) = (n_env as f64 / m as f64, n_cos as f64 / m as f64);
    let basis = onb(normal);
    let mut rng = stream([TAG ^ mix64(m as u64), p.seed, key_t, pixel]);
    let mut half = [DVec3::ZERO; 2];
    let mut count = [0u32; 2];
    let (mut lum_sum, mut lum_sq) = (0.0f64, 0.0f64);
    let mut rays = 0u64;
    for k in 0..m {
        let xi = (uniform_f64(&mut rng), uniform_f64(&mut rng));
        let drawn = if mis && k % 2 == 1 {
            let d = cosine_dir(basis, xi);
            Some((d, env.lookup(d), dist.pdf(d)))
        } else {
            dist.sample(xi).map(|s| (s.dir, env.sample_radiance(&s), s.pdf))
        };
        let mut g = DVec3::ZERO;
        if let Some((dir, radiance, pdf_env)) = drawn {
            let d = Vec3A::from(dir);
            let cos = normal.dot(d);
            if cos > 0.0 {
                let q = r_env * pdf_env + r_cos * cos as f64 / PI;
                let visible = match accel {
                    Some(a) => {
                        rays += 1;
                        !a.occluded(origin, d)
                    }
                    None => true,
                };
                if visible && q > 0.0 {
                    g = brdf * radiance.as_dvec3() * (cos as f64 / q);
                }
            }
        }
        let h = ((k >> 1) & 1) as usize;
        half[h] += g;
        count[h] += 1;
        let l = luminance(g.as_vec3()) as f64;
        lum_sum += l;
        lum_sq += l * l;
    }
    let mean = (half[0] + half[1]) / m as f64;
    let a = half[0] / count[0].max(1) as f64;
    let b = if count[1] > 0 { half[1] / count[1] as f64 } else { a };
    let var = if m > 1 { ((lum_sq - lum_sum * lum_sum / m as f64) / (m - 1) as f64).max(0.0) } else { 0.0 };
    ((mean.as_vec3(), ((a - b) * 0.5).as_vec3(), (var / m as f64).sqrt() as f32), rays)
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
    /// Per rendered frame: RMS over pixels of the luminance standard error (`None` for a
    /// frame read from the cache, which keeps only the half-sample difference).
    stderr_rms: Vec<Option<f64>>,
}

impl ShadeReference {
    /// The system with these parameters.
    pub fn new(params: ReferenceParams) -> Self {
        ShadeReference { params, stderr_rms: Vec::new() }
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
        let mut p = params_of(&self.params);
        p["pixel"] = "centre".into();
        p
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let t = res.frame;
        let p = self.params;
        let (w, h) = (res.camera.width as usize, res.camera.height as usize);
        // A frame an earlier run cached under the same key is read, not rendered.
        if let Some(c) = res.reference_cache.as_mut().and_then(|c| c.read(t, w * h)) {
            self.stderr_rms.push(None);
            res.stats.shadow_rays.push(c.shadow_rays);
            res.framebuffer = c.mean;
            res.half_diff = Some(c.half_diff);
        } else {
            let gbuffer = res
                .gbuffer
                .as_ref()
                .ok_or_else(|| Error::System { system: "shade_reference", message: "trace_primary did not run".into() })?;
            let env = super::frame_env(world, t, "shade_reference")?;
            let t0 = std::time::Instant::now();
            let dist = Distribution2D::new(&env);
            let img = render_reference(gbuffer, &env, &dist, res.accel.as_ref(), w, &p, t)?;
            let seconds = t0.elapsed().as_secs_f64();
            let hits = gbuffer.hits.max(1) as f64;
            self.stderr_rms.push(Some((img.stderr.iter().map(|&s| s as f64 * s as f64).sum::<f64>() / hits).sqrt()));
            if let Some(c) = res.reference_cache.as_mut() {
                c.write(t, w, &img.mean, &img.half_diff, img.shadow_rays, seconds)?;
            }
            res.stats.shadow_rays.push(img.shadow_rays);
            res.framebuffer = img.mean;
            res.half_diff = Some(img.half_diff);
        }
        debug_assert_eq!(res.framebuffer.len(), w * h);
        res.reports.insert(
            self.name().into(),
            serde_json::json!({
                "params": p,
                "pixel_filter": PIXEL_FILTER,
                "stderr_rms_luminance_per_frame": self.stderr_rms,
                "note": "RMS over surface pixels of the standard error of the linear luminance of each pixel's mean",
            }),
        );
        Ok(())
    }
}
