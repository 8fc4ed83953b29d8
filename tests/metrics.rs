//! Metrics and ground truth: E(t), RMSE and relMSE on hand-computed arrays; the reference
//! converges as 1/√M with independent points, faster with MIS and Sobol sets, knows its own
//! noise either way, and stops at a noise target; MIS and plain sampling agree; per-frame
//! importance sampling is unbiased against the reference.

use crate::common::{run, scene_in, temp_dir, world_for};
use dibl_ecs::color::ToneMap;
use dibl_ecs::envmap::source::load_frame;
use dibl_ecs::envmap::{Distribution2D, EnvMap};
use dibl_ecs::resources::{ActiveLights, PrimaryHit, Resources};
use dibl_ecs::systems::geometry::LoadGeometry;
use dibl_ecs::systems::metrics::{brightness, inconsistency, inconsistency_series, intensity, rel_mse, rmse, Intensity, REL_MSE_EPSILON};
use dibl_ecs::systems::sampling::{draw_frame, Draw, XiPattern};
use dibl_ecs::systems::shading::{self, render_reference, PixelPoints, Reference, ReferenceImage, ReferenceParams};
use glam::Vec3;

#[test]
fn inconsistency_matches_hand_computed_values() {
    // Pixel 0: w = |1 − 1| + 1 = 1, ΔX = −1, ΔX̂ = 0 → 1. Pixel 1: w = |2 − 1| + 1 = 2,
    // ΔX = 0, ΔX̂ = −2 → 4. E = (1 + 4) / 2.
    assert_eq!(inconsistency(&[1.0, 2.0], &[2.0, 2.0], &[1.0, 1.0], &[1.0, 3.0]), 2.5);
    // w = 1.25, ΔX = 0.25, ΔX̂ = −0.25 → 1.25 · 0.5.
    assert_eq!(inconsistency(&[0.5], &[0.25], &[0.25], &[0.5]), 0.625);
    // F frames give F − 1 values, pair t being (t, t+1).
    let x = vec![vec![0.0f32], vec![1.0], vec![1.0]];
    let r = vec![vec![0.0f32], vec![0.0], vec![0.0]];
    assert_eq!(inconsistency_series(&x, &r), vec![1.0, 0.0]);
    assert_eq!(rmse(&[1.0, 3.0], &[1.0, 1.0]), 2f64.sqrt());
    let expect = (4.0 / (1.0 + REL_MSE_EPSILON)) / 2.0;
    assert!((rel_mse(&[1.0, 3.0], &[1.0, 1.0], REL_MSE_EPSILON) - expect).abs() < 1e-15);
    // Brightness over the masked pixels only.
    assert_eq!(brightness(&[2.0, 9.0], &[1.0, 1.0], Some(&[true, false])), 2.0);
    assert_eq!(brightness(&[2.0, 4.0], &[1.0, 2.0], None), 2.0);
}

#[test]
fn a_render_equal_to_the_reference_scores_zero_and_a_constant_bias_has_no_flicker() {
    let r: Vec<Vec<f32>> = (0..4).map(|t| (0..10).map(|i| ((i * 7 + t * 3) % 5) as f32 * 0.2).collect()).collect();
    assert!(inconsistency_series(&r, &r).iter().all(|&e| e == 0.0));
    assert!(r.iter().all(|f| rmse(f, f) == 0.0 && rel_mse(f, f, REL_MSE_EPSILON) == 0.0));
    // E(t) sees only changes over time: an image off by a constant is biased (RMSE > 0)
    // but steady (E = 0). This is why the report also shows RMSE and brightness.
    let biased: Vec<Vec<f32>> = r.iter().map(|f| f.iter().map(|x| x + 0.1).collect()).collect();
    assert!(inconsistency_series(&biased, &r).iter().all(|&e| e.abs() < 1e-7));
    assert!(rmse(&biased[0], &r[0]) > 0.09);
}

#[test]
fn intensities_are_exposed_luminance_and_display_luminance() {
    let img = [Vec3::new(1.0, 1.0, 1.0), Vec3::new(1e6, 0.0, 0.0)];
    let lin = intensity(&img, Intensity::Linear, -1.0, ToneMap::Aces);
    assert!((lin[0] - 0.5).abs() < 1e-6 && (lin[1] - 0.5 * 0.2126e6).abs() < 1.0);
    let disp = intensity(&img, Intensity::Display, -1.0, ToneMap::Aces);
    assert!(disp.iter().all(|&d| (0.0..=1.0).contains(&d)));
    assert!((disp[1] - 0.2126).abs() < 1e-4, "a saturated red pixel has the display luminance of red");
}

