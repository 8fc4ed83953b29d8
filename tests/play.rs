//! `play` end to end: valid EXR, PNG, GIF and run.json; identical bytes for any thread count;
//! errors exit 2 with a message and leave no partial files.

use crate::common::temp_dir;
use std::path::Path;
use std::process::Command;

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
)"#;

fn dibl(args: &[&str], threads: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dibl-ecs")).args(args).env("RAYON_NUM_THREADS", threads).output().unwrap()
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap()))
        .collect();
    v.push(("preview.gif".into(), std::fs::read(dir.join("preview.gif")).unwrap()));
    v.sort();
    v
}

#[test]
fn play_writes_valid_outputs_identically_for_1_and_2_threads() {
    let dir = temp_dir("play");
    let scene = dir.join("tiny.ron");
    std::fs::write(&scene, TINY).unwrap();
    let (o1, o2) = (dir.join("t1"), dir.join("t2"));
    for (out, threads) in [(&o1, "1"), (&o2, "2")] {
        let r = dibl(&["play", scene.to_str().unwrap(), "--out", out.to_str().unwrap()], threads);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    let (f1, f2) = (files(&o1), files(&o2));
    assert_eq!(f1.len(), 4 * 2 + 1);
    for (a, b) in f1.iter().zip(&f2) {
        assert_eq!(a.0, b.0);
        assert!(a.1 == b.1, "{} differs between 1 and 2 threads", a.0);
    }
    // Each file decodes, at the right size, with finite values.
    let exr = dibl_ecs::envmap::io::decode_env(&o1.join("frames/0002.exr"), &std::fs::read(o1.join("frames/0002.exr")).unwrap(), 1 << 20)
        .unwrap();
    assert_eq!((exr.width, exr.height), (40, 30));
    assert!(exr.texels.iter().all(|c| c.is_finite()) && exr.texels.iter().any(|c| c.x > 0.0));
    let png = image::open(o1.join("frames/0003.png")).unwrap();
    assert_eq!((png.width(), png.height()), (40, 30));
    let gif = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(std::fs::File::open(o1.join("preview.gif")).unwrap())).unwrap();
    use image::AnimationDecoder;
    assert_eq!(gif.into_frames().count(), 4);
    let run: serde_json::Value = serde_json::from_slice(&std::fs::read(o1.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["frame_count"], 4);
    assert_eq!(run["stats"]["lights_active"].as_array().unwrap().len(), 4);
    assert!(run["shadow_rays_total"].as_u64().unwrap() > 0);
    assert!(run["timings"]["per_frame"]["shade_tiles"].as_array().unwrap().len() == 4);
    assert!(run["plan"].as_array().unwrap().iter().any(|p| p["system"] == "sample_importance"));
    // No temporary files are left behind.
    assert!(std::fs::read_dir(o1.join("frames")).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".tmp")));
}

#[test]
fn bad_scene_exits_2_with_located_message_and_writes_nothing() {
    let dir = temp_dir("badplay");
    let scene = dir.join("bad.ron");
    std::fs::write(&scene, TINY.replace("fov_y", "fovy")).unwrap();
    let out = dir.join("out");
    let r = dibl(&["play", scene.to_str().unwrap(), "--out", out.to_str().unwrap()], "2");
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.starts_with("error: ") && err.contains("bad.ron:3:") && err.contains("fovy"), "{err}");
    assert!(!out.exists());
    let r = dibl(&["play", dir.join("missing.ron").to_str().unwrap()], "2");
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("missing.ron"));
}

