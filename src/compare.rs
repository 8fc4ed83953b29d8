//! `dibl-ecs compare scene.ron`: every schedule of a scene (the default and each variant)
//! played on the same VEM and scored against ground truth, with cost, error, temporal
//! inconsistency and brightness, as tables, plots and preview strips.
//!
//! **Ground truth** is the `shade_reference` estimator (per-pixel Monte Carlo, MIS on Sobol sets, of
//! each frame, `systems/shading/reference.rs`): the scene's [`Scene::reference`] schedule
//! (the variant named `reference`, else `Reference(spp: 1024)` with the default schedule's
//! seed; `--reference-spp` overrides its `spp`). It is played through the schedule like any
//! shading, with the metrics family's `record_reference` keeping each frame in memory
//! ([`GroundTruth`]); it is not scored as a method. Its frames are cached in
//! `<cache>/<hash>/NNNN.exr` (+ `NNNN-halfdiff.exr`, `NNNN.json`), keyed by a hash of the
//! serialised camera, geometry, environment and reference parameters and of the bytes of
//! every file they name, so repeated comparisons do not recompute them.
//!
//! With [`CompareOptions::reference_frames`] the ground truth is instead read from EXR
//! frames another renderer made (`#` pattern, numbered by frame); its own noise is then
//! unknown.
//!
//! **Methods** are played with [`app::play`] into `<out>/<variant>/` (`run.json`; frame files
//! only with [`CompareOptions::write_frames`]), and the metrics family's `measure` scores
//! each frame in memory as it is rendered. With [`CompareOptions::seeds`] = N, a variant
//! whose run depends on its seed ([`crate::systems::uses_seed`], asked of the families) is
//! played N times, run k with the seed [`run_seed`]`(seed, k)` (run 0 with the schedule's
//! own seed) into `<out>/<variant>/seed-k/` (run 0 in `<out>/<variant>/`); every metric is
//! then the mean over the runs with a 95% Student-t interval ([`Interval`]). Other variants
//! run once. Variants named `group@budget` (e.g. `is@64`,
//! `is@128`) form one curve per group in `error_vs_time`; any other name is a point of its
//! own.
//!
//! **External variants** ([`CompareOptions::extra_variants`], `--extra-variant`): EXR
//! frames another renderer made, read and checked like `--reference-frames`, scored by the
//! same metric functions against the same reference and reported after the methods, marked
//! [`VariantSummary::external`] (one run, seconds as given, shadow rays unknown).
//!
//! **Cost** of a method: the systems whose [`Role`] is a method's cost — `preprocess` =
//! sampling and clustering, `per frame` = activation, shadow reuse and shading — not the
//! shared setup (environment, geometry, BVH, primary rays, light files), scoring or file
//! writing; `total = preprocess + Σ per frame`.
//!
//! **Outputs** in `<out>/`: `report.md`, `report.csv` (one row per variant),
//! `report-frames.csv` (one row per variant and frame), `report.json` (both),
//! `error_vs_time.png`/`.svg`, `inconsistency.png`/`.svg` (both with the intervals as error
//! bars and bands), `pareto.png`/`.svg` (E against relMSE and relMSE against shadow rays,
//! with their Pareto fronts), `preview_NNNN.png` (reference | each variant's run 0, for a few frames),
//! `compare.gif` (every frame: reference | each method's run 0, with its difference from
//! the reference below; see [`animation`]).
//! Metrics are those of [`crate::systems::metrics`].

pub mod animation;
mod external;
pub mod plot;
mod reference;
mod report;

pub use external::ExtraVariant;
pub use report::summary;

use crate::app::{self, PlayOptions};
use crate::color::ToneMap;
use crate::io::create_dir;
use crate::resources::GroundTruth;
use crate::scene::{Format, Scene, Scoring};
use crate::schedule::Role;
pub use crate::stats::Interval;
use crate::systems::shading::ReferenceParams;
use crate::{Error, Result};
use glam::Vec3;
use serde::Serialize;
use std::path::PathBuf;
use std::sync::Arc;

