//! Knowing the cost before paying it: runs whose estimated memory exceeds the limit are
//! refused with exit 2 before they allocate or write anything, naming the field that drives
//! the cost; an allocation that fails anyway is an error, never an abort.

use crate::common::temp_dir;
use std::path::Path;
use std::process::{Command, Output};

const SCENE: &str = r#"Scene(
    name: "budget",
    camera: (eye: (0.0, 1.0, 4.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: WIDTH, height: WIDTH),
    geometry: [ Box(min: (-0.5, 0.0, -0.5), max: (0.5, 1.0, 0.5), albedo: (0.5, 0.5, 0.5)) ],
    environment: SunSky(width: 64, height: 32, frames: 48, sun_path: [(90.0, 20.0), (200.0, 50.0)]),
    output: (formats: [Exr]),
    input: (max_memory: LIMIT),
    schedule: (seed: 1, sampler: Importance(samples: SAMPLES), clusterer: KMeans(k: 64)),
)"#;

fn write_scene(dir: &Path, width: u32, samples: u32, limit: &str) -> std::path::PathBuf {
    let text = SCENE.replace("WIDTH", &width.to_string()).replace("SAMPLES", &samples.to_string()).replace("LIMIT", limit);
    let path = dir.join("scene.ron");
    std::fs::write(&path, text).unwrap();
    path
}