#[test]
fn plan_lists_only_what_the_scene_needs() {
    let dir = temp_dir("plan");
    let lit = dir.join("lit.ron");
    std::fs::write(&lit, TINY).unwrap();
    let r = dibl(&["plan", lit.to_str().unwrap()], "1");
    let text = String::from_utf8_lossy(&r.stdout);
    for s in ["load_environment", "sample_importance", "cluster_per_frame", "build_bvh", "activate_lights", "shade_tiles", "write_gif"] {
        assert!(text.contains(s), "{s} missing from\n{text}");
    }
    // No geometry: no BVH, no lights; no Gif format: no write_gif.
    let bare = dir.join("bare.ron");
    let bare_text = r#"Scene(name: "bare", camera: (eye: (0.0, 0.0, 1.0), target: (0.0, 0.0, 0.0), fov_y: 40.0, width: 8, height: 8),
        environment: SunSky(width: 16, height: 8, frames: 2, sun_path: [(90.0, 20.0)]), output: (formats: [Png]),
        schedule: (sampler: Importance(samples: 4), clusterer: PerFrame))"#;
    std::fs::write(&bare, bare_text).unwrap();
    let r = dibl(&["plan", bare.to_str().unwrap()], "1");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let full = String::from_utf8_lossy(&r.stdout);
    let (text, left_out) = full.split_once("left out:").expect("the plan says what it left out");
    assert!(left_out.contains("no geometry") && left_out.contains("write_gif"), "{left_out}");
    for s in ["build_bvh", "sample_importance", "activate_lights", "write_gif", "load_geometry"] {
        assert!(!text.contains(s), "{s} scheduled without need:\n{text}");
    }
    assert!(text.contains("shade_tiles") && text.contains("trace_primary"));
    // Reference shading samples per pixel: no sampler, clusterer, activation or light files.
    let reference = dir.join("reference.ron");
    std::fs::write(&reference, TINY.replace("clusterer: PerFrame", "clusterer: PerFrame, shading: Reference(spp: 4)")).unwrap();
    let r = dibl(&["plan", reference.to_str().unwrap()], "1");
    let full = String::from_utf8_lossy(&r.stdout);
    let text = full.split("left out:").next().unwrap();
    assert!(text.contains("shade_reference") && text.contains("build_bvh"), "{text}");
    for s in ["sample_importance", "cluster_per_frame", "activate_lights", "save_lights", "write_light_figure"] {
        assert!(!text.contains(s), "{s} scheduled for a reference:\n{text}");
    }
}

#[test]
fn saved_lights_rerender_the_same_bytes_and_shards_concatenate() {
    let dir = temp_dir("lights");
    let scene = dir.join("tiny.ron");
    std::fs::write(&scene, TINY).unwrap();
    let s = scene.to_str().unwrap();
    let full = dir.join("full");
    assert!(dibl(&["play", s, "--out", full.to_str().unwrap()], "2").status.success());
    let lights = full.join("lights.ron");
    assert!(lights.exists() && full.join("lights.png").exists());
    // Two shards rendered from the saved lights at the same time into one folder, with 1 and
    // 2 threads (as a job array would): neither disturbs the other's temporary files.
    let shards = dir.join("shards");
    let children: Vec<std::process::Child> = [("0..3", "1"), ("3..4", "2")]
        .iter()
        .map(|(range, threads)| {
            Command::new(env!("CARGO_BIN_EXE_dibl-ecs"))
                .args(["play", s, "--out", shards.to_str().unwrap(), "--lights", lights.to_str().unwrap(), "--frames", range])
                .env("RAYON_NUM_THREADS", threads)
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let r = c.wait_with_output().unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    for t in 0..4 {
        for ext in ["exr", "png"] {
            let name = format!("frames/{t:04}.{ext}");
            assert!(std::fs::read(full.join(&name)).unwrap() == std::fs::read(shards.join(&name)).unwrap(), "{name} differs");
        }
    }
    // The shard's plan shows no sampling or clustering.
    // Each shard keeps its own run report (and GIF, light figure) under its frame range.
    assert!(shards.join("run-0000-0003.json").exists() && shards.join("preview-0000-0003.gif").exists());
    assert!(!shards.join("run.json").exists());
    let run: serde_json::Value = serde_json::from_slice(&std::fs::read(shards.join("run-0003-0004.json")).unwrap()).unwrap();
    let plan: Vec<String> = run["plan"].as_array().unwrap().iter().map(|p| p["system"].as_str().unwrap().to_string()).collect();
    assert!(plan.contains(&"load_lights".to_string()) && !plan.contains(&"sample_importance".to_string()), "{plan:?}");
    // A light file for another VEM length is refused with its field named.
    let bad = dir.join("bad.ron");
    std::fs::write(&bad, std::fs::read_to_string(&lights).unwrap().replace("frame_count: 4", "frame_count: 5")).unwrap();
    let r = dibl(&["play", s, "--out", dir.join("x").to_str().unwrap(), "--lights", bad.to_str().unwrap()], "1");
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("frame_count"));
}

#[test]
fn every_bundled_scene_renders_identical_bytes_for_1_and_2_threads_and_on_rerun() {
    // The first two frames of every scene (the whole preprocess runs: sampling and
    // clustering of all frames), three times: 1 thread, 2 threads, 2 threads again.
    let dir = temp_dir("bundled");
    for entry in std::fs::read_dir("scenes").unwrap() {
        let scene = entry.unwrap().path();
        if scene.extension().is_none_or(|e| e != "ron") {
            continue;
        }
        let name = scene.file_stem().unwrap().to_string_lossy().into_owned();
        let frames = dibl_ecs::scene::Scene::load(&scene).unwrap().frame_count;
        if frames > 2000 {
            // The long scene's preprocess (every frame sampled and clustered) takes minutes
            // three times over; its windowed clustering is checked on 1 and 2 threads in
            // `windows`, and its play by `cargo bench --bench scaling`.
            continue;
        }
        let frames = frames.min(2);
        let mut outputs = Vec::new();
        for (k, threads) in ["1", "2", "2"].iter().enumerate() {
            let out = dir.join(format!("{name}-{k}"));
            let r = dibl(&["play", scene.to_str().unwrap(), "--out", out.to_str().unwrap(), "--frames", &format!("0..{frames}")], threads);
            assert!(r.status.success(), "{name}: {}", String::from_utf8_lossy(&r.stderr));
            let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(out.join("frames"))
                .unwrap()
                .map(|e| e.unwrap().path())
                .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap()))
                .collect();
            files.push(("lights.ron".into(), std::fs::read(out.join("lights.ron")).unwrap()));
            files.sort();
            outputs.push(files);
        }
        assert!(!outputs[0].is_empty());
        assert!(outputs[0] == outputs[1], "{name}: 1 and 2 threads differ");
        assert!(outputs[1] == outputs[2], "{name}: a rerun differs");
    }
}