/// Options of [`compare`].
#[derive(Clone, Debug)]
pub struct CompareOptions {
    /// Output folder; default the scene's `output.dir`, else `out/<scene name>`.
    pub out: Option<PathBuf>,
    /// Reference cache folder; default `<out>/.reference-cache`.
    pub cache: Option<PathBuf>,
    /// Recompute the reference even if it is cached (the cache is then overwritten).
    pub no_cache: bool,
    /// Compare only these variants (`default` names the file's schedule); default all.
    pub variants: Option<Vec<String>>,
    /// Also write each method's frames (the scene's `output.formats`, EXR included) into
    /// `<out>/<variant>/frames/`.
    pub write_frames: bool,
    /// Number of frames shown in preview strips (evenly spaced, first and last included).
    pub previews: usize,
    /// Progress bars and one line per step on stderr.
    pub progress: bool,
    /// Runs of each variant whose run depends on its seed (`--seeds N`, at least 1): run k
    /// uses the seed [`run_seed`]`(seed, k)`. 1 runs every variant once with its own seed.
    pub seeds: u32,
    /// Score against EXR frames made elsewhere instead of rendering the reference
    /// (`--reference-frames`): a path with a run of `#` replaced by the zero-padded frame
    /// number (`ref/####.exr`: frame 0 is `ref/0000.exr`; relative to the working
    /// directory), linear RGB of the camera's size.
    pub reference_frames: Option<String>,
    /// Methods another renderer ran (`--extra-variant NAME=PATTERN`, `--extra-seconds
    /// NAME=S`): their frames are scored like the methods' and reported beside them, marked
    /// external.
    pub extra_variants: Vec<ExtraVariant>,
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions {
            out: None,
            cache: None,
            no_cache: false,
            variants: None,
            previews: 3,
            progress: false,
            write_frames: false,
            seeds: 1,
            reference_frames: None,
            extra_variants: Vec::new(),
        }
    }
}

/// The seed of run `k` of a schedule whose seed is `seed`: `seed` itself for run 0 (so one
/// run reproduces `play`), otherwise a hash of both (unrelated streams for every run).
pub fn run_seed(seed: u64, k: u32) -> u64 {
    if k == 0 {
        seed
    } else {
        crate::rng::hash_key([0x5eed_5eed, seed, k as u64, 0])
    }
}

/// Everything `compare` measured; `report.json` is this, serialised.
#[derive(Clone, Debug, Serialize)]
pub struct CompareReport {
    /// Scene file.
    pub scene: String,
    /// Scene name.
    pub name: String,
    /// Output folder.
    pub out_dir: PathBuf,
    /// Frames of the VEM (all are rendered).
    pub frames: u32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Preview exposure (stops) and tone map: they define the intensities.
    pub exposure: f32,
    /// Preview tone map.
    pub tone_map: ToneMap,
    /// Pixels that see geometry (the brightness ratio's pixel set), averaged over the
    /// frames and rounded down when the scene moves (each frame's ratio uses its own set).
    pub surface_pixels: usize,
    /// Runs asked for of each variant that depends on its seed (`--seeds`).
    pub seeds: u32,
    /// The metric definitions, in words.
    pub definitions: Vec<String>,
    /// Ground truth and its own noise.
    pub reference: ReferenceSummary,
    /// Per intensity (lin, disp): the reference's own RMSE noise against the lowest mean
    /// RMSE of any method, `None` without a noise estimate or methods. A ratio well below 1
    /// (≤ ¼) means the methods' RMSEs are resolved; near 1 they measure the reference.
    pub noise_to_best: [Option<NoiseToBest>; 2],
    /// One entry per method, in run order.
    pub variants: Vec<VariantSummary>,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// The reference's own RMSE noise over the best method's RMSE, for one intensity.
#[derive(Clone, Debug, Serialize)]
pub struct NoiseToBest {
    /// The method with the lowest mean RMSE.
    pub variant: String,
    /// Its mean RMSE.
    pub best_rmse: f64,
    /// The reference's RMSE noise ÷ `best_rmse`.
    pub ratio: f64,
}

/// The reference: how it was made, what it cost, how noisy it is.
#[derive(Clone, Debug, Serialize)]
pub struct ReferenceSummary {
    /// Where its frames come from (serialised as `"source": "rendered" | "external"` with
    /// that source's fields beside it).
    #[serde(flatten)]
    pub source: ReferenceSource,
    /// Seconds of rendering, as recorded when each frame was rendered (NaN, `null` in JSON,
    /// for an external reference).
    pub seconds: f64,
    /// Shadow rays over all frames (0 for an external reference).
    pub shadow_rays: u64,
    /// Estimated RMSE of the reference itself (RMS of the half-sample difference), mean
    /// over frames: linear, display (NaN, unknown, for an external reference).
    pub noise_rmse: [f64; 2],
    /// Estimated floor of E(t) set by the reference's own noise, mean over frame pairs:
    /// linear, display (NaN, unknown, for an external reference).
    pub noise_e: [f64; 2],
    /// Why a rendered reference's own noise is unknown (then `noise_rmse` and `noise_e` are
    /// NaN, `null` in JSON): its half-sample estimates are not independent, e.g. fewer than
    /// two samples per half. `None` when it is estimated (or the reference is external).
    pub noise_unknown: Option<String>,
    /// Per frame (empty for an external reference).
    pub per_frame: Vec<ReferenceFrame>,
}

/// Where the reference's frames come from.
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "source", rename_all = "snake_case")]
pub enum ReferenceSource {
    /// Rendered by the scene's reference schedule (or read from its cache).
    Rendered {
        /// Estimator parameters.
        params: ReferenceParams,
        /// Pixel filter of reference and methods.
        pixel_filter: String,
        /// Cache folder of these frames.
        cache_dir: PathBuf,
        /// Frames rendered in this run (the others came from the cache).
        frames_rendered: u32,
    },
    /// Read from EXR frames another renderer made (`--reference-frames`); own noise unknown.
    External {
        /// The `#` pattern as given.
        pattern: String,
        /// The file of every frame, in frame order.
        files: Vec<PathBuf>,
    },
}

