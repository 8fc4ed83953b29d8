//! Scaling benchmark: how preprocess time, frame time and peak memory grow with the number
//! of frames, samples per frame, k, resolution and triangle count, on the built-in sun-sky
//! scene with clustering (one parameter varied at a time from 48 frames, 1024 samples/frame,
//! k = 512, 256×256, the church). One run per row (the largest take tens of seconds).
//!
//! `cargo bench --bench scaling` prints a markdown table. Peak memory is the process's
//! VmHWM after the row, so it only grows down the table; the per-row growth is what counts.
//!
//! A second table (`cargo bench --bench scaling -- long` prints it alone) plays
//! `scenes/sun-sky-long.ron` whole at 100, 1000 and 10 000 frames (k per frame of
//! scenes/paper.ron, windowed clustering), each in its own `dibl-ecs play` process so that
//! its peak memory (VmHWM, from `run.json`) is the row's own: clustering seconds (every
//! window), how the windows stopped, peak memory of the whole play, and the render per
//! frame with shadow reuse.

use dibl_ecs::app::{play, PlayOptions};
use dibl_ecs::resources::Resources;
use dibl_ecs::scene::{EnvironmentConfig, Format, GeometryConfig, Scene};
use dibl_ecs::schedule::Role;
use dibl_ecs::systems::clustering::ClustererConfig;
use dibl_ecs::systems::sampling::SamplerConfig;

fn base() -> Scene {
    let mut s = Scene::embedded().unwrap();
    s.output.formats = vec![Format::Exr];
    s
}

fn set_frames(s: &mut Scene, n: u32) {
    if let EnvironmentConfig::SunSky { frames, .. } = &mut s.environment {
        *frames = n;
    }
    // Re-derive the frame count from the edited environment.
    let env = s.environment.clone();
    s.set_environment(env);
}

fn set_samples(s: &mut Scene, n: u32) {
    if let Some(SamplerConfig::Importance(d)) = &mut s.schedule.sampler_config {
        d.samples = n;
    }
}

fn set_k(s: &mut Scene, n: u32) {
    if let Some(ClustererConfig::KMeans(p)) = &mut s.schedule.clusterer_config {
        p.k = n;
    }
}