#[test]
fn reused_visibility_gives_the_same_bytes_with_fewer_rays() {
    // Persistent lights from a file (lifetimes widened to span frames), rendered with and
    // without cache_visibility: identical frames, and the reuse traces fewer shadow rays.
    let dir = temp_dir("reuse");
    let scene = dir.join("tiny.ron");
    std::fs::write(&scene, TINY).unwrap();
    let s = scene.to_str().unwrap();
    let first = dir.join("first");
    assert!(dibl(&["play", s, "--out", first.to_str().unwrap()], "2").status.success());
    let text = std::fs::read_to_string(first.join("lights.ron")).unwrap();
    let mut file: dibl_ecs::systems::lights::LightFile = ron::from_str(&text).unwrap();
    for (k, l) in file.lights.iter_mut().enumerate() {
        (l.start, l.end) = if k % 3 == 0 { (0, 3) } else { (l.start, (l.start + 1).min(3)) };
    }
    // Every sixth light moves: it holds its direction for two frames, then jumps to
    // another light's (a direction track), so its mask must be traced again.
    let dirs: Vec<[f32; 3]> = file.lights.iter().map(|l| l.dir).collect();
    for (k, l) in file.lights.iter_mut().enumerate().filter(|(k, _)| k % 6 == 0) {
        l.dirs = Some(vec![l.dir, l.dir, dirs[(k + 7) % dirs.len()], dirs[(k + 7) % dirs.len()]]);
    }
    let persistent = dir.join("persistent.ron");
    std::fs::write(&persistent, ron::to_string(&file).unwrap()).unwrap();
    let frozen = dir.join("frozen.ron");
    file.lights.iter_mut().for_each(|l| l.dirs = None);
    std::fs::write(&frozen, ron::to_string(&file).unwrap()).unwrap();
    let mut rays = Vec::new();
    for (name, extra) in [("reuse", None), ("direct", Some("--no-reuse"))] {
        let out = dir.join(name);
        let mut args = vec!["play", s, "--out", out.to_str().unwrap(), "--lights", persistent.to_str().unwrap()];
        args.extend(extra);
        let r = dibl(&args, "2");
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let run: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
        let planned = run["plan"].as_array().unwrap().iter().any(|p| p["system"] == "cache_visibility");
        assert_eq!(planned, extra.is_none(), "{name}");
        rays.push(run["shadow_rays_total"].as_u64().unwrap());
    }
    for t in 0..4 {
        let name = format!("frames/{t:04}.exr");
        assert!(std::fs::read(dir.join("reuse").join(&name)).unwrap() == std::fs::read(dir.join("direct").join(&name)).unwrap(), "{name}");
    }
    assert!(rays[0] < rays[1], "reuse traced {} rays, direct {}", rays[0], rays[1]);
    // The tracks are read: without them the last frames differ.
    let out = dir.join("frozen");
    assert!(dibl(&["play", s, "--out", out.to_str().unwrap(), "--lights", frozen.to_str().unwrap()], "2").status.success());
    let moved = |t: u32| {
        std::fs::read(out.join(format!("frames/{t:04}.exr"))).unwrap()
            != std::fs::read(dir.join("reuse").join(format!("frames/{t:04}.exr"))).unwrap()
    };
    assert!(!moved(0) && moved(3), "direction tracks are not applied");
}

