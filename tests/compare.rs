//! `compare` end to end on a tiny scene: every report file is written with finite numbers,
//! a method identical to the reference scores exactly 0, and the second run takes the
//! reference from the cache; `--seeds N` repeats each variant that depends on its seed and
//! reports intervals; `--reference-frames` scores against EXR frames made elsewhere.

use crate::common::{scene_in, temp_dir};
use dibl_ecs::compare::{animation, plot};
use dibl_ecs::compare::{compare, CompareOptions, CompareReport, Interval, ReferenceSource, VariantRun, VariantSummary};
use dibl_ecs::envmap::io::write_exr;
use dibl_ecs::scene::{Assets, Overrides, Scene};
use glam::Vec3;
use std::process::Command;

const TINY: &str = r#"Scene(
    name: "tiny-compare",
    camera: (eye: (4.0, 3.0, 6.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 24, height: 16),
    geometry: [
        Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
        Box(min: (-1.0, 0.0, -1.0), max: (1.0, 1.5, 1.0), albedo: (0.7, 0.3, 0.2)),
    ],
    environment: SunSky(width: 32, height: 16, frames: 4, sun_path: [(90.0, 20.0), (200.0, 40.0)]),
    output: (formats: [Exr], exposure: -3.0),
    schedule: (seed: 2, sampler: Importance(samples: 8), clusterer: PerFrame),
    variants: [
        (name: "is@16", schedule: (seed: 2, sampler: Importance(samples: 16), clusterer: PerFrame)),
        (name: "crn@8", schedule: (seed: 2, sampler: Importance(samples: 8, same_every_frame: true), clusterer: PerFrame)),
        (name: "kmeans", schedule: (seed: 2, sampler: Importance(samples: 16), clusterer: KMeans(k: 8))),
        (name: "pixel@4", schedule: (seed: 5, sampler: Importance(samples: 1), clusterer: PerFrame,
            shading: Reference(spp: 4, same_every_frame: false))),
        (name: "copy", schedule: (seed: 9, sampler: Importance(samples: 1), clusterer: PerFrame, shading: Reference(spp: 64))),
        (name: "reference", schedule: (seed: 9, sampler: Importance(samples: 1), clusterer: PerFrame, shading: Reference(spp: 64))),
    ],
)"#;

#[test]
fn compare_writes_every_file_with_finite_numbers_and_caches_the_reference() {
    let dir = temp_dir("compare");
    let scene = scene_in(TINY, &dir);
    let opts = CompareOptions { out: Some(dir.join("out")), cache: Some(dir.join("cache")), previews: 2, ..Default::default() };
    let report = compare(&scene, &opts).unwrap_or_else(|e| panic!("{e}"));
    let names: Vec<&str> = report.variants.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(names, ["default", "is@16", "crn@8", "kmeans", "pixel@4", "copy"], "`reference` is ground truth, not a method");
    assert_eq!(report.reference.params().map(|p| p.config.spp), Some(64));
    assert_eq!(report.reference.frames_rendered(), 4);
    for v in &report.variants {
        assert_eq!(v.runs.len(), 1, "{}: one seed, one run", v.name);
        let run = &v.runs[0];
        let nums = [run.rmse, run.rel_mse, run.e].concat();
        assert!(nums.iter().chain(&run.brightness).all(|x| x.is_finite()), "{}: {nums:?} {:?}", v.name, run.brightness);
        assert_eq!(run.per_frame.len(), 4);
        assert_eq!(run.per_frame.iter().filter(|f| f.e.is_some()).count(), 3, "E(t) is defined for F − 1 pairs");
        assert!(run.total_seconds > 0.0 && run.shadow_rays > 0);
        // One run: each value is that run's, with no interval.
        assert_eq!((v.rmse.map(|i| i.mean), v.e.map(|i| i.mean), v.total_seconds.mean), (run.rmse, run.e, run.total_seconds));
        assert!(v.rmse.iter().chain(&v.e).chain(&v.brightness).all(|i| i.n == 1 && i.lo.is_none() && i.hi.is_none()));
        assert_eq!(v.per_frame.len(), 4);
    }
    assert!(report.reference.noise_rmse.iter().chain(&report.reference.noise_e).all(|x| x.is_finite() && *x > 0.0));
    // The same estimator with the same seed reproduces the reference bit for bit.
    let copy = &report.variants[5].runs[0];
    assert_eq!((copy.rmse, copy.e, copy.brightness[0]), ([0.0; 2], [0.0; 2], 1.0));
    let default = &report.variants[0].runs[0];
    assert!(default.rmse[1] > 0.0 && default.e[1] > 0.0 && default.lights_alive == Some(8.0));
    assert_eq!(report.variants[4].runs[0].lights_alive, None, "per-pixel shading has no lights");
    assert_eq!(report.variants[0].e_disp_ratio.mean, 1.0, "the baseline over itself");
    assert_eq!(report.variants[1].e_disp_ratio.mean, report.variants[1].runs[0].e[1] / default.e[1]);
    let out = dir.join("out");
    for f in [
        "report.md",
        "report.csv",
        "report-frames.csv",
        "report.json",
        "error_vs_time.png",
        "error_vs_time.svg",
        "inconsistency.png",
        "inconsistency.svg",
        "pareto.png",
        "pareto.svg",
        "preview_0000.png",
        "preview_0003.png",
    ] {
        let p = out.join(f);
        assert!(std::fs::metadata(&p).map(|m| m.len() > 0).unwrap_or(false), "{f} missing or empty");
        assert!(report.files.contains(&p), "{f} not listed");
    }
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["variants"].as_array().unwrap().len(), 6);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| kmeans |") && md.contains("reference's own noise") && md.contains("ε = 0.01"), "{md}");
    assert!(md.contains("n = 1, no interval") && !md.contains(" ± "), "one seed: no interval is printed\n{md}");
    // A copy of the reference has no error and no flicker: it alone is the Pareto front.
    let front = format!("no other method lower in both): `{}`.", report.variants[5].name);
    assert!(md.contains(&front), "{front}\n{md}");
    assert_eq!(std::fs::read_to_string(out.join("report-frames.csv")).unwrap().lines().count(), 1 + 6 * 4 + 4);
    let strip = image::open(out.join("preview_0003.png")).unwrap();
    // 7 tiles, four per row, the 24×16 images scaled ×6 (to at least 128 px wide).
    assert!(strip.width() >= 4 * 144 + 3 * 4 && strip.height() > 2 * 96, "{}×{}", strip.width(), strip.height());
    for f in ["compare.gif", "compare-2.gif"] {
        assert!(report.files.contains(&out.join(f)), "{f} not listed (six methods, four per GIF)");
    }
    check_figure_colours(&report);
    assert!(image::open(out.join("error_vs_time.png")).unwrap().width() > 100);
    // Methods are scored in memory: no frame files unless asked for.
    assert!(!out.join("default").join("frames").exists(), "compare wrote frames nobody asked for");
    assert!(out.join("default").join("run.json").exists());
    // Again: the reference comes from the cache, and every score is the same.
    let again = compare(&scene, &CompareOptions { variants: Some(vec!["default".into(), "pixel@4".into()]), ..opts.clone() }).unwrap();
    assert_eq!(again.reference.frames_rendered(), 0);
    assert_eq!(again.reference.noise_e, report.reference.noise_e);
    assert_eq!(again.variants.len(), 2);
    assert_eq!((again.variants[0].runs[0].rmse, again.variants[0].runs[0].e), (default.rmse, default.e));
    assert_eq!(again.variants[1].runs[0].e, report.variants[4].runs[0].e);
    // Asked for, the frames are written, and the scores do not change.
    let written = compare(&scene, &CompareOptions { variants: Some(vec!["kmeans".into()]), write_frames: true, ..opts.clone() }).unwrap();
    assert!(out.join("kmeans").join("frames").join("0003.exr").exists());
    assert_eq!(
        (written.variants[0].runs[0].rmse, written.variants[0].runs[0].e),
        (report.variants[3].runs[0].rmse, report.variants[3].runs[0].e)
    );
}

