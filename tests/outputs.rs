//! Outputs that cannot mix: variants default to folders of their own, a folder holds one run
//! (`manifest.json`) and refuses another, shards of one run merge into it, a light file is
//! tied to its environment, `output.dir` resolves against the scene file, the reference
//! cache stays inside the output folder, and a reference too thin to estimate its own noise
//! says so.

use crate::common::{scene_in, temp_dir};
use dibl_ecs::compare::{compare, CompareOptions};
use std::path::Path;
use std::process::{Command, Output, Stdio};

const TINY: &str = r#"Scene(
    name: "tiny",
    camera: (eye: (4.0, 3.0, 6.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 40, height: 30),
    geometry: [
        Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
        Box(min: (-1.0, 0.0, -1.0), max: (1.0, 1.5, 1.0), albedo: (0.7, 0.3, 0.2)),
    ],
    environment: SunSky(width: 64, height: 32, frames: 4, sun_path: [(90.0, 20.0), (200.0, 40.0)]),
    output: (exposure: -3.0),
    schedule: (seed: 2, sampler: Importance(samples: 32), clusterer: PerFrame),
    variants: [
        (name: "crn", schedule: (seed: 2, sampler: Importance(samples: 32, same_every_frame: true), clusterer: PerFrame)),
        (name: "slow", schedule: (seed: 2, sampler: Importance(samples: 1), clusterer: PerFrame, shading: Reference(spp: 8192))),
    ],
)"#;

fn dibl_in(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dibl-ecs")).args(args).current_dir(cwd).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap_or_else(|e| panic!("{}: {e}", dir.display()))).unwrap()
}

#[test]
fn variants_default_to_folders_of_their_own() {
    let dir = temp_dir("variant-dirs");
    std::fs::write(dir.join("tiny.ron"), TINY).unwrap();
    for args in [&["play", "tiny.ron", "--frames", "1..2"][..], &["play", "tiny.ron", "--variant", "crn", "--frames", "1..2"]] {
        let r = dibl_in(&dir, args);
        assert!(r.status.success(), "{args:?}: {}", stderr(&r));
    }
    let (base, crn) = (dir.join("out/tiny"), dir.join("out/tiny/crn"));
    assert_eq!(manifest(&base)["run"]["variant"], "default");
    assert_eq!(manifest(&crn)["run"]["variant"], "crn");
    assert_ne!(manifest(&base)["run"]["hash"], manifest(&crn)["run"]["hash"]);
    // Each folder holds its own run's frame; the same-every-frame variant's differs (from
    // frame 1 on: it reuses frame 0's samples).
    let a = std::fs::read(base.join("frames/0001.exr")).unwrap();
    let b = std::fs::read(crn.join("frames/0001.exr")).unwrap();
    assert!(a != b, "the variants rendered the same frame: is the test scene's variant a no-op?");
}

