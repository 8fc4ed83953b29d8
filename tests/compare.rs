//! `compare` end to end on a tiny scene: every report file is written with finite numbers,
//! a method identical to the reference scores exactly 0, and the second run takes the
//! reference from the cache.

use crate::common::{scene_in, temp_dir};
use dibl_ecs::compare::{compare, CompareOptions};
use dibl_ecs::scene::{Assets, Overrides, Scene};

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
    assert_eq!(report.reference.params.config.spp, 64);
    assert_eq!(report.reference.frames_rendered, 4);
    for v in &report.variants {
        let nums = [v.rmse, v.rel_mse, v.e].concat();
        assert!(nums.iter().chain(&v.brightness).all(|x| x.is_finite()), "{}: {nums:?} {:?}", v.name, v.brightness);
        assert_eq!(v.per_frame.len(), 4);
        assert_eq!(v.per_frame.iter().filter(|f| f.e.is_some()).count(), 3, "E(t) is defined for F − 1 pairs");
        assert!(v.total_seconds > 0.0 && v.shadow_rays > 0);
    }
    assert!(report.reference.noise_rmse.iter().chain(&report.reference.noise_e).all(|x| x.is_finite() && *x > 0.0));
    // The same estimator with the same seed reproduces the reference bit for bit.
    let copy = &report.variants[5];
    assert_eq!((copy.rmse, copy.e, copy.brightness[0]), ([0.0; 2], [0.0; 2], 1.0));
    let default = &report.variants[0];
    assert!(default.rmse[1] > 0.0 && default.e[1] > 0.0 && default.lights_alive == Some(8.0));
    assert_eq!(report.variants[4].lights_alive, None, "per-pixel shading has no lights");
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
    assert_eq!(std::fs::read_to_string(out.join("report-frames.csv")).unwrap().lines().count(), 1 + 6 * 4 + 4);
    let strip = image::open(out.join("preview_0003.png")).unwrap();
    assert_eq!((strip.width(), strip.height()), (4 * 24 + 3 * 4, 2 * (16 + 22) + 4), "7 tiles, four per row");
    assert!(image::open(out.join("error_vs_time.png")).unwrap().width() > 100);
    // Methods are scored in memory: no frame files unless asked for.
    assert!(!out.join("default").join("frames").exists(), "compare wrote frames nobody asked for");
    assert!(out.join("default").join("run.json").exists());
    // Again: the reference comes from the cache, and every score is the same.
    let again = compare(&scene, &CompareOptions { variants: Some(vec!["default".into(), "pixel@4".into()]), ..opts.clone() }).unwrap();
    assert_eq!(again.reference.frames_rendered, 0);
    assert_eq!(again.reference.noise_e, report.reference.noise_e);
    assert_eq!(again.variants.len(), 2);
    assert_eq!((again.variants[0].rmse, again.variants[0].e), (default.rmse, default.e));
    assert_eq!(again.variants[1].e, report.variants[4].e);
    // Asked for, the frames are written, and the scores do not change.
    let written = compare(&scene, &CompareOptions { variants: Some(vec!["kmeans".into()]), write_frames: true, ..opts.clone() }).unwrap();
    assert!(out.join("kmeans").join("frames").join("0003.exr").exists());
    assert_eq!((written.variants[0].rmse, written.variants[0].e), (report.variants[3].rmse, report.variants[3].e));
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
    assert!(report.variants.iter().all(|v| v.e.iter().all(|e| e.is_finite())));
}
