//! The entry points the CLI calls: `play` (render a scene), `plan` (print its schedule) and
//! `vem` (write its environment frames), as library functions so tests call them too.

use crate::budget::{self, Estimate};
use crate::envmap::io::write_exr;
use crate::envmap::source::load_frame;
use crate::fingerprint::EnvFingerprint;
use crate::io::create_dir;
use crate::manifest::{self, RunId};
use crate::resources::{GroundTruth, ReferenceCache, Resources};
use crate::scene::{Assets, Scene};
use crate::schedule::Role;
use crate::systems::build_schedule;
use crate::{Error, Result};
use hecs::World;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Options of `play` that are not part of the scene (the scene carries the command line's
/// choices, resolved by [`Scene::resolve`]).
#[derive(Clone, Debug, Default)]
pub struct PlayOptions {
    /// Output folder; default the scene's `output.dir`, else `out/<scene name>`.
    pub out: Option<PathBuf>,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// The reference to score against (`compare`, with `Scoring::Measure`).
    pub truth: Option<Arc<GroundTruth>>,
    /// Where the reference's frames are cached (`compare`, with `Scoring::Record`).
    pub reference_cache: Option<ReferenceCache>,
    /// Replace a finished run of another scene or variant in the output folder (its files
    /// are removed) instead of refusing it (`compare`, which rewrites its folders whole).
    /// A run still writing there is refused either way.
    pub replace: bool,
    /// The progress label (default `play of <scene> (variant `v`)`).
    pub label: Option<String>,
    /// Estimated seconds of the work after this run (the rest of a comparison), shown with
    /// the progress.
    pub after_seconds: Option<f64>,
}

/// What a finished `play` leaves: the world and resources after the last system.
pub struct Played {
    /// Output folder.
    pub out_dir: PathBuf,
    /// The world (frames, samples, lights, meshes).
    pub world: World,
    /// The resources (timings, stats, reports).
    pub resources: Resources,
    /// Wall time of the whole run, seconds.
    pub wall_seconds: f64,
}

/// The output folder of a scene's default schedule when none is given: `output.dir`,
/// relative to the scene file's folder like every path in the scene file (to the working
/// directory for the built-in scene), else `out/<scene name>` relative to the working
/// directory.
pub fn scene_out_dir(scene: &Scene) -> PathBuf {
    match (&scene.output.dir, &scene.assets) {
        (Some(d), Assets::Dir(base)) => base.join(d),
        (Some(d), Assets::Embedded) => PathBuf::from(d),
        (None, _) => Path::new("out").join(scene.name()),
    }
}

/// The output folder of `play` when none is given: [`scene_out_dir`] for the default
/// schedule, `<that>/<variant>/` for a variant (as `compare` lays out its runs), so
/// variants never write into one folder.
pub fn default_out_dir(scene: &Scene) -> PathBuf {
    let base = scene_out_dir(scene);
    if scene.variant == "default" {
        base
    } else {
        base.join(variant_dir(&scene.variant))
    }
}

/// A folder name for a variant: its name with anything but `[A-Za-z0-9._@-]` replaced by `_`.
pub fn variant_dir(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || "._@-".contains(c) { c } else { '_' }).collect()
}

/// The schedule `play` would run, as text, without running it.
pub fn plan(scene: &Scene) -> String {
    let s = build_schedule(scene);
    let frames = &scene.run.frames;
    let n = frames.end.saturating_sub(frames.start);
    format!(
        "scene {} (variant `{}`), {n} frame{} ({}..{} of {})\n{}",
        scene.path.display(),
        scene.variant,
        if n == 1 { "" } else { "s" },
        frames.start,
        frames.end,
        scene.frame_count,
        s.describe()
    ) + &Estimate::of(scene).describe()
        + &clustering_work(scene)
}

/// [`plan`] followed by the shadow-ray estimate, whose probe loads the VEM and meshes and
/// builds the BVH (a fraction of a second on the bundled scenes): what `dibl-ecs plan`
/// prints.
pub fn plan_with_rays(scene: &Scene) -> String {
    // The probe holds the run's VEM frames and G-buffer: not for a run that would be refused.
    let rays = match budget::check(scene, &Estimate::of(scene)) {
        Err(_) => budget::RayEstimate { rays: None, how: "the run exceeds the memory limit, and so would the probe".into() },
        Ok(()) => {
            budget::estimate_rays(scene).unwrap_or_else(|e| budget::RayEstimate { rays: None, how: format!("the probe failed: {e:#}") })
        }
    };
    plan(scene) + &rays.describe()
}

