//! Numerical stability on stiff and extreme inputs (the matrix in docs/testing.md). Each case asserts
//! finite output and the property that matters for it.

use crate::common::{scene_in, temp_dir};
use dibl_ecs::app::{play, PlayOptions};
use dibl_ecs::envmap::io::{decode_env, write_exr};
use dibl_ecs::envmap::sky::{render_sky, SkyParams};
use dibl_ecs::envmap::{texel_solid_angle, Distribution2D, EnvMap, PiecewiseConstant2D};
use dibl_ecs::systems::sampling::{draw_frame, Draw, XiPattern};
use glam::{Vec3, Vec3A};
use std::path::Path;

/// `∫ L dω` (luminance) of a map, in f64.
fn integral(map: &EnvMap) -> f64 {
    (0..map.height)
        .map(|j| {
            texel_solid_angle(j, map.width, map.height)
                * (0..map.width).map(|i| dibl_ecs::color::luminance(map.texel(i, j)) as f64).sum::<f64>()
        })
        .sum()
}

/// Draw `n` stratified samples and check every weight is finite, every pdf consistent, and
/// that Σ c estimates ∫ L dω within `tol`.
fn check_sampling(map: &EnvMap, n: u32, tol: f64) {
    let dist = Distribution2D::new(map);
    let samples = draw_frame(map, &dist, 0, &Draw { samples: n, xi: XiPattern::Stratified, same_every_frame: false }, 17);
    assert!(!samples.is_empty());
    let mut sum = 0.0;
    for s in &samples {
        assert!(s.weight.is_finite() && s.weight.min_element() >= 0.0 && (s.dir.length() - 1.0).abs() < 1e-5, "{s:?}");
        assert!(dist.pdf(s.dir).is_finite());
        sum += dibl_ecs::color::luminance(s.weight) as f64;
    }
    let want = integral(map);
    assert!(((sum - want) / want).abs() < tol, "Σc = {sum}, ∫L dω = {want} ({}×{})", map.width, map.height);
}

#[test]
fn sun_1e6_and_1e9_times_the_sky() {
    for ratio in [1e6f32, 1e9] {
        let p = SkyParams {
            turbidity: 3.0,
            sun_elevation: 35.0,
            sun_azimuth: 120.0,
            sun_diameter: 0.53,
            sun_to_sky: ratio,
            scale: 1.0,
            ground_albedo: 0.2,
        };
        for (w, h) in [(64, 32), (512, 256)] {
            let map = EnvMap::new(w, h, render_sky(&p, w, h));
            assert!(map.first_invalid().is_none());
            check_sampling(&map, 20_000, 0.01);
        }
    }
}

#[test]
fn a_single_nonzero_texel_and_energy_at_the_poles() {
    let (w, h) = (16, 8);
    for k in [37, 0, 5, w * h - 1] {
        // 37: an ordinary texel; 0 and 5: the zenith row (sin θ → 0); w·h−1: the nadir row.
        let mut map = EnvMap::constant(w, h, Vec3::ZERO);
        map.texels[k] = Vec3::splat(3.0);
        let dist = Distribution2D::new(&map);
        for s in draw_frame(&map, &dist, 0, &Draw { samples: 2000, xi: XiPattern::Independent, same_every_frame: false }, 1) {
            let (i, j) = dibl_ecs::envmap::texel_of(dibl_ecs::envmap::dir_to_uv(s.dir), w, h);
            assert!((j * w + i).abs_diff(k) <= 1, "sample left texel {k}");
        }
        check_sampling(&map, 20_000, 0.01);
    }
    // All energy in the top row: every direction lies in the polar cap.
    let mut cap = EnvMap::constant(w, h, Vec3::ZERO);
    for i in 0..w {
        cap.texels[i] = Vec3::splat(1.0 + i as f32);
    }
    let dist = Distribution2D::new(&cap);
    for s in draw_frame(&cap, &dist, 0, &Draw { samples: 5000, xi: XiPattern::Halton, same_every_frame: false }, 2) {
        assert!(s.dir.y >= (std::f32::consts::PI / h as f32).cos() - 1e-6);
    }
    check_sampling(&cap, 20_000, 0.01);
}

