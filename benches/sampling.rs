//! Sampling benchmark: distribution build time per frame and samples per second, on the
//! procedural sky (sun disc 4·10⁵ × the zenith) at 512×256 and 2048×1024, nearest and
//! bilinear, 1 thread.
//!
//! `cargo bench --bench sampling` prints a markdown table of medians over 5 runs.

use dibl_ecs::envmap::sky::{render_sky, SkyParams};
use dibl_ecs::envmap::{Distribution2D, EnvMap, Interpolation};
use dibl_ecs::systems::sampling::{draw_frame, Draw, XiPattern};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let p = SkyParams {
        turbidity: 3.0,
        sun_elevation: 30.0,
        sun_azimuth: 140.0,
        sun_diameter: 0.53,
        sun_to_sky: 4e5,
        scale: 1.0,
        ground_albedo: 0.2,
    };
    println!("| map | interpolation | sky render ms | distribution build ms | ξ pattern | M samples/s |");
    println!("|---|---|---:|---:|---|---:|");
    for ((w, h), interpolation) in
        [(512, 256), (2048, 1024)].into_iter().flat_map(|s| [Interpolation::Nearest, Interpolation::Bilinear].map(move |i| (s, i)))
    {
        let (mut render, mut build) = (vec![], vec![]);
        let mut map = EnvMap::constant(1, 1, glam::Vec3::ZERO);
        for _ in 0..5 {
            let t0 = Instant::now();
            map = EnvMap::new(w, h, render_sky(&p, w, h)).with_interpolation(interpolation);
            render.push(1e3 * t0.elapsed().as_secs_f64());
            let t0 = Instant::now();
            std::hint::black_box(Distribution2D::new(&map));
            build.push(1e3 * t0.elapsed().as_secs_f64());
        }
        let dist = Distribution2D::new(&map);
        for xi in [XiPattern::Independent, XiPattern::Stratified, XiPattern::Halton] {
            let n = 1 << 20;
            let rates = (0..5)
                .map(|_| {
                    let t0 = Instant::now();
                    std::hint::black_box(draw_frame(&map, &dist, 0, &Draw { samples: n, xi, same_every_frame: false }, 1));
                    n as f64 / t0.elapsed().as_secs_f64() / 1e6
                })
                .collect();
            println!(
                "| {w}×{h} | {interpolation:?} | {:.1} | {:.2} | {xi:?} | {:.2} |",
                median(render.clone()),
                median(build.clone()),
                median(rates)
            );
        }
    }
}