#[test]
fn a_reference_variant_must_use_reference_shading() {
    let dir = temp_dir("compare-bad");
    let bad = TINY.replace(
        r#"(name: "reference", schedule: (seed: 9, sampler: Importance(samples: 1), clusterer: PerFrame, shading: Reference(spp: 64))),"#,
        r#"(name: "reference", schedule: (seed: 9, sampler: Importance(samples: 1), clusterer: PerFrame)),"#,
    );
    // Refused when the scene is parsed, before anything is rendered, naming the field.
    let err = Scene::parse(&bad, &dir.join("test.ron"), Assets::Dir(dir.clone())).expect_err("must not parse").to_string();
    assert!(err.contains("variants[5].schedule.shading") && err.contains("Reference"), "{err}");
}

/// A metric of a run and the same metric over the runs, for the seed tests.
type Metric = (&'static str, fn(&VariantRun) -> f64, fn(&VariantSummary) -> Interval);

const METRICS: [Metric; 5] = [
    ("RMSE disp", |r| r.rmse[1], |v| v.rmse[1]),
    ("RMSE lin", |r| r.rmse[0], |v| v.rmse[0]),
    ("relMSE disp", |r| r.rel_mse[1], |v| v.rel_mse[1]),
    ("E disp", |r| r.e[1], |v| v.e[1]),
    ("brightness", |r| r.brightness[0], |v| v.brightness[0]),
];

/// Each run's scores, without its timings (which differ between any two runs).
fn scores(r: &VariantRun) -> String {
    format!("{} {:?} {:?} {:?} {:?} {} {:?}", r.seed, r.rmse, r.rel_mse, r.e, r.brightness, r.shadow_rays, r.lights_alive)
}

#[test]
fn seeds_give_each_variant_differing_runs_and_intervals_around_their_mean() {
    let dir = temp_dir("compare-seeds");
    let scene = scene_in(TINY, &dir);
    let base = CompareOptions {
        out: Some(dir.join("one")),
        cache: Some(dir.join("cache")),
        previews: 1,
        variants: Some(vec!["default".into(), "kmeans".into(), "pixel@4".into()]),
        ..Default::default()
    };
    let one = compare(&scene, &base).unwrap_or_else(|e| panic!("{e}"));
    let three =
        compare(&scene, &CompareOptions { out: Some(dir.join("three")), seeds: 3, ..base.clone() }).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(three.reference.frames_rendered(), 0, "the reference is rendered once, then read from the cache");
    let t = 4.302653; // t_(0.975, 2)
    for (v1, v3) in one.variants.iter().zip(&three.variants) {
        let name = &v3.name;
        assert!(v3.uses_seed, "{name}");
        assert_eq!(v3.runs.len(), 3, "{name}: three seeds, three runs");
        let seeds: Vec<u64> = v3.runs.iter().map(|r| r.seed).collect();
        assert_eq!(seeds[0], v3.schedule.as_ref().expect("a method has a schedule").seed, "{name}: run 0 uses the schedule's own seed");
        assert!(seeds[0] != seeds[1] && seeds[1] != seeds[2] && seeds[0] != seeds[2], "{name}: seeds {seeds:?}");
        // `--seeds 1` is run 0 of `--seeds 3`, number for number.
        assert_eq!(v1.runs.len(), 1);
        assert_eq!(scores(&v1.runs[0]), scores(&v3.runs[0]), "{name}: run 0 differs from the one-seed run");
        for (label, of_run, of_variant) in METRICS {
            let x: Vec<f64> = v3.runs.iter().map(of_run).collect();
            assert!(x[0] != x[1] && x[1] != x[2] && x[0] != x[2], "{name}, {label}: the seeds gave {x:?}");
            let i = of_variant(v3);
            let mean = x.iter().sum::<f64>() / 3.0;
            let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
            let half = t * sd / 3f64.sqrt();
            let (lo, hi) = (i.lo.expect("an interval"), i.hi.expect("an interval"));
            assert_eq!(i.n, 3, "{name}, {label}");
            assert!((i.mean - mean).abs() <= 1e-12 * mean.abs(), "{name}, {label}: mean {} of {x:?}", i.mean);
            assert!(lo < i.mean && i.mean < hi && i.width() > 0.0, "{name}, {label}: {lo} {} {hi}", i.mean);
            assert!((lo - (mean - half)).abs() <= 1e-5 * half && (hi - (mean + half)).abs() <= 1e-5 * half, "{name}, {label}: t interval");
            // One seed: that run's value, no interval.
            let single = of_variant(v1);
            assert_eq!((single.mean, single.n, single.lo, single.hi), (of_run(&v1.runs[0]), 1, None, None), "{name}, {label}");
        }
        assert!(v3.per_frame.iter().all(|f| f.rmse[1].n == 3 && f.rmse[1].width() > 0.0), "{name}: per-frame intervals");
        assert!(v3.per_frame[..3].iter().all(|f| f.e.is_some_and(|e| e[1].n == 3)), "{name}: per-pair intervals");
        for k in 1..3 {
            assert!(v3.dir.join(format!("seed-{k}")).join("run.json").exists(), "{name}: run {k}'s run.json");
        }
    }
    // A ratio: the geometric mean of the per-seed ratios, paired by seed index.
    let (base_v, kmeans) = (&three.variants[0], &three.variants[1]);
    let logs: Vec<f64> = (0..3).map(|k| (kmeans.runs[k].e[1] / base_v.runs[k].e[1]).ln()).collect();
    let g = (logs.iter().sum::<f64>() / 3.0).exp();
    let r = kmeans.e_disp_ratio;
    assert!((r.mean - g).abs() <= 1e-12 * g && r.n == 3, "ratio {r:?}, geometric mean {g}");
    assert!(r.lo.unwrap() < g && g < r.hi.unwrap(), "ratio {r:?}");
    assert_eq!(one.variants[1].e_disp_ratio.mean, one.variants[1].runs[0].e[1] / one.variants[0].runs[0].e[1], "one seed: the plain ratio");
    check_seed_files(&three);
}

/// What `--seeds 3` writes: per-seed values in report.json, intervals in the tables.
fn check_seed_files(r: &CompareReport) {
    let out = &r.out_dir;
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let v0 = &json["variants"][0];
    assert_eq!(v0["runs"].as_array().map(Vec::len), Some(3), "per-seed runs in report.json");
    assert_eq!(v0["runs"][2]["per_frame"].as_array().map(Vec::len), Some(4), "per-seed frames in report.json");
    assert_eq!(v0["rmse"][1]["n"], 3);
    assert!(v0["rmse"][1]["lo"].is_f64() && v0["rmse"][1]["hi"].is_f64() && v0["rmse"][1]["mean"].is_f64());
    assert_eq!(json["seeds"], 3);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| variant | runs |") && md.contains("| kmeans | 3 |"), "{md}");
    assert!(md.contains(" ± ") && md.contains("Student-t") && md.contains("geometric mean"), "{md}");
    for file in ["report.csv", "report-frames.csv"] {
        let csv = std::fs::read_to_string(out.join(file)).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let col = header.iter().position(|c| *c == "rmse_disp_lo").unwrap_or_else(|| panic!("{file}: no rmse_disp_lo"));
        for line in csv.lines().skip(1) {
            let fields: Vec<&str> = line.split(',').collect();
            assert_eq!(fields.len(), header.len(), "{file}: {line}");
            if !line.starts_with("reference_noise") {
                assert!(fields[col].parse::<f64>().is_ok(), "{file}: {line}");
            }
        }
    }
}

#[test]
fn a_variant_that_does_not_depend_on_its_seed_runs_once() {
    // Without geometry every pixel shows the environment: no schedule draws a random number.
    let dir = temp_dir("compare-seeds-once");
    let text = TINY.replace(
        r#"geometry: [
        Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
        Box(min: (-1.0, 0.0, -1.0), max: (1.0, 1.5, 1.0), albedo: (0.7, 0.3, 0.2)),
    ],"#,
        "geometry: [],",
    );
    assert!(!text.contains("Plane"));
    let scene = scene_in(&text, &dir);
    let opts = CompareOptions {
        out: Some(dir.join("out")),
        cache: Some(dir.join("cache")),
        previews: 0,
        seeds: 3,
        variants: Some(vec!["default".into(), "pixel@4".into()]),
        ..Default::default()
    };
    let report = compare(&scene, &opts).unwrap_or_else(|e| panic!("{e}"));
    for v in &report.variants {
        assert!(!v.uses_seed, "{}", v.name);
        assert_eq!(v.runs.len(), 1, "{}: runs once whatever --seeds", v.name);
        assert!(v.rmse.iter().all(|i| i.n == 1 && !i.has_interval()), "{}: one run, no interval", v.name);
        assert!(!v.dir.join("seed-1").exists());
    }
    let md = std::fs::read_to_string(report.out_dir.join("report.md")).unwrap();
    assert!(md.contains("run once, as they do not: default, pixel@4") && md.contains("| default | 1 |"), "{md}");
}

