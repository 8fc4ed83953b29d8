//! Scaling benchmark: how preprocess time, frame time and peak memory grow with the number
//! of frames, samples per frame, k, resolution and triangle count, on the built-in sun-sky
//! scene with clustering (one parameter varied at a time from 48 frames, 1024 samples/frame,
//! k = 512, 256×256, the church). One run per row (the largest take tens of seconds).
//!
//! `cargo bench --bench scaling` prints a markdown table. Peak memory is the process's
//! VmHWM after the row, so it only grows down the table; the per-row growth is what counts.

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

fn main() {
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
