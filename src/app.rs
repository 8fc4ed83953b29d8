//! The entry points the CLI calls: `play` (render a scene), `plan` (print its schedule) and
//! `vem` (write its environment frames), as library functions so tests call them too.

use crate::envmap::io::write_exr;
use crate::envmap::source::load_frame;
use crate::io::create_dir;
use crate::resources::Resources;
use crate::scene::Scene;
use crate::systems::{build_schedule, RunOptions};
use crate::{Error, Result};
use hecs::World;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Options of `play`.
#[derive(Clone, Debug, Default)]
pub struct PlayOptions {
    /// Output folder; default the scene's `output.dir`, else `out/<scene name>`.
    pub out: Option<PathBuf>,
    /// Render only these frames (`[start, end)`); default all.
    pub frames: Option<Range<u32>>,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Render from this light file instead of sampling and clustering.
    pub lights: Option<PathBuf>,
    /// Do not reuse persistent lights' shadow tests across frames (to measure the reuse).
    pub no_reuse: bool,
}

impl PlayOptions {
    fn run_options(&self) -> RunOptions {
        RunOptions { lights: self.lights.clone(), reuse_visibility: !self.no_reuse }
    }
}

/// What a finished `play` leaves: the world and resources after the last system.
pub struct Played {
    /// Output folder.
    pub out_dir: PathBuf,
    /// The world (frames, samples, lights, meshes).
    pub world: World,
    /// The resources (timings, stats, reports).
    pub resources: Resources,
}

/// The output folder of a scene when none is given.
pub fn default_out_dir(scene: &Scene) -> PathBuf {
    match &scene.file.output.dir {
        Some(d) => PathBuf::from(d),
        None => Path::new("out").join(scene.name()),
    }
}

/// The schedule `play` would run, as text, without running it.
pub fn plan(scene: &Scene, opts: &PlayOptions) -> String {
    let s = build_schedule(scene, &opts.run_options());
    format!(
        "scene {} (variant `{}`), {} frames\n{}",
        scene.path.display(),
        scene.variant,
        scene.file.environment.frame_count(),
        s.describe()
    )
}

/// Render a scene: run its schedule and write its outputs.
pub fn play(scene: Scene, opts: &PlayOptions) -> Result<Played> {
    let out_dir = opts.out.clone().unwrap_or_else(|| default_out_dir(&scene));
    let frame_count = scene.file.environment.frame_count();
    let frames = opts.frames.clone().unwrap_or(0..frame_count);
    if frames.start >= frames.end || frames.end > frame_count {
        return Err(Error::value(
            &scene.path,
            "--frames",
            format!("range {}..{} is empty or outside the VEM's 0..{frame_count}", frames.start, frames.end),
        ));
    }
    if opts.lights.is_some() && !scene.schedule.shading.uses_lights() {
        return Err(Error::value(&scene.path, "--lights", "the selected schedule's shading does not use lights (it is a Reference)"));
    }
    create_dir(&out_dir)?;
    remove_stale_temp_files(&out_dir);
    let mut schedule = build_schedule(&scene, &opts.run_options());
    let mut res = Resources::new(Arc::new(scene), out_dir.clone());
    res.frames = frames.clone();
    let plan = schedule.entries();
    res.reports.insert("plan".into(), serde_json::to_value(plan).unwrap_or_default());
    let mut world = World::new();
    let bar = frames_bar(opts.progress, frames.end - frames.start, "preprocess");
    if let Some(b) = &bar {
        b.enable_steady_tick(std::time::Duration::from_millis(250));
    }
    // Long preprocess systems (clustering a thousand frames) show which one is running.
    schedule.run_preprocess_with(&mut world, &mut res, |name| {
        if let Some(b) = &bar {
            b.set_message(name.to_string());
            b.tick();
        }
    })?;
    if let Some(b) = &bar {
        b.set_message("frames");
    }
    for t in frames {
        schedule.run_frame(&mut world, &mut res, t)?;
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    schedule.run_finish(&mut world, &mut res)?;
    Ok(Played { out_dir, world, resources: res })
}

/// A progress bar over `len` frames on stderr (hidden when stderr is not a terminal), or
/// none when `on` is false.
pub(crate) fn frames_bar(on: bool, len: u32, msg: &'static str) -> Option<indicatif::ProgressBar> {
    on.then(|| {
        let b = indicatif::ProgressBar::new(len as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("{msg:>18} [{bar:40}] {pos}/{len} frames  {elapsed} (eta {eta})")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_message(msg);
        b
    })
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
    let shade = ["shade_tiles", "cache_visibility", "shade_reference"].iter().map(|s| r.timings.per_frame_of(s)).sum::<f64>();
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
    if let Some(k) = r.reports.get("cluster_kmeans") {
        s.push_str(&format!(
            "k-means: {} iterations, stopped: {}, converged: {}, final Σ D = {}\n",
            k["iterations"], k["stop"], k["converged"], k["distance_sum"]
        ));
    }
    if rays > 0 && shade > 0.0 {
        s.push_str(&format!(
            "shadow rays {rays} ({:.0} per frame), {:.2} M rays/s in shading\n",
            rays as f64 / n,
            rays as f64 / shade / 1e6
        ));
    }
    s.push_str(&format!("output: {}\n", p.out_dir.display()));
    s
}

/// Write every frame of the scene's VEM as `dir/NNNN.exr`; returns the paths.
pub fn write_vem(scene: &Scene, dir: &Path) -> Result<Vec<PathBuf>> {
    create_dir(dir)?;
    let mut paths = Vec::new();
    for t in 0..scene.file.environment.frame_count() {
        let (map, _) = load_frame(&scene.file.environment, &scene.file.input, &scene.assets, t)?;
        let p = dir.join(format!("{t:04}.exr"));
        write_exr(&p, map.width, map.height, &map.texels)?;
        paths.push(p);
    }
    Ok(paths)
}