const SUN_SKY: &str = "SunSky(width: 64, height: 32, frames: 2, sun_path: [(60.0, 35.0)], sun_to_sky: 1000.0)";

/// A `width`² sphere on a plane under a sun-and-sky: the G-buffer, BVH and frame 0.
fn setup(width: u32, name: &str) -> (Resources, EnvMap, Distribution2D) {
    setup_in(width, name, SUN_SKY)
}

/// [`setup`] under the environment source `environment`.
fn setup_in(width: u32, name: &str, environment: &str) -> (Resources, EnvMap, Distribution2D) {
    let text = format!(
        r#"Scene(name: "conv",
        camera: (eye: (0.0, 2.0, 6.0), target: (0.0, 0.6, 0.0), fov_y: 36.0, width: {width}, height: {width}),
        geometry: [
            Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
            Sphere(center: (0.0, 1.0, 0.0), radius: 1.0, albedo: (0.7, 0.6, 0.5), segments: 24),
        ],
        environment: {environment},
        schedule: (sampler: Importance(samples: 1), clusterer: PerFrame))"#
    );
    let dir = temp_dir(&format!("metrics-{name}"));
    let scene = scene_in(&text, &dir);
    let env = load_frame(&scene.environment, &scene.input, &scene.assets, 0).unwrap().0;
    let (mut world, mut res) = world_for(scene, &dir.join("out"));
    run(&mut world, &mut res, &mut [&mut LoadGeometry, &mut shading::BuildBvh, &mut shading::TracePrimary]);
    let dist = Distribution2D::new(&env);
    (res, env, dist)
}

fn reference_with(res: &Resources, env: &EnvMap, dist: &Distribution2D, config: Reference, seed: u64) -> ReferenceImage {
    let p = ReferenceParams { config, seed };
    render_reference(res.gbuffer.as_ref().unwrap(), env, dist, res.accel.as_ref(), &p, 0).expect("reference")
}

fn reference(res: &Resources, env: &EnvMap, dist: &Distribution2D, spp: u32, mis: bool, seed: u64) -> ReferenceImage {
    reference_with(res, env, dist, Reference { spp, mis, ..Reference::default() }, seed)
}

fn independent(spp: u32) -> Reference {
    Reference { spp, mis: false, points: PixelPoints::Independent, ..Reference::default() }
}

/// Per pixel, the mean luminance of `seeds` independent renders and its standard error.
fn over_seeds(res: &Resources, env: &EnvMap, dist: &Distribution2D, config: Reference, seeds: u64, base: u64) -> (Vec<f64>, Vec<f64>) {
    let runs: Vec<Vec<f32>> = (0..seeds).map(|s| lum(&reference_with(res, env, dist, config, base + s).mean)).collect();
    let n = runs[0].len();
    let k = seeds as f64;
    let mean: Vec<f64> = (0..n).map(|i| runs.iter().map(|r| r[i] as f64).sum::<f64>() / k).collect();
    let se = (0..n).map(|i| (runs.iter().map(|r| (r[i] as f64 - mean[i]).powi(2)).sum::<f64>() / (k - 1.0) / k).sqrt()).collect();
    (mean, se)
}

fn lum(img: &[Vec3]) -> Vec<f32> {
    intensity(img, Intensity::Linear, 0.0, ToneMap::Clamp)
}

#[test]
fn reference_error_shrinks_as_expected_and_its_noise_estimate_is_honest() {
    let (res, env, dist) = setup(16, "sqrt-m");
    let m = 32u32;
    let truth_img = reference_with(&res, &env, &dist, Reference { spp: 16384, ..Reference::default() }, 999);
    let truth = lum(&truth_img.mean);
    let zero = vec![0.0; truth.len()];
    // The truth's own MSE (its half difference), taken off the measured MSEs below.
    let truth_mse = rmse(&lum(&truth_img.half_diff), &zero).powi(2);
    let seeds = 16;
    let mut own = Vec::new();
    for config in [independent(m), independent(4 * m), Reference { spp: m, ..Reference::default() }] {
        let (mut mse, mut half) = (0.0f64, 0.0f64);
        for seed in 0..seeds {
            let img = reference_with(&res, &env, &dist, config, seed);
            assert_eq!(img.spp, m.max(config.spp));
            mse += rmse(&lum(&img.mean), &truth).powi(2) / seeds as f64;
            half += rmse(&lum(&img.half_diff), &zero).powi(2) / seeds as f64;
        }
        let actual = mse - truth_mse;
        // The estimate from the two independently scrambled halves is honest, for
        // independent points and for stratified ones alike.
        let r = (half / actual).sqrt();
        assert!((r - 1.0).abs() < 0.12, "{config:?}: estimated RMSE / actual = {r}");
        own.push(actual);
    }
    // Independent points: MSE ∝ 1/M.
    let ratio = (own[0] / own[1]).sqrt();
    assert!((ratio / 2.0 - 1.0).abs() < 0.1, "RMSE(M)/RMSE(4M) = {ratio}, expected 2");
    // The default (MIS, Sobol) is well below independent light sampling at the same M.
    assert!(own[2] < own[0] / 2.0, "MSE of the default {} against independent light sampling {}", own[2], own[0]);
}