/// Run `dibl-ecs` with `args` (and `env`), asking it to report its peak resident memory.
fn run(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_dibl-ecs"));
    c.args(args).env("DIBL_PRINT_PEAK_MEMORY", "1");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

/// The child's peak resident memory in bytes, from its own report.
fn peak(out: &Output) -> u64 {
    let err = String::from_utf8_lossy(&out.stderr);
    let line = err.lines().find(|l| l.starts_with("peak memory:")).unwrap_or_else(|| panic!("no peak report in {err}"));
    line.split_whitespace().nth(3).and_then(|kb| kb.parse::<u64>().ok()).expect("VmHWM in kB") * 1024
}

#[test]
fn a_huge_image_is_refused_before_it_allocates() {
    // 32768² is inside the documented range of camera sizes; its buffers need > 60 GiB.
    let dir = temp_dir("budget-image");
    let scene = write_scene(&dir, 32768, 64, "Some(16000000000)");
    let out_dir = dir.join("out");
    let out = run(&["play", scene.to_str().unwrap(), "--out", out_dir.to_str().unwrap()], &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    // The largest term named: the per-sample buffers (the shader's sum over lights, then the G-buffer).
    assert!(
        err.contains("camera.width/height") && (err.contains("G-buffer") || err.contains("sum over lights")) && err.contains("--force"),
        "{err}"
    );
    assert!(peak(&out) < 100 << 20, "a refused run held {} bytes", peak(&out));
    assert!(!out_dir.exists(), "a refused run created its output folder");
    // `plan` shows the same estimate without refusing.
    let plan = run(&["plan", scene.to_str().unwrap()], &[]);
    let text = String::from_utf8_lossy(&plan.stdout);
    assert_eq!(plan.status.code(), Some(0));
    assert!(text.contains("estimated peak memory") && text.contains("48.0 GiB  G-buffer"), "{text}");
    assert!(text.contains("estimated shadow rays: unknown (the run exceeds the memory limit"), "{text}");
    assert!(peak(&plan) < 100 << 20, "plan held {} bytes", peak(&plan));
}

#[test]
fn a_huge_sample_count_is_refused_naming_the_sampler() {
    // 48 frames × 2²⁰ samples clustered together: ≈ 11 GiB of samples and k-means state.
    let dir = temp_dir("budget-samples");
    let scene = write_scene(&dir, 16, 1 << 20, "Some(4000000000)");
    let out_dir = dir.join("out");
    let compare_dir = dir.join("compare");
    for args in [
        vec!["play", scene.to_str().unwrap(), "--out", out_dir.to_str().unwrap()],
        vec!["compare", scene.to_str().unwrap(), "--out", compare_dir.to_str().unwrap()],
    ] {
        let out = run(&args, &[]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("schedule.sampler.samples") && err.contains("samples and lights"), "{args:?}: {err}");
        assert!(peak(&out) < 100 << 20, "{args:?}: a refused run held {} bytes", peak(&out));
    }
    assert!(!out_dir.exists() && !compare_dir.exists(), "a refused run created its output folder");
}

#[test]
fn a_failed_allocation_is_an_error_not_an_abort() {
    // `--force` past the estimate, and an allocation limit (a test hook) below the G-buffer's
    // 96 × 96 × 48 = 442 368 bytes (above the samples' and k-means' checks, 55 296 and 122 880):
    // the error path, exit 2, no frame written.
    let dir = temp_dir("budget-alloc");
    let scene = write_scene(&dir, 96, 16, "None");
    let out_dir = dir.join("out");
    let out = run(&["play", scene.to_str().unwrap(), "--out", out_dir.to_str().unwrap(), "--force"], &[("DIBL_ALLOC_LIMIT", "200000")]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("out of memory allocating") && err.contains("G-buffer"), "{err}");
    assert!(!out_dir.join("frames").exists(), "frames were written after a failed allocation");
    // Without the hook the same run succeeds.
    let ok = run(&["play", scene.to_str().unwrap(), "--out", out_dir.to_str().unwrap()], &[]);
    assert_eq!(ok.status.code(), Some(0), "{}", String::from_utf8_lossy(&ok.stderr));
}

#[test]
fn long_preprocessing_reports_its_progress() {
    // Every frame sampled and every k-means iteration, with the samples still moving, reach
    // the progress sink as they happen (the frames bar shows the latest line).
    use dibl_ecs::systems::build_schedule;
    use std::sync::{Arc, Mutex};
    let dir = temp_dir("budget-progress");
    let scene = dibl_ecs::scene::Scene::load(&write_scene(&dir, 16, 256, "None")).unwrap();
    let mut schedule = build_schedule(&scene);
    std::fs::create_dir_all(dir.join("out")).unwrap();
    let (mut world, mut res) = crate::common::world_for(scene, &dir.join("out"));
    let lines = Arc::new(Mutex::new(Vec::<String>::new()));
    let sink = lines.clone();
    res.progress = Some(Arc::new(move |l: &str| sink.lock().unwrap().push(l.to_string())));
    schedule.run_preprocess(&mut world, &mut res).unwrap();
    let lines = lines.lock().unwrap();
    let sampled = lines.iter().filter(|l| l.starts_with("sample_importance: frame ")).count();
    assert_eq!(sampled, 48, "one line per sampled frame");
    let report = &res.reports["cluster_kmeans"];
    let changes: Vec<u64> = report["changes"].as_array().unwrap().iter().map(|c| c.as_u64().unwrap()).collect();
    let iterations: Vec<&String> = lines.iter().filter(|l| l.starts_with("k-means iteration ")).collect();
    assert_eq!(iterations.len(), changes.len(), "one line per iteration");
    for (k, (line, moved)) in iterations.iter().zip(&changes).enumerate() {
        assert_eq!(**line, format!("k-means iteration {}: {moved} of {} samples moved", k + 1, 48 * 256));
    }
}

/// Bundled scenes longer than this are left to the benchmarks when a test would play them whole.
const LONG_FRAMES: u32 = 2000;

#[test]
fn the_estimate_is_within_a_quarter_of_the_measured_peak_on_every_bundled_scene() {
    // `plan`'s estimate against `peak_memory_bytes` (VmHWM) of a real `play`, per scene.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut scenes: Vec<_> =
        std::fs::read_dir(&root).unwrap().flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "ron")).collect();
    scenes.sort();
    assert!(scenes.len() >= 4);
    for path in scenes {
        let scene = dibl_ecs::scene::Scene::load(&path).unwrap();
        if scene.frame_count > LONG_FRAMES {
            // The long scene's whole play takes many minutes: its peak is measured by
            // `cargo bench --bench scaling` instead.
            continue;
        }
        let estimate = dibl_ecs::budget::Estimate::of(&scene).total() as f64;
        let out = temp_dir(&format!("budget-peak-{}", scene.name()));
        let run = run(&["play", path.to_str().unwrap(), "--out", out.to_str().unwrap()], &[]);
        assert_eq!(run.status.code(), Some(0), "{}", String::from_utf8_lossy(&run.stderr));
        let report: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
        let measured = report["peak_memory_bytes"].as_u64().expect("peak memory") as f64;
        let ratio = estimate / measured;
        eprintln!("{}: estimate {:.1} MiB, measured {:.1} MiB ({ratio:.2})", scene.name(), estimate / 1048576.0, measured / 1048576.0);
        assert!((0.75..=1.25).contains(&ratio), "{}: estimate {estimate} against a measured peak of {measured}", path.display());
    }
}