impl ReferenceSummary {
    /// The estimator's parameters of a rendered reference (`None` for an external one).
    pub fn params(&self) -> Option<&ReferenceParams> {
        match &self.source {
            ReferenceSource::Rendered { params, .. } => Some(params),
            ReferenceSource::External { .. } => None,
        }
    }

    /// Frames rendered in this run (0 for an external reference).
    pub fn frames_rendered(&self) -> u32 {
        match &self.source {
            ReferenceSource::Rendered { frames_rendered, .. } => *frames_rendered,
            ReferenceSource::External { .. } => 0,
        }
    }
}

/// One reference frame.
#[derive(Clone, Debug, Serialize)]
pub struct ReferenceFrame {
    /// Frame.
    pub frame: u32,
    /// Seconds it took to render.
    pub seconds: f64,
    /// Whether it came from the cache.
    pub cached: bool,
    /// Shadow rays.
    pub shadow_rays: u64,
    /// Estimated RMSE of this frame of the reference: linear, display.
    pub noise_rmse: [f64; 2],
    /// Estimated E(t) floor for the pair (t, t+1): linear, display; `None` for the last frame.
    pub noise_e: Option<[f64; 2]>,
}

/// One method's cost and scores: each value the mean over its runs (one per seed) with its
/// 95% interval ([`Interval`]; none with one run), and every run's own values in `runs`.
#[derive(Clone, Debug, Serialize)]
pub struct VariantSummary {
    /// Variant name (`default` for the file's schedule).
    pub name: String,
    /// Curve it belongs to in `error_vs_time` (the name before `@`).
    pub group: String,
    /// The schedule as configured (the seed of run 0); `None` for an external variant.
    pub schedule: Option<crate::scene::ScheduleConfig>,
    /// Rendered elsewhere and read from files (`--extra-variant`): one run, its seconds as
    /// given, its shadow rays unknown.
    pub external: bool,
    /// Whether its run depends on the schedule's seed (asked of its families); a variant
    /// that does not ran once whatever `--seeds`.
    pub uses_seed: bool,
    /// Folder of run 0's `run.json` (and frames); run k's is `<dir>/seed-k/`.
    pub dir: PathBuf,
    /// Mean number of lights alive per frame (`None` for per-pixel shading).
    pub lights_alive: Option<Interval>,
    /// Seconds of the method's preprocess (sampling, clustering).
    pub preprocess_seconds: Interval,
    /// Seconds of the shared setup: the systems whose role is `Setup` (environment,
    /// geometry, BVH, primary rays, loading a light file; not writing `lights.ron`).
    pub setup_seconds: Interval,
    /// Mean seconds per frame (activation and shading).
    pub per_frame_seconds: Interval,
    /// `preprocess + Σ per frame`, seconds.
    pub total_seconds: Interval,
    /// Shadow rays over all frames.
    pub shadow_rays: Interval,
    /// Mean RMSE over frames: linear, display.
    pub rmse: [Interval; 2],
    /// Mean relMSE over frames: linear, display.
    pub rel_mse: [Interval; 2],
    /// Mean E(t) over frame pairs: linear, display.
    pub e: [Interval; 2],
    /// Mean E(t) (display) over the baseline's (`default`, else the first variant): the
    /// geometric mean of the ratios of runs with the same seed index, with the exponentiated
    /// t-interval of their logs ([`Interval::ratio`]).
    pub e_disp_ratio: Interval,
    /// Brightness ratio: mean, min, max over frames.
    pub brightness: [Interval; 3],
    /// The most reusing shadow tests can speed it up over tracing every light every frame:
    /// `B = Σ_t lights alive ÷ lights traced (born or moved)` (mean over runs; `None`
    /// without lights; 1 when every light is new every frame).
    pub reuse_bound: Option<f64>,
    /// Its per-frame speed-up over the per-frame baseline with about as many lights per
    /// frame ([`ReuseSpeedup`]), for variants whose lights persist (`reuse_bound > 1`).
    pub reuse_speedup: Option<ReuseSpeedup>,
    /// Per frame, over the runs.
    pub per_frame: Vec<FrameSummary>,
    /// Every run, in seed order.
    pub runs: Vec<VariantRun>,
}