#[test]
fn a_noise_target_stops_when_reached_and_reports_where() {
    let (res, env, dist) = setup(16, "noise-target");
    let capped = reference_with(&res, &env, &dist, Reference { spp: 64, noise: Some(1e-9), ..Reference::default() }, 3);
    assert_eq!(capped.spp, 64, "an unreachable target stops at the cap");
    let coarse = reference_with(&res, &env, &dist, Reference { spp: 1 << 14, noise: Some(0.05), ..Reference::default() }, 3);
    let fine = reference_with(&res, &env, &dist, Reference { spp: 1 << 14, noise: Some(0.005), ..Reference::default() }, 3);
    assert!(coarse.noise <= 0.05 && fine.noise <= 0.005, "{} {}", coarse.noise, fine.noise);
    assert!(coarse.spp < fine.spp && fine.spp < 1 << 14, "{} {}", coarse.spp, fine.spp);
    // Doubling from 16: the sample count before the last was not enough.
    let before = reference_with(&res, &env, &dist, Reference { spp: fine.spp / 2, ..Reference::default() }, 3);
    assert!(before.noise > 0.005, "{} spp already reached {}", fine.spp / 2, before.noise);
    // The rounds add up to the same estimate as one pass of the final count (up to the
    // order of f64 sums).
    let once = reference_with(&res, &env, &dist, Reference { spp: fine.spp, ..Reference::default() }, 3);
    let worst = fine.mean.iter().zip(&once.mean).map(|(a, b)| (*a - *b).abs().max_element()).fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "progressive and one-pass estimates differ by {worst}");
}

#[test]
fn mis_and_light_sampling_agree_and_threads_do_not_matter() {
    let (res, env, dist) = setup(12, "mis");
    let (a, sa) = over_seeds(&res, &env, &dist, independent(512), 24, 100);
    let (b, sb) = over_seeds(&res, &env, &dist, Reference { spp: 512, ..Reference::default() }, 24, 200);
    let mut worst = 0.0f64;
    for i in 0..a.len() {
        let s = (sa[i].powi(2) + sb[i].powi(2)).sqrt();
        if s > 0.0 {
            worst = worst.max((a[i] - b[i]).abs() / s);
        } else {
            assert_eq!(a[i], b[i], "pixel {i} without noise differs");
        }
    }
    // 144 pixels, t with 46 dof: |t| < 5 has a false alarm rate of about 0.1 %.
    assert!(worst < 5.0, "largest |t| between MIS and light sampling: {worst}");
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| reference(&res, &env, &dist, 64, true, 3));
    assert_eq!(one, reference(&res, &env, &dist, 64, true, 3), "the image depends on the thread count");
}

#[test]
fn a_bilinear_turned_map_agrees_under_mis_and_light_sampling() {
    // Light sampling weighs `sample_radiance / pdf` of drawn directions; MIS adds cosine
    // directions weighed by `lookup(d)` and `pdf(d)`. They agree only if lookup, the
    // sample's radiance and the pdf describe one bilinear function and its density.
    let sky = SUN_SKY.replace("sun_to_sky: 1000.0", "sun_to_sky: 1000.0, interpolation: Bilinear, rotation_y: 17.0");
    let (res, env, dist) = setup_in(12, "mis-bilinear", &sky);
    assert_eq!(env.interpolation, dibl_ecs::envmap::Interpolation::Bilinear);
    assert!(matches!(dist, Distribution2D::Bilinear(_)));
    let (a, sa) = over_seeds(&res, &env, &dist, independent(512), 24, 40);
    let (b, sb) = over_seeds(&res, &env, &dist, Reference { spp: 512, ..Reference::default() }, 24, 100);
    let mut worst = 0.0f64;
    for i in 0..a.len() {
        let s = (sa[i].powi(2) + sb[i].powi(2)).sqrt();
        if s > 0.0 {
            worst = worst.max((a[i] - b[i]).abs() / s);
        }
    }
    // 144 pixels, t with 46 dof: |t| < 5 has a false alarm rate of about 0.1 %.
    assert!(worst < 5.0, "largest |t| between MIS and light sampling on a bilinear map: {worst}");
}