#[test]
fn another_run_into_a_used_folder_exits_2_naming_the_folder_and_both_runs() {
    let dir = temp_dir("other-run");
    std::fs::write(dir.join("long.ron"), TINY).unwrap();
    // The same scene, 2 frames instead of 4 (a stale folder of a longer run).
    std::fs::write(dir.join("short.ron"), TINY.replace("frames: 4", "frames: 2")).unwrap();
    let out = dir.join("shot");
    let o = out.to_str().unwrap();
    assert!(dibl_in(&dir, &["play", "long.ron", "--out", o]).status.success());
    let before = std::fs::read(out.join("manifest.json")).unwrap();
    let frame = std::fs::read(out.join("frames/0000.exr")).unwrap();
    let r = dibl_in(&dir, &["play", "short.ron", "--out", o]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    let err = stderr(&r);
    let old = manifest(&out)["run"]["hash"].as_str().unwrap().to_string();
    for want in [o, "long.ron", "4 frames", "short.ron", "2 frames", old.as_str(), "--out", "delete the folder"] {
        assert!(err.contains(want), "`{want}` missing from: {err}");
    }
    // Nothing of the refused run was written.
    assert!(std::fs::read(out.join("manifest.json")).unwrap() == before);
    assert!(std::fs::read(out.join("frames/0000.exr")).unwrap() == frame);
    // The same run again (a rerun) is welcome, and so is another variant's elsewhere.
    assert!(dibl_in(&dir, &["play", "long.ron", "--out", o, "--frames", "1..2"]).status.success());
    let r = dibl_in(&dir, &["play", "long.ron", "--variant", "crn", "--out", o, "--frames", "0..1"]);
    assert_eq!(r.status.code(), Some(2), "another variant into the folder: {}", stderr(&r));
    // Outputs without a manifest (an older version's folder) are refused as well.
    let legacy = dir.join("legacy");
    std::fs::create_dir_all(legacy.join("frames")).unwrap();
    std::fs::write(legacy.join("frames/0003.png"), b"old").unwrap();
    let r = dibl_in(&dir, &["play", "long.ron", "--out", legacy.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("without a manifest"), "{}", stderr(&r));
}

#[test]
fn shards_of_one_run_merge_their_frames_into_the_manifest() {
    let dir = temp_dir("shard-manifest");
    std::fs::write(dir.join("tiny.ron"), TINY).unwrap();
    let prep = dir.join("prep");
    assert!(dibl_in(&dir, &["play", "tiny.ron", "--out", prep.to_str().unwrap(), "--frames", "0..1"]).status.success());
    let lights = prep.join("lights.ron");
    let shot = dir.join("shot");
    // Three shards at once, as separate processes (a job array).
    let children: Vec<_> = ["0..1", "1..3", "3..4"]
        .iter()
        .map(|range| {
            Command::new(env!("CARGO_BIN_EXE_dibl-ecs"))
                .args(["play", "tiny.ron", "--out", shot.to_str().unwrap(), "--lights", lights.to_str().unwrap(), "--frames", range])
                .current_dir(&dir)
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let r = c.wait_with_output().unwrap();
        assert!(r.status.success(), "{}", stderr(&r));
    }
    let m = manifest(&shot);
    assert_eq!(m["frames"], serde_json::json!([0, 1, 2, 3]));
    let shards = m["shards"].as_array().unwrap();
    assert_eq!(shards.len(), 3);
    assert!(shards.iter().all(|s| s["state"] == "complete"), "{shards:?}");
    let files: Vec<&str> = m["files"].as_array().unwrap().iter().map(|f| f.as_str().unwrap()).collect();
    for t in 0..4 {
        assert!(files.contains(&format!("frames/{t:04}.exr").as_str()), "frame {t} missing from {files:?}");
    }
    for f in ["run-0000-0001.json", "run-0001-0003.json", "run-0003-0004.json"] {
        assert!(files.contains(&f) && shot.join(f).exists(), "{f}");
    }
}

#[test]
fn a_concurrent_run_of_another_variant_is_refused_before_its_first_frame() {
    let dir = temp_dir("concurrent");
    std::fs::write(dir.join("tiny.ron"), TINY).unwrap();
    let out = dir.join("shared");
    let o = out.to_str().unwrap().to_string();
    // A slow run (8192 spp per pixel), then another variant into its folder while it renders.
    let mut slow = Command::new(env!("CARGO_BIN_EXE_dibl-ecs"))
        .args(["play", "tiny.ron", "--variant", "slow", "--out", &o])
        .current_dir(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !out.join("manifest.json").exists() {
        assert!(t0.elapsed().as_secs() < 60, "the slow run never claimed its folder");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let r = dibl_in(&dir, &["play", "tiny.ron", "--out", &o]);
    let still_running = slow.try_wait().unwrap().is_none();
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(still_running, "the slow run finished before the second started: make it slower");
    assert!(stderr(&r).contains("being written by") && stderr(&r).contains("variant `slow`"), "{}", stderr(&r));
    let done = slow.wait_with_output().unwrap();
    assert!(done.status.success(), "{}", stderr(&done));
    // The folder holds the slow run's frames only, all of them.
    let m = manifest(&out);
    assert_eq!((m["run"]["variant"].as_str(), m["frames"].as_array().map(Vec::len)), (Some("slow"), Some(4)));
    let run: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["variant"], "slow");
    assert!(!out.join("lights.ron").exists(), "the refused per-frame run wrote its lights");
}

#[test]
fn a_light_file_of_another_environment_is_refused_naming_both() {
    let dir = temp_dir("lights-fingerprint");
    std::fs::write(dir.join("a.ron"), TINY).unwrap();
    // Same frame count, another sun path: lights of a.ron do not light b.ron.
    std::fs::write(dir.join("b.ron"), TINY.replace("(200.0, 40.0)", "(250.0, 60.0)")).unwrap();
    // The same environment in a scene of another name and camera: its lights are valid.
    std::fs::write(
        dir.join("c.ron"),
        TINY.replace("name: \"tiny\"", "name: \"other\"").replace("width: 40, height: 30", "width: 20, height: 20"),
    )
    .unwrap();
    assert!(dibl_in(&dir, &["play", "a.ron", "--out", "a"]).status.success());
    let text = std::fs::read_to_string(dir.join("a/lights.ron")).unwrap();
    let file: dibl_ecs::systems::lights::LightFile = ron::from_str(&text).unwrap();
    let made = file.environment.clone().expect("lights.ron records the environment's fingerprint");
    assert!(made.scene.ends_with("a.ron"));
    let r = dibl_in(&dir, &["play", "b.ron", "--out", "b", "--lights", "a/lights.ron"]);
    assert_eq!(r.status.code(), Some(2));
    let err = stderr(&r);
    assert!(err.contains("a.ron") && err.contains("b.ron") && err.contains(&made.hash) && err.contains("environment"), "{err}");
    assert!(!dir.join("b").exists(), "a refused run leaves its folder behind");
    let r = dibl_in(&dir, &["play", "c.ron", "--out", "c", "--lights", "a/lights.ron"]);
    assert!(r.status.success(), "{}", stderr(&r));
    // A file without a fingerprint (older) loads, with a warning.
    let old = dibl_ecs::systems::lights::LightFile { environment: None, ..file };
    std::fs::write(dir.join("old.ron"), ron::to_string(&old).unwrap()).unwrap();
    let r = dibl_in(&dir, &["play", "a.ron", "--out", "old", "--lights", "old.ron"]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(stderr(&r).contains("warning") && stderr(&r).contains("no environment fingerprint"), "{}", stderr(&r));
}

#[test]
fn output_dir_is_relative_to_the_scene_file_and_out_to_the_working_directory() {
    let dir = temp_dir("output-dir");
    std::fs::create_dir_all(dir.join("scenes")).unwrap();
    std::fs::write(dir.join("scenes/s.ron"), TINY.replace("output: (", "output: (dir: Some(\"renders\"), ")).unwrap();
    std::fs::write(dir.join("scenes/plain.ron"), TINY).unwrap();
    for args in [
        &["play", "scenes/s.ron", "--frames", "0..1"][..],
        &["play", "scenes/s.ron", "--variant", "crn", "--frames", "0..1"],
        &["play", "scenes/plain.ron", "--frames", "0..1"],
        &["play", "scenes/s.ron", "--out", "cli", "--frames", "0..1"],
    ] {
        let r = dibl_in(&dir, args);
        assert!(r.status.success(), "{args:?}: {}", stderr(&r));
    }
    // `output.dir` beside the scene file, as every path the scene file names.
    assert!(dir.join("scenes/renders/frames/0000.exr").exists());
    assert!(dir.join("scenes/renders/crn/frames/0000.exr").exists());
    assert!(!dir.join("renders").exists());
    // The default `out/<name>` and `--out` under the working directory.
    assert!(dir.join("out/tiny/frames/0000.exr").exists());
    assert!(dir.join("cli/frames/0000.exr").exists());
    // The library resolves the same way.
    let s = dibl_ecs::scene::Scene::load(&dir.join("scenes/s.ron")).unwrap();
    assert_eq!(dibl_ecs::app::default_out_dir(&s), dir.join("scenes").join("renders"));
}

const COMPARE: &str = r#"Scene(
    name: "tiny-cmp",
    camera: (eye: (4.0, 3.0, 6.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 16, height: 12),
    geometry: [
        Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
        Box(min: (-1.0, 0.0, -1.0), max: (1.0, 1.5, 1.0), albedo: (0.7, 0.3, 0.2)),
    ],
    environment: SunSky(width: 32, height: 16, frames: 3, sun_path: [(90.0, 20.0), (200.0, 40.0)]),
    output: (formats: [Exr], exposure: -3.0),
    schedule: (seed: 2, sampler: Importance(samples: 8), clusterer: PerFrame),
    variants: [
        (name: "reference", schedule: (seed: 9, sampler: Importance(samples: 1), clusterer: PerFrame, shading: Reference(spp: 16))),
    ],
)"#;

#[test]
fn the_reference_cache_is_inside_the_output_folder_unless_cache_says_otherwise() {
    let dir = temp_dir("cache-inside");
    let scene = scene_in(COMPARE, &dir);
    let out = dir.join("cmp");
    let r = compare(&scene, &CompareOptions { out: Some(out.clone()), ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
    let cache_dir = match &r.reference.source {
        dibl_ecs::compare::ReferenceSource::Rendered { cache_dir, .. } => cache_dir.clone(),
        other => panic!("{other:?}"),
    };
    assert!(cache_dir.starts_with(out.join(".reference-cache")), "{}", cache_dir.display());
    assert!(cache_dir.join("0002.exr").exists());
    assert!(!dir.join(".reference-cache").exists(), "the cache went beside the output folder");
    // A second comparison reads it; `--cache` still puts it elsewhere.
    let again = compare(&scene, &CompareOptions { out: Some(out.clone()), ..Default::default() }).unwrap();
    assert_eq!(again.reference.frames_rendered(), 0);
    let elsewhere = dir.join("cache");
    let r = compare(&scene, &CompareOptions { out: Some(out.clone()), cache: Some(elsewhere.clone()), ..Default::default() }).unwrap();
    assert_eq!(r.reference.frames_rendered(), 3);
    assert!(std::fs::read_dir(&elsewhere).unwrap().count() == 1);
    // A rerun with another reference replaces the finished reference run in its folder.
    let mut more = scene.clone();
    more.reference.shading = more.reference.shading.with_samples_per_pixel(32).unwrap();
    let r = compare(&more, &CompareOptions { out: Some(out.clone()), ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.reference.frames_rendered(), 3);
}

#[test]
fn a_reference_too_thin_to_split_reports_its_noise_as_unknown() {
    let dir = temp_dir("thin-reference");
    // One sample per half without MIS: the halves cannot estimate the noise.
    let thin = COMPARE.replace("shading: Reference(spp: 16)", "shading: Reference(spp: 1, mis: false)");
    let scene = scene_in(&thin, &dir);
    let out = dir.join("cmp");
    let r = compare(&scene, &CompareOptions { out: Some(out.clone()), ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
    assert!(r.reference.noise_rmse.iter().chain(&r.reference.noise_e).all(|x| x.is_nan()), "{:?}", r.reference.noise_rmse);
    assert!(r.reference.noise_unknown.as_deref().is_some_and(|w| w.contains("sample per half")), "{:?}", r.reference.noise_unknown);
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert!(json["reference"]["noise_rmse"][0].is_null() && json["reference"]["noise_unknown"].is_string());
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let row = md.lines().find(|l| l.contains("reference's own noise*")).unwrap();
    assert!(!row.contains("| 0 |") && row.contains("—"), "{row}");
    assert!(md.contains("noise is unknown"), "{md}");
    // With MIS, 1 spp becomes one sample of each technique per half: estimated, and not 0.
    let mis = scene_in(&COMPARE.replace("shading: Reference(spp: 16)", "shading: Reference(spp: 1)"), &dir);
    let r = compare(&mis, &CompareOptions { out: Some(dir.join("mis")), ..Default::default() }).unwrap();
    assert!(
        r.reference.noise_unknown.is_none() && r.reference.noise_rmse.iter().all(|&x| x.is_finite() && x > 0.0),
        "{:?}",
        r.reference.noise_rmse
    );
}

#[test]
fn a_comparison_and_the_default_run_share_the_scene_folder() {
    // `compare` writes its report into the scene's folder and its runs into subfolders; the
    // default schedule's `play` into the same folder is not refused for it, and the report
    // files are left alone.
    let dir = temp_dir("compare-then-play");
    std::fs::write(dir.join("c.ron"), COMPARE).unwrap();
    let r = dibl_in(&dir, &["compare", "c.ron", "--previews", "1"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let base = dir.join("out/tiny-cmp");
    let report = std::fs::read(base.join("report.md")).unwrap();
    assert!(std::fs::read_dir(&base).unwrap().flatten().any(|e| e.file_name().to_string_lossy().starts_with("preview_")));
    let r = dibl_in(&dir, &["play", "c.ron"]);
    assert!(r.status.success(), "play after compare: {}", stderr(&r));
    assert_eq!(manifest(&base)["run"]["variant"], "default");
    assert_eq!(std::fs::read(base.join("report.md")).unwrap(), report, "play touched the comparison's report");
}

#[test]
fn a_rerun_of_compare_removes_the_report_files_it_no_longer_writes() {
    let dir = temp_dir("compare-stale");
    let scene = scene_in(COMPARE, &dir);
    let out = dir.join("cmp");
    let previews = |r: &dibl_ecs::compare::CompareReport| -> Vec<String> {
        let mut p: Vec<String> = std::fs::read_dir(&r.out_dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with("preview_"))
            .collect();
        p.sort();
        p
    };
    let three = compare(&scene, &CompareOptions { out: Some(out.clone()), previews: 3, ..Default::default() }).unwrap();
    assert_eq!(previews(&three).len(), 3);
    let one = compare(&scene, &CompareOptions { out: Some(out.clone()), previews: 1, ..Default::default() }).unwrap();
    assert_eq!(previews(&one).len(), 1, "the earlier comparison's extra strips stayed: {:?}", previews(&one));
    assert!(one.files.iter().all(|f| f.exists()), "a file the report lists is missing");
}