/// The frames of `report`'s rendered reference (from its cache), copied to
/// `dir/ref/frame_NNNN.exr` as another renderer's output would be; returns the pattern.
fn external_copy(report: &CompareReport, dir: &std::path::Path) -> String {
    let ReferenceSource::Rendered { cache_dir, .. } = &report.reference.source else { panic!("a rendered reference") };
    std::fs::create_dir_all(dir.join("ref")).unwrap();
    for t in 0..report.frames {
        std::fs::copy(cache_dir.join(format!("{t:04}.exr")), dir.join("ref").join(format!("frame_{t:04}.exr"))).unwrap();
    }
    dir.join("ref").join("frame_####.exr").display().to_string()
}

#[test]
fn external_reference_frames_score_as_the_rendered_reference() {
    external_scores_as_rendered(TINY, "compare-external");
    // With sub-pixel samples too: the surface pixels (brightness) are the image's, not the
    // sample grid's.
    let sub = TINY.replacen("height: ", "pixel_samples: 4, height: ", 1);
    assert_ne!(sub, TINY);
    external_scores_as_rendered(&sub, "compare-external-sub");
}

fn external_scores_as_rendered(text: &str, name: &str) {
    let dir = temp_dir(name);
    let scene = scene_in(text, &dir);
    let opts = CompareOptions {
        out: Some(dir.join("rendered")),
        cache: Some(dir.join("cache")),
        previews: 2,
        variants: Some(vec!["default".into(), "kmeans".into(), "pixel@4".into()]),
        ..Default::default()
    };
    let rendered = compare(&scene, &opts).unwrap_or_else(|e| panic!("{e}"));
    let pattern = external_copy(&rendered, &dir);
    let external = compare(
        &scene,
        &CompareOptions {
            out: Some(dir.join("external")),
            cache: Some(dir.join("unused-cache")),
            reference_frames: Some(pattern.clone()),
            ..opts
        },
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert!(!dir.join("unused-cache").exists(), "an external reference renders and caches nothing");
    assert_eq!(external.surface_pixels, rendered.surface_pixels);
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1e-30);
    for (a, b) in external.variants.iter().zip(&rendered.variants) {
        let (a, b) = (&a.runs[0], &b.runs[0]);
        let (x, y) = ([a.rmse, a.rel_mse, a.e].concat(), [b.rmse, b.rel_mse, b.e].concat());
        assert!(y.iter().all(|v| *v > 0.0), "{y:?}");
        assert!(x.iter().zip(&y).all(|(p, q)| close(*p, *q)), "external {x:?}, rendered {y:?}");
        assert!(a.brightness.iter().zip(&b.brightness).all(|(p, q)| close(*p, *q)));
        assert!(a.per_frame.iter().zip(&b.per_frame).all(|(p, q)| close(p.rmse[1], q.rmse[1])));
    }
    assert!(external.reference.noise_rmse.iter().chain(&external.reference.noise_e).all(|x| x.is_nan()), "own noise unknown");
    let md = std::fs::read_to_string(external.out_dir.join("report.md")).unwrap();
    assert!(md.contains(&format!("external reference: `{pattern}`, own noise unknown")), "{md}");
    assert!(!md.contains("*reference's own noise*"), "no noise row for an external reference\n{md}");
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(external.out_dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["reference"]["source"], "external");
    assert!(json["reference"]["noise_e"][1].is_null());
    assert_eq!(json["reference"]["files"].as_array().map(Vec::len), Some(4));
    for f in ["error_vs_time.png", "inconsistency.png", "preview_0000.png", "preview_0003.png", "report.csv"] {
        assert!(external.files.contains(&external.out_dir.join(f)), "{f}");
    }
}