#[test]
fn per_frame_importance_sampling_is_unbiased() {
    // Mean of many seeds of shade_tiles with N importance-sampled lights against a 16k-spp
    // reference: a z-test per pixel (Bonferroni over 64 pixels) and on the image mean.
    let (mut res, env, dist) = setup(8, "unbiased");
    let (n, seeds) = (16u32, 1024u64);
    let (ref_mean_px, ref_se) = over_seeds(&res, &env, &dist, Reference { spp: 4096, ..Reference::default() }, 4, 7);
    let ref_lum: Vec<f32> = ref_mean_px.iter().map(|&x| x as f32).collect();
    let gb = res.gbuffer.take().unwrap();
    let hits: Vec<usize> = (0..gb.pixels.len()).filter(|&i| matches!(gb.pixels[i], PrimaryHit::Hit { .. })).collect();
    assert!(hits.len() > 40);
    let (mut sum, mut sq) = (vec![0.0f64; ref_lum.len()], vec![0.0f64; ref_lum.len()]);
    let mut img_means = Vec::new();
    let mut out = vec![Vec3::ZERO; ref_lum.len()];
    for seed in 0..seeds {
        let samples = draw_frame(&env, &dist, 0, &Draw { samples: n, xi: XiPattern::Independent, same_every_frame: false }, seed);
        let lights = ActiveLights {
            ids: samples.iter().map(|s| s.id).collect(),
            dirs: samples.iter().map(|s| s.dir.into()).collect(),
            radiance: samples.iter().map(|s| s.weight).collect(),
            ..Default::default()
        };
        shading::shade_frame(&gb, &env, &lights, res.accel.as_ref(), 8, 8, 4, &mut out);
        let l = lum(&out);
        for &i in &hits {
            sum[i] += l[i] as f64;
            sq[i] += (l[i] as f64).powi(2);
        }
        img_means.push(hits.iter().map(|&i| l[i] as f64).sum::<f64>() / hits.len() as f64);
    }
    let s = seeds as f64;
    let mut worst = 0.0f64;
    for &i in &hits {
        let mean = sum[i] / s;
        let var = (sq[i] / s - mean * mean).max(0.0) * s / (s - 1.0);
        let se = (var / s + ref_se[i].powi(2)).sqrt();
        worst = worst.max((mean - ref_lum[i] as f64).abs() / se);
    }
    assert!(worst < 4.0, "largest per-pixel |z| = {worst}");
    let ref_mean = hits.iter().map(|&i| ref_lum[i] as f64).sum::<f64>() / hits.len() as f64;
    let z_mean = |scale: f64| {
        let m: Vec<f64> = img_means.iter().map(|x| x * scale).collect();
        let mu = m.iter().sum::<f64>() / s;
        let var = m.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (s - 1.0);
        let ref_se = (hits.iter().map(|&i| ref_se[i].powi(2)).sum::<f64>()).sqrt() / hits.len() as f64;
        (mu - ref_mean) / (var / s + ref_se * ref_se).sqrt()
    };
    assert!(z_mean(1.0).abs() < 3.0, "image mean z = {}", z_mean(1.0));
    // The test has power: a 3 % bias would be caught.
    assert!(z_mean(1.03).abs() > 4.0, "a 3 % bias goes unnoticed (z = {})", z_mean(1.03));
}

#[test]
fn common_random_numbers_repeat_the_noise_and_fresh_ones_do_not() {
    let (res, env, dist) = setup(8, "crn");
    let gb = res.gbuffer.as_ref().unwrap();
    let render = |same: bool, t: u32| {
        let p = ReferenceParams { config: Reference { spp: 16, same_every_frame: same, ..Reference::default() }, seed: 1 };
        render_reference(gb, &env, &dist, res.accel.as_ref(), &p, t).expect("reference").mean
    };
    assert_eq!(render(true, 0), render(true, 5), "same_every_frame: the same map gives the same image in any frame");
    assert_ne!(render(false, 0), render(false, 5));
}