/// The plan's line on the clusterer's work, for schedules that cluster.
fn clustering_work(scene: &Scene) -> String {
    let sampled = !scene.geometry.is_empty() && scene.schedule.shading.uses_lights() && scene.run.lights.is_none();
    match scene.schedule.clusterer().work_per_iteration(scene.frame_count, scene.schedule.sampler().samples_per_frame()) {
        Some((distances, cap)) if sampled => format!(
            "clustering work: {distances} distances per brute-force assignment step (the accelerated one evaluates a small share), at most {cap} steps\n"
        ),
        _ => String::new(),
    }
}

/// Render a scene: run its schedule and write its outputs.
pub fn play(scene: Scene, opts: &PlayOptions) -> Result<Played> {
    let started = std::time::Instant::now();
    let out_dir = opts.out.clone().unwrap_or_else(|| default_out_dir(&scene));
    let frames = scene.run.frames.clone();
    // `Scene::resolve` checks the range; a scene edited through the library may not have.
    if frames.start >= frames.end || frames.end > scene.frame_count {
        return Err(Error::value(
            &scene.path,
            "frames",
            format!("range {}..{} is empty or outside the VEM's 0..{}", frames.start, frames.end, scene.frame_count),
        ));
    }
    // Refused before anything is allocated or written.
    if !scene.run.force {
        budget::check(&scene, &Estimate::of(&scene))?;
    }
    // A missing input is named before any output folder exists; then the folder is claimed
    // for this run before anything is written into it (manifest.json).
    scene.check_inputs()?;
    let environment = EnvFingerprint::of(&scene);
    let claim = manifest::claim(&out_dir, &RunId::of(&scene, &environment)?, frames.clone(), opts.replace)?;
    remove_stale_temp_files(&out_dir);
    let label = opts.label.clone().unwrap_or_else(|| format!("play of {} (variant `{}`)", scene.path.display(), scene.variant));
    crate::interrupt::set_task(label.clone());
    // What an interrupt message reports as complete on disk.
    let writes_frames = scene.output.formats.iter().any(|f| matches!(f, crate::scene::Format::Exr | crate::scene::Format::Png));
    if writes_frames {
        crate::interrupt::set_frames(&out_dir.join("frames"), "written to", frames.clone());
    } else if let Some(c) = &opts.reference_cache {
        crate::interrupt::set_frames(&c.dir, "cached in", frames.clone());
    }
    let mut schedule = build_schedule(&scene);
    let mut res = Resources::new(Arc::new(scene), out_dir.clone());
    res.truth = opts.truth.clone();
    res.reference_cache = opts.reference_cache.clone();
    res.environment = Some(environment);
    let plan = schedule.entries();
    res.reports.insert("plan".into(), serde_json::to_value(plan).unwrap_or_default());
    let mut world = World::new();
    let progress = Arc::new(std::sync::Mutex::new(crate::progress::Progress::new(
        opts.progress,
        label,
        frames.end - frames.start,
        opts.after_seconds,
    )));
    if opts.progress {
        let p = progress.clone();
        res.progress = Some(Arc::new(move |line: &str| lock(&p).note(line)));
    }
    // Long preprocess systems (clustering a thousand frames) show which one is running.
    schedule.run_preprocess_with(&mut world, &mut res, |name| {
        lock(&progress).note(name);
        crate::interrupt::check()
    })?;
    lock(&progress).frames_begin();
    for t in frames {
        crate::interrupt::check()?;
        schedule.run_frame(&mut world, &mut res, t)?;
        crate::interrupt::frame_done(t);
        lock(&progress).frame_done();
    }
    lock(&progress).finish();
    schedule.run_finish(&mut world, &mut res)?;
    claim.complete(&res.written)?;
    Ok(Played { out_dir, world, resources: res, wall_seconds: started.elapsed().as_secs_f64() })
}

/// The progress, also after a panic elsewhere (it only prints).
fn lock(p: &std::sync::Mutex<crate::progress::Progress>) -> std::sync::MutexGuard<'_, crate::progress::Progress> {
    p.lock().unwrap_or_else(|e| e.into_inner())
}

