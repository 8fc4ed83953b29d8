//! Rendering benchmark of the bundled `sun-sky.ron`: shadow rays per second, ms per frame of
//! shading, BVH build time, for 1 and 2 threads, for the per-frame baseline (every light
//! new every frame) and for clustering (persistent lights, shadow masks reused), and the
//! shading cost of 200 active lights at 512×512. Prints markdown tables of medians.
//!
//! `cargo bench --bench render` (add `-- --runs 5` for more runs).

use dibl_ecs::app::{play, PlayOptions, Played};
use dibl_ecs::scene::{Format, Overrides, Scene};
use dibl_ecs::schedule::Role;
use dibl_ecs::systems::clustering::ClustererConfig;
use dibl_ecs::systems::sampling::{Draw, SamplerConfig, XiPattern};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// The built-in scene with only EXR output (keeps PNG/GIF encoding out of the timings).
fn scene(variant: &str) -> Scene {
    let mut s = Scene::embedded().unwrap().with_variant(variant).unwrap();
    s.output.formats = vec![Format::Exr];
    s
}

fn run(threads: usize, scene: Scene, out: &std::path::Path, no_reuse: bool) -> Played {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let scene = scene.resolve(&Overrides { no_reuse, ..Default::default() }).unwrap();
    pool.install(|| play(scene, &PlayOptions { out: Some(out.to_path_buf()), ..Default::default() })).unwrap()
}

/// Seconds of shading over all frames: shade_tiles plus cache_visibility (the systems that
/// trace shadow rays and shade).
fn shading_secs(p: &Played) -> f64 {
    p.resources.timings.frame_seconds(Role::renders).iter().sum()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let runs = args.iter().position(|a| a == "--runs").and_then(|i| args.get(i + 1)).and_then(|s| s.parse().ok()).unwrap_or(3usize);
    let out = std::env::temp_dir().join("dibl-bench-render");
    println!("scene: scenes/sun-sky.ron (built in, 256×256, 48 frames), {runs} runs per row, medians\n");
    println!("| variant | threads | shading ms/frame | shadow rays/frame | M shadow rays/s | lights alive/frame | build_bvh ms | trace_primary ms |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for (variant, no_reuse) in [("per-frame", false), ("default", true), ("default", false)] {
        for threads in [1, 2] {
            let (mut ms, mut mrays, mut bvh, mut prim) = (vec![], vec![], vec![], vec![]);
            let (mut rays_per_frame, mut alive) = (0.0, 0.0);
            for _ in 0..runs {
                let p = run(threads, scene(variant), &out, no_reuse);
                let r = &p.resources;
                let shade = shading_secs(&p);
                let frames = r.stats.shadow_rays.len() as f64;
                let rays: u64 = r.stats.shadow_rays.iter().sum();
                ms.push(1e3 * shade / frames);
                mrays.push(rays as f64 / shade / 1e6);
                rays_per_frame = rays as f64 / frames;
                alive = r.stats.lights_active.iter().map(|&x| x as f64).sum::<f64>() / frames;
                let stage = |n: &str| r.timings.preprocess.iter().find(|(s, _)| s == n).map_or(0.0, |(_, t)| 1e3 * t);
                bvh.push(stage("build_bvh"));
                prim.push(stage("trace_primary"));
            }
            let name = match (variant, no_reuse) {
                ("default", false) => "kmeans, masks reused",
                ("default", true) => "kmeans, --no-reuse",
                _ => "per-frame (72 lights)",
            };
            println!(
                "| {name} | {threads} | {:.1} | {rays_per_frame:.0} | {:.1} | {alive:.1} | {:.2} | {:.2} |",
                median(ms),
                median(mrays),
                median(bvh),
                median(prim)
            );
        }
    }
    // 200 active lights per frame at 512×512: the per-frame baseline with N = 200.
    println!("\n| 200 lights/frame at 512×512 | threads | shading ms/frame | M shadow rays/s |");
    println!("|---|---:|---:|---:|");
    for threads in [1, 2] {
        let (mut ms, mut mrays) = (vec![], vec![]);
        for _ in 0..runs {
            let mut s = scene("per-frame");
            s.camera.width = 512;
            s.camera.height = 512;
            s.schedule.sampler_config =
                Some(SamplerConfig::Importance(Draw { samples: 200, xi: XiPattern::Independent, same_every_frame: false }));
            s.schedule.clusterer_config = Some(ClustererConfig::PerFrame);
            if let dibl_ecs::scene::EnvironmentConfig::SunSky { frames, .. } = &mut s.environment {
                *frames = 8;
            }
            // Re-derive the frame count from the edited environment.
            let env = s.environment.clone();
            s.set_environment(env);
            let p = run(threads, s, &out, false);
            let frames = p.resources.stats.shadow_rays.len() as f64;
            let rays: u64 = p.resources.stats.shadow_rays.iter().sum();
            ms.push(1e3 * shading_secs(&p) / frames);
            mrays.push(rays as f64 / shading_secs(&p) / 1e6);
        }
        println!("| per-frame, 8 frames | {threads} | {:.1} | {:.1} |", median(ms), median(mrays));
    }
    let _ = std::fs::remove_dir_all(&out);
}
