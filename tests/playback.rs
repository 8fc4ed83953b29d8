//! Playback: the incremental sum over lights and masks traced up front give the bytes of the
//! direct path (every shadow ray traced, every frame summed from zero), for every radiance
//! mode, on 1 and 2 threads and in shards that start mid-sequence; `run.json` states the
//! reuse bound and the up-front masks' memory.

use crate::common::temp_dir;
use std::path::Path;
use std::process::Command;

/// 8 frames, k-means lights that live several frames; 40×30 pixels (the last row of 8×8
/// blocks is partial).
const SCENE: &str = r#"Scene(
    name: "playback",
    camera: (eye: (4.0, 3.0, 6.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 40, height: 30),
    geometry: [
        Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
        Box(min: (-1.0, 0.0, -1.0), max: (1.0, 1.5, 1.0), albedo: (0.7, 0.3, 0.2)),
    ],
    environment: SunSky(width: 64, height: 32, frames: 8, sun_path: [(90.0, 20.0), (200.0, 40.0)]),
    output: (formats: [Exr], exposure: -3.0),
    schedule: (seed: 2, sampler: Importance(samples: 64),
        clusterer: KMeans(k: 24, gamma: 0.25, radiance: RADIANCE), shading: Tiles(masks: MASKS)),
)"#;

fn play(scene: &Path, out: &Path, threads: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["play", scene.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend(extra);
    let r = Command::new(env!("CARGO_BIN_EXE_dibl-ecs")).args(&args).env("RAYON_NUM_THREADS", threads).output().unwrap();
    assert!(r.status.success(), "{args:?}: {}", String::from_utf8_lossy(&r.stderr));
    let run = std::fs::read_dir(out).unwrap().map(|e| e.unwrap().path()).find(|p| {
        let n = p.file_name().unwrap().to_string_lossy().into_owned();
        n.starts_with("run") && n.ends_with(".json")
    });
    serde_json::from_slice(&std::fs::read(run.expect("a run report")).unwrap()).unwrap()
}

fn frame(dir: &Path, t: u32) -> Vec<u8> {
    std::fs::read(dir.join(format!("frames/{t:04}.exr"))).unwrap_or_else(|e| panic!("{}: frame {t}: {e}", dir.display()))
}

#[test]
fn incremental_sums_and_up_front_masks_give_the_direct_paths_bytes() {
    let dir = temp_dir("playback");
    for radiance in ["SpanAverage", "PerFrame", "Exact"] {
        let write = |masks: &str| {
            let p = dir.join(format!("{radiance}-{masks}.ron"));
            std::fs::write(&p, SCENE.replace("RADIANCE", radiance).replace("MASKS", masks)).unwrap();
            p
        };
        let (birth, front) = (write("OnBirth"), write("UpFront"));
        let out = |name: &str| dir.join(format!("{radiance}-{name}"));
        let direct = play(&birth, &out("direct"), "2", &["--no-reuse"]);
        let mut runs = vec![("direct", direct.clone())];
        for (name, scene, threads, extra) in [
            ("reuse-2", &birth, "2", &[][..]),
            ("reuse-1", &birth, "1", &[]),
            ("up-front-2", &front, "2", &[]),
            ("up-front-1", &front, "1", &[]),
            ("shard-a", &birth, "2", &["--frames", "0..3"]),
            ("shard-b", &birth, "1", &["--frames", "3..8"]),
            ("front-shard-b", &front, "2", &["--frames", "5..8"]),
        ] {
            runs.push((name, play(scene, &out(name), threads, extra)));
        }
        for (name, run) in &runs[1..] {
            let (a, b) = (run["frames"][0].as_u64().unwrap() as u32, run["frames"][1].as_u64().unwrap() as u32);
            for t in a..b {
                assert!(frame(&out(name), t) == frame(&out("direct"), t), "{radiance}, {name}: frame {t} differs from the direct path");
            }
        }
        // The direct path sums every frame from zero; the reuse keeps the exact sum of
        // constant-radiance lights (SpanAverage) from frame to frame.
        let sum = |run: &serde_json::Value, k: &str| run["reports"]["shade_tiles"][k].as_u64().unwrap();
        assert_eq!(sum(&direct, "frames_updated"), 0, "{radiance}");
        let reuse = &runs[1].1;
        if radiance == "SpanAverage" {
            assert!(sum(reuse, "frames_updated") >= 4, "{radiance}: {}", reuse["reports"]["shade_tiles"]);
        }
        // The reuse bound: lights alive ÷ lights traced, > 1 for lights that persist, and
        // the traced lights are what the reuse traced.
        let stats = &reuse["stats"];
        let alive: u64 = stats["lights_active"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).sum();
        let new: u64 = stats["lights_new"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).sum();
        let b = reuse["reuse_bound"].as_f64().unwrap();
        assert!((b - alive as f64 / new as f64).abs() < 1e-12 && b > 1.5, "{radiance}: B = {b}, {alive} / {new}");
        assert!(reuse["playback_frames_per_second"].as_f64().unwrap() > 0.0);
        // Up front: every light of the rendered frames traced once before the first frame, 1 bit
        // per sample each, in whole 8×8 blocks (40×32 samples for 40×30).
        let front = &runs[3].1;
        let tm = &front["reports"]["trace_masks"];
        let masks = tm["masks"].as_u64().unwrap();
        assert_eq!(tm["mask_bytes"].as_u64().unwrap(), masks * 5 * 4 * 8, "{tm}");
        assert!(masks >= new.min(24) && masks <= 24, "{radiance}: {masks} masks, {new} lights traced on birth");
        assert!(tm["bits_per_sample_per_light"].as_f64().unwrap() <= 40.0 * 32.0 / (40.0 * 30.0) + 1e-12);
        // No light moves: the frames trace nothing.
        let rays: u64 = front["stats"]["shadow_rays"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).sum();
        assert_eq!(rays, 0, "{radiance}: frames traced after the masks were traced up front");
    }
}
