//! Integration tests of the clustering family: `cluster_kmeans` run through the `System`
//! trait on hand-built worlds and on real sun-sky samples, plus its metric and iteration
//! exposed for direct checks.

use dibl_ecs::components::{Cluster, ClusterId, Lifetime, Light, RadianceTrack, Sample};
use dibl_ecs::resources::Resources;
use dibl_ecs::rng::{stream, uniform_f64};
use dibl_ecs::scene::{Assets, EnvironmentConfig, Scene};
use dibl_ecs::schedule::{params_line, System};
use dibl_ecs::systems::activation::ActivateLights;
use dibl_ecs::systems::clustering::kmeans::{
    angle_term, cluster_samples, fingerprint, kmeans, points, CycleDetector, LuminanceNorm, StopReason,
};
use dibl_ecs::systems::clustering::{self, ClustererConfig, KMeans, KMeansInit, LuminanceScale, Metric, RadianceMode};
use dibl_ecs::systems::environment::LoadEnvironment;
use dibl_ecs::systems::sampling::{Draw, SamplerConfig, XiPattern};
use glam::{DVec3, Vec3};
use hecs::World;
use std::path::Path;
use std::sync::Arc;

// ---------------------------------------------------------------------------------------
// Helpers

fn scene_text(frames: u32, clusterer: &str) -> String {
    format!(
        r#"Scene(
    name: "kmeans-test",
    camera: (eye: (0, 1, 5), target: (0, 1, 0), fov_y: 40, width: 8, height: 8),
    geometry: [ Sphere(center: (0, 1, 0), radius: 1, albedo: (0.5, 0.5, 0.5)) ],
    environment: Constant(radiance: (1, 1, 1), frames: {frames}),
    schedule: (seed: 5, sampler: Importance(samples: 16), clusterer: {clusterer}),
)"#
    )
}

fn resources(frames: u32) -> Resources {
    let scene = Scene::parse(&scene_text(frames, "PerFrame"), Path::new("test.ron"), Assets::Dir(".".into())).expect("test scene parses");
    Resources::new(Arc::new(scene), std::env::temp_dir().join("dibl-kmeans-test"))
}

/// Uniform on the sphere from two uniforms.
fn sphere_dir(u: f64, v: f64) -> Vec3 {
    let z = 1.0 - 2.0 * u;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = std::f64::consts::TAU * v;
    DVec3::new(r * phi.cos(), r * phi.sin(), z).as_vec3()
}

/// `n` random samples over `frames` frames, ids 0..n in frame order, luminance spanning ~e⁶.
fn random_samples(n: u32, frames: u32, seed: u64) -> Vec<Sample> {
    let mut rng = stream([0x7e57, seed, 0, 0]);
    (0..n)
        .map(|i| {
            let dir = sphere_dir(uniform_f64(&mut rng), uniform_f64(&mut rng));
            let lum = (6.0 * uniform_f64(&mut rng)).exp() as f32;
            let w = Vec3::new(0.5 + uniform_f64(&mut rng) as f32, 1.0, 0.5 + uniform_f64(&mut rng) as f32) * lum * 0.01;
            Sample { id: i, frame: i * frames / n, dir, weight: w, env_luminance: lum }
        })
        .collect()
}

/// A world holding `samples`, spawned in reverse id order (hecs order must not matter).
fn world_with(samples: &[Sample]) -> World {
    let mut world = World::new();
    world.spawn_batch(samples.iter().rev().map(|s| (*s,)));
    world
}

/// The paper's parameters with `k` clusters; the seed is [`SEED`] unless a test sets one.
fn params(k: u32) -> KMeans {
    KMeans::paper(k)
}

/// The schedule seed the tests run with (a `KMeans::seed` overrides it, as in `build`).
const SEED: u64 = 1;

/// The seed `cluster_kmeans` uses for `p`.
fn seed_of(p: &KMeans) -> u64 {
    p.seed.unwrap_or(SEED)
}

/// `p` with the metric weights α, β, γ.
fn weighted(m: Metric, p: KMeans) -> KMeans {
    KMeans { alpha: m.alpha as f32, beta: m.beta as f32, gamma: m.gamma as f32, ..p }
}

/// What `cluster_kmeans` left in the world, sorted by id.
#[derive(Debug, PartialEq)]
struct Made {
    lights: Vec<(Light, Lifetime, Option<RadianceTrack>)>,
    clusters: Vec<Cluster>,
    /// `(sample, cluster id)` by sample id.
    members: Vec<(Sample, u32)>,
}

fn collect(world: &World) -> Made {
    let mut lights: Vec<_> =
        world.query::<(&Light, &Lifetime, Option<&RadianceTrack>)>().iter().map(|(l, t, r)| (*l, *t, r.cloned())).collect();
    lights.sort_by_key(|l| l.0.id);
    let mut clusters: Vec<Cluster> = world.query::<&Cluster>().iter().copied().collect();
    clusters.sort_by_key(|c| c.id);
    let mut members: Vec<(Sample, u32)> = world.query::<(&Sample, &ClusterId)>().iter().map(|(s, c)| (*s, c.0)).collect();
    members.sort_by_key(|m| m.0.id);
    Made { lights, clusters, members }
}

/// Run `cluster_kmeans` with `p` on `samples` in a world whose VEM has `frames` frames.
fn run(samples: &[Sample], frames: u32, p: KMeans) -> (Made, serde_json::Value) {
    let mut world = world_with(samples);
    let mut res = resources(frames);
    let mut sys = clustering::ClusterKMeans { params: p, seed: seed_of(&p) };
    sys.run(&mut world, &mut res).expect("cluster_kmeans runs");
    assert_eq!(res.stats.lights as usize, world.query::<&Light>().iter().count());
    (collect(&world), res.reports["cluster_kmeans"].clone())
}