fn cli(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dibl-ecs")).args(args).output().unwrap()
}

#[test]
fn the_cli_takes_seeds_and_reference_frames_and_refuses_bad_frames_naming_the_file() {
    let dir = temp_dir("compare-cli");
    let scene = dir.join("tiny.ron");
    std::fs::write(&scene, TINY).unwrap();
    let (scene, out) = (scene.display().to_string(), dir.join("out").display().to_string());
    let cache = dir.join("cache").display().to_string();
    let run =
        cli(&["compare", &scene, "--out", &out, "--cache", &cache, "--variants", "default,pixel@4", "--seeds", "2", "--previews", "0"]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stdout.contains("| default | 2 |") && stdout.contains(" ± "), "{stdout}");
    assert!(stderr.contains("seed 2 of 2"), "progress names the seed: {stderr}");
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("out").join("report.json")).unwrap()).unwrap();
    assert_eq!(json["variants"][1]["runs"].as_array().map(Vec::len), Some(2));
    assert_eq!(cli(&["compare", &scene, "--seeds", "0"]).status.code(), Some(2), "--seeds 0 is refused");
    // Frames another renderer made: 4 frames of 24×16.
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let pattern = frames.join("####.exr").display().to_string();
    let grey = vec![Vec3::splat(0.25); 24 * 16];
    for t in 0..4 {
        write_exr(&frames.join(format!("{t:04}.exr")), 24, 16, &grey).unwrap();
    }
    let ok = cli(&["compare", &scene, "--out", &out, "--variants", "default", "--previews", "0", "--reference-frames", &pattern]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert!(String::from_utf8_lossy(&ok.stdout).contains("own noise unknown"));
    let refused = |what: &str, needles: &[&str]| {
        let r = cli(&["compare", &scene, "--out", &out, "--variants", "default", "--reference-frames", &pattern]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{what}: {err}");
        for n in needles {
            assert!(err.contains(n), "{what}: `{n}` not in {err}");
        }
    };
    write_exr(&frames.join("0002.exr"), 12, 16, &grey[..12 * 16]).unwrap();
    refused("a wrong-sized frame", &["0002.exr", "12×16", "24×16"]);
    write_exr(&frames.join("0002.exr"), 24, 16, &grey).unwrap();
    let mut bad = grey.clone();
    bad[5 * 24 + 3] = Vec3::new(0.1, -1.0, 0.1);
    write_exr(&frames.join("0001.exr"), 24, 16, &bad).unwrap();
    refused("a negative pixel", &["0001.exr", "(3, 5)", "non-negative"]);
    write_exr(&frames.join("0001.exr"), 24, 16, &grey).unwrap();
    std::fs::remove_file(frames.join("0003.exr")).unwrap();
    refused("a missing frame", &["0003.exr"]);
    let conflicting = cli(&["compare", &scene, "--reference-frames", &pattern, "--reference-spp", "8"]);
    assert_eq!(conflicting.status.code(), Some(2), "--reference-spp means nothing with --reference-frames");
}

/// The bundled quick comparison (about 2 minutes, so not run by default):
/// `cargo test --release --test tests bundled -- --ignored --nocapture`. Set
/// `DIBL_COMPARE_SCENE` to compare another scene file (e.g. `scenes/paper.ron`),
/// `DIBL_COMPARE_VARIANTS` (comma-separated) to pick variants, `DIBL_COMPARE_SPP` to
/// override the reference's spp; the report goes to `out/<scene name>/`.
#[test]
#[ignore]
fn bundled_scene_compares() {
    let path =
        std::env::var("DIBL_COMPARE_SCENE").unwrap_or_else(|_| concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/compare-quick.ron").into());
    let t0 = std::time::Instant::now();
    let variants = std::env::var("DIBL_COMPARE_VARIANTS").ok().map(|v| v.split(',').map(str::to_string).collect());
    let reference_spp = std::env::var("DIBL_COMPARE_SPP").ok().map(|s| s.parse().expect("DIBL_COMPARE_SPP is a number"));
    let scene = Scene::load(std::path::Path::new(&path))
        .and_then(|s| s.resolve(&Overrides { reference_spp, ..Default::default() }))
        .unwrap_or_else(|e| panic!("{e}"));
    let opts = CompareOptions { progress: true, variants, ..Default::default() };
    let report = compare(&scene, &opts).unwrap_or_else(|e| panic!("{e}"));
    println!("{}", dibl_ecs::compare::summary(&report));
    println!("wall time {:.1} s", t0.elapsed().as_secs_f64());
    assert!(report.variants.iter().all(|v| v.e.iter().all(|e| e.mean.is_finite())));
}

/// The colour next to `name` in a figure's legend (drawn last, in the column right of the
/// plots): the first colour other than black in the three elements before its text.
fn legend_colour(svg: &str, name: &str) -> String {
    let lines: Vec<&str> = svg.lines().collect();
    let at = lines.iter().rposition(|l| l.trim() == name).unwrap_or_else(|| panic!("`{name}` not in the legend"));
    for l in lines[at.saturating_sub(4)..at].iter().rev() {
        for key in ["fill=\"#", "stroke=\"#"] {
            if let Some(i) = l.find(key) {
                let c = &l[i + key.len()..i + key.len() + 6];
                if c != "000000" && c != "FFFFFF" {
                    return c.to_string();
                }
            }
        }
    }
    panic!("no colour before `{name}`'s legend entry");
}

/// One colour per variant in every figure: the legend colours of both SVGs are the ones
/// `variant_colours` assigns, all distinct, and each variant's point is drawn in it.
fn check_figure_colours(report: &CompareReport) {
    let colours = plot::variant_colours(report);
    assert_eq!(colours.len(), report.variants.len());
    let hex: Vec<String> = colours.iter().map(|(_, c)| format!("{:02X}{:02X}{:02X}", c[0], c[1], c[2])).collect();
    let mut distinct = hex.clone();
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), hex.len(), "two variants share a colour: {hex:?}");
    let e = std::fs::read_to_string(report.out_dir.join("error_vs_time.svg")).unwrap();
    let i = std::fs::read_to_string(report.out_dir.join("inconsistency.svg")).unwrap();
    for ((name, _), h) in colours.iter().zip(&hex) {
        assert_eq!(&legend_colour(&e, name), h, "{name} in error_vs_time");
        assert_eq!(&legend_colour(&i, name), h, "{name} in inconsistency");
        assert!(e.matches(&format!("fill=\"#{h}\"")).count() >= 2, "{name}: its point and its legend key in #{h}");
    }
}

