//! Playback benchmark: `scenes/paper.ron` at 512×512 with every light's shadow mask traced
//! up front (`Tiles(masks: UpFront)`), so that a frame is only the sum over its live lights
//! and the tone map. For span-average, per-frame-radiance and exact-energy lights (k-means,
//! k chosen for about 200 lights alive per frame), and for tracked lights (which trace the
//! lights that moved in each frame), on 2 threads: frames/s, ms/frame of the sum
//! (activation, mask look-up, shading with environment look-ups for misses) and of the tone
//! map (exposure, tone map, sRGB to 8 bits), the masks' memory and the up-front trace
//! time. Medians of `--runs` runs (3 by default). Ends with one line per radiance mode:
//! `playback 512x512 200 lights <mode>: <X> frames/s`.
//!
//! `cargo bench --bench playback` (add `-- --runs 5` for more runs, `-- --threads 1`).

use dibl_ecs::app::{play, PlayOptions, Played};
use dibl_ecs::color::srgb8_image;
use dibl_ecs::scene::{Overrides, Scene};
use dibl_ecs::schedule::Role;
use dibl_ecs::systems::clustering::{ClustererConfig, RadianceMode, Track};
use dibl_ecs::systems::shading::{Masks, ShadingConfig, Tiles};
use rayon::prelude::*;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// k-means lights per 48 frames for about 200 alive per frame on this VEM at 512×512: chosen
/// by measurement, not tuned for speed (k = 1440 gave 135 alive per frame; lights alive grow
/// about linearly with k; the table's `lights alive/frame` column shows what this k gives).
const K: u32 = 2130;

fn scene(radiance: RadianceMode, track: Option<Track>) -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.ron");
    let mut s = Scene::load(&path).expect("scenes/paper.ron");
    s.camera.width = 512;
    s.camera.height = 512;
    // No files: the frames stay in memory (what a player shows).
    s.output.formats.clear();
    let Some(ClustererConfig::KMeans(mut km)) = s.schedule.clusterer_config.clone() else { panic!("paper.ron clusters with KMeans") };
    km.k = K;
    km.radiance = radiance;
    km.track = track;
    s.schedule.clusterer_config = Some(ClustererConfig::KMeans(km));
    s.schedule.shading = ShadingConfig::Tiles(Tiles { masks: Masks::UpFront, ..Tiles::default() });
    s
}

struct Row {
    fps: f64,
    sum_ms: f64,
    tone_ms: f64,
    alive: f64,
    rays_per_frame: f64,
    mask_mib: f64,
    masks: u64,
    trace_s: f64,
}

fn run(threads: usize, scene: Scene, out: &std::path::Path) -> Row {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let scene = scene.resolve(&Overrides::default()).unwrap();
    let (exposure, tone_map) = (scene.output.exposure, scene.output.tone_map);
    let p: Played =
        pool.install(|| play(scene, &PlayOptions { out: Some(out.to_path_buf()), replace: true, ..Default::default() })).unwrap();
    let r = &p.resources;
    let frames = r.stats.lights_active.len() as f64;
    let sum_s: f64 = r.timings.frame_seconds(Role::is_method_cost).iter().sum::<f64>() / frames;
    // The tone map of a frame, timed on the last frame (the same work for every frame).
    let reps = 20;
    let t0 = Instant::now();
    let mut bytes = 0usize;
    for _ in 0..reps {
        // In parallel over rows of pixels, as a player would (the same bytes as one call).
        bytes += pool
            .install(|| r.framebuffer.par_chunks(4096).map(|c| srgb8_image(c, exposure, tone_map)).collect::<Vec<Vec<u8>>>().concat())
            .len();
    }
    assert!(bytes > 0);
    let tone_s = t0.elapsed().as_secs_f64() / reps as f64;
    let tm = &r.reports["trace_masks"];
    Row {
        fps: 1.0 / (sum_s + tone_s),
        sum_ms: 1e3 * sum_s,
        tone_ms: 1e3 * tone_s,
        alive: r.stats.lights_active.iter().map(|&x| x as f64).sum::<f64>() / frames,
        rays_per_frame: r.stats.shadow_rays.iter().sum::<u64>() as f64 / frames,
        mask_mib: tm["mask_bytes"].as_f64().unwrap_or(0.0) / (1 << 20) as f64,
        masks: tm["masks"].as_u64().unwrap_or(0),
        trace_s: tm["seconds"].as_f64().unwrap_or(0.0),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).and_then(|s| s.parse().ok());
    let runs: usize = arg("--runs").unwrap_or(3);
    let threads: usize = arg("--threads").unwrap_or(2);
    let out = std::env::temp_dir().join("dibl-bench-playback");
    println!("scene: scenes/paper.ron at 512×512, 48 frames, k-means k = {K}, masks traced up front; {threads} threads, {runs} runs per row, medians\n");
    println!("| lights | frames/s | ms/frame sum | ms/frame tone map | lights alive/frame | shadow rays/frame | masks | mask MiB | up-front trace s |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    let modes = [
        ("span-average", RadianceMode::SpanAverage, None),
        ("per-frame-radiance", RadianceMode::PerFrame, None),
        ("exact-energy", RadianceMode::Exact, None),
        ("tracked (per-frame radiance, retrace 0.5°)", RadianceMode::PerFrame, Some(Track { retrace_degrees: 0.5, co_moving: false })),
    ];
    let mut last = Vec::new();
    for (name, radiance, track) in modes {
        let rows: Vec<Row> = (0..runs).map(|_| run(threads, scene(radiance, track), &out)).collect();
        let m = |g: &dyn Fn(&Row) -> f64| median(rows.iter().map(g).collect());
        let fps = m(&|r| r.fps);
        println!(
            "| {name} | {fps:.1} | {:.2} | {:.2} | {:.1} | {:.0} | {} | {:.1} | {:.2} |",
            m(&|r| r.sum_ms),
            m(&|r| r.tone_ms),
            m(&|r| r.alive),
            m(&|r| r.rays_per_frame),
            rows[0].masks,
            m(&|r| r.mask_mib),
            m(&|r| r.trace_s)
        );
        last.push((name, fps, m(&|r| r.alive)));
    }
    println!();
    for (name, fps, alive) in last {
        let name = name.split(' ').next().unwrap_or(name);
        println!("playback 512x512 {:.0} lights {name}: {fps:.1} frames/s", alive.round());
    }
    let _ = std::fs::remove_dir_all(&out);
}