/// Whether the report says the iteration converged: its assignment stopped changing, or
/// there was nothing to iterate (`k ≥` samples).
fn converged(report: &serde_json::Value) -> bool {
    matches!(report["stop"].as_str(), Some("converged" | "trivial"))
}

fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(1e-30)
}

/// The invariants every run must satisfy, whatever the input.
fn check_invariants(made: &Made, samples: &[Sample], mode: RadianceMode) {
    // Every sample in exactly one cluster (one ClusterId each, present for all).
    assert_eq!(made.members.len(), samples.len(), "every sample has a ClusterId");
    let m = made.lights.len();
    assert_eq!(made.clusters.len(), m);
    for (j, (l, _, _)) in made.lights.iter().enumerate() {
        assert_eq!(l.id as usize, j, "light ids are dense");
        assert_eq!(made.clusters[j].id as usize, j);
    }
    let mut count = vec![0u32; m];
    let mut first = vec![u32::MAX; m];
    let (mut lo, mut hi) = (vec![u32::MAX; m], vec![0u32; m]);
    let mut energy = vec![DVec3::ZERO; m];
    for (s, c) in &made.members {
        let c = *c as usize;
        assert!(c < m, "cluster id {c} out of 0..{m}");
        count[c] += 1;
        first[c] = first[c].min(s.id);
        lo[c] = lo[c].min(s.frame);
        hi[c] = hi[c].max(s.frame);
        energy[c] += s.weight.as_dvec3();
    }
    assert!(first.windows(2).all(|w| w[0] < w[1]), "ids ordered by smallest member sample id");
    let total: DVec3 = samples.iter().map(|s| s.weight.as_dvec3()).sum();
    let mut light_total = DVec3::ZERO;
    for (j, (l, life, track)) in made.lights.iter().enumerate() {
        assert!(count[j] > 0, "no empty light");
        assert_eq!(made.clusters[j].members, count[j]);
        assert_eq!((life.start, life.end), (lo[j], hi[j]), "lifetime = [min, max] member frame");
        assert!(l.dir.is_finite() && (l.dir.length() - 1.0).abs() < 1e-5, "light {j} direction {} not unit", l.dir);
        assert!(l.radiance.is_finite());
        let c = &made.clusters[j];
        assert!(c.dir.is_finite() && c.luminance.is_finite() && c.time.is_finite());
        assert!(c.time >= lo[j] as f32 - 1e-3 && c.time <= hi[j] as f32 + 1e-3, "centroid time inside the lifetime");
        let span = life.frames() as f64;
        light_total += l.radiance.as_dvec3() * span;
        for ch in 0..3 {
            assert!(rel_close(l.radiance.as_dvec3()[ch] * span, energy[j][ch], 1e-6), "Eq. 8 per light");
        }
        match mode {
            RadianceMode::SpanAverage => assert!(track.is_none()),
            RadianceMode::Exact | RadianceMode::Moment => panic!("the exact modes are checked by the clusterer contract"),
            RadianceMode::PerFrame => {
                let track = track.as_ref().expect("PerFrame lights carry a RadianceTrack");
                assert_eq!(track.0.len(), life.frames() as usize);
                assert!(track.0.iter().all(|v| v.is_finite() && v.min_element() >= 0.0));
            }
        }
    }
    for ch in 0..3 {
        assert!(rel_close(light_total[ch], total[ch], 1e-6), "Σ R·span = Σ c: {light_total} vs {total}");
    }
    if mode == RadianceMode::PerFrame {
        // Per light and frame, the track is exactly the sum of that frame's members.
        let mut per = std::collections::BTreeMap::<(u32, u32), DVec3>::new();
        for (s, c) in &made.members {
            *per.entry((*c, s.frame)).or_default() += s.weight.as_dvec3();
        }
        for (l, life, track) in &made.lights {
            for (i, v) in track.as_ref().expect("track").0.iter().enumerate() {
                let want = per.get(&(l.id, life.start + i as u32)).copied().unwrap_or(DVec3::ZERO);
                for ch in 0..3 {
                    assert!(rel_close(v.as_dvec3()[ch], want[ch], 1e-6), "track of light {} frame {}", l.id, life.start + i as u32);
                }
            }
        }
    }
}