#[test]
fn tiny_and_very_wide_maps() {
    for (w, h) in [(1, 1), (2, 1), (4, 2), (8192, 16)] {
        let texels = (0..w * h).map(|k| Vec3::splat(1.0 + (k % 7) as f32)).collect();
        check_sampling(&EnvMap::new(w, h, texels), 20_000, 0.01);
    }
}

#[test]
fn xi_at_the_ends_and_on_texel_boundaries() {
    let map = EnvMap::new(8, 4, (0..32).map(|k| Vec3::splat(if k % 3 == 0 { 0.0 } else { k as f32 })).collect());
    let dist = PiecewiseConstant2D::new(&map);
    let one = 1.0 - f64::EPSILON;
    let mut xis = vec![(0.0, 0.0), (one, one), (0.0, one), (one, 0.0)];
    // Every CDF step of the marginal and of each row, exactly and one ulp below.
    for &c in &dist.marginal.cdf {
        for row in &dist.rows {
            for &r in &row.cdf {
                xis.push((r.min(one), c.min(one)));
                xis.push((f64::max(r - f64::EPSILON, 0.0), f64::max(c - f64::EPSILON, 0.0)));
            }
        }
    }
    for xi in xis {
        let s = dist.sample(xi).unwrap();
        assert!(map.texel(s.texel.0, s.texel.1).x > 0.0, "ξ {xi:?} drew a black texel");
        let p = dist.pdf(s.dir);
        assert!(s.pdf.is_finite() && s.pdf > 0.0 && p.is_finite(), "ξ {xi:?}: {} vs {p}", s.pdf);
        // ξ on a CDF step puts the sample exactly on a texel edge; its f32 direction may round
        // into the neighbour, whose pdf `pdf(dir)` then returns (the sample's weight uses its
        // own texel). Within ~1e-7 rad of a pole f32 cannot resolve θ or φ at all. Away from
        // both, the pdfs agree.
        let uv = dibl_ecs::envmap::dir_to_uv(s.dir);
        let (fu, fv) = ((uv.x * 8.0).fract(), (uv.y * 4.0).fract());
        let on_edge = [fu, fv].iter().any(|f| f.min(1.0 - f) < 1e-5);
        if !on_edge && (1.0 - s.dir.y.abs()) > 1e-6 {
            assert!(((s.pdf - p) / p).abs() < 1e-3, "ξ {xi:?}: {} vs {p}", s.pdf);
        }
    }
}

#[test]
fn half_float_maximum_values_load_and_sample() {
    use exr::prelude::{Image, SpecificChannels, WritableImage};
    let dir = temp_dir("half");
    let path = dir.join("half.exr");
    let max = exr::prelude::f16::MAX;
    let channels = SpecificChannels::rgb(|exr::math::Vec2(x, _y): exr::math::Vec2<usize>| {
        if x == 3 {
            (max, max, max)
        } else {
            (exr::prelude::f16::ONE, exr::prelude::f16::ONE, exr::prelude::f16::ONE)
        }
    });
    Image::from_channels((8, 4), channels).write().to_file(&path).unwrap();
    let map = decode_env(&path, &std::fs::read(&path).unwrap(), 1 << 20).unwrap();
    assert_eq!(map.texel(3, 1), Vec3::splat(65504.0));
    check_sampling(&map, 20_000, 0.01);
}

const LIT: &str = r#"Scene(name: "lit",
    camera: (eye: (3.0, 2.5, 5.0), target: (0.0, 0.5, 0.0), fov_y: 45.0, width: 24, height: 18),
    geometry: [
        Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
        Box(min: (-0.5, 0.0, -0.5), max: (0.5, 1.0, 0.5), albedo: (0.8, 0.8, 0.8)),
    ],
    environment: ENV,
    output: (formats: [Exr, Png]),
    schedule: (sampler: Importance(samples: 64), clusterer: PerFrame))"#;

fn frames_of(out: &Path, n: u32) -> Vec<EnvMap> {
    (0..n)
        .map(|t| {
            let p = out.join(format!("frames/{t:04}.exr"));
            decode_env(&p, &std::fs::read(&p).unwrap(), 1 << 24).unwrap()
        })
        .collect()
}