fn row(label: &str, scene: Scene) {
    let out = std::env::temp_dir().join("dibl-bench-scaling");
    let p = play(scene, &PlayOptions { out: Some(out.clone()), ..Default::default() }).unwrap();
    let r: &Resources = &p.resources;
    let stage = |n: &str| r.timings.preprocess.iter().filter(|(s, _)| s == n).map(|(_, t)| t).sum::<f64>();
    let frames = r.stats.shadow_rays.len().max(1) as f64;
    // Activation, shadow reuse and shading (activate_lights, cache_visibility, shade_tiles).
    let per_frame =
        r.timings.frame_seconds(|role| matches!(role, Role::Activation | Role::Visibility | Role::Shader)).iter().sum::<f64>() / frames;
    let it = r
        .reports
        .get("cluster_kmeans")
        .map_or("—".to_string(), |k| format!("{} ({})", k["iterations"], k["stop"].as_str().unwrap_or("")));
    let alive = r.stats.lights_active.iter().map(|&x| x as f64).sum::<f64>() / frames;
    println!(
        "| {label} | {} | {} | {:.2} | {:.2} | {it} | {:.1} | {:.1} | {:.0} | {:.0} |",
        r.stats.samples,
        r.stats.triangles,
        stage("sample_importance") + stage("load_environment"),
        stage("cluster_kmeans"),
        alive,
        1e3 * per_frame,
        r.stats.shadow_rays.iter().sum::<u64>() as f64 / frames,
        dibl_ecs::systems::output::peak_memory_bytes().unwrap_or(0) as f64 / (1 << 20) as f64,
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// One row of the long-sequence table: `scenes/sun-sky-long.ron` at `frames` frames, k
/// scaled to keep its k per frame, played whole by the binary in a process of its own.
fn long_row(frames: u32) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenes/sun-sky-long.ron")).unwrap();
    let k = (512.0 * frames as f64 / 48.0).round() as u32;
    let text = text.replace("frames: 10000,", &format!("frames: {frames},")).replace("k: 106667,", &format!("k: {k},"));
    let dir = std::env::temp_dir().join(format!("dibl-bench-long-{frames}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // Beside the bundled scene, so its asset paths resolve.
    let scene = root.join(format!("scenes/.bench-long-{frames}.ron"));
    std::fs::write(&scene, text).unwrap();
    let t0 = std::time::Instant::now();
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_dibl-ecs"))
        .args(["play", scene.to_str().unwrap(), "--out", dir.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    let _ = std::fs::remove_file(&scene);
    assert!(status.success(), "play of {frames} frames failed");
    let wall = t0.elapsed().as_secs_f64();
    let run: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap();
    let stage = |n: &str| {
        run["timings"]["preprocess"].as_array().unwrap().iter().filter(|e| e[0] == n).map(|e| e[1].as_f64().unwrap()).sum::<f64>()
    };
    let km = &run["reports"]["cluster_kmeans"];
    let roles = &run["timings"]["roles"];
    let per_frame: f64 = run["timings"]["per_frame"]
        .as_object()
        .unwrap()
        .iter()
        .filter(|(name, _)| matches!(roles[name.as_str()].as_str(), Some("activation" | "visibility" | "shader")))
        .map(|(_, v)| v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).sum::<f64>())
        .sum::<f64>()
        / frames as f64;
    let alive = run["stats"]["lights_active"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).sum::<f64>() / frames as f64;
    println!(
        "| {frames} | {k} | {} | {:.1} | {:.1} | {} / {} / {} | {:.1} | {:.1} | {:.0} | {:.0} |",
        run["stats"]["samples"],
        stage("sample_importance") + stage("load_environment"),
        stage("cluster_kmeans"),
        km["windows_converged"],
        km["windows_cycle"],
        km["windows_capped"],
        alive,
        1e3 * per_frame,
        run["peak_memory_bytes"].as_f64().unwrap_or(0.0) / (1 << 20) as f64,
        wall,
    );
    let _ = std::fs::remove_dir_all(&dir);
}

fn main() {
    let long_only = std::env::args().any(|a| a == "long");
    if !long_only {
        short_table();
    }
    println!();
    println!("| frames | k | samples | VEM + sampling s | clustering s (all windows) | windows converged / cycle / capped | lights alive/frame | render ms/frame (reuse) | peak MiB (whole play) | play s |");
    println!("|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|");
    for n in [100, 1000, 10_000] {
        long_row(n);
    }
}

fn short_table() {
    println!("| varied | samples | triangles | VEM + sampling s | clustering s | iterations | lights alive/frame | shading ms/frame | shadow rays/frame | peak MiB so far |");
    println!("|---|---:|---:|---:|---:|---|---:|---:|---:|---:|");
    for n in [10, 100, 1000] {
        let mut s = base();
        set_frames(&mut s, n);
        row(&format!("frames {n}"), s);
    }
    for n in [256, 1024, 4096] {
        let mut s = base();
        set_samples(&mut s, n);
        row(&format!("samples/frame {n}"), s);
    }
    for n in [64, 512, 2048] {
        let mut s = base();
        set_k(&mut s, n);
        row(&format!("k {n}"), s);
    }
    for n in [128, 256, 512] {
        let mut s = base();
        s.camera.width = n;
        s.camera.height = n;
        row(&format!("resolution {n}²"), s);
    }
    for segments in [16, 256, 1024] {
        // The church plus a tessellated sphere: 16 → ~250, 256 → ~65 k, 1024 → ~1 M triangles.
        let mut s = base();
        s.geometry.push(GeometryConfig::Sphere { center: [-7.0, 1.5, 3.0], radius: 1.5, albedo: [0.6, 0.6, 0.6], segments, motion: None });
        row(&format!("sphere segments {segments}"), s);
    }
}
