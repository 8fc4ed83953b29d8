//! Long sequences: windowed clustering (one window is the global clustering bit for bit;
//! lights carried across window boundaries, no seam in E(t); the same bytes on 1 and 2
//! threads and across `--frames` shards with `--lights`), and frames streamed from files
//! that are checked before anything is written.

use crate::common::temp_dir;
use dibl_ecs::envmap::io::{decode_env, write_exr};
use dibl_ecs::systems::metrics::{inconsistency, intensity, Intensity};
use glam::Vec3;
use std::path::Path;
use std::process::Command;

fn dibl(args: &[&str], threads: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dibl-ecs")).args(args).env("RAYON_NUM_THREADS", threads).output().unwrap()
}

/// A small sun-sky scene of `frames` frames clustered by `clusterer`.
fn scene(frames: u32, samples: u32, size: u32, clusterer: &str) -> String {
    format!(
        r#"Scene(name: "w",
    camera: (eye: (0.0, 1.5, 6.0), target: (0.0, 0.6, 0.0), fov_y: 40.0, width: {size}, height: {size}),
    geometry: [
        Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
        Sphere(center: (0.0, 0.8, 0.0), radius: 0.8, albedo: (0.6, 0.6, 0.6), segments: 24),
    ],
    environment: SunSky(width: 128, height: 64, frames: {frames}, sun_path: [(95.0, 6.0), (180.0, 50.0), (265.0, 6.0)],
        turbidity: 3.0, sun_diameter: 0.53, sun_to_sky: 400000.0),
    output: (formats: [Exr], exposure: -3.0, tone_map: Aces),
    schedule: (seed: 3, sampler: Importance(samples: {samples}), clusterer: {clusterer}),
)"#
    )
}

/// Play `text` into `dir/name`, with extra arguments. The scene is always `dir/s.ron`: the
/// light file records the scene it was made from.
fn play(dir: &Path, name: &str, text: &str, extra: &[&str], threads: &str) -> std::path::PathBuf {
    let path = dir.join("s.ron");
    std::fs::write(&path, text).unwrap();
    let out = dir.join(name);
    let mut args = vec!["play", path.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend(extra);
    let r = dibl(&args, threads);
    assert!(r.status.success(), "{name}: {}", String::from_utf8_lossy(&r.stderr));
    out
}

fn frame_bytes(out: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(out.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap()))
        .collect();
    v.sort();
    v
}

fn report(out: &Path, file: &str) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join(file)).unwrap()).unwrap()
}

/// `(start, end)` of every light in a light file.
fn lifetimes(out: &Path) -> Vec<(u32, u32)> {
    let file: dibl_ecs::systems::lights::LightFile = ron::from_str(&std::fs::read_to_string(out.join("lights.ron")).unwrap()).unwrap();
    file.lights.iter().map(|l| (l.start, l.end)).collect()
}

#[test]
fn one_window_covering_the_sequence_is_the_global_clustering_bit_for_bit() {
    let dir = temp_dir("windows-one");
    let global = play(&dir, "global", &scene(12, 128, 16, "KMeans(k: 48)"), &[], "2");
    for (name, window) in [("exact", "(frames: 12, overlap: 3)"), ("longer", "(frames: 40, overlap: 10)")] {
        let out = play(&dir, name, &scene(12, 128, 16, &format!("KMeans(k: 48, window: {window})")), &[], "2");
        assert!(
            std::fs::read(out.join("lights.ron")).unwrap() == std::fs::read(global.join("lights.ron")).unwrap(),
            "{name}: lights differ"
        );
        assert!(frame_bytes(&out) == frame_bytes(&global), "{name}: frames differ");
        let k = &report(&out, "run.json")["reports"]["cluster_kmeans"];
        assert_eq!((k["windows"].as_u64(), k["window_stats"][0]["k"].as_u64()), (Some(1), Some(48)), "{name}: {k}");
    }
}

