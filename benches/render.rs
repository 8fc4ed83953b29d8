//! Rendering benchmark of the bundled `sun-sky.ron` (issue 2's performance floors):
//! shadow rays per second, ms per frame of `shade_tiles`, BVH build time, for 1 and 2
//! threads. Prints a markdown table of medians over several runs.
//!
//! `cargo bench --bench render` (add `-- --runs 5` for more runs).

use dibl_ecs::app::{play, PlayOptions};
use dibl_ecs::scene::{Format, Scene};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let runs = args.iter().position(|a| a == "--runs").and_then(|i| args.get(i + 1)).and_then(|s| s.parse().ok()).unwrap_or(3usize);
    let out = std::env::temp_dir().join("dibl-bench-render");
    println!("scene: scenes/sun-sky.ron (built in), {runs} runs per row, medians\n");
    println!("| threads | shade_tiles ms/frame | shadow rays/frame | M shadow rays/s | build_bvh ms | trace_primary ms | triangles |");
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let (mut ms, mut mrays, mut bvh, mut prim) = (vec![], vec![], vec![], vec![]);
        let (mut rays_per_frame, mut tris) = (0.0, 0);
        for _ in 0..runs {
            let mut scene = Scene::embedded().unwrap();
            scene.file.output.formats = vec![Format::Exr]; // keep PNG/GIF encoding out of the loop
            let p = pool.install(|| play(scene, &PlayOptions { out: Some(out.clone()), ..Default::default() })).unwrap();
            let r = &p.resources;
            let shade = r.timings.per_frame_of("shade_tiles");
            let frames = r.stats.shadow_rays.len() as f64;
            let rays: u64 = r.stats.shadow_rays.iter().sum();
            ms.push(1e3 * shade / frames);
            mrays.push(rays as f64 / shade / 1e6);
            rays_per_frame = rays as f64 / frames;
            tris = r.stats.triangles;
            let stage = |n: &str| r.timings.preprocess.iter().find(|(s, _)| s == n).map_or(0.0, |(_, t)| 1e3 * t);
            bvh.push(stage("build_bvh"));
            prim.push(stage("trace_primary"));
        }
        println!(
            "| {threads} | {:.1} | {:.0} | {:.1} | {:.2} | {:.2} | {tris} |",
            median(ms),
            rays_per_frame,
            median(mrays),
            median(bvh),
            median(prim)
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}