/// Labels parse back to their tick, are unique and short (no float noise).
fn check_labels(ticks: &[plot::Tick]) {
    let mut seen = std::collections::BTreeSet::new();
    for (x, l) in ticks {
        let back: f64 = l.parse().unwrap_or_else(|_| panic!("label `{l}` is not a number"));
        assert!((back - x).abs() <= 1e-12 * x.abs().max(1e-300), "`{l}` labels {x}");
        assert!(l.len() <= 7, "`{l}`: float noise");
        assert!(seen.insert(l.clone()), "`{l}` twice in {ticks:?}");
    }
}

#[test]
fn compare_axis_ticks_are_clean_at_any_range_and_never_collide() {
    dibl_ecs::figure::register_font().unwrap();
    for (lo, hi) in [(0.003, 0.05), (0.05, 2.5), (0.03, 2.6), (6.0, 11.0), (0.9, 1.1), (1e-3, 1e4), (0.2, 0.8), (1e-5, 1e8), (0.25, 0.35)] {
        for pixels in [150.0, 480.0, 1200.0] {
            let (ticks, minor) = plot::log_ticks(lo, hi, pixels, 12.0);
            assert!(ticks.len() >= 2, "{lo}..{hi} at {pixels} px: {ticks:?}");
            check_labels(&ticks);
            assert!(ticks.iter().all(|t| t.0 >= lo && t.0 <= hi) && ticks.windows(2).all(|w| w[0].0 < w[1].0));
            // Labels centred on their tick do not overlap, with a gap.
            let pos = |x: f64| (x.ln() - lo.ln()) / (hi.ln() - lo.ln()) * pixels;
            for w in ticks.windows(2) {
                let (a, b) = (dibl_ecs::figure::text_size(&w[0].1, 12.0).0 as f64, dibl_ecs::figure::text_size(&w[1].1, 12.0).0 as f64);
                if ticks.len() > 2 {
                    assert!(
                        pos(w[1].0) - pos(w[0].0) >= (a + b) / 2.0 + 4.0,
                        "{lo}..{hi} at {pixels} px: {:?} collide",
                        (&w[0].1, &w[1].1)
                    );
                }
            }
            // Unlabelled grid lines only between labelled decades, never a dense band.
            assert!(minor.len() <= 2 * ticks.len() + 2, "{minor:?}");
        }
    }
    // Few ticks where there is little room, more where there is much.
    assert!(plot::log_ticks(1e-3, 1e4, 150.0, 12.0).0.len() < plot::log_ticks(1e-3, 1e4, 1200.0, 12.0).0.len());
    for hi in [0.3, 0.6000000000000001, 1.0, 1e-4, 37.0, 0.0123, 5e6] {
        let (ticks, top) = plot::linear_ticks(hi, 6);
        check_labels(&ticks);
        assert!(top >= hi && top <= hi * 2.6 && (3..=12).contains(&ticks.len()), "{hi}: {ticks:?} top {top}");
        assert_eq!(ticks.last().map(|t| t.0), Some(top));
    }
    assert_eq!(
        plot::linear_ticks(0.6, 6).0.iter().map(|t| t.1.as_str()).collect::<Vec<_>>(),
        ["0", "0.1", "0.2", "0.3", "0.4", "0.5", "0.6"]
    );
}