/// A variant's per-frame time against the per-frame baseline (lights that each live one
/// frame, `reuse_bound` 1) whose lights alive per frame are closest to its own (within
/// ±25%): what reusing shadow tests bought, to be read against `reuse_bound`.
#[derive(Clone, Debug, Serialize)]
pub struct ReuseSpeedup {
    /// The baseline variant.
    pub baseline: String,
    /// Its mean lights alive per frame.
    pub baseline_lights: f64,
    /// Baseline ms/frame ÷ this variant's ms/frame (activation, visibility and shading).
    pub speedup: f64,
    /// `speedup ÷ reuse_bound`: the share of the bound reached.
    pub of_bound: f64,
}

/// Each variant with persistent lights against its per-frame baseline (see [`ReuseSpeedup`]).
fn reuse_speedups(variants: &mut [VariantSummary]) {
    let per_frame: Vec<(String, f64, f64)> = variants
        .iter()
        .filter(|v| v.reuse_bound.is_some_and(|b| b <= 1.0 + 1e-9))
        .filter_map(|v| Some((v.name.clone(), v.lights_alive.as_ref()?.mean, v.per_frame_seconds.mean)))
        .collect();
    for v in variants.iter_mut() {
        let (Some(bound), Some(lights)) = (v.reuse_bound, v.lights_alive.as_ref().map(|l| l.mean)) else { continue };
        if bound <= 1.0 + 1e-9 || !(v.per_frame_seconds.mean > 0.0) {
            continue;
        }
        let near = per_frame
            .iter()
            .filter(|b| (b.1 - lights).abs() <= 0.25 * lights)
            .min_by(|a, b| (a.1 - lights).abs().total_cmp(&(b.1 - lights).abs()));
        v.reuse_speedup = near.map(|(name, l, secs)| {
            let speedup = secs / v.per_frame_seconds.mean;
            ReuseSpeedup { baseline: name.clone(), baseline_lights: *l, speedup, of_bound: speedup / bound }
        });
    }
}

/// One frame of one method, over its runs.
#[derive(Clone, Debug, Serialize)]
pub struct FrameSummary {
    /// Frame.
    pub frame: u32,
    /// Lights alive.
    pub lights_alive: Option<Interval>,
    /// Shadow rays.
    pub shadow_rays: Option<Interval>,
    /// Seconds of activation and shading.
    pub seconds: Interval,
    /// RMSE: linear, display.
    pub rmse: [Interval; 2],
    /// relMSE: linear, display.
    pub rel_mse: [Interval; 2],
    /// E(t) of the pair (t, t+1): linear, display; `None` for the last frame.
    pub e: Option<[Interval; 2]>,
    /// Brightness ratio.
    pub brightness: Interval,
}

/// One run of one method (one seed).
#[derive(Clone, Debug, Serialize)]
pub struct VariantRun {
    /// Run index k (0 = the schedule's own seed).
    pub index: u32,
    /// The seed it ran with: [`run_seed`]`(schedule seed, k)`.
    pub seed: u64,
    /// Folder of its frames and `run.json`.
    pub dir: PathBuf,
    /// Mean number of lights alive per frame (`None` for per-pixel shading).
    pub lights_alive: Option<f64>,
    /// Seconds of the method's preprocess (sampling, clustering).
    pub preprocess_seconds: f64,
    /// Seconds of the shared setup.
    pub setup_seconds: f64,
    /// Mean seconds per frame (activation and shading).
    pub per_frame_seconds: f64,
    /// `preprocess + Σ per frame`, seconds.
    pub total_seconds: f64,
    /// Shadow rays over all frames.
    pub shadow_rays: u64,
    /// Mean RMSE over frames: linear, display.
    pub rmse: [f64; 2],
    /// Mean relMSE over frames: linear, display.
    pub rel_mse: [f64; 2],
    /// Mean E(t) over frame pairs: linear, display.
    pub e: [f64; 2],
    /// Brightness ratio: mean, min, max over frames.
    pub brightness: [f64; 3],
    /// The reuse bound of this run ([`Stats::reuse_bound`](crate::resources::Stats::reuse_bound)).
    pub reuse_bound: Option<f64>,
    /// The systems' own reports (e.g. clustering iterations), from `run.json`.
    pub reports: serde_json::Value,
    /// Per frame.
    pub per_frame: Vec<VariantFrame>,
}