/// Samples from `scenes/sun-sky.ron` with `frames` frames and `n` samples/frame, through
/// the same systems `play` runs.
fn sun_sky_samples(frames: u32, n: u32) -> (Vec<Sample>, Resources, World) {
    let mut scene = Scene::load(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/sun-sky.ron"))).expect("sun-sky loads");
    if let EnvironmentConfig::SunSky { frames: f, width, height, .. } = &mut scene.environment {
        *f = frames;
        // Half resolution keeps the test fast; the sun stays a few texels wide.
        (*width, *height) = (256, 128);
    }
    // Re-derive the frame count from the edited environment.
    let env = scene.environment.clone();
    scene.set_environment(env);
    scene.schedule.sampler_config =
        Some(SamplerConfig::Importance(Draw { samples: n, xi: XiPattern::Independent, same_every_frame: false }));
    let sampler = scene.schedule.sampler().clone();
    let mut res = Resources::new(Arc::new(scene), std::env::temp_dir());
    let mut world = World::new();
    LoadEnvironment { all_frames: true }.run(&mut world, &mut res).expect("environment");
    sampler.build(SEED).run(&mut world, &mut res).expect("sampling");
    let samples: Vec<Sample> = world.query::<&Sample>().iter().copied().collect();
    (samples, res, world)
}

// ---------------------------------------------------------------------------------------
// RON

#[test]
fn one_ron_line_switches_to_kmeans_with_defaults() {
    let scene =
        Scene::parse(&scene_text(10, "KMeans(k: 512, alpha: 3.0, beta: 3.0, gamma: 1.0)"), Path::new("t.ron"), Assets::Dir(".".into()))
            .expect("parses");
    let ClustererConfig::KMeans(KMeans {
        k,
        alpha,
        beta,
        gamma,
        max_iterations,
        seed,
        init,
        luminance,
        radiance,
        accelerate,
        track,
        window,
    }) = scene.schedule.clusterer().clone()
    else {
        panic!("not KMeans: {:?}", scene.schedule.clusterer())
    };
    assert_eq!((k, alpha, beta, gamma, max_iterations, seed), (512, 3.0, 3.0, 1.0, 300, None));
    assert_eq!(
        (init, luminance, radiance, accelerate, track, window),
        (KMeansInit::Random, LuminanceScale::Linear, RadianceMode::SpanAverage, true, None, None)
    );
    let sys = scene.schedule.clusterer().build(scene.schedule.seed);
    assert_eq!(sys.name(), "cluster_kmeans");
    let p = params_line(&sys.params());
    for want in [
        "k=512",
        "alpha=3",
        "beta=3",
        "gamma=1",
        "max_iterations=300",
        "seed=5",
        "init=Random",
        "luminance=Linear",
        "radiance=SpanAverage",
        "accelerate=true",
    ] {
        assert!(p.contains(want), "`{want}` missing from `{p}`");
    }

    // Only k is required; every other field can be set, and the seed overrides the schedule's.
    let scene = Scene::parse(
        &scene_text(
            10,
            "KMeans(k: 8, max_iterations: 7, seed: Some(9), init: PlusPlus, luminance: Log, radiance: PerFrame, accelerate: false)",
        ),
        Path::new("t.ron"),
        Assets::Dir(".".into()),
    )
    .expect("parses");
    let p = params_line(&scene.schedule.clusterer().build(scene.schedule.seed).params());
    for want in ["k=8", "max_iterations=7", "seed=9", "init=PlusPlus", "luminance=Log", "radiance=PerFrame", "accelerate=false"] {
        assert!(p.contains(want), "`{want}` missing from `{p}`");
    }
}

#[test]
fn bad_kmeans_parameters_are_rejected_with_their_field() {
    let parse =
        |c: &str| Scene::parse(&scene_text(10, c), Path::new("t.ron"), Assets::Dir(".".into())).map(|_| ()).map_err(|e| e.to_string());
    let e = parse("KMeans(k: 8, gama: 1.0)").expect_err("misspelt field");
    assert!(e.contains("gama") && e.contains(':'), "{e}");
    let e = parse("KMeans(alpha: 1.0)").expect_err("k is required");
    assert!(e.contains('k'), "{e}");
    for (cfg, field) in [
        ("KMeans(k: 0)", "schedule.clusterer.k"),
        ("KMeans(k: 8, alpha: -1.0)", "schedule.clusterer.alpha"),
        ("KMeans(k: 8, gamma: inf)", "schedule.clusterer.gamma"),
        ("KMeans(k: 8, alpha: 0.0, beta: 0.0, gamma: 0.0)", "schedule.clusterer.alpha"),
        ("KMeans(k: 8, max_iterations: 0)", "schedule.clusterer.max_iterations"),
    ] {
        let e = parse(cfg).expect_err(cfg);
        assert!(e.contains(field), "{cfg}: {e}");
    }
}

// ---------------------------------------------------------------------------------------
// Metric

#[test]
fn metric_terms_match_design_and_form_a_metric() {
    let samples = random_samples(300, 10, 3);
    let norm = LuminanceNorm::new(&samples, LuminanceScale::Linear);
    let max = samples.iter().map(|s| s.env_luminance).fold(0.0, f32::max) as f64;
    assert_eq!(norm.max, max);
    let pts = points(&samples, 10, &norm).expect("finite samples");
    let m = Metric { alpha: 3.0, beta: 3.0, gamma: 1.0 };
    let mut rng = stream([0x3e7, 0, 0, 0]);
    let mut pick = || (uniform_f64(&mut rng) * pts.len() as f64) as usize;
    for _ in 0..20_000 {
        let (a, b, c) = (pick(), pick(), pick());
        let (u, v, w) = (&pts[a], &pts[b], &pts[c]);
        let t = m.terms(u, v);
        for x in [t.p, t.l, t.t] {
            assert!((0.0..=1.0).contains(&x), "term {x} outside [0, 1]");
        }
        // The metric as docs/design.md §1 writes it, literally.
        let (su, sv) = (&samples[a], &samples[b]);
        let p = (su.dir.as_dvec3().normalize().dot(sv.dir.as_dvec3().normalize())).clamp(-1.0, 1.0).acos() / std::f64::consts::PI;
        assert!((t.p - p).abs() < 1e-6, "P {} vs acos form {p}", t.p);
        assert!((t.l - (su.env_luminance as f64 - sv.env_luminance as f64).abs() / max).abs() < 1e-12);
        assert!((t.t - (su.frame as f64 - sv.frame as f64).abs() / 10.0).abs() < 1e-15);
        assert_eq!(m.distance(u, v), m.distance(v, u), "symmetric");
        assert_eq!(m.distance(u, u), 0.0);
        assert!((m.distance(u, v) - (3.0 * t.p + 3.0 * t.l + t.t)).abs() < 1e-12);
        assert!(m.distance(u, w) <= m.distance(u, v) + m.distance(v, w) + 1e-12, "triangle inequality");
    }
    // The angle term is accurate where acos is not: tiny and near-π angles.
    let e = DVec3::X;
    let tiny = DVec3::new(1.0, 1e-9, 0.0).normalize();
    assert!((angle_term(e, tiny) * std::f64::consts::PI - 1e-9).abs() < 1e-20);
    assert!((angle_term(e, -tiny) - (1.0 - 1e-9 / std::f64::consts::PI)).abs() < 1e-15);
}

#[test]
fn luminance_and_time_terms_vanish_when_undefined() {
    // max luminance 0 → L = 0 (no 0/0), and one frame → T = 0.
    let mut samples = random_samples(50, 1, 4);
    samples.iter_mut().for_each(|s| s.env_luminance = 0.0);
    for scale in [LuminanceScale::Linear, LuminanceScale::Log] {
        let norm = LuminanceNorm::new(&samples, scale);
        let pts = points(&samples, 1, &norm).expect("finite");
        for u in &pts {
            for v in &pts {
                let t = Metric::PAPER.terms(u, v);
                assert_eq!((t.l, t.t), (0.0, 0.0));
                assert!(t.p.is_finite());
            }
        }
        assert_eq!(norm.luminance(0.5), 0.0);
    }
    // Log mode is monotone, in [0, 1], and its inverse round-trips.
    let samples = random_samples(200, 5, 5);
    let norm = LuminanceNorm::new(&samples, LuminanceScale::Log);
    let mut sorted: Vec<f64> = samples.iter().map(|s| s.env_luminance as f64).collect();
    sorted.sort_by(f64::total_cmp);
    let coords: Vec<f64> = sorted.iter().map(|&l| norm.coord(l)).collect();
    assert!(coords.windows(2).all(|w| w[0] <= w[1]) && coords[0] >= 0.0 && (coords[coords.len() - 1] - 1.0).abs() < 1e-12);
    for &l in &sorted {
        assert!(rel_close(norm.luminance(norm.coord(l)), l, 1e-9));
    }
}

#[test]
fn log_luminance_resolves_the_sky_next_to_the_sun() {
    // On a real sun-sky map the linear term squeezes the whole sky near 0; the log term
    // spreads it over a useful part of [0, 1] while keeping the sun at 1.
    let (samples, _, _) = sun_sky_samples(3, 256);
    let max = samples.iter().map(|s| s.env_luminance).fold(0.0, f32::max) as f64;
    let sky: Vec<&Sample> = samples.iter().filter(|s| (s.env_luminance as f64) < max * 1e-3).collect();
    assert!(sky.len() > 10, "some samples land on the sky");
    let spread = |scale| {
        let norm = LuminanceNorm::new(&samples, scale);
        let c: Vec<f64> = sky.iter().map(|s| norm.coord(s.env_luminance as f64)).collect();
        (c.iter().fold(f64::INFINITY, |a, &b| a.min(b)), c.iter().fold(0.0f64, |a, &b| a.max(b)), norm.coord(max))
    };
    let (lo, hi, top) = spread(LuminanceScale::Linear);
    assert!(hi - lo < 1e-3 && top == 1.0, "linear: sky in [{lo}, {hi}]");
    let (lo, hi, top) = spread(LuminanceScale::Log);
    assert!(hi - lo > 0.1 && (top - 1.0).abs() < 1e-12, "log: sky in [{lo}, {hi}]");
}

// ---------------------------------------------------------------------------------------
// Energy, lifetimes, membership

#[test]
fn span_average_preserves_energy_and_lifetimes() {
    let samples = random_samples(3000, 10, 1);
    let (made, report) = run(&samples, 10, params(40));
    check_invariants(&made, &samples, RadianceMode::SpanAverage);
    assert_eq!(made.lights.len(), 40);
    assert_eq!(report["samples"], 3000);
    assert!(report["iterations"].as_u64().expect("iterations") >= 2);
    assert!(report["distance_sum"].as_f64().expect("distance_sum").is_finite());
    // The time term makes lights live for part of the sequence, not all of it.
    assert!(made.lights.iter().any(|l| l.1.frames() < 10));
}

#[test]
fn per_frame_radiance_matches_each_frames_members() {
    let samples = random_samples(3000, 10, 2);
    let p = KMeans { radiance: RadianceMode::PerFrame, ..params(40) };
    let (made, _) = run(&samples, 10, p);
    check_invariants(&made, &samples, RadianceMode::PerFrame);
    // Same clustering as SpanAverage: the mode only changes how radiance is spread.
    let (span, _) = run(&samples, 10, params(40));
    assert_eq!(made.members, span.members);
    assert_eq!(made.lights.iter().map(|l| l.0).collect::<Vec<_>>(), span.lights.iter().map(|l| l.0).collect::<Vec<_>>());
}

#[test]
fn frames_without_samples_get_zero_radiance_per_frame() {
    // Frames 3..=6 are black (no samples); lights that span them have zeros there.
    let samples: Vec<Sample> = random_samples(2000, 10, 7).into_iter().filter(|s| !(3..=6).contains(&s.frame)).collect();
    let p = KMeans { radiance: RadianceMode::PerFrame, alpha: 3.0, beta: 0.0, gamma: 0.2, ..params(6) };
    let (made, _) = run(&samples, 10, p);
    check_invariants(&made, &samples, RadianceMode::PerFrame);
    let spanning = made.lights.iter().filter(|l| l.1.start < 3 && l.1.end > 6).count();
    assert!(spanning > 0, "weak time weight → some light spans the gap");
    for (_, life, track) in &made.lights {
        for t in 3..=6 {
            if life.contains(t) {
                assert_eq!(track.as_ref().expect("track").0[(t - life.start) as usize], Vec3::ZERO);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Accelerated = brute force, determinism

#[test]
fn hamerly_equals_brute_force_on_random_samples() {
    let samples = random_samples(6000, 20, 11);
    let configs = [
        params(50),
        KMeans { init: KMeansInit::PlusPlus, luminance: LuminanceScale::Log, ..params(50) },
        KMeans { alpha: 0.0, beta: 1.0, gamma: 1.0, ..params(30) },
        KMeans { alpha: 1.0, beta: 0.0, gamma: 0.0, ..params(30) },
        KMeans { alpha: 1.0, beta: 0.5, gamma: 0.0, init: KMeansInit::PlusPlus, ..params(200) },
    ];
    for p in configs {
        let fast = cluster_samples(&samples, 20, &p, SEED).expect("hamerly");
        let slow = cluster_samples(&samples, 20, &KMeans { accelerate: false, ..p }, SEED).expect("brute");
        assert_eq!(fast.result.assignment, slow.result.assignment, "{p:?}");
        assert_eq!(fast.result.iterations, slow.result.iterations, "{p:?}");
        assert_eq!(fast.result.changes, slow.result.changes, "{p:?}");
        assert_eq!(fast.result.stop, slow.result.stop);
        assert_eq!(fast.lights, slow.lights);
        assert_eq!(fast.result.distance_sum, slow.result.distance_sum);
        assert_eq!(slow.result.distance_evals, slow.result.iterations as u64 * 6000 * p.k as u64, "brute force evaluates all");
        assert!(
            fast.result.total_evals() * 2 < slow.result.total_evals(),
            "{p:?}: {} vs {}",
            fast.result.total_evals(),
            slow.result.total_evals()
        );
    }
}

#[test]
fn hamerly_equals_brute_force_on_sun_sky_samples() {
    let (samples, res, _) = sun_sky_samples(12, 256);
    assert!(samples.len() > 3000);
    for p in [params(64), KMeans { luminance: LuminanceScale::Log, init: KMeansInit::PlusPlus, ..params(64) }] {
        let fast = cluster_samples(&samples, res.frame_count, &p, SEED).expect("hamerly");
        let slow = cluster_samples(&samples, res.frame_count, &KMeans { accelerate: false, ..p }, SEED).expect("brute");
        assert_eq!(fast.result.assignment, slow.result.assignment);
        assert_eq!(fast.result.iterations, slow.result.iterations);
        assert_eq!(fast.lights, slow.lights);
        assert!(
            fast.result.total_evals() * 3 < slow.result.total_evals(),
            "{} vs {}",
            fast.result.total_evals(),
            slow.result.total_evals()
        );
    }
}

#[test]
fn lights_do_not_depend_on_thread_count() {
    // More samples than one chunk (4096), so the work really is split.
    let samples = random_samples(12_000, 30, 13);
    let configs = [params(64), KMeans { init: KMeansInit::PlusPlus, radiance: RadianceMode::PerFrame, ..params(64) }];
    for p in configs {
        let go = |threads| rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool").install(|| run(&samples, 30, p));
        let (one, r1) = go(1);
        let (two, r2) = go(2);
        assert_eq!(one, two);
        assert_eq!(r1["distance_sum"], r2["distance_sum"]);
        assert_eq!(r1["distance_evals"], r2["distance_evals"]);
    }
    // And the seed matters: another seed, another clustering.
    let (a, _) = run(&samples, 30, params(64));
    let (b, _) = run(&samples, 30, KMeans { seed: Some(2), ..params(64) });
    assert_ne!(a.members, b.members);
}

// ---------------------------------------------------------------------------------------
// Stated rules

#[test]
fn k_at_least_samples_makes_each_sample_its_own_light() {
    let samples = random_samples(37, 5, 17);
    for k in [37, 38, 1000] {
        let (made, report) = run(&samples, 5, params(k));
        check_invariants(&made, &samples, RadianceMode::SpanAverage);
        assert_eq!(made.lights.len(), 37);
        assert_eq!(report["iterations"], 0);
        assert_eq!(report["stop"], "trivial");
        for ((l, life, _), (s, c)) in made.lights.iter().zip(&made.members) {
            assert_eq!(*c, l.id);
            assert_eq!((life.start, life.end), (s.frame, s.frame));
            assert_eq!(l.radiance, s.weight);
            assert!((l.dir - s.dir).length() < 1e-6);
        }
    }
    // No samples at all: no lights, no error.
    let (made, report) = run(&[], 5, params(8));
    assert!(made.lights.is_empty() && made.clusters.is_empty());
    assert_eq!(report["clusters"], 0);
}

#[test]
fn identical_samples_reseed_empty_clusters_without_nan() {
    let s = Sample { id: 0, frame: 2, dir: Vec3::new(0.0, 0.6, 0.8), weight: Vec3::new(0.1, 0.2, 0.3), env_luminance: 4.0 };
    let samples: Vec<Sample> = (0..50).map(|i| Sample { id: i, ..s }).collect();
    for accelerate in [true, false] {
        for init in [KMeansInit::Random, KMeansInit::PlusPlus] {
            let (made, report) = run(&samples, 5, KMeans { accelerate, init, ..params(5) });
            check_invariants(&made, &samples, RadianceMode::SpanAverage);
            // All centroids coincide, so all samples tie to cluster 0 and the 4 others are
            // re-seeded.
            assert_eq!(made.lights.len(), 5);
            assert!(report["empty_reseeds"].as_u64().expect("reseeds") >= 4);
            // Normalising a mean of identical unit vectors is not exact, so the centroids differ
            // by ~1e-16, ties resolve by rounding noise and the iteration may flip between
            // two states: a real 2-cycle, which the detector must catch within a few steps.
            let stop = report["stop"].as_str().expect("stop");
            assert!(stop == "converged" || stop == "cycle", "{stop}");
            assert!(report["iterations"].as_u64().expect("iterations") <= 4);
            for (l, life, _) in &made.lights {
                assert!((l.dir - s.dir).length() < 1e-6);
                assert_eq!((life.start, life.end), (2, 2));
            }
        }
    }
}

#[test]
fn opposite_members_fall_back_to_a_member_direction() {
    // Two samples in opposite directions, k = 1: the mean direction is exactly zero.
    let a = Sample { id: 0, frame: 0, dir: Vec3::X, weight: Vec3::ONE, env_luminance: 1.0 };
    let b = Sample { id: 1, dir: -Vec3::X, ..a };
    let (made, report) = run(&[a, b], 1, params(1));
    check_invariants(&made, &[a, b], RadianceMode::SpanAverage);
    assert_eq!(made.lights.len(), 1);
    assert_eq!(made.lights[0].0.dir, Vec3::X, "the lowest sample id wins the tie");
    assert_eq!(report["degenerate_means"], 1);
    // Six samples along ±x, ±y, ±z: the mean is ~0 in every component; the light must
    // still be one of the member directions, never NaN.
    let six: Vec<Sample> = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z]
        .iter()
        .enumerate()
        .map(|(i, d)| Sample { id: i as u32, dir: *d, ..a })
        .collect();
    let (made, _) = run(&six, 1, params(1));
    check_invariants(&made, &six, RadianceMode::SpanAverage);
    assert!(six.iter().any(|s| s.dir == made.lights[0].0.dir));
}

#[test]
fn one_frame_ignores_the_time_weight() {
    let samples = random_samples(2000, 1, 19);
    assert!(samples.iter().all(|s| s.frame == 0));
    let (a, _) = run(&samples, 1, params(20));
    let (b, _) = run(&samples, 1, KMeans { gamma: 50.0, ..params(20) });
    check_invariants(&a, &samples, RadianceMode::SpanAverage);
    assert_eq!(a.members, b.members);
    assert!(a.lights.iter().all(|l| (l.1.start, l.1.end) == (0, 0)));
}

#[test]
fn zero_luminance_ignores_the_luminance_weight() {
    let mut samples = random_samples(2000, 4, 23);
    samples.iter_mut().for_each(|s| s.env_luminance = 0.0);
    for scale in [LuminanceScale::Linear, LuminanceScale::Log] {
        let (a, ra) = run(&samples, 4, KMeans { luminance: scale, ..params(20) });
        let (b, _) = run(&samples, 4, KMeans { luminance: scale, beta: 0.0, ..params(20) });
        check_invariants(&a, &samples, RadianceMode::SpanAverage);
        assert_eq!(a.members, b.members);
        assert!(ra["distance_sum"].as_f64().expect("sum").is_finite());
        assert!(a.clusters.iter().all(|c| c.luminance == 0.0));
    }
}

#[test]
fn any_single_weight_may_be_zero() {
    let samples = random_samples(3000, 10, 29);
    for metric in [
        Metric { alpha: 0.0, beta: 3.0, gamma: 1.0 },
        Metric { alpha: 3.0, beta: 0.0, gamma: 1.0 },
        Metric { alpha: 3.0, beta: 3.0, gamma: 0.0 },
        Metric { alpha: 0.0, beta: 0.0, gamma: 1.0 },
    ] {
        for mode in [RadianceMode::SpanAverage, RadianceMode::PerFrame] {
            let (made, _) = run(&samples, 10, KMeans { radiance: mode, ..weighted(metric, params(25)) });
            check_invariants(&made, &samples, mode);
            assert_eq!(made.lights.len(), 25);
        }
    }
    // γ = 0: nothing ties a light to its frames, so some light spans (nearly) everything.
    let (made, _) = run(&samples, 10, KMeans { gamma: 0.0, ..params(25) });
    assert!(made.lights.iter().any(|l| l.1.frames() >= 9));
    // Only time: lights are runs of consecutive frames that do not overlap much.
    let (made, _) = run(&samples, 10, KMeans { alpha: 0.0, beta: 0.0, gamma: 1.0, ..params(5) });
    assert!(made.lights.iter().all(|l| l.1.frames() <= 4), "{:?}", made.lights.iter().map(|l| l.1).collect::<Vec<_>>());
}

#[test]
fn initialisation_picks_distinct_samples() {
    // With k = n − 1 distinct samples, a duplicate initial centre would leave a cluster
    // empty after the first assignment (and need a re-seed).
    let samples = random_samples(400, 4, 31);
    for init in [KMeansInit::Random, KMeansInit::PlusPlus] {
        for seed in 0..5 {
            let (_, report) = run(&samples, 4, KMeans { init, seed: Some(seed), max_iterations: 1, ..params(399) });
            assert_eq!(report["empty_reseeds"], 0, "{init:?} seed {seed}");
            assert_eq!(report["stop"], "max_iterations");
            assert_eq!(report["iterations"], 1);
        }
    }
}

#[test]
fn max_iterations_stops_with_valid_lights() {
    let samples = random_samples(3000, 10, 37);
    let (made, report) = run(&samples, 10, KMeans { max_iterations: 2, ..params(40) });
    check_invariants(&made, &samples, RadianceMode::SpanAverage);
    assert_eq!(report["stop"], "max_iterations");
    assert!(!converged(&report));
    assert_eq!(report["iterations"], 2);
    let (_, report) = run(&samples, 10, KMeans { max_iterations: 1000, ..params(40) });
    assert_eq!(report["stop"], "converged");
    assert!(converged(&report));
    let changes = report["changes"].as_array().expect("changes");
    assert_eq!(changes.last().and_then(|c| c.as_u64()), Some(0));
    assert_eq!(changes[0], 3000, "the first assignment counts every sample");
}

#[test]
fn cycle_detector_finds_repeated_assignments() {
    let mut d = CycleDetector::new();
    assert_eq!(d.observe(1, &[0, 1, 1, 2]), None);
    assert_eq!(d.observe(2, &[0, 1, 2, 2]), None);
    assert_eq!(d.observe(3, &[0, 2, 1, 2]), None);
    assert_eq!(d.observe(4, &[0, 1, 2, 2]), Some(2), "state of iteration 2 again: a cycle of period 2");
    assert_eq!(d.observe(5, &[0, 1, 1, 2]), Some(1));
    // The fingerprint sees order and length, not just the multiset.
    assert_ne!(fingerprint(&[0, 1]), fingerprint(&[1, 0]));
    assert_ne!(fingerprint(&[0]), fingerprint(&[0, 0]));
    assert_eq!(fingerprint(&[3, 1, 4]), fingerprint(&vec![3, 1, 4]));
    // Long assignments (many chunks): one change anywhere shows, and threads do not matter.
    let long: Vec<u32> = (0..50_000u32).map(|i| i % 97).collect();
    let mut other = long.clone();
    other[41_000] = 3;
    assert_ne!(fingerprint(&long), fingerprint(&other));
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool").install(|| fingerprint(&long));
    assert_eq!(one, fingerprint(&long));
}

#[test]
fn cycles_stop_the_iteration() {
    // Search small random inputs for a cycling iteration; every run must stop, with a
    // consistent report, and any cycle found must have period ≥ 2.
    let mut found = 0;
    for seed in 0..300 {
        let samples = random_samples(24, 3, 1000 + seed);
        let norm = LuminanceNorm::new(&samples, LuminanceScale::Linear);
        let pts = points(&samples, 3, &norm).expect("finite");
        let opts =
            KMeans { alpha: 3.0, beta: 0.3, gamma: 1.0, max_iterations: 200, init: KMeansInit::Random, accelerate: true, ..params(5) };
        let r = kmeans(&pts, &opts, seed);
        assert_eq!(r.changes.len() as u32, r.iterations);
        match r.stop {
            StopReason::Cycle { first, period } => {
                found += 1;
                assert!(period >= 2 && first + period == r.iterations);
            }
            StopReason::Converged => assert_eq!(r.changes.last(), Some(&0)),
            other => panic!("unexpected stop {other:?}"),
        }
    }
    eprintln!("cycles found: {found} of 300");
}

// ---------------------------------------------------------------------------------------
// Real samples, end to end through activation

#[test]
fn sun_sky_per_frame_mode_is_unbiased_in_every_frame() {
    let (samples, mut res, mut world) = sun_sky_samples(12, 256);
    let frames = res.frame_count;
    let mut sys = clustering::ClusterKMeans { params: KMeans { radiance: RadianceMode::PerFrame, ..params(64) }, seed: SEED };
    sys.run(&mut world, &mut res).expect("cluster");
    let made = collect(&world);
    check_invariants(&made, &samples, RadianceMode::PerFrame);
    // Through activation: every frame's active radiance sums to that frame's Σ c.
    for t in 0..frames {
        res.frame = t;
        ActivateLights::default().run(&mut world, &mut res).expect("activate");
        let active: DVec3 = res.active.radiance.iter().map(|r| r.as_dvec3()).sum();
        let want: DVec3 = samples.iter().filter(|s| s.frame == t).map(|s| s.weight.as_dvec3()).sum();
        for ch in 0..3 {
            assert!(rel_close(active[ch], want[ch], 1e-5), "frame {t}: {active} vs {want}");
        }
    }
    let report = &res.reports["cluster_kmeans"];
    assert!(report["iterations"].as_u64().expect("iterations") >= 1);
    assert!(["converged", "cycle", "max_iterations"].contains(&report["stop"].as_str().expect("stop")));
}

// ---------------------------------------------------------------------------------------
// Tracked lights

/// A 32×16 map, dim everywhere but one bright texel, written as `map.exr` in `dir`.
fn write_spot_map(dir: &Path) {
    let (w, h) = (32, 16);
    let texels: Vec<Vec3> = (0..w * h).map(|k| if k == 5 * w + 8 { Vec3::new(400.0, 380.0, 360.0) } else { Vec3::splat(0.2) }).collect();
    dibl_ecs::envmap::io::write_exr(&dir.join("map.exr"), w, h, &texels).expect("write map");
}

/// A scene turning the spot map by a fifth of a turn over 8 frames, with `clusterer`.
fn rotating_scene(clusterer: &str) -> String {
    format!(
        r#"Scene(name: "track",
            camera: (eye: (0.0, 1.0, 5.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 8, height: 8),
            geometry: [ Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 10.0, albedo: (0.5, 0.5, 0.5)) ],
            environment: Rotating(path: "map.exr", frames: 8, turns: 0.2),
            output: (formats: []),
            schedule: (seed: 4, sampler: Importance(samples: 512), clusterer: {clusterer}))"#
    )
}

/// What the user's path (parse → schedule → preprocess) made: samples with their light,
/// and the lights with their tracks, by id.
type TrackedLight = (Light, Lifetime, Option<RadianceTrack>, Option<Vec<Vec3>>);
fn preprocess_tracked(text: &str, dir: &Path) -> (Vec<(Sample, u32)>, Vec<TrackedLight>) {
    let scene = crate::common::scene_in(text, dir);
    let mut schedule = dibl_ecs::systems::build_schedule(&scene);
    std::fs::create_dir_all(dir.join("out")).expect("out dir");
    let (mut world, mut res) = crate::common::world_for(scene, &dir.join("out"));
    schedule.run_preprocess(&mut world, &mut res).unwrap_or_else(|e| panic!("preprocess: {e}"));
    let mut members: Vec<(Sample, u32)> = world.query::<(&Sample, &ClusterId)>().iter().map(|(s, c)| (*s, c.0)).collect();
    members.sort_by_key(|m| m.0.id);
    let mut lights: Vec<TrackedLight> = world
        .query::<(&Light, &Lifetime, Option<&RadianceTrack>, Option<&dibl_ecs::components::DirectionTrack>)>()
        .iter()
        .map(|(l, t, r, d)| (*l, *t, r.cloned(), d.map(|d| d.0.clone())))
        .collect();
    lights.sort_by_key(|l| l.0.id);
    (members, lights)
}

fn degrees_between(a: DVec3, b: DVec3) -> f64 {
    angle_term(a, b) * 180.0
}

#[test]
fn tracked_lights_follow_their_members_within_the_tolerance() {
    let dir = crate::common::temp_dir("track-follow");
    write_spot_map(&dir);
    let fixed = preprocess_tracked(&rotating_scene("KMeans(k: 12, radiance: PerFrame)"), &dir);
    for (tol, co_moving) in [(0.0, false), (2.0, false), (0.0, true), (2.0, true)] {
        let text = rotating_scene(&format!("KMeans(k: 12, radiance: PerFrame, track: (retrace_degrees: {tol}, co_moving: {co_moving}))"));
        let (members, lights) = preprocess_tracked(&text, &dir);
        if !co_moving {
            // Tracking after the clustering leaves the clustering, lifetimes and energies
            // as they were; it only adds the direction tracks.
            assert_eq!(members, fixed.0, "post-process tracking changed the clustering");
            let strip = |l: &[TrackedLight]| l.iter().map(|l| (l.0, l.1, l.2.clone())).collect::<Vec<_>>();
            assert_eq!(strip(&lights), strip(&fixed.1));
        }
        let mut jumps = 0;
        let mut moved = 0.0f64;
        for (light, life, radiance, dirs) in &lights {
            let dirs = dirs.as_ref().expect("every tracked light has a direction track");
            let radiance = radiance.as_ref().expect("PerFrame radiance");
            assert_eq!(dirs.len() as u32, life.frames());
            for t in life.start..=life.end {
                let k = (t - life.start) as usize;
                let of_frame: Vec<&Sample> = members.iter().filter(|m| m.1 == light.id && m.0.frame == t).map(|m| &m.0).collect();
                // Energy: the frame's members' Σc.
                let sum: DVec3 = of_frame.iter().map(|s| s.weight.as_dvec3()).sum();
                assert!((radiance.0[k].as_dvec3() - sum).abs().max_element() <= 1e-5 * sum.abs().max_element().max(1e-30));
                if of_frame.is_empty() {
                    continue;
                }
                let mean: DVec3 = of_frame.iter().map(|s| s.dir.as_dvec3().normalize()).sum();
                let off = degrees_between(dirs[k].as_dvec3(), mean);
                assert!(off <= tol + 1e-3, "tol {tol}, co-moving {co_moving}: light {} frame {t} is {off}° off its members", light.id);
                if k > 0 && dirs[k] != dirs[k - 1] {
                    jumps += 1;
                }
            }
            moved = moved.max(degrees_between(dirs[0].as_dvec3(), dirs[dirs.len() - 1].as_dvec3()));
        }
        // The map turns 72° over the sequence: some light really moves with it.
        assert!(moved > 5.0, "tol {tol}: no light moved ({moved}°)");
        eprintln!("tol {tol}, co-moving {co_moving}: {} lights, {jumps} direction changes", lights.len());
    }
}

#[test]
fn co_moving_bounds_equal_brute_force() {
    let (samples, res, _) = sun_sky_samples(12, 256);
    for p in [
        KMeans { track: Some(clustering::Track { retrace_degrees: 0.5, co_moving: true }), ..params(48) },
        KMeans {
            track: Some(clustering::Track { retrace_degrees: 0.0, co_moving: true }),
            init: KMeansInit::PlusPlus,
            luminance: LuminanceScale::Log,
            radiance: RadianceMode::PerFrame,
            ..params(40)
        },
    ] {
        let fast = cluster_samples(&samples, res.frame_count, &p, SEED).expect("bounds");
        let slow = cluster_samples(&samples, res.frame_count, &KMeans { accelerate: false, ..p }, SEED).expect("brute");
        assert_eq!(fast.ids, slow.ids);
        assert_eq!(fast.lights, slow.lights);
        assert_eq!(fast.result.iterations, slow.result.iterations);
        assert!(fast.result.distance_evals < slow.result.distance_evals, "the bounds skipped nothing");
    }
}

#[test]
fn bad_track_parameters_are_rejected_with_their_field() {
    for bad in ["-0.5", "45.5", "inf", "NaN"] {
        let text = scene_text(4, &format!("KMeans(k: 8, track: (retrace_degrees: {bad}))"));
        let e = Scene::parse(&text, Path::new("t.ron"), Assets::Dir(".".into())).map(|_| ()).expect_err(bad).to_string();
        assert!(e.contains("schedule.clusterer.track.retrace_degrees"), "{bad}: {e}");
    }
    let text = scene_text(4, "KMeans(k: 8, track: (retrace_degree: 1.0))");
    let e = Scene::parse(&text, Path::new("t.ron"), Assets::Dir(".".into())).map(|_| ()).expect_err("misspelt").to_string();
    assert!(e.contains("retrace_degree"), "{e}");
    for good in ["KMeans(k: 8, track: (retrace_degrees: 0.0))", "KMeans(k: 8, track: Some(retrace_degrees: 45.0, co_moving: true))"] {
        Scene::parse(&scene_text(4, good), Path::new("t.ron"), Assets::Dir(".".into())).unwrap_or_else(|e| panic!("{good}: {e}"));
    }
}