#[test]
fn compare_strip_captions_fit_on_their_own_band_at_any_image_size() {
    dibl_ecs::figure::register_font().unwrap();
    let (w, h) = (32, 32);
    let names = ["reference", "kmeans-frame-long-name@256", "is@16"];
    let tiles: Vec<plot::Tile> = names
        .iter()
        .enumerate()
        .map(|(k, n)| plot::Tile {
            lines: vec![n.to_string(), format!("RMSE 0.01{k}")],
            swatch: (k > 0).then_some([200, 30, 30]),
            rgb: vec![128; w * h * 3],
        })
        .collect();
    let (rgb, sw, sh) = plot::strip(&tiles, w, h).unwrap();
    let lay = plot::StripLayout::of(&tiles, w, h, 4);
    assert_eq!((sw as usize, sh as usize), lay.size(h));
    let need = dibl_ecs::figure::text_size(names[1], plot::CAPTION_PX).0 as usize;
    assert!(lay.cell_w >= need + 20, "cell {} px for a caption {need} px wide", lay.cell_w);
    assert!(lay.scale * w >= plot::MIN_TILE_W, "a 32 px image is scaled up to be seen");
    let px = |x: usize, y: usize| &rgb[(y * sw as usize + x) * 3..][..3];
    for k in 0..tiles.len() {
        let (x0, y0) = lay.cell(k, h);
        // Text pixels in the band: how far right they reach, and none on the band's edges.
        let mut right = 0;
        for y in y0..y0 + lay.band_h {
            for x in x0..x0 + lay.cell_w {
                let p = px(x, y);
                if p[0] > 120 && p[1] > 120 && p[2] > 120 {
                    right = right.max(x - x0);
                    assert!(
                        x > x0 + 1 && x + 2 < x0 + lay.cell_w && y > y0 && y + 1 < y0 + lay.band_h,
                        "tile {k}: caption clipped at ({x}, {y})"
                    );
                }
            }
        }
        let text = dibl_ecs::figure::text_size(names[k], plot::CAPTION_PX).0 as usize;
        assert!(right as f64 >= 0.8 * text as f64, "tile {k}: the caption reaches {right} px of {text}: cut off");
        // The image under the band, scaled up.
        let (cx, cy) = (x0 + lay.cell_w / 2, y0 + lay.band_h + lay.scale * h / 2);
        assert_eq!(px(cx, cy), [128, 128, 128]);
    }
}

const STATIC_SUN: &str = "sun_path: [(90.0, 20.0)]";

#[test]
fn compare_gif_shows_every_frame_and_flicker() {
    use image::AnimationDecoder;
    let dir = temp_dir("compare-gif");
    let text = TINY.replace("sun_path: [(90.0, 20.0), (200.0, 40.0)]", STATIC_SUN);
    assert!(text.contains(STATIC_SUN));
    let scene = scene_in(&text, &dir);
    let names = vec!["crn@8".to_string(), "pixel@4".to_string()];
    let opts = CompareOptions {
        out: Some(dir.join("out")),
        cache: Some(dir.join("cache")),
        previews: 1,
        variants: Some(names.clone()),
        ..Default::default()
    };
    let report = compare(&scene, &opts).unwrap_or_else(|e| panic!("{e}"));
    let path = dir.join("out").join("compare.gif");
    assert!(report.files.contains(&path) && !dir.join("out").join("compare-2.gif").exists());
    let file = std::io::BufReader::new(std::fs::File::open(&path).unwrap());
    let frames: Vec<image::RgbaImage> =
        image::codecs::gif::GifDecoder::new(file).unwrap().into_frames().map(|f| f.unwrap().into_buffer()).collect();
    assert_eq!(frames.len(), 4, "one GIF frame per VEM frame");
    let cells = animation::image_cells(&report, &names, 24, 16);
    assert_eq!((frames[0].width() as usize) >= cells.iter().map(|c| c.1[0] + c.1[2]).max().unwrap(), true);
    // Mean absolute change of a tile between frames 0 and 1 (8-bit, over RGB).
    let change = |label: &str| {
        let [x, y, w, h] = cells.iter().find(|c| c.0 == label).unwrap_or_else(|| panic!("no cell {label}: {cells:?}")).1;
        let mut sum = 0.0;
        for yy in y..y + h {
            for xx in x..x + w {
                let (a, b) = (frames[0].get_pixel(xx as u32, yy as u32), frames[1].get_pixel(xx as u32, yy as u32));
                sum += (0..3).map(|c| (a[c] as f64 - b[c] as f64).abs()).sum::<f64>() / 3.0;
            }
        }
        sum / (w * h) as f64
    };
    // A static sky: the reference and the common-random-number method hold still, the
    // per-pixel method with fresh samples every frame flickers, in its image and its
    // difference from the reference.
    let (still, crn, flicker, diff) = (change("reference"), change("crn@8"), change("pixel@4"), change("pixel@4 − ref."));
    assert!(
        flicker > 4.0 * still.max(crn) + 1.0 && diff > 4.0 * still + 1.0,
        "reference {still}, crn@8 {crn}, pixel@4 {flicker} (difference {diff})"
    );
}