/// Remove the temporary files an interrupted run left (see [`crate::io::is_stale_temp`]) in
/// the output folder and its `frames/`; those of runs still writing are left alone.
fn remove_stale_temp_files(out_dir: &Path) {
    for dir in [out_dir.to_path_buf(), out_dir.join("frames")] {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if crate::io::is_stale_temp(&name) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// A text table of what a run did and what it cost.
pub fn summary(p: &Played) -> String {
    let r = &p.resources;
    let n = r.stats.shadow_rays.len().max(1) as f64;
    let frames = r.frames.end - r.frames.start;
    let shade: f64 = r.timings.frame_seconds(Role::renders).iter().sum();
    let rays: u64 = r.stats.shadow_rays.iter().sum();
    let mean_lights = r.stats.lights_active.iter().map(|&x| x as f64).sum::<f64>() / r.stats.lights_active.len().max(1) as f64;
    let mut s = String::new();
    s.push_str(&format!("{:<24}{:>12}\n", "system", "seconds"));
    for (name, secs) in &r.timings.preprocess {
        s.push_str(&format!("{:<24}{:>12.3}\n", name, secs));
    }
    for (name, v) in &r.timings.per_frame {
        s.push_str(&format!(
            "{:<24}{:>12.3}   ({:.1} ms/frame)\n",
            name,
            v.iter().sum::<f64>(),
            1e3 * v.iter().sum::<f64>() / v.len().max(1) as f64
        ));
    }
    for (name, secs) in &r.timings.finish {
        s.push_str(&format!("{:<24}{:>12.3}\n", name, secs));
    }
    s.push_str(&format!(
        "frames {frames}, samples {}, lights {}, lights alive per frame {mean_lights:.1}\n",
        r.stats.samples, r.stats.lights
    ));
    // The clusterer's iteration, for clusterers that report one.
    let clusterer = r.timings.roles.iter().find(|(_, role)| **role == Role::Clusterer).map(|(name, _)| name);
    if let Some(k) = clusterer.and_then(|c| r.reports.get(c)).filter(|k| k.get("iterations").is_some_and(|i| i.is_u64())) {
        s.push_str(&format!(
            "k-means: {} iterations, stopped: {}, final Σ D = {:.3}\n",
            k["iterations"],
            k["stop"].as_str().unwrap_or("?"),
            k["distance_sum"].as_f64().unwrap_or(f64::NAN)
        ));
    }
    let reused: u64 = r.stats.shadow_rays_reused.iter().sum();
    if reused > 0 && shade > 0.0 {
        // Rays per second alone would make the reuse look slower (it skips the cheap,
        // coherent part of the work): count the shadow tests answered, traced or reused.
        let tests = rays + reused;
        s.push_str(&format!(
            "shadow rays: {} traced ({} per frame), {} avoided by reusing persistent lights' masks ({:.0}% of {} shadow tests); {} shadow tests/s in shading\n",
            count(rays as f64),
            count(rays as f64 / n),
            count(reused as f64),
            100.0 * reused as f64 / tests as f64,
            count(tests as f64),
            count(tests as f64 / shade)
        ));
    } else if rays > 0 && shade > 0.0 {
        s.push_str(&format!(
            "shadow rays: {} traced ({} per frame), {} rays/s in shading\n",
            count(rays as f64),
            count(rays as f64 / n),
            count(rays as f64 / shade)
        ));
    }
    if let Some(b) = r.stats.reuse_bound() {
        s.push_str(&format!(
            "reuse bound B = {b:.2} (lights alive per frame ÷ lights traced on birth or move: the most reusing shadow tests can save)\n"
        ));
    }
    if let Some(fps) = r.timings.playback_frames_per_second() {
        let out: f64 = r.timings.frame_seconds(|role| role == Role::Output).iter().sum::<f64>()
            + r.timings.finish.iter().filter(|(n, _)| r.timings.roles.get(n) == Some(&Role::Output)).map(|(_, s)| s).sum::<f64>();
        s.push_str(&format!(
            "playback: {fps:.1} frames/s ({:.1} ms/frame: activation, shadow tests, shading; no file writing); writing files {:.3} s ({:.0}% of rendering)\n",
            1e3 / fps,
            out,
            100.0 * out * fps / frames.max(1) as f64
        ));
    }
    s.push_str(&format!("wall time: {}\n", crate::progress::human(p.wall_seconds)));
    s.push_str(&format!("output: {}\n", p.out_dir.display()));
    s
}

/// A count for people: `950`, `12.3 k`, `4.56 M`, `1.23 G`.
fn count(x: f64) -> String {
    match x {
        x if x >= 1e9 => format!("{:.2} G", x / 1e9),
        x if x >= 1e6 => format!("{:.2} M", x / 1e6),
        x if x >= 1e4 => format!("{:.1} k", x / 1e3),
        x => format!("{x:.0}"),
    }
}

/// Write every frame of the scene's VEM as `dir/NNNN.exr`; returns the paths.
pub fn write_vem(scene: &Scene, dir: &Path) -> Result<Vec<PathBuf>> {
    create_dir(dir)?;
    let mut paths = Vec::new();
    for t in 0..scene.frame_count {
        let (map, _) = load_frame(&scene.environment, &scene.input, &scene.assets, t)?;
        let p = dir.join(format!("{t:04}.exr"));
        write_exr(&p, map.width, map.height, &map.texels)?;
        paths.push(p);
    }
    Ok(paths)
}