#[test]
fn windows_carry_lights_across_their_boundaries_with_the_same_bytes_on_any_threads_and_shards() {
    let dir = temp_dir("windows-carry");
    let (frames, k) = (24u32, 96u32);
    let text = scene(frames, 128, 16, &format!("KMeans(k: {k}, window: (frames: 8, overlap: 2))"));
    let one = play(&dir, "t1", &text, &[], "1");
    let two = play(&dir, "t2", &text, &[], "2");
    assert!(std::fs::read(one.join("lights.ron")).unwrap() == std::fs::read(two.join("lights.ron")).unwrap(), "1 and 2 threads: lights");
    assert!(frame_bytes(&one) == frame_bytes(&two), "1 and 2 threads: frames");

    // Windows [0,8) [6,14) [12,20) [16,24), cut in the middle of what they share.
    let run = report(&two, "run.json");
    let km = &run["reports"]["cluster_kmeans"];
    assert_eq!(km["windows"], 4, "{km}");
    let owned: Vec<(u64, u64)> =
        km["window_stats"].as_array().unwrap().iter().map(|w| (w["owned"][0].as_u64().unwrap(), w["owned"][1].as_u64().unwrap())).collect();
    assert_eq!(owned, vec![(0, 7), (7, 13), (13, 18), (18, 24)]);
    assert_eq!(km["windows_capped"], 0, "{km}");
    for w in km["window_stats"].as_array().unwrap().iter().skip(1) {
        assert!(w["carried"].as_u64().unwrap() > 0, "every later window continues clusters: {w}");
    }
    // A light's life runs on across a cut as it does across any other pair of frames:
    // the lights alive in both frames of a pair, at the cuts and elsewhere.
    let lives = lifetimes(&two);
    let both = |t: u32| lives.iter().filter(|&&(a, b)| a <= t && t < b).count() as f64;
    let cuts = [7u32, 13, 18];
    let at_cuts = cuts.iter().map(|&c| both(c - 1)).sum::<f64>() / cuts.len() as f64;
    let others: Vec<f64> = (0..frames - 1).filter(|t| !cuts.contains(&(t + 1))).map(both).collect();
    let elsewhere = others.iter().sum::<f64>() / others.len() as f64;
    eprintln!("lights continuing across a cut {at_cuts:.1}, across other pairs {elsewhere:.1}");
    assert!(at_cuts >= 0.5 * elsewhere, "lights break at the cuts: {at_cuts} continue there, {elsewhere} elsewhere");
    // Shards from the light file: the same bytes, each loading only the lights alive in it.
    let lights = two.join("lights.ron");
    let total = lives.len() as u64;
    let mut shards = Vec::new();
    for range in ["0..10", "10..24"] {
        let name = format!("shard-{}", range.replace("..", "-"));
        let out = play(&dir, &name, &text, &["--frames", range, "--lights", lights.to_str().unwrap()], "2");
        let (a, b) = range.split_once("..").unwrap();
        let rep = report(&out, &format!("run-{:04}-{:04}.json", a.parse::<u32>().unwrap(), b.parse::<u32>().unwrap()));
        let spawned = rep["reports"]["load_lights"]["lights_spawned"].as_u64().unwrap();
        assert!(spawned > 0 && spawned < total, "{range}: {spawned} of {total} lights spawned");
        shards.extend(frame_bytes(&out));
    }
    shards.sort();
    assert!(shards == frame_bytes(&two), "shards differ from the whole run");
    // k per frame of window: each window of W frames has round(k · W / F) clusters, and
    // the lights made are at most k (the global count) and at least the owned share of it.
    for w in km["window_stats"].as_array().unwrap() {
        let len = w["frames"][1].as_u64().unwrap() - w["frames"][0].as_u64().unwrap();
        assert_eq!(w["k"].as_u64().unwrap(), (k as u64 * len + frames as u64 / 2) / frames as u64, "{w}");
    }
    assert!(total <= k as u64 && total as f64 >= 0.5 * k as f64, "{total} lights for k = {k}");
    // Lights alive per frame against the global clustering's (printed; see the README).
    let global = play(&dir, "global", &scene(frames, 128, 16, &format!("KMeans(k: {k})")), &[], "2");
    let alive = |out: &Path| {
        let run = report(out, "run.json");
        run["stats"]["lights_active"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).sum::<f64>() / frames as f64
    };
    eprintln!("lights alive per frame: windowed {:.1}, global {:.1}", alive(&two), alive(&global));
}