#[test]
fn compare_lights_png_is_labelled_with_a_legend_at_a_readable_size() {
    use dibl_ecs::systems::output::panel_size;
    assert_eq!(panel_size(128, 64), (512, 256));
    assert_eq!(panel_size(32, 16), (512, 256));
    assert_eq!(panel_size(600, 300), (600, 300));
    assert_eq!(panel_size(4096, 2048), (1024, 512));
    let dir = temp_dir("compare-lights-png");
    let text = TINY.replace("clusterer: PerFrame),\n    variants", "clusterer: KMeans(k: 4)),\n    variants");
    assert!(text.contains("KMeans(k: 4)),\n    variants"));
    let scene = scene_in(&text, &dir);
    let out = dir.join("play");
    dibl_ecs::app::play(
        scene,
        &dibl_ecs::app::PlayOptions { out: Some(out.clone()), progress: false, truth: None, reference_cache: None, ..Default::default() },
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let img = image::open(out.join("lights.png")).unwrap().to_rgb8();
    // A 32×16 map: 4 frames of 512×256 panels, each under a label band, then a legend.
    assert!(img.width() >= 512 && img.height() >= 4 * 256 + 3 * 20, "{}×{}", img.width(), img.height());
    let count = |c: [u8; 3], rows: std::ops::Range<u32>| {
        rows.flat_map(|y| (0..img.width()).map(move |x| (x, y))).filter(|&(x, y)| img.get_pixel(x, y).0 == c).count()
    };
    // Label bands: white text on a dark band above the first panel.
    assert!(count([255, 255, 255], 0..24) > 50, "no frame label");
    // Persistent lights (k-means) marked in red, with rings scaled with the panel.
    assert!(count([255, 40, 40], 24..24 + 256) > 40, "no persistent-light rings in frame 0");
    // The legend at the bottom: a red and a green ring with black text.
    let h = img.height();
    assert!(count([255, 40, 40], h - 80..h) > 10 && count([40, 255, 60], h - 80..h) > 10 && count([0, 0, 0], h - 80..h) > 200, "no legend");
}

#[test]
fn an_extra_variant_of_the_references_own_frames_scores_zero_and_is_marked_external() {
    let dir = temp_dir("compare-extra");
    let scene = scene_in(TINY, &dir);
    let opts = CompareOptions {
        out: Some(dir.join("first")),
        cache: Some(dir.join("cache")),
        previews: 2,
        variants: Some(vec!["default".into()]),
        ..Default::default()
    };
    let first = compare(&scene, &opts).unwrap_or_else(|e| panic!("{e}"));
    let pattern = external_copy(&first, &dir);
    let extra = dibl_ecs::compare::ExtraVariant { name: "other@64".into(), pattern: pattern.clone(), seconds: Some(2.5) };
    let report = compare(&scene, &CompareOptions { out: Some(dir.join("out")), extra_variants: vec![extra], ..opts })
        .unwrap_or_else(|e| panic!("{e}"));
    let names: Vec<&str> = report.variants.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(names, ["default", "other@64"]);
    let (method, x) = (&report.variants[0], &report.variants[1]);
    assert!(!method.external && x.external && x.schedule.is_none() && !x.uses_seed);
    // The reference's own frames: no error, no flicker beyond it, all its light.
    assert!(x.rmse.iter().chain(&x.rel_mse).chain(&x.e).all(|i| i.mean.abs() < 1e-9), "{:?} {:?} {:?}", x.rmse, x.rel_mse, x.e);
    assert!((x.brightness[0].mean - 1.0).abs() < 1e-9);
    assert!(method.rmse[1].mean > 1e-4, "the method is scored as before: {:?}", method.rmse);
    assert_eq!(x.per_frame.iter().filter(|f| f.e.is_some()).count(), 3, "E over the F − 1 pairs");
    assert_eq!((x.runs.len(), x.total_seconds.mean, x.per_frame_seconds.mean), (1, 2.5, 2.5 / 4.0));
    assert!(x.shadow_rays.mean.is_nan(), "shadow rays unknown");
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(report.out_dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["variants"][1]["external"], true);
    assert_eq!(json["variants"][0]["external"], false);
    assert_eq!(json["variants"][1]["group"], "other (external)");
    let md = std::fs::read_to_string(report.out_dir.join("report.md")).unwrap();
    assert!(md.contains("| other@64 (external) |") && md.contains("| 2.5000 | — |"), "{md}");
    let csv = std::fs::read_to_string(report.out_dir.join("report.csv")).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",external") && csv.lines().nth(2).unwrap().ends_with(",true"), "{csv}");
    // On the figures: the legend names the external curve.
    let svg = std::fs::read_to_string(report.out_dir.join("error_vs_time.svg")).unwrap();
    assert!(svg.contains("other@64 (external)"), "error_vs_time shows the external variant, marked");
    // (Not on pareto's log axes: its relMSE and E are 0.)
}