/// One frame of one run of one method.
#[derive(Clone, Debug, Serialize)]
pub struct VariantFrame {
    /// Frame.
    pub frame: u32,
    /// Lights alive.
    pub lights_alive: Option<u32>,
    /// Shadow rays.
    pub shadow_rays: Option<u64>,
    /// Seconds of activation and shading.
    pub seconds: f64,
    /// RMSE: linear, display.
    pub rmse: [f64; 2],
    /// relMSE: linear, display.
    pub rel_mse: [f64; 2],
    /// E(t) of the pair (t, t+1): linear, display; `None` for the last frame.
    pub e: Option<[f64; 2]>,
    /// Brightness ratio.
    pub brightness: f64,
}

/// Bump when the reference estimator changes, so old caches are not reused (2: the ray
/// kernel of `accel::wide`, whose answers differ from obvhs's traversal at float edge cases;
/// 3: MIS by default, Owen-scrambled Sobol sets in two independent halves).
const REFERENCE_CACHE_VERSION: u32 = 3;

fn fail(message: impl Into<String>) -> Error {
    Error::System { system: "compare", message: message.into() }
}

/// Run every method of `scene` (each `opts.seeds` times if it depends on its seed) and the
/// reference (once, or read from `opts.reference_frames`), score them and write the report
/// files. The scene's overrides (`--reference-spp`) are already resolved into it.
pub fn compare(scene: &Scene, opts: &CompareOptions) -> Result<CompareReport> {
    if opts.seeds == 0 {
        return Err(Error::value(&scene.path, "--seeds", "must be at least 1"));
    }
    let out_dir = opts.out.clone().unwrap_or_else(|| app::scene_out_dir(scene));
    let methods = method_names(scene, opts)?;
    // Every run of the comparison is checked before any is started or any file written.
    if !scene.run.force {
        for (s, estimate) in run_estimates(scene, opts)? {
            crate::budget::check(&s, &estimate)?;
        }
    }
    let frames = scene.frame_count;
    let shown = preview_frames(frames, opts.previews);
    // External frames are all read and checked before any output is written.
    let external = match &opts.reference_frames {
        Some(pattern) => Some(reference::external_reference(scene, pattern, &shown)?),
        None => None,
    };
    external::check(scene, &opts.extra_variants)?;
    scene.check_inputs()?;
    // Runs of the methods: each variant that depends on its seed runs `seeds` times.
    let total_runs: u32 = methods
        .iter()
        .map(|m| scene.clone().with_variant(m).map_or(1, |s| if crate::systems::uses_seed(&s) { opts.seeds } else { 1 }))
        .sum();
    crate::interrupt::set_outer(Some(format!("compare of {}", scene.path.display())));
    if opts.progress {
        // Said at once: the reference alone can take minutes.
        let runs = total_runs;
        let reference = match &opts.reference_frames {
            Some(p) => format!("the reference from {p}"),
            None => format!(
                "the reference ({} spp unless cached)",
                scene.reference.shading.samples_per_pixel().map_or("?".into(), |n| n.to_string())
            ),
        };
        eprintln!(
            "compare: {} ({frames} frame{}): {reference}, then {} method{} in {runs} run{}: {}",
            scene.path.display(),
            if frames == 1 { "" } else { "s" },
            methods.len(),
            if methods.len() == 1 { "" } else { "s" },
            if runs == 1 { "" } else { "s" },
            methods.join(", ")
        );
    }
    create_dir(&out_dir)?;
    let (truth, reference) = match external {
        Some(r) => r,
        None => {
            // Inside the folder asked for: a comparison writes nothing outside it.
            let cache_root = opts.cache.clone().unwrap_or_else(|| out_dir.join(".reference-cache"));
            reference::reference_run(scene, &out_dir, &cache_root, opts, &shown)?
        }
    };
    let mut variants = Vec::new();
    // Wall seconds of the method runs so far, for the whole comparison's time left.
    let (mut runs_done, mut run_seconds) = (0u32, 0.0f64);
    let mut previews: Vec<(String, Vec<Vec<Vec3>>)> = vec![("reference".into(), truth.previews.iter().map(|p| p.1.clone()).collect())];
    // Every frame of each method's run 0, shrunk, for the animated strips.
    let mut thumbs: Vec<(String, Vec<crate::scoring::Thumb>)> = Vec::new();
    for (k, name) in methods.iter().enumerate() {
        let s = scene.clone().with_variant(name)?;
        let uses_seed = crate::systems::uses_seed(&s);
        let n = if uses_seed { opts.seeds } else { 1 };
        let dir = out_dir.join(dir_name(name));
        let mut runs = Vec::new();
        for i in 0..n {
            if opts.progress {
                let seeds = match (uses_seed, opts.seeds) {
                    (_, 1) => String::new(),
                    (false, _) => ", one run: it does not depend on its seed".into(),
                    (true, _) => format!(", seed {} of {n} (seed {})", i + 1, run_seed(s.schedule.seed, i)),
                };
                eprintln!("compare: variant `{name}` ({}/{}){seeds}", k + 1, methods.len());
            }
            let run_dir = if i == 0 { dir.clone() } else { dir.join(format!("seed-{i}")) };
            let label = if n > 1 { format!("`{name}` seed {}/{n}", i + 1) } else { format!("`{name}`") };
            // The runs after this one, at the mean wall time of those done so far.
            let after = (runs_done > 0).then(|| (total_runs - runs_done - 1) as f64 * run_seconds / runs_done as f64);
            let t0 = std::time::Instant::now();
            let (run, shots, frames) = run_method(&s, i, run_dir, &truth, opts, &shown, label, after)?;
            runs_done += 1;
            run_seconds += t0.elapsed().as_secs_f64();
            if i == 0 {
                previews.push((name.clone(), shots));
                thumbs.push((name.clone(), frames));
            }
            runs.push(run);
        }
        variants.push(summarize(name, Some(s.schedule), uses_seed, dir, runs));
    }
    for x in &opts.extra_variants {
        if opts.progress {
            eprintln!("compare: external variant `{}` from {}", x.name, x.pattern);
        }
        let (v, shots, frames) = external::score(scene, x, &truth, &shown)?;
        previews.push((x.name.clone(), shots));
        thumbs.push((x.name.clone(), frames));
        variants.push(v);
    }
    // E over the baseline's, paired by run index.
    let base_e: Option<Vec<f64>> = report::baseline(&variants).map(|b| b.runs.iter().map(|r| r.e[1]).collect());
    for v in &mut variants {
        let e: Vec<f64> = v.runs.iter().map(|r| r.e[1]).collect();
        v.e_disp_ratio = base_e.as_ref().map_or(Interval::of(&[]), |b| Interval::ratio(&e, b));
    }
    reuse_speedups(&mut variants);
    let noise_to_best = [0, 1].map(|k| {
        let noise = reference.noise_rmse[k];
        let best = variants.iter().filter(|v| v.rmse[k].mean.is_finite()).min_by(|a, b| a.rmse[k].mean.total_cmp(&b.rmse[k].mean))?;
        (noise.is_finite() && best.rmse[k].mean > 0.0).then(|| NoiseToBest {
            variant: best.name.clone(),
            best_rmse: best.rmse[k].mean,
            ratio: noise / best.rmse[k].mean,
        })
    });
    let mut report = CompareReport {
        scene: scene.path.display().to_string(),
        name: scene.name().to_string(),
        out_dir: out_dir.clone(),
        frames,
        width: scene.camera.width,
        height: scene.camera.height,
        exposure: scene.output.exposure,
        tone_map: scene.output.tone_map,
        surface_pixels: {
            let counts: Vec<usize> = truth.masks.iter().map(|m| m.iter().filter(|&&x| x).count()).collect();
            counts.iter().sum::<usize>() / counts.len().max(1)
        },
        seeds: opts.seeds,
        definitions: report::definitions(opts.seeds),
        reference,
        noise_to_best,
        variants,
        files: Vec::new(),
    };
    let animation = report::Animation { reference: &truth.thumbs, methods: &thumbs, delay_ms: scene.output.gif_delay_ms };
    report::write_all(&mut report, &shown, &previews, &animation)?;
    crate::interrupt::set_outer(None);
    Ok(report)
}