#[test]
fn black_environment_and_a_day_to_night_sequence() {
    let dir = temp_dir("night");
    let s = scene_in(&LIT.replace("ENV", "Constant(radiance: (0.0, 0.0, 0.0), frames: 2)"), &dir);
    let p = play(s, &PlayOptions { out: Some(dir.join("black")), ..Default::default() }).unwrap();
    assert_eq!(p.resources.stats.lights_active, vec![0, 0]);
    for f in frames_of(&dir.join("black"), 2) {
        assert!(f.texels.iter().all(|&c| c == Vec3::ZERO));
    }
    // Frames 0–1 lit, 2–3 black: the night frames have no lights and black pixels.
    for t in 0..4 {
        let c = if t < 2 { Vec3::new(1.0, 0.9, 0.8) } else { Vec3::ZERO };
        write_exr(&dir.join(format!("n_{t:02}.exr")), 8, 4, &vec![c; 32]).unwrap();
    }
    let s = scene_in(&LIT.replace("ENV", r#"Sequence(pattern: "n_##.exr", start: 0, end: 3)"#), &dir);
    let p = play(s, &PlayOptions { out: Some(dir.join("seq")), ..Default::default() }).unwrap();
    assert_eq!(p.resources.stats.lights_active, vec![64, 64, 0, 0]);
    let frames = frames_of(&dir.join("seq"), 4);
    assert!(frames[0].texels.iter().all(|c| c.is_finite() && c.x > 0.0));
    assert!(frames[3].texels.iter().all(|&c| c == Vec3::ZERO));
}

#[test]
fn invalid_texels_are_an_error_or_zeroed_by_policy() {
    let dir = temp_dir("nan");
    let mut texels = vec![Vec3::ONE; 32];
    texels[5] = Vec3::new(f32::NAN, 1.0, 1.0);
    texels[6] = Vec3::new(1.0, f32::INFINITY, 1.0);
    texels[7] = Vec3::new(1.0, 1.0, -2.0);
    // write_exr refuses non-finite values, so write this one with exr directly.
    exr::prelude::write_rgb_file(dir.join("bad.exr"), 8, 4, |x, y| {
        let c = texels[y * 8 + x];
        (c.x, c.y, c.z)
    })
    .unwrap();
    let text = LIT.replace("ENV", r#"Static(path: "bad.exr")"#);
    let e = play(scene_in(&text, &dir), &PlayOptions { out: Some(dir.join("o1")), ..Default::default() }).err().unwrap().to_string();
    assert!(e.contains("bad.exr") && e.contains("texel (5, 0)") && e.contains("invalid_texels"), "{e}");
    let text = text.replace("output: (", "input: (invalid_texels: Zero), output: (");
    let p = play(scene_in(&text, &dir), &PlayOptions { out: Some(dir.join("o2")), ..Default::default() }).unwrap();
    assert_eq!(p.resources.reports["load_environment"]["texels_sanitized"], 3);
    assert!(frames_of(&dir.join("o2"), 1)[0].texels.iter().all(|c| c.is_finite()));
}

#[test]
fn grazing_light_gives_finite_small_values() {
    use crate::common::{run, world_for};
    use dibl_ecs::systems::{environment::LoadEnvironment, geometry::LoadGeometry, shading};
    let dir = temp_dir("grazing");
    let text = LIT.replace("ENV", "Constant(radiance: (0.0, 0.0, 0.0))");
    let (mut world, mut res) = world_for(scene_in(&text, &dir), &dir);
    run(
        &mut world,
        &mut res,
        &mut [&mut LoadEnvironment { all_frames: true }, &mut LoadGeometry, &mut shading::BuildBvh, &mut shading::TracePrimary],
    );
    for (cos, lit) in [(1e-7f32, true), (-1e-7, false)] {
        res.active.clear();
        res.active.ids.push(0);
        res.active.dirs.push(Vec3A::new((1.0 - cos * cos).sqrt(), cos, 0.0));
        res.active.radiance.push(Vec3::ONE);
        shading::ShadingConfig::default().build(0).run(&mut world, &mut res).unwrap();
        assert!(res.framebuffer.iter().all(|c| c.is_finite() && c.x >= 0.0 && c.x < 1.0));
        if !lit {
            // The ground never sees a light from below its horizon; only the box's side does.
            assert!(res.framebuffer.iter().all(|c| c.x <= 0.8 / std::f32::consts::PI + 1e-6));
        }
    }
}

#[test]
fn degenerate_triangles_and_missing_normals() {
    let dir = temp_dir("degenerate");
    // Two good triangles, a zero-area one, a repeated-vertex one; no normals although smooth is asked for.
    std::fs::write(dir.join("m.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nv 1 1 0\nf 1 2 3\nf 2 4 5\nf 1 2 4\nf 3 3 3\n").unwrap();
    let text = LIT
        .replace("Box(min: (-0.5, 0.0, -0.5), max: (0.5, 1.0, 0.5), albedo: (0.8, 0.8, 0.8))", r#"Obj(path: "m.obj", smooth: true)"#)
        .replace("ENV", "Constant(radiance: (1.0, 1.0, 1.0))");
    let p = play(scene_in(&text, &dir), &PlayOptions { out: Some(dir.join("o")), ..Default::default() }).unwrap();
    assert_eq!(p.resources.reports["load_geometry"]["degenerate_dropped"], 2);
    assert_eq!(p.resources.stats.triangles, 2 + 2);
    assert!(frames_of(&dir.join("o"), 1)[0].texels.iter().all(|c| c.is_finite()));
}

#[test]
fn camera_inside_a_closed_box_sees_only_the_dark_inside() {
    let dir = temp_dir("inside");
    let text = r#"Scene(name: "inside",
        camera: (eye: (0.0, 0.0, 0.0), target: (0.0, 0.0, -1.0), fov_y: 120.0, width: 16, height: 16),
        geometry: [ Box(min: (-1.0, -1.0, -1.0), max: (1.0, 1.0, 1.0), albedo: (0.5, 0.5, 0.5)) ],
        environment: Constant(radiance: (1.0, 1.0, 1.0)),
        schedule: (sampler: Importance(samples: 256), clusterer: PerFrame))"#;
    let p = play(scene_in(text, &dir), &PlayOptions { out: Some(dir.join("o")), ..Default::default() }).unwrap();
    assert_eq!(p.resources.gbuffer.as_ref().unwrap().hits, 256);
    // Every light is outside the closed box: every pixel is exactly black (no light leaks).
    let leaks: Vec<(usize, Vec3)> = p.resources.framebuffer.iter().copied().enumerate().filter(|(_, c)| *c != Vec3::ZERO).collect();
    assert!(leaks.is_empty(), "{leaks:?}");
}

#[test]
fn exposure_extremes_and_huge_values_stay_in_range() {
    let dir = temp_dir("exposure");
    for exposure in ["64.0", "-64.0"] {
        let text =
            LIT.replace("ENV", "Constant(radiance: (1e30, 1e30, 1e30))").replace("output: (", &format!("output: (exposure: {exposure}, "));
        let out = dir.join(exposure);
        play(scene_in(&text, &dir), &PlayOptions { out: Some(out.clone()), ..Default::default() }).unwrap();
        let png = image::open(out.join("frames/0000.png")).unwrap().into_rgb8();
        let want = if exposure.starts_with('-') { None } else { Some(255u8) };
        if let Some(v) = want {
            assert!(png.pixels().all(|p| p.0 == [v; 3]), "exposure {exposure}");
        }
        assert!(frames_of(&out, 1)[0].texels.iter().all(|c| c.is_finite()));
    }
    let e = dibl_ecs::scene::Scene::parse(
        &LIT.replace("ENV", "Constant(radiance: (1.0, 1.0, 1.0))").replace("output: (", "output: (exposure: 65.0, "),
        Path::new("x.ron"),
        dibl_ecs::scene::Assets::Dir(".".into()),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("output.exposure"), "{e}");
}

/// Synthetic samples: `per_frame` per frame over `frames` frames, directions on a spiral
/// drifting with time, luminance varying; weights 1.
fn synthetic_samples(frames: u32, per_frame: u32) -> Vec<dibl_ecs::components::Sample> {
    (0..frames * per_frame)
        .map(|id| {
            let (t, k) = (id / per_frame, id % per_frame);
            let phi = k as f32 * 2.4 + t as f32 * 0.01;
            let y = 1.0 - 2.0 * (k as f32 + 0.5) / per_frame as f32;
            let r = (1.0 - y * y).sqrt();
            dibl_ecs::components::Sample {
                id,
                frame: t,
                dir: Vec3::new(r * phi.cos(), y, r * phi.sin()),
                weight: Vec3::splat(1.0 + (id % 5) as f32),
                env_luminance: 1.0 + (id % 7) as f32 * 100.0,
            }
        })
        .collect()
}

#[test]
fn clustering_ten_thousand_frames_and_extreme_weights() {
    use dibl_ecs::systems::clustering::kmeans::cluster_samples;
    use dibl_ecs::systems::clustering::KMeans;
    let check = |samples: &[dibl_ecs::components::Sample], frames: u32, params: &KMeans, seed: u64| {
        let out = cluster_samples(samples, frames, params, seed).unwrap();
        let total: f64 = samples.iter().map(|s| s.weight.x as f64).sum();
        let energy: f64 = out.lights.iter().map(|l| l.light.radiance.x as f64 * l.lifetime.frames() as f64).sum();
        assert!(((energy - total) / total).abs() < 1e-5, "energy {energy} vs {total}");
        for l in &out.lights {
            assert!(l.light.dir.is_finite() && (l.light.dir.length() - 1.0).abs() < 1e-4 && l.light.radiance.is_finite());
            assert!(l.lifetime.start <= l.lifetime.end && l.lifetime.end < frames);
        }
        assert!(out.result.distance_sum.is_finite());
        out
    };
    // 10 000 frames × 2 samples: the time term's 1/F is 1e-4 per frame.
    let long = synthetic_samples(10_000, 2);
    let out = check(&long, 10_000, &KMeans { max_iterations: 50, ..KMeans::paper(64) }, 3);
    assert_eq!(out.lights.len(), 64);
    // Weights of 0 and 10⁶ in every position.
    let short = synthetic_samples(20, 64);
    for (alpha, beta, gamma) in [(1e6, 0.0, 0.0), (0.0, 1e6, 0.0), (0.0, 0.0, 1e6), (1e6, 1e6, 1e6), (1e6, 1.0, 1e-6)] {
        let params = KMeans { alpha, beta, gamma, max_iterations: 100, ..KMeans::paper(32) };
        check(&short, 20, &params, 1);
    }
    // k = 1: one light over the whole sequence carrying all the energy.
    let out = check(&short, 20, &KMeans::paper(1), 1);
    assert_eq!((out.lights.len(), out.lights[0].lifetime.start, out.lights[0].lifetime.end), (1, 0, 19));
}

#[test]
fn cycle_detection_triggers_on_identical_samples() {
    // Identical samples: every sample ties to cluster 0, the empty clusters are re-seeded
    // with one sample each, whose centroid then equals the others' to rounding, and the
    // assignment alternates between two states. The detector must stop it as a 2-cycle
    // (not run to max_iterations), with finite lights carrying all the energy.
    use dibl_ecs::systems::clustering::kmeans::{cluster_samples, StopReason};
    use dibl_ecs::systems::clustering::KMeans;
    let s = dibl_ecs::components::Sample { id: 0, frame: 2, dir: Vec3::new(0.0, 0.6, 0.8), weight: Vec3::splat(0.5), env_luminance: 4.0 };
    let samples: Vec<_> = (0..50).map(|id| dibl_ecs::components::Sample { id, ..s }).collect();
    for k in [2, 5] {
        let out = cluster_samples(&samples, 10, &KMeans::paper(k), 1).unwrap();
        assert!(matches!(out.result.stop, StopReason::Cycle { period: 2, .. }), "{:?}", out.result.stop);
        assert!(out.result.iterations < 10);
        let energy: f32 = out.lights.iter().map(|l| l.light.radiance.x * l.lifetime.frames() as f32).sum();
        assert!((energy - 25.0).abs() < 1e-4 && out.lights.iter().all(|l| l.light.dir.is_finite()));
    }
}