#[test]
fn the_ray_estimate_is_within_a_tenth_of_the_counted_rays() {
    // `plan`'s estimate (no ray traced) against the rays a run counts: every bundled scene's
    // default schedule and every variant of the quick comparison (per-frame, clustered with
    // reuse, per-frame k-means, uniform, per-pixel shading).
    use dibl_ecs::app::{play, PlayOptions};
    use dibl_ecs::scene::Scene;
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut runs: Vec<(std::path::PathBuf, String)> = Vec::new();
    for name in ["sun-sky", "paper", "studio", "compare-quick"] {
        runs.push((root.join(format!("{name}.ron")), "default".into()));
    }
    let quick = Scene::load(&root.join("compare-quick.ron")).unwrap();
    runs.extend(quick.schedules.iter().skip(1).map(|(n, _)| (root.join("compare-quick.ron"), n.clone())));
    for (path, variant) in runs {
        let mut scene = Scene::load(&path).unwrap().with_variant(&variant).unwrap();
        scene.output.formats.clear();
        let estimate = dibl_ecs::budget::estimate_rays(&scene).unwrap();
        let want = estimate.rays.unwrap_or_else(|| panic!("{} {variant}: {}", path.display(), estimate.how)) as f64;
        let out = temp_dir(&format!("budget-rays-{variant}"));
        let played = play(scene, &PlayOptions { out: Some(out), ..Default::default() }).unwrap();
        let counted = played.resources.stats.shadow_rays.iter().sum::<u64>() as f64;
        let err = (want - counted).abs() / counted.max(1.0);
        eprintln!("{} {variant}: estimated {want}, counted {counted} ({:.2}%)", path.display(), 100.0 * err);
        assert!(err <= 0.10, "{} {variant}: estimated {want} rays, counted {counted}", path.display());
    }
    // What cannot be told before clustering is said, not guessed.
    let mut scene = Scene::load(&root.join("sun-sky.ron")).unwrap();
    scene.run.reuse_visibility = false;
    let unknown = dibl_ecs::budget::estimate_rays(&scene).unwrap();
    assert!(unknown.rays.is_none() && unknown.how.contains("lifetimes"), "{unknown:?}");
}

#[test]
fn the_estimate_is_within_a_quarter_of_the_measured_peak_when_a_big_mesh_moves() {
    // A half-million-triangle sphere sliding over two frames: posed from its mesh at rest
    // and its BVH rebuilt each frame, against the same sphere held still.
    let dir = temp_dir("budget-moving");
    for (name, motion) in [("still", ""), ("moving", ", motion: (keys: [(frame: 0), (frame: 1, translate: (0.5, 0.0, 0.0))])")] {
        let text = format!(
            r#"Scene(name: "{name}", camera: (eye: (0.0, 0.0, 5.0), target: (0.0, 0.0, 0.0), fov_y: 45.0, width: 16, height: 16),
  geometry: [ Sphere(center: (0.0, 0.0, 0.0), radius: 1.0, albedo: (0.5, 0.5, 0.5), segments: 512{motion}) ],
  environment: Constant(radiance: (1.0, 1.0, 1.0), frames: 2),
  output: (formats: [Exr]),
  schedule: (seed: 1, sampler: Importance(samples: 16), clusterer: PerFrame))"#
        );
        let path = dir.join(format!("{name}.ron"));
        std::fs::write(&path, text).unwrap();
        let scene = dibl_ecs::scene::Scene::load(&path).unwrap();
        assert_eq!(scene.holds_still(), name == "still");
        let estimate = dibl_ecs::budget::Estimate::of(&scene).total() as f64;
        let out = dir.join(format!("out-{name}"));
        let run = run(&["play", path.to_str().unwrap(), "--out", out.to_str().unwrap()], &[]);
        assert_eq!(run.status.code(), Some(0), "{}", String::from_utf8_lossy(&run.stderr));
        let measured = peak(&run) as f64;
        let ratio = estimate / measured;
        eprintln!("{name}: estimate {:.1} MiB, measured {:.1} MiB ({ratio:.2})", estimate / 1048576.0, measured / 1048576.0);
        assert!((0.75..=1.25).contains(&ratio), "{name}: estimate {estimate} against a measured peak of {measured}");
    }
}