/// Each run the comparison makes (the reference unless it is read from files, then the
/// methods) with its memory estimate. (A method's runs with other seeds are the same size.)
pub fn run_estimates(scene: &Scene, opts: &CompareOptions) -> Result<Vec<(Scene, crate::budget::Estimate)>> {
    let reference = opts.reference_frames.is_none().then(|| "reference".to_string());
    reference
        .into_iter()
        .chain(method_names(scene, opts)?)
        .map(|name| {
            let mut s = scene.clone().with_variant(&name)?;
            // As the run will be played: every frame, scored, frames written only if asked.
            s.run.frames = 0..scene.frame_count;
            s.run.scoring = Scoring::Measure { previews: Vec::new() };
            if !opts.write_frames {
                s.output.formats.clear();
            }
            let estimate = crate::budget::Estimate::of(&s);
            Ok((s, estimate))
        })
        .collect()
}

/// The methods to play: `default` and every variant but `reference`, or the chosen ones.
/// Unless chosen, `default` is left out when a variant has the very same schedule: it is
/// played once, under the variant's name (a scene's own schedule can so carry a name, e.g.
/// `paper`, that reads the same across scenes), first, as the baseline of the ratios.
fn method_names(scene: &Scene, opts: &CompareOptions) -> Result<Vec<String>> {
    let all: Vec<String> = scene.schedules.iter().map(|(n, _)| n.clone()).collect();
    match &opts.variants {
        None => {
            let key = |s: &crate::scene::ScheduleConfig| serde_json::to_string(s).unwrap_or_default();
            let own = scene.schedules.first().map(|(_, s)| key(s));
            // The variant that stands for `default` goes first: the report's ratios are
            // taken against it.
            let Some(stand_in) = scene.schedules.iter().skip(1).find(|(_, s)| Some(key(s)) == own).map(|(n, _)| n.clone()) else {
                return Ok(all);
            };
            Ok(std::iter::once(stand_in.clone()).chain(all.into_iter().filter(|n| n != "default" && *n != stand_in)).collect())
        }
        Some(chosen) => {
            for c in chosen {
                if !all.contains(c) {
                    return Err(Error::value(&scene.path, "variants", format!("no method variant named `{c}`; known: {}", all.join(", "))));
                }
            }
            Ok(all.into_iter().filter(|n| chosen.contains(n)).collect())
        }
    }
}