#[test]
fn vem_writes_every_frame_as_the_environment_loads_it() {
    let dir = temp_dir("vem");
    let scene = dir.join("tiny.ron");
    std::fs::write(&scene, TINY).unwrap();
    let out = dir.join("vem");
    let r = dibl(&["vem", scene.to_str().unwrap(), "--out", out.to_str().unwrap()], "2");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let s = dibl_ecs::scene::Scene::load(&scene).unwrap();
    for t in 0..4 {
        let p = out.join(format!("{t:04}.exr"));
        let written = dibl_ecs::envmap::io::decode_env(&p, &std::fs::read(&p).unwrap(), 1 << 20).unwrap();
        let (loaded, _) = dibl_ecs::envmap::source::load_frame(&s.environment, &s.input, &s.assets, t).unwrap();
        assert!(written == loaded, "frame {t} differs from the VEM as loaded");
    }
    assert!(!out.join("0004.exr").exists());
}

#[test]
fn tracked_lights_reuse_shadows_between_jumps_and_stay_exact() {
    // Tracked lights with a tolerance are traced at birth and at each jump of their
    // direction: fewer shadow rays than following exactly (no reuse), and the same bytes as
    // tracing every ray (--no-reuse).
    let dir = temp_dir("track");
    let mut rays = Vec::new();
    for (name, tol, extra) in [("exact", "0.0", None), ("held", "20.0", None), ("held-direct", "20.0", Some("--no-reuse"))] {
        let text = TINY.replace(
            "clusterer: PerFrame",
            &format!("clusterer: KMeans(k: 16, radiance: PerFrame, track: (retrace_degrees: {tol}, co_moving: true))"),
        );
        let scene = dir.join(format!("{name}.ron"));
        std::fs::write(&scene, text).unwrap();
        let out = dir.join(name);
        let mut args = vec!["play", scene.to_str().unwrap(), "--out", out.to_str().unwrap()];
        args.extend(extra);
        let r = dibl(&args, "2");
        assert!(r.status.success(), "{name}: {}", String::from_utf8_lossy(&r.stderr));
        let run: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
        let planned = run["plan"].as_array().unwrap().iter().any(|p| p["system"] == "cache_visibility");
        assert_eq!(planned, name == "held", "{name}: cache_visibility scheduled = {planned}");
        assert!(std::fs::read_to_string(out.join("lights.ron")).unwrap().contains("dirs: Some("), "{name}: no direction tracks saved");
        rays.push(run["shadow_rays_total"].as_u64().unwrap());
    }
    assert!(rays[1] < rays[0], "held traced {} rays, exact {}", rays[1], rays[0]);
    for t in 0..4 {
        let name = format!("frames/{t:04}.exr");
        assert!(
            std::fs::read(dir.join("held").join(&name)).unwrap() == std::fs::read(dir.join("held-direct").join(&name)).unwrap(),
            "{name}"
        );
    }
}
