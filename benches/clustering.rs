//! `cargo bench --bench clustering`: k-means on real sun-sky samples at the paper's size
//! (1024 samples/frame, k = 512, α=3 β=3 γ=1), Hamerly-accelerated against brute force, at
//! 10, 100 and 1000 frames. Prints a markdown table; not a test (no assertion but that the
//! two assignment modes agree).
//!
//! Environment: `DIBL_BENCH_FRAMES=10,100` to choose sizes, `DIBL_BENCH_RUNS=3` for runs per
//! cheap size, `DIBL_BENCH_BRUTE_MAX=100` largest frame count brute force is run at,
//! `DIBL_BENCH_MAXIT=300` the iteration cap.

use dibl_ecs::components::Sample;
use dibl_ecs::resources::Resources;
use dibl_ecs::scene::{EnvironmentConfig, Scene};
use dibl_ecs::schedule::System;
use dibl_ecs::systems::clustering::kmeans::{cluster_samples, ClusteringOutput};
use dibl_ecs::systems::clustering::KMeans;
use dibl_ecs::systems::environment::LoadEnvironment;
use dibl_ecs::systems::sampling::{Draw, SamplerConfig, XiPattern};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

const SAMPLES_PER_FRAME: u32 = 1024;
const K: u32 = 512;

/// Real samples: `scenes/sun-sky.ron` with `frames` frames and 1024 samples per frame,
/// through the same systems `play` runs.
fn sun_sky_samples(frames: u32) -> (Vec<Sample>, u32) {
    let mut scene = Scene::load(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/sun-sky.ron"))).expect("scenes/sun-sky.ron loads");
    if let EnvironmentConfig::SunSky { frames: f, .. } = &mut scene.environment {
        *f = frames;
    }
    // Re-derive the frame count from the edited environment.
    let env = scene.environment.clone();
    scene.set_environment(env);
    scene.schedule.sampler_config =
        Some(SamplerConfig::Importance(Draw { samples: SAMPLES_PER_FRAME, xi: XiPattern::Independent, same_every_frame: false }));
    let seed = scene.schedule.seed;
    let sampler = scene.schedule.sampler().clone();
    let mut res = Resources::new(Arc::new(scene), std::env::temp_dir());
    let mut world = hecs::World::new();
    LoadEnvironment { all_frames: true }.run(&mut world, &mut res).expect("environment");
    sampler.build(seed).run(&mut world, &mut res).expect("sampling");
    let samples: Vec<Sample> = world.query::<&Sample>().iter().copied().collect();
    (samples, res.frame_count)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Row {
    frames: u32,
    samples: usize,
    mode: &'static str,
    runs: usize,
    seconds: f64,
    out: ClusteringOutput,
}

/// Cluster with seed 1; `accelerate` = Hamerly's bounds, else brute force.
fn run(samples: &[Sample], frames: u32, accelerate: bool, runs: usize) -> (f64, ClusteringOutput) {
    let max_iterations = env_list("DIBL_BENCH_MAXIT", &[300])[0].max(1);
    let params = KMeans { accelerate, max_iterations, ..KMeans::paper(K) };
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..runs {
        let t0 = Instant::now();
        let out = cluster_samples(samples, frames, &params, 1).expect("clustering");
        times.push(t0.elapsed().as_secs_f64());
        last = Some(out);
    }
    (median(times), last.expect("runs ≥ 1"))
}

fn env_list(name: &str, default: &[u32]) -> Vec<u32> {
    std::env::var(name).ok().map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect()).unwrap_or_else(|| default.to_vec())
}

fn main() {
    let sizes = env_list("DIBL_BENCH_FRAMES", &[10, 100, 1000]);
    let runs = env_list("DIBL_BENCH_RUNS", &[3])[0].max(1) as usize;
    let brute_max = env_list("DIBL_BENCH_BRUTE_MAX", &[100])[0];
    let threads = rayon::current_num_threads();
    let mut rows: Vec<Row> = Vec::new();
    let mut notes: Vec<String> = Vec::new();
    for &frames in &sizes {
        let t0 = Instant::now();
        let (samples, f) = sun_sky_samples(frames);
        eprintln!("{frames} frames: {} samples in {:.1} s", samples.len(), t0.elapsed().as_secs_f64());
        let cheap = frames <= 100;
        let (seconds, fast) = run(&samples, f, true, if cheap { runs } else { 1 });
        eprintln!("  hamerly {seconds:.2} s, {} iterations ({})", fast.result.iterations, fast.result.stop.as_str());
        rows.push(Row { frames, samples: samples.len(), mode: "Hamerly", runs: if cheap { runs } else { 1 }, seconds, out: fast });
        if frames <= brute_max {
            let brute_runs = if frames <= 10 { runs } else { 1 };
            let (seconds, slow) = run(&samples, f, false, brute_runs);
            eprintln!("  brute {seconds:.2} s");
            let fast = &rows.last().expect("pushed").out;
            let same = slow.result.assignment == fast.result.assignment
                && slow.result.iterations == fast.result.iterations
                && slow.lights == fast.lights;
            notes.push(format!("{frames} frames: accelerated and brute-force results identical: {}", if same { "yes" } else { "**NO**" }));
            rows.push(Row { frames, samples: samples.len(), mode: "brute force", runs: brute_runs, seconds, out: slow });
        } else {
            notes.push(format!("{frames} frames: brute force not run (≈ iterations × n × k = {:.2e} distances)", {
                let r = &rows.last().expect("pushed").out.result;
                r.iterations as f64 * r.assignment.len() as f64 * K as f64
            }));
        }
    }
    println!(
        "\nk-means on sun-sky samples: {SAMPLES_PER_FRAME} samples/frame, k = {K}, α=3 β=3 γ=1, Random init, seed 1, {threads} threads\n"
    );
    println!("| frames | samples | assignment | runs | median s | ms / iteration | iterations | stop | changed in last | lights | point–centroid evals | all evals | evals vs brute | time vs brute |");
    println!("|---:|---:|---|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|");
    for (i, r) in rows.iter().enumerate() {
        let res = &r.out.result;
        let brute_evals = res.iterations as f64 * res.assignment.len() as f64 * K as f64;
        let brute = rows.iter().skip(i + 1).find(|b| b.frames == r.frames && b.mode == "brute force");
        let (ratio, speed) = match (r.mode, brute) {
            ("Hamerly", Some(b)) => (
                format!("{:.1}× fewer", b.out.result.total_evals() as f64 / res.total_evals() as f64),
                format!("{:.1}× faster", b.seconds / r.seconds),
            ),
            ("Hamerly", None) => (format!("{:.1}× fewer (vs n·k·iterations)", brute_evals / res.total_evals() as f64), "—".into()),
            _ => ("1×".into(), "1×".into()),
        };
        println!(
            "| {} | {} | {} | {} | {:.2} | {:.1} | {} | {} | {} | {} | {:.3e} | {:.3e} | {} | {} |",
            r.frames,
            r.samples,
            r.mode,
            r.runs,
            r.seconds,
            1e3 * r.seconds / res.iterations.max(1) as f64,
            res.iterations,
            res.stop.as_str(),
            res.changes.last().copied().unwrap_or(0),
            r.out.lights.len(),
            res.distance_evals as f64,
            res.total_evals() as f64,
            ratio,
            speed
        );
    }
    println!();
    for n in notes {
        println!("- {n}");
    }
}