/// `count` frames evenly spaced over `0..frames`, first and last included, ascending.
fn preview_frames(frames: u32, count: usize) -> Vec<u32> {
    let mut v: Vec<u32> = match count {
        0 => Vec::new(),
        1 => vec![frames / 2],
        c => (0..c).map(|k| ((k as f64 * (frames - 1) as f64 / (c - 1) as f64).round()) as u32).collect(),
    };
    v.dedup();
    v
}

/// Mean of per-pair values (linear, display); NaN when there is no pair (one frame).
fn mean_pairs(pairs: &[[f64; 2]]) -> [f64; 2] {
    [0, 1].map(|k| if pairs.is_empty() { f64::NAN } else { pairs.iter().map(|e| e[k]).sum::<f64>() / pairs.len() as f64 })
}

/// A folder name for a variant: its name with anything but `[A-Za-z0-9._@-]` replaced.
fn dir_name(name: &str) -> String {
    app::variant_dir(name)
}

/// The runs of one variant summarised: each value's mean and interval over the runs.
fn summarize(
    name: &str,
    schedule: Option<crate::scene::ScheduleConfig>,
    uses_seed: bool,
    dir: PathBuf,
    runs: Vec<VariantRun>,
) -> VariantSummary {
    let over = |g: &dyn Fn(&VariantRun) -> f64| Interval::of(&runs.iter().map(g).collect::<Vec<_>>());
    let frames = runs.first().map_or(0, |r| r.per_frame.len());
    let per_frame = (0..frames)
        .map(|j| {
            let at: Vec<&VariantFrame> = runs.iter().filter_map(|r| r.per_frame.get(j)).collect();
            let over = |g: &dyn Fn(&VariantFrame) -> f64| Interval::of(&at.iter().map(|f| g(f)).collect::<Vec<_>>());
            let some = |g: &dyn Fn(&VariantFrame) -> Option<f64>| {
                let v: Option<Vec<f64>> = at.iter().map(|f| g(f)).collect();
                v.map(|v| Interval::of(&v))
            };
            FrameSummary {
                frame: at[0].frame,
                lights_alive: some(&|f| f.lights_alive.map(|l| l as f64)),
                shadow_rays: some(&|f| f.shadow_rays.map(|l| l as f64)),
                seconds: over(&|f| f.seconds),
                rmse: [0, 1].map(|k| over(&|f| f.rmse[k])),
                rel_mse: [0, 1].map(|k| over(&|f| f.rel_mse[k])),
                e: at.iter().all(|f| f.e.is_some()).then(|| [0, 1].map(|k| over(&|f| f.e.map_or(f64::NAN, |e| e[k])))),
                brightness: over(&|f| f.brightness),
            }
        })
        .collect();
    let lights: Option<Vec<f64>> = runs.iter().map(|r| r.lights_alive).collect();
    VariantSummary {
        name: name.to_string(),
        group: name.split('@').next().unwrap_or(name).to_string(),
        schedule,
        external: false,
        uses_seed,
        dir,
        lights_alive: lights.map(|l| Interval::of(&l)),
        preprocess_seconds: over(&|r| r.preprocess_seconds),
        setup_seconds: over(&|r| r.setup_seconds),
        per_frame_seconds: over(&|r| r.per_frame_seconds),
        total_seconds: over(&|r| r.total_seconds),
        shadow_rays: over(&|r| r.shadow_rays as f64),
        rmse: [0, 1].map(|k| over(&|r| r.rmse[k])),
        rel_mse: [0, 1].map(|k| over(&|r| r.rel_mse[k])),
        e: [0, 1].map(|k| over(&|r| r.e[k])),
        e_disp_ratio: Interval::of(&[]),
        brightness: [0, 1, 2].map(|k| over(&|r| r.brightness[k])),
        reuse_bound: {
            let b: Option<Vec<f64>> = runs.iter().map(|r| r.reuse_bound).collect();
            b.filter(|b| !b.is_empty()).map(|b| b.iter().sum::<f64>() / b.len() as f64)
        },
        reuse_speedup: None,
        per_frame,
        runs,
    }
}