#[test]
fn the_cli_takes_extra_variants_and_refuses_bad_ones_naming_the_file() {
    let dir = temp_dir("compare-extra-cli");
    let scene = dir.join("tiny.ron");
    std::fs::write(&scene, TINY).unwrap();
    let (scene, out) = (scene.display().to_string(), dir.join("out").display().to_string());
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let pattern = frames.join("####.exr").display().to_string();
    let grey = vec![Vec3::splat(0.25); 24 * 16];
    for t in 0..4 {
        write_exr(&frames.join(format!("{t:04}.exr")), 24, 16, &grey).unwrap();
    }
    let base = ["compare", &scene, "--out", &out, "--variants", "default", "--previews", "0", "--reference-frames", &pattern];
    let with = |extra: &[&str]| cli(&[&base[..], extra].concat());
    let spec = format!("grey={pattern}");
    let ok = with(&["--extra-variant", &spec, "--extra-seconds", "grey=3"]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert!(String::from_utf8_lossy(&ok.stdout).contains("| grey (external) |"));
    let refused = |what: &str, extra: &[&str], needles: &[&str]| {
        let r = with(extra);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{what}: {err}");
        for n in needles {
            assert!(err.contains(n), "{what}: `{n}` not in {err}");
        }
    };
    refused("seconds of no extra variant", &["--extra-variant", &spec, "--extra-seconds", "gray=3"], &["gray"]);
    refused("no NAME=", &["--extra-variant", &pattern], &["NAME=VALUE"]);
    refused("a scene variant's name", &["--extra-variant", &format!("kmeans={pattern}")], &["kmeans"]);
    refused("a name that would break a table", &["--extra-variant", &format!("a|b={pattern}")], &["a|b", "letters"]);
    write_exr(&frames.join("0002.exr"), 12, 16, &grey[..12 * 16]).unwrap();
    let other = dir.join("other");
    std::fs::create_dir_all(&other).unwrap();
    for t in 0..4 {
        write_exr(&other.join(format!("{t:04}.exr")), 24, 16, &grey).unwrap();
    }
    // The reference from `other`, the extra variant from `frames` with a wrong-sized frame.
    let good = other.join("####.exr").display().to_string();
    let r = cli(&["compare", &scene, "--out", &out, "--variants", "default", "--reference-frames", &good, "--extra-variant", &spec]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(err.contains("0002.exr") && err.contains("12×16"), "{err}");
    write_exr(&frames.join("0002.exr"), 24, 16, &grey).unwrap();
    std::fs::remove_file(frames.join("0003.exr")).unwrap();
    let r = cli(&["compare", &scene, "--out", &out, "--variants", "default", "--reference-frames", &good, "--extra-variant", &spec]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(err.contains("0003.exr"), "a missing frame is named: {err}");
    let mut bad = grey.clone();
    bad[7] = Vec3::new(-1.0, 0.0, 0.0);
    write_exr(&frames.join("0003.exr"), 24, 16, &bad).unwrap();
    let r = cli(&["compare", &scene, "--out", &out, "--variants", "default", "--reference-frames", &good, "--extra-variant", &spec]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(err.contains("0003.exr") && err.contains("(7, 0)") && err.contains("non-negative"), "an invalid pixel is named: {err}");
}

/// A camera that turns from a box on its left to the box, nearer, on its right: the pixels
/// that see geometry in frame 0 see the sky in frame 1.
const TURNING: &str = r#"Scene(
    name: "turning",
    camera: (eye: (0.0, 1.0, 6.0), target: (2.0, 1.0, 0.0), fov_y: 40.0, width: 32, height: 24,
        motion: (keys: [(frame: 0), (frame: 1, eye: (0.0, 1.0, 4.5), target: (-2.0, 1.0, 0.0))])),
    geometry: [ Box(min: (-0.5, 0.0, -0.5), max: (0.5, 2.0, 0.5), albedo: (0.7, 0.7, 0.7)) ],
    environment: SunSky(width: 64, height: 32, frames: 2, sun_path: [(90.0, 25.0)]),
    output: (formats: [Exr]),
    schedule: (seed: 2, sampler: Importance(samples: 16), clusterer: PerFrame),
    variants: [(name: "reference", schedule: (seed: 9, sampler: Importance(samples: 1), clusterer: PerFrame, shading: Reference(spp: 16)))],
)"#;

#[test]
fn under_a_moving_camera_each_frame_is_scored_over_its_own_surface_pixels() {
    let dir = temp_dir("compare-moving");
    let scene = scene_in(TURNING, &dir);
    assert!(!scene.holds_still());
    let opts = CompareOptions {
        out: Some(dir.join("moving")),
        cache: Some(dir.join("cache")),
        previews: 0,
        variants: Some(vec!["default".into()]),
        ..Default::default()
    };
    let moving = compare(&scene, &opts).unwrap_or_else(|e| panic!("{e}"));
    // Each frame's surface pixels, from the static scene of that frame's camera.
    let still: Vec<usize> = (0..2)
        .map(|t| {
            let mut s = scene_in(TURNING, &dir);
            s.camera = scene.camera.at(t);
            assert!(s.holds_still());
            let o = CompareOptions { out: Some(dir.join(format!("still{t}"))), cache: Some(dir.join(format!("cache{t}"))), ..opts.clone() };
            compare(&s, &o).unwrap_or_else(|e| panic!("{e}")).surface_pixels
        })
        .collect();
    assert!(still[0] > 0 && still[1] > 0 && still[0] != still[1], "{still:?}");
    assert_eq!(moving.surface_pixels, (still[0] + still[1]) / 2);
    // Over frame 0's pixels, frame 1 would compare sky with the same sky: a ratio of exactly 1.
    let frames = &moving.variants[0].runs[0].per_frame;
    assert!(
        frames.iter().all(|f| f.brightness.is_finite() && f.brightness != 1.0),
        "{:?}",
        frames.iter().map(|f| f.brightness).collect::<Vec<_>>()
    );
    // An external reference poses its masks per frame as the rendered one records them.
    let pattern = external_copy(&moving, &dir);
    let external =
        compare(&scene, &CompareOptions { out: Some(dir.join("external")), reference_frames: Some(pattern), cache: None, ..opts })
            .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(external.surface_pixels, moving.surface_pixels);
    for (a, b) in external.variants[0].runs[0].per_frame.iter().zip(frames) {
        assert!((a.brightness - b.brightness).abs() <= 1e-9 * b.brightness.abs(), "{} vs {}", a.brightness, b.brightness);
    }
}
