//! What a user sees: progress lines in a log, Ctrl-C, summaries, input checks of `plan`,
//! and the wording of errors (each through the binary, exit code 2 for bad input).

use crate::common::temp_dir;
use dibl_ecs::envmap::io::write_exr;
use glam::Vec3;
use std::path::Path;
use std::process::{Command, Output, Stdio};

const SCENE: &str = r#"Scene(
    name: "fb",
    camera: (eye: (0.0, 1.0, 4.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 24, height: 16),
    geometry: [ GEOMETRY ],
    environment: ENV,
    output: (formats: [Exr, Png]),
    schedule: (sampler: Importance(samples: 8), clusterer: PerFrame),
    variants: [ (name: "reference", schedule: (shading: Reference(spp: 4))) ],
)"#;

const BOX: &str = "Box(min: (-0.5, 0.0, -0.5), max: (0.5, 1.0, 0.5), albedo: (0.5, 0.5, 0.5))";

fn scene(geometry: &str, env: &str) -> String {
    SCENE.replace("GEOMETRY", geometry).replace("ENV", env)
}

fn write_scene(dir: &Path, text: &str) -> String {
    let p = dir.join("s.ron");
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

fn dibl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dibl-ecs")).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// `--frames` errors name the flag once, the path once, one cause, and that B is exclusive;
/// open ranges run to the end or from 0.
#[test]
fn frames_flag_wording_and_open_ranges() {
    let dir = temp_dir("fb-frames");
    let s = write_scene(&dir, &scene(BOX, "Constant(radiance: (1.0, 1.0, 1.0), frames: 6)"));
    let r = dibl(&["play", &s, "--frames", "5..5", "--out", dir.join("o").to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    assert_eq!(stderr(&r).trim(), format!("error: {s}: --frames 5..5: the range is empty; the scene has 6 frames (0..6, B exclusive)"));
    assert!(!dir.join("o").exists(), "a refused run creates no folder");
    let r = dibl(&["plan", &s, "--frames", "3..9"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("--frames 3..9: the range ends past the last frame; the scene has 6 frames"), "{}", stderr(&r));
    let r = dibl(&["plan", &s, "--frames", "4.."]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(stdout(&r).contains("2 frames (4..6 of 6)"), "{}", stdout(&r));
    let r = dibl(&["plan", &s, "--frames", "..1"]);
    assert!(stdout(&r).contains("1 frame (0..1 of 6)"), "{}", stdout(&r));
    let r = dibl(&["plan", &s, "--frames", "a..2"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("`a` is not a frame number"), "{}", stderr(&r));
    let o = dir.join("o2");
    let r = dibl(&["play", &s, "--frames", "4..", "--out", o.to_str().unwrap()]);
    assert!(r.status.success(), "{}", stderr(&r));
    let mut names: Vec<String> =
        std::fs::read_dir(o.join("frames")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names, ["0004.exr", "0004.png", "0005.exr", "0005.png"]);
}

/// `plan` checks that every input exists (OBJ, every file of a sequence, a static map, the
/// light file) and exits 2 naming it; `play` refuses before creating any output folder.
#[test]
fn plan_checks_every_input_and_a_failed_run_leaves_no_folder() {
    let dir = temp_dir("fb-inputs");
    let obj = scene(r#"Obj(path: "nope.obj")"#, "Constant(radiance: (1.0, 1.0, 1.0))");
    let s = write_scene(&dir, &obj);
    let r = dibl(&["plan", &s]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("nope.obj"), "{}", stderr(&r));
    let out = dir.join("new/deeper");
    let r = dibl(&["play", &s, "--out", out.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).starts_with(&format!("error: playing {s}: ")) && stderr(&r).contains("nope.obj"), "{}", stderr(&r));
    assert!(!dir.join("new").exists(), "no output folder after a missing OBJ");
    // `compare` errors carry the same context line.
    let r = dibl(&["compare", &s, "--out", out.to_str().unwrap(), "--cache", dir.join("cache").to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains(&format!("error: comparing {s}: ")) && stderr(&r).contains("nope.obj"), "{}", stderr(&r));
    assert!(!dir.join("new").exists() && !dir.join("cache").exists());
    // A sequence with a missing file, a missing static map.
    for t in [0, 1, 3] {
        write_exr(&dir.join(format!("e_{t}.exr")), 8, 4, &vec![Vec3::ONE; 32]).unwrap();
    }
    let s = write_scene(&dir, &scene(BOX, r#"Sequence(pattern: "e_#.exr", start: 0, end: 3)"#));
    let r = dibl(&["plan", &s]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("e_2.exr"), "{}", stderr(&r));
    let s = write_scene(&dir, &scene(BOX, r#"Static(path: "gone.hdr")"#));
    let r = dibl(&["plan", &s]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("gone.hdr"), "{}", stderr(&r));
    // The light file.
    let s = write_scene(&dir, &scene(BOX, "Constant(radiance: (1.0, 1.0, 1.0))"));
    let r = dibl(&["plan", &s, "--lights", dir.join("lights-gone.ron").to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("lights-gone.ron"), "{}", stderr(&r));
}

/// A missing MTL is a warning on stderr (in `plan` and `play`) and is recorded in run.json.
#[test]
fn a_missing_mtl_is_warned_and_recorded() {
    let dir = temp_dir("fb-mtl");
    std::fs::write(dir.join("tri.obj"), "mtllib missing.mtl\nv -1 0 0\nv 1 0 0\nv 0 1 0\nusemtl red\nf 1 2 3\n").unwrap();
    let s = write_scene(&dir, &scene(r#"Obj(path: "tri.obj")"#, "Constant(radiance: (1.0, 1.0, 1.0))"));
    let r = dibl(&["plan", &s]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(stderr(&r).contains("warning:") && stderr(&r).contains("missing.mtl"), "{}", stderr(&r));
    let out = dir.join("out");
    let r = dibl(&["play", &s, "--out", out.to_str().unwrap()]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(stderr(&r).contains("warning:") && stderr(&r).contains("missing.mtl") && stderr(&r).contains("0.8"), "{}", stderr(&r));
    let run: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    let missing = run["reports"]["load_geometry"]["missing_mtl"].as_array().unwrap_or_else(|| panic!("{run}"));
    assert_eq!(missing.len(), 1);
    assert!(missing[0].as_str().unwrap().ends_with("missing.mtl"));
}

/// Reference schedules need no sampler or clusterer; the others still do, and a given one
/// is still validated.
#[test]
fn sampler_and_clusterer_are_optional_only_where_unused() {
    let dir = temp_dir("fb-optional");
    let text = scene(BOX, "Constant(radiance: (1.0, 1.0, 1.0))");
    let reference = text.replace("(sampler: Importance(samples: 8), clusterer: PerFrame)", "(shading: Reference(spp: 4))");
    let s = write_scene(&dir, &reference);
    let out = dir.join("out");
    let r = dibl(&["play", &s, "--out", out.to_str().unwrap()]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(out.join("frames/0000.exr").exists());
    let no_sampler = text.replace("sampler: Importance(samples: 8), ", "");
    let r = dibl(&["plan", &write_scene(&dir, &no_sampler)]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("schedule.sampler") && stderr(&r).contains("missing"), "{}", stderr(&r));
    let bad = reference.replace("(shading: Reference(spp: 4))", "(sampler: Importance(samples: 0), shading: Reference(spp: 4))");
    let r = dibl(&["plan", &write_scene(&dir, &bad)]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("schedule.sampler.samples"), "{}", stderr(&r));
    // The reference's plan names every system it leaves out.
    let r = dibl(&["plan", &write_scene(&dir, &text), "--variant", "reference"]);
    let plan = stdout(&r);
    let left_out = plan.split("left out:").nth(1).unwrap_or_else(|| panic!("{plan}"));
    for sys in ["sampling", "clustering", "save_lights", "activate_lights", "cache_visibility", "write_light_figure", "write_gif"] {
        assert!(left_out.contains(sys), "{sys}: {plan}");
    }
}

/// `--out FILE`, an optional field written without `Some`, and the size-limit hint.
#[test]
fn messages_say_what_to_do() {
    let dir = temp_dir("fb-wording");
    let s = write_scene(&dir, &scene(BOX, "Constant(radiance: (1.0, 1.0, 1.0))"));
    let file = dir.join("afile");
    std::fs::write(&file, "x").unwrap();
    let r = dibl(&["play", &s, "--out", file.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains(&format!("{}: exists and is a file, not a folder", file.display())), "{}", stderr(&r));
    // An optional field takes its value as is (or `Some(..)`).
    let text = scene(BOX, "Constant(radiance: (1.0, 1.0, 1.0))").replace("output: (", "output: (dir: \"rendered\", ");
    let r = dibl(&["plan", &write_scene(&dir, &text)]);
    assert!(r.status.success(), "{}", stderr(&r));
    write_exr(&dir.join("ok.exr"), 8, 4, &vec![Vec3::ONE; 32]).unwrap();
    let text = scene(BOX, r#"Static(path: "ok.exr")"#).replace("output: (", "input: (max_texels: 16), output: (");
    let r = dibl(&["play", &write_scene(&dir, &text), "--out", dir.join("o").to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("`input.max_texels`"), "{}", stderr(&r));
    assert!(!dir.join("o").exists(), "an error before the first file leaves no output folder");
}

/// No long float noise in what `play` prints; the wall time is there; a reuse run reports
/// the rays it avoided.
#[test]
fn summaries_are_readable() {
    let dir = temp_dir("fb-summary");
    let ground = format!("{BOX}, Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 10.0, albedo: (0.5, 0.5, 0.5))");
    let text = scene(&ground, "SunSky(width: 32, height: 16, frames: 4, sun_path: [(90.0, 30.0), (270.0, 30.0)])")
        .replace("clusterer: PerFrame", "clusterer: KMeans(k: 8)");
    let s = write_scene(&dir, &text);
    let r = dibl(&["play", &s, "--out", dir.join("o").to_str().unwrap()]);
    assert!(r.status.success(), "{}", stderr(&r));
    let out = stdout(&r);
    assert!(out.contains("wall time: "), "{out}");
    assert!(out.contains("avoided by reusing"), "{out}");
    let long_float = out.split(|c: char| !(c.is_ascii_digit() || c == '.')).any(|w| w.split_once('.').is_some_and(|(_, f)| f.len() > 4));
    assert!(!long_float, "{out}");
    // In a log (stderr not a terminal) progress is printed as plain lines.
    let err = stderr(&r);
    assert!(err.contains("play of") && err.contains("frame 1/4") && err.contains("left"), "{err}");
}

/// `compare` says at once what it is doing, and shows the reference's and each run's
/// progress in a log.
#[test]
fn compare_progress_in_a_log() {
    let dir = temp_dir("fb-compare");
    let text = scene(BOX, "Constant(radiance: (1.0, 1.0, 1.0), frames: 3)");
    let s = write_scene(&dir, &text);
    let r = dibl(&["compare", &s, "--out", dir.join("o").to_str().unwrap(), "--previews", "0", "--seeds", "2"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let err = stderr(&r);
    let first = err.lines().next().unwrap_or("");
    assert!(first.starts_with("compare: ") && first.contains("the reference") && first.contains("default"), "{err}");
    assert!(err.contains("reference (4 spp): frame 1/3"), "{err}");
    assert!(err.contains("`default` seed 2/2: frame 1/3") && err.contains("left for the whole comparison"), "{err}");
}

/// Ctrl-C: one line naming what was interrupted and the frames complete on disk, exit 130,
/// only whole frames, no temporary file, no empty folder.
#[test]
fn ctrl_c_says_what_is_complete() {
    let dir = temp_dir("fb-sigint");
    let text = scene(BOX, "SunSky(width: 128, height: 64, frames: 200, sun_path: [(90.0, 10.0), (270.0, 10.0)])")
        .replace("width: 24, height: 16", "width: 200, height: 150")
        .replace("samples: 8", "samples: 512");
    let s = write_scene(&dir, &text);
    let out = dir.join("out");
    let child = Command::new(env!("CARGO_BIN_EXE_dibl-ecs"))
        .args(["play", &s, "--out", out.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !out.join("frames/0002.png").exists() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let kill = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    let r = child.wait_with_output().unwrap();
    let err = stderr(&r);
    assert_eq!(r.status.code(), Some(130), "{err}");
    let line = err.lines().find(|l| l.starts_with("interrupted: ")).unwrap_or_else(|| panic!("{err}"));
    assert!(line.contains("play of") && line.contains(&format!("written to {}", out.join("frames").display())), "{line}");
    // "frames 0–K of 0..200": exactly frames 0..=K are on disk, each whole.
    let k: u32 =
        line.split("frames 0–").nth(1).and_then(|t| t.split(' ').next()).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("{line}"));
    assert!(k < 199, "{line}");
    let mut names: Vec<String> =
        std::fs::read_dir(out.join("frames")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    let expected: Vec<String> = (0..=k).flat_map(|t| [format!("{t:04}.exr"), format!("{t:04}.png")]).collect();
    assert_eq!(names, expected, "{line}");
    for n in names.iter().filter(|n| n.ends_with(".exr")) {
        let p = out.join("frames").join(n);
        dibl_ecs::envmap::io::decode_env(&p, &std::fs::read(&p).unwrap(), 1 << 24).unwrap_or_else(|e| panic!("{e}"));
    }
    assert!(std::fs::read_dir(&out).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".tmp")));
}