/// Play run `index` of one method (`s`, its variant selected) into `dir`, with every frame
/// scored in memory against the reference.
#[allow(clippy::too_many_arguments)]
fn run_method(
    s: &Scene,
    index: u32,
    dir: PathBuf,
    truth: &Arc<GroundTruth>,
    opts: &CompareOptions,
    shown: &[u32],
    label: String,
    after_seconds: Option<f64>,
) -> Result<(VariantRun, Vec<Vec<Vec3>>, Vec<crate::scoring::Thumb>)> {
    let name = s.variant.clone();
    let mut s = s.clone();
    s.schedule.seed = run_seed(s.schedule.seed, index);
    s.run.frames = 0..s.frame_count;
    s.run.scoring = Scoring::Measure { previews: shown.to_vec() };
    if !opts.write_frames {
        s.output.formats.clear();
    } else if !s.output.formats.contains(&Format::Exr) {
        s.output.formats.push(Format::Exr);
    }
    let schedule = s.schedule.clone();
    let played = app::play(
        s,
        &PlayOptions {
            out: Some(dir.clone()),
            progress: opts.progress,
            truth: Some(truth.clone()),
            reference_cache: None,
            label: Some(label),
            after_seconds,
            replace: true,
        },
    )?;
    let r = played.resources;
    let setup_seconds = r.timings.preprocess_seconds(|role| role == Role::Setup);
    let preprocess_seconds = r.timings.preprocess_seconds(Role::is_method_cost);
    let frame_seconds = r.timings.frame_seconds(Role::is_method_cost);
    // Per-pixel shading has no lights.
    let lights = if schedule.shading.uses_lights() { r.stats.lights_active.clone() } else { Vec::new() };
    let rays = r.stats.shadow_rays.clone();
    let mut reports = serde_json::to_value(&r.reports).unwrap_or_default();
    if let Some(m) = reports.as_object_mut() {
        m.remove("plan");
    }
    if r.scores.len() != truth.intensities.len() {
        return Err(fail(format!("variant `{name}`: {} frames scored of {}", r.scores.len(), truth.intensities.len())));
    }
    let per_frame: Vec<VariantFrame> = r
        .scores
        .iter()
        .enumerate()
        .map(|(k, sc)| VariantFrame {
            frame: sc.frame,
            lights_alive: lights.get(k).copied(),
            shadow_rays: rays.get(k).copied(),
            seconds: frame_seconds.get(k).copied().unwrap_or(0.0),
            rmse: sc.rmse,
            rel_mse: sc.rel_mse,
            e: sc.e,
            brightness: sc.brightness,
        })
        .collect();
    let shots = r.score_previews.into_iter().map(|p| p.1).collect();
    let thumbs = r.score_thumbs;
    let f = per_frame.len().max(1) as f64;
    let mean = |g: &dyn Fn(&VariantFrame) -> f64| per_frame.iter().map(g).sum::<f64>() / f;
    let pairs: Vec<[f64; 2]> = per_frame.iter().filter_map(|r| r.e).collect();
    let bright: Vec<f64> = per_frame.iter().map(|r| r.brightness).filter(|b| b.is_finite()).collect();
    let run = VariantRun {
        index,
        seed: schedule.seed,
        dir,
        lights_alive: (!lights.is_empty()).then(|| lights.iter().map(|&l| l as f64).sum::<f64>() / lights.len() as f64),
        preprocess_seconds,
        setup_seconds,
        per_frame_seconds: frame_seconds.iter().sum::<f64>() / f,
        total_seconds: preprocess_seconds + frame_seconds.iter().sum::<f64>(),
        shadow_rays: rays.iter().sum(),
        rmse: [0, 1].map(|k| mean(&|r| r.rmse[k])),
        rel_mse: [0, 1].map(|k| mean(&|r| r.rel_mse[k])),
        e: mean_pairs(&pairs),
        brightness: brightness_summary(&bright),
        reuse_bound: if schedule.shading.uses_lights() { r.stats.reuse_bound() } else { None },
        reports,
        per_frame,
    };
    Ok((run, shots, thumbs))
}

/// A run's brightness over its frames: `[mean, min, max]`, NaN without a frame that has
/// one.
fn brightness_summary(bright: &[f64]) -> [f64; 3] {
    if bright.is_empty() {
        return [f64::NAN; 3];
    }
    [
        bright.iter().sum::<f64>() / bright.len() as f64,
        bright.iter().cloned().fold(f64::INFINITY, f64::min),
        bright.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
    ]
}