#[test]
fn no_seam_at_window_boundaries_in_the_temporal_inconsistency() {
    // E(t) of the frame pairs that straddle a cut against the other pairs, both against the
    // reference: the floor is a mean at the cuts at most 1.2× the mean elsewhere.
    let dir = temp_dir("windows-seams");
    let frames = 48u32;
    let text = scene(frames, 256, 32, "KMeans(k: 192, window: (frames: 12, overlap: 4))");
    let windowed = play(&dir, "windowed", &text, &[], "2");
    let reference = play(&dir, "reference", &text, &["--variant", "reference"], "2");
    let km = &report(&windowed, "run.json")["reports"]["cluster_kmeans"];
    let cuts: Vec<u32> = km["window_stats"].as_array().unwrap().iter().skip(1).map(|w| w["owned"][0].as_u64().unwrap() as u32).collect();
    assert!(cuts.len() >= 4, "{km}");
    let load = |out: &Path, t: u32| {
        let p = out.join(format!("frames/{t:04}.exr"));
        let m = decode_env(&p, &std::fs::read(&p).unwrap(), 1 << 24).unwrap();
        intensity(&m.texels, Intensity::Display, -3.0, dibl_ecs::color::ToneMap::Aces)
    };
    let x: Vec<Vec<f32>> = (0..frames).map(|t| load(&windowed, t)).collect();
    let r: Vec<Vec<f32>> = (0..frames).map(|t| load(&reference, t)).collect();
    let e: Vec<f64> = (0..frames as usize - 1).map(|t| inconsistency(&x[t], &x[t + 1], &r[t], &r[t + 1])).collect();
    let at = |t: usize| cuts.contains(&(t as u32 + 1));
    let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
    let boundary = mean((0..e.len()).filter(|&t| at(t)).map(|t| e[t]).collect());
    let other = mean((0..e.len()).filter(|&t| !at(t)).map(|t| e[t]).collect());
    eprintln!("E at window boundaries {boundary:.3e}, elsewhere {other:.3e} ({:.2}×)", boundary / other);
    assert!(boundary <= 1.2 * other, "a seam: E {boundary} at the boundaries against {other} elsewhere");
}

#[test]
fn a_broken_file_in_the_middle_of_a_sequence_is_named_before_any_frame_is_written() {
    let dir = temp_dir("windows-broken");
    let (w, h) = (16usize, 8usize);
    let texels: Vec<Vec3> = (0..w * h).map(|k| Vec3::splat(0.5 + (k % 7) as f32 * 0.1)).collect();
    let write = |t: u32, w: usize, h: usize| write_exr(&dir.join(format!("f_{t:04}.exr")), w, h, &texels[..w * h]).unwrap();
    let text = |frames: &str| {
        scene(6, 32, 8, "PerFrame").replace(
            "environment: SunSky(width: 128, height: 64, frames: 6, sun_path: [(95.0, 6.0), (180.0, 50.0), (265.0, 6.0)],\n        turbidity: 3.0, sun_diameter: 0.53, sun_to_sky: 400000.0)",
            &format!(r#"environment: Sequence(pattern: "f_####.exr", start: 0, end: 5){frames}"#),
        )
    };
    let fail = |name: &str, extra: &[&str], want: &str| {
        let path = dir.join("s.ron");
        std::fs::write(&path, text("")).unwrap();
        let out = dir.join(name);
        let mut args = vec!["play", path.to_str().unwrap(), "--out", out.to_str().unwrap()];
        args.extend(extra);
        let r = dibl(&args, "2");
        let err = String::from_utf8_lossy(&r.stderr).into_owned();
        assert_eq!(r.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(want), "{name}: the error does not name {want}: {err}");
        let written = std::fs::read_dir(out.join("frames")).map(|d| d.count()).unwrap_or(0);
        assert_eq!(written, 0, "{name}: frames were written");
    };
    for t in 0..6 {
        write(t, w, h);
    }
    // Of another size in the middle (the header is enough to tell).
    write(3, 8, 4);
    fail("size", &[], "f_0003.exr");
    fail("size-shard", &["--frames", "2..6"], "f_0003.exr");
    write(3, w, h);
    // Truncated in the middle: sampling reads it first; a shard that samples nothing
    // decodes its frames before the first is written.
    let bytes = std::fs::read(dir.join("f_0004.exr")).unwrap();
    std::fs::write(dir.join("f_0004.exr"), &bytes[..bytes.len() * 2 / 3]).unwrap();
    fail("truncated", &[], "f_0004.exr");
    let reference = ["--variant", "reference", "--frames", "1..6"];
    fail("truncated-reference", &reference, "f_0004.exr");
    // Missing in the middle.
    std::fs::remove_file(dir.join("f_0004.exr")).unwrap();
    fail("missing", &[], "f_0004.exr");
}
