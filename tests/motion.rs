//! Moving cameras and objects, through scene files and `play`: a moving sequence is, frame
//! by frame, the static scene of that frame's poses (bit for bit); a moving blade's shadow
//! lands where the light's direction puts it; the white furnace holds while things move;
//! shards and thread counts give the same bytes; bad keys are refused naming the key.

use crate::common::temp_dir;
use dibl_ecs::camera::Camera;
use dibl_ecs::scene::{parse_ron, to_ron, Assets, Scene, SceneFile, TransformKey};
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::process::Command;

fn dibl(args: &[&str], threads: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dibl-ecs")).args(args).env("RAYON_NUM_THREADS", threads).output().unwrap()
}

/// Play the scene `text` (written to `dir/<name>.ron`, output to `dir/<name>-out`) and
/// assert it is refused with exit 2; its stderr and output folder.
fn play_refused(dir: &Path, name: &str, text: &str) -> (String, PathBuf) {
    let scene = dir.join(format!("{name}.ron"));
    std::fs::write(&scene, text).unwrap();
    let out = dir.join(format!("{name}-out"));
    let r = dibl(&["play", scene.to_str().unwrap(), "--out", out.to_str().unwrap()], "1");
    let err = String::from_utf8_lossy(&r.stderr).into_owned();
    assert_eq!(r.status.code(), Some(2), "{name}: {err}");
    (err, out)
}

fn play(scene: &Path, out: &Path, extra: &[&str], threads: &str) {
    let mut args = vec!["play", scene.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let r = dibl(&args, threads);
    assert!(r.status.success(), "{}: {}", scene.display(), String::from_utf8_lossy(&r.stderr));
}

/// Frame `t`'s linear RGB image and its size.
fn frame(out: &Path, t: u32) -> (Vec<Vec3>, usize, usize) {
    let p = out.join(format!("frames/{t:04}.exr"));
    let m = dibl_ecs::envmap::io::decode_env(&p, &std::fs::read(&p).unwrap(), 1 << 24).unwrap();
    (m.texels, m.width, m.height)
}

/// A camera circling a box on a plane (Catmull-Rom through three keys, the fov widening),
/// the box turning and sliding, a sun moving: persistent k-means lights, shadows on.
const MOVING: &str = r#"Scene(
    name: "moving",
    camera: (eye: (6.0, 3.0, 6.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 40, height: 30,
        motion: (interpolation: CatmullRom, keys: [
            (frame: 0),
            (frame: 2, eye: (-2.0, 4.0, 7.5), fov_y: 46.0),
            (frame: 5, eye: (-7.0, 3.0, 2.0), target: (0.0, 1.0, 0.0), up: (0.1, 1.0, 0.0)),
        ])),
    geometry: [
        Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
        Box(min: (-1.0, 0.0, -1.0), max: (1.0, 1.5, 1.0), albedo: (0.7, 0.3, 0.2),
            motion: (pivot: (0.0, 0.0, 0.0), keys: [(frame: 1), (frame: 4, translate: (1.5, 0.0, -0.5), rotate: (0.0, 50.0, 0.0), scale: 0.8)])),
        Sphere(center: (-2.5, 0.8, 1.0), radius: 0.8, albedo: (0.3, 0.6, 0.3), segments: 16),
    ],
    environment: SunSky(width: 64, height: 32, frames: 6, sun_path: [(90.0, 25.0), (200.0, 45.0)]),
    output: (exposure: -3.0, formats: [Exr, Png]),
    schedule: (seed: 2, sampler: Importance(samples: 64), clusterer: KMeans(k: 24)),
)"#;

/// The static scene of frame `t` of `moving`: the camera at `t`, every moving entry's
/// motion replaced by one key holding its transform at `t`.
fn static_at(moving: &SceneFile, t: u32) -> SceneFile {
    let mut s = moving.clone();
    s.camera = moving.camera.at(t);
    for g in &mut s.geometry {
        use dibl_ecs::scene::GeometryConfig::*;
        let m = match g {
            Obj { motion, .. } | Plane { motion, .. } | Quad { motion, .. } | Sphere { motion, .. } | Box { motion, .. } => motion,
        };
        if let Some(m) = m {
            let key = m.key_at(t);
            m.keys = vec![TransformKey { frame: 0, ..key }];
        }
    }
    s
}

#[test]
fn a_moving_sequence_is_bit_for_bit_each_frame_rendered_as_its_own_static_scene() {
    let dir = temp_dir("motion-static");
    let scene = dir.join("moving.ron");
    std::fs::write(&scene, MOVING).unwrap();
    let full = dir.join("full");
    play(&scene, &full, &[], "2");
    let lights = full.join("lights.ron");
    let file: SceneFile = parse_ron(MOVING).unwrap();
    let mut distinct = std::collections::HashSet::new();
    for t in 0..6 {
        let one = dir.join(format!("static-{t}.ron"));
        let text = to_ron(&static_at(&file, t));
        std::fs::write(&one, &text).unwrap();
        let parsed = Scene::load(&one).unwrap();
        assert!(!parsed.camera_moves() && parsed.moving_geometry().is_empty(), "frame {t}'s scene is static: {text}");
        // The static scene keeps the shadow masks across frames; the moving one cannot.
        let plan =
            String::from_utf8_lossy(&dibl(&["plan", one.to_str().unwrap(), "--lights", lights.to_str().unwrap()], "1").stdout).into_owned();
        assert!(plan.split("left out:").next().unwrap().contains("cache_visibility"), "{plan}");
        let out = dir.join(format!("static-{t}"));
        play(&one, &out, &["--lights", lights.to_str().unwrap(), "--frames", &format!("{t}..{}", t + 1)], "1");
        let name = format!("frames/{t:04}.exr");
        let (a, b) = (std::fs::read(full.join(&name)).unwrap(), std::fs::read(out.join(&name)).unwrap());
        assert!(a == b, "frame {t}: the moving sequence differs from its static scene");
        distinct.insert(a);
    }
    assert_eq!(distinct.len(), 6, "every frame shows another pose");
    let plan = String::from_utf8_lossy(&dibl(&["plan", scene.to_str().unwrap()], "1").stdout).into_owned();
    let (scheduled, left_out) = plan.split_once("left out:").unwrap();
    let per_frame = scheduled.split("per frame:").nth(1).unwrap();
    for s in ["pose_camera", "pose_meshes", "build_bvh", "trace_primary"] {
        assert!(per_frame.contains(s), "{s} not per frame:\n{plan}");
    }
    assert!(!per_frame.contains("cache_visibility"), "{plan}");
    assert!(left_out.contains("cache_visibility: geometry[1] move"), "{plan}");
    assert!(left_out.contains("build_bvh (once)") && left_out.contains("trace_primary (once)"), "{plan}");
    // A moving camera over static geometry: the BVH stays built once, the masks still go.
    let camera_only = dir.join("camera-only.ron");
    std::fs::write(&camera_only, MOVING.replace("(frame: 4, translate: (1.5, 0.0, -0.5), rotate: (0.0, 50.0, 0.0), scale: 0.8)", ""))
        .unwrap();
    let plan = String::from_utf8_lossy(&dibl(&["plan", camera_only.to_str().unwrap()], "1").stdout).into_owned();
    let (scheduled, left_out) = plan.split_once("left out:").unwrap();
    assert!(scheduled.split("per frame:").next().unwrap().contains("build_bvh"), "{plan}");
    assert!(left_out.contains("cache_visibility: the camera moves"), "{plan}");
}

#[test]
fn shards_and_thread_counts_give_the_full_runs_bytes_with_moving_camera_and_objects() {
    let dir = temp_dir("motion-shards");
    let scene = dir.join("moving.ron");
    std::fs::write(&scene, MOVING).unwrap();
    let (one, two) = (dir.join("one"), dir.join("two"));
    play(&scene, &one, &[], "1");
    play(&scene, &two, &[], "2");
    let lights = one.join("lights.ron");
    assert!(std::fs::read(&lights).unwrap() == std::fs::read(two.join("lights.ron")).unwrap());
    let shards = dir.join("shards");
    for (range, threads) in [("0..2", "2"), ("2..5", "1"), ("5..6", "2")] {
        play(&scene, &shards, &["--lights", lights.to_str().unwrap(), "--frames", range], threads);
    }
    for t in 0..6 {
        for ext in ["exr", "png"] {
            let name = format!("frames/{t:04}.{ext}");
            let a = std::fs::read(one.join(&name)).unwrap();
            assert!(a == std::fs::read(two.join(&name)).unwrap(), "{name}: 1 and 2 threads differ");
            assert!(a == std::fs::read(shards.join(&name)).unwrap(), "{name}: the shard differs from the full run");
        }
    }
}

#[test]
fn a_moving_blades_shadow_lands_where_the_light_puts_it_in_every_frame() {
    // A horizontal blade 1 above a plane slides +0.5 in x per frame; the only light is a
    // 0.5° lamp at 30° elevation towards +X, so the blade's shadow is the blade moved by
    // −cot 30° = −√3 in x: x ∈ [−0.5, 0.5] − √3 + 0.5·t, z ∈ [−1, 1]. The camera looks
    // straight down.
    let text = r#"Scene(name: "blade",
        camera: (eye: (0.0, 10.0, 0.0), target: (0.0, 0.0, 0.0), up: (0.0, 0.0, -1.0), fov_y: 30.0, width: 96, height: 48),
        geometry: [
            Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 30.0, albedo: (0.5, 0.5, 0.5)),
            Quad(corner: (-0.5, 1.0, -1.0), edge_u: (1.0, 0.0, 0.0), edge_v: (0.0, 0.0, 2.0), albedo: (0.5, 0.5, 0.5),
                motion: (keys: [(frame: 0), (frame: 3, translate: (1.5, 0.0, 0.0))])),
        ],
        environment: Constant(radiance: (0.0, 0.0, 0.0), width: 256, height: 128, frames: 4,
            lamps: [(azimuth: 90.0, elevation: 30.0, diameter: 0.5, radiance: (50000.0, 50000.0, 50000.0))]),
        output: (formats: [Exr]),
        schedule: (seed: 3, sampler: Importance(samples: 64), clusterer: PerFrame))"#;
    let dir = temp_dir("motion-shadow");
    let scene_path = dir.join("blade.ron");
    std::fs::write(&scene_path, text).unwrap();
    let out = dir.join("out");
    play(&scene_path, &out, &[], "2");
    let scene = Scene::parse(text, &scene_path, Assets::Dir(dir.clone())).unwrap();
    for t in 0..4u32 {
        let (img, w, h) = frame(&out, t);
        let cam = Camera::new(&scene.camera.at(t));
        let tx = 0.5 * t as f32;
        let shift = 3f32.sqrt();
        let (edge0, edge1) = (-0.5 - shift + tx, 0.5 - shift + tx);
        // One pixel's width on the plane. The lights lie within the lamp's texel (1.4° at
        // this map size), which moves an edge by at most 4 · 0.7° ≈ 0.05 (half a pixel).
        let px = 2.0 * 10.0 * cam.tan_half_fov / h as f32;
        let lit = img.iter().map(|c| c.y).fold(0.0f32, f32::max);
        assert!(lit > 0.0, "frame {t}: nothing lit");
        let (mut shadow_sum, mut shadow_n, mut checked) = (0.0f64, 0usize, 0usize);
        for (k, c) in img.iter().enumerate() {
            let (i, j) = (k % w, k / w);
            let d = cam.ray_dir(i as f32 + 0.5, j as f32 + 0.5);
            let at = |y: f32| cam.eye + d * ((cam.eye.y - y) / -d.y);
            let (ground, blade) = (at(0.0), at(1.0));
            if ground.z.abs() > 0.8 {
                continue; // outside the shadow's middle: its z ends are not what is checked
            }
            if (blade.x - tx).abs() < 0.5 + px && blade.z.abs() < 1.0 + px {
                continue; // the blade itself hides the ground here
            }
            if (ground.x - edge0).abs() < 1.5 * px || (ground.x - edge1).abs() < 1.5 * px {
                continue; // a pixel on the edge is partly lit
            }
            let in_shadow = ground.x > edge0 && ground.x < edge1;
            checked += 1;
            if in_shadow {
                assert!(c.y < 0.02 * lit, "frame {t}: pixel ({i}, {j}) at x = {} should be in the shadow, is {}", ground.x, c.y);
                shadow_sum += ground.x as f64;
                shadow_n += 1;
            } else {
                assert!(c.y > 0.9 * lit, "frame {t}: pixel ({i}, {j}) at x = {} should be lit, is {} of {lit}", ground.x, c.y);
            }
        }
        assert!(checked > 800 && shadow_n > 40, "frame {t}: {checked} pixels checked, {shadow_n} in the shadow");
        let centre = shadow_sum / shadow_n as f64;
        let expected = (tx - shift) as f64;
        assert!((centre - expected).abs() < 0.5 * px as f64, "frame {t}: shadow centred at x = {centre}, expected {expected}");
    }
}

#[test]
fn the_white_furnace_holds_while_camera_and_sphere_move() {
    // Constant radiance 1, albedo 0.5, one convex sphere moving, turning and growing, seen by
    // a circling camera: every pixel is the sphere at 0.5 or the environment at 1.
    let text = r#"Scene(name: "furnace-moving",
        camera: (eye: (0.0, 0.0, 5.0), target: (0.0, 0.0, 0.0), fov_y: 45.0, width: 48, height: 48,
            motion: (interpolation: CatmullRom, keys: [(frame: 0), (frame: 2, eye: (4.0, 1.0, 3.0)), (frame: 4, eye: (5.0, -1.0, -1.0), target: (0.5, 0.0, 0.0))])),
        geometry: [ Sphere(center: (0.0, 0.0, 0.0), radius: 1.0, albedo: (0.5, 0.5, 0.5), segments: 48,
            motion: (pivot: (0.0, 0.0, 0.0), keys: [(frame: 0), (frame: 4, translate: (0.5, 0.3, 0.0), rotate: (30.0, 120.0, 0.0), scale: 1.4)])) ],
        environment: Constant(radiance: (1.0, 1.0, 1.0), frames: 5),
        output: (formats: [Exr]),
        schedule: (seed: 4, sampler: Importance(samples: 8192, xi: Stratified), clusterer: PerFrame))"#;
    let dir = temp_dir("motion-furnace");
    let scene = dir.join("furnace.ron");
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("out");
    play(&scene, &out, &[], "2");
    let mut hits_per_frame = Vec::new();
    for t in 0..5 {
        let (img, _, _) = frame(&out, t);
        let sphere: Vec<f64> = img.iter().filter(|c| c.y != 1.0).map(|c| c.y as f64).collect();
        assert!(sphere.len() > 300, "frame {t}: the sphere covers {} pixels", sphere.len());
        let mean = sphere.iter().sum::<f64>() / sphere.len() as f64;
        assert!((mean - 0.5).abs() < 0.01, "frame {t}: mean of the sphere's pixels {mean}, not albedo × L = 0.5");
        let worst = sphere.iter().map(|x| (x - 0.5).abs()).fold(0.0, f64::max);
        assert!(worst < 0.1, "frame {t}: a pixel strays {worst} from 0.5 (self-shadowing of a convex object)");
        hits_per_frame.push(sphere.len());
    }
    assert!(hits_per_frame.windows(2).any(|w| w[0] != w[1]), "the sphere grows on screen: {hits_per_frame:?}");
}

#[test]
fn bad_keys_exit_2_naming_the_key_and_write_nothing() {
    let dir = temp_dir("motion-bad");
    let base = |camera_motion: &str, box_motion: &str| {
        format!(
            r#"Scene(name: "bad",
            camera: (eye: (0.0, 0.0, 5.0), target: (0.0, 0.0, 0.0), fov_y: 40.0, width: 8, height: 8{camera_motion}),
            geometry: [ Plane(center: (0.0, -1.0, 0.0), normal: (0.0, 1.0, 0.0), size: 10.0, albedo: (0.5, 0.5, 0.5)),
                Box(min: (-1.0, -1.0, -1.0), max: (1.0, 1.0, 1.0), albedo: (0.5, 0.5, 0.5){box_motion}) ],
            environment: Constant(radiance: (1.0, 1.0, 1.0), frames: 8),
            schedule: (sampler: Importance(samples: 4), clusterer: PerFrame))"#
        )
    };
    let cases = [
        (base(", motion: (keys: [(frame: 0), (frame: 8, eye: (1.0, 0.0, 5.0))])", ""), "camera.motion.keys[1].frame", "0..8"),
        (base(", motion: (keys: [(frame: 2), (frame: 1)])", ""), "camera.motion.keys[1].frame", "ascending"),
        (base("", ", motion: (keys: [(frame: 1), (frame: 1, translate: (1.0, 0.0, 0.0))])"), "geometry[1].motion.keys[1].frame", "duplicate"),
        (base("", ", motion: (keys: [])"), "geometry[1].motion.keys", "at least one key"),
        // Up turns from +Y to −Y through the view direction: fine at both keys, parallel
        // (zero here) at frame 1 only.
        (base(", motion: (keys: [(frame: 0, up: (0.0, 1.0, -1.0)), (frame: 2, up: (0.0, -1.0, -1.0))])", ""), "camera.motion.keys[1].up", "at frame 1"),
        (base(", motion: (keys: [(frame: 0), (frame: 3, eye: (0.0, 0.0, 0.0))])", ""), "camera.motion.keys[1].target", "at frame 3"),
        // A spline swings the scale below 0 between positive keys.
        (
            base("", ", motion: (interpolation: CatmullRom, keys: [(frame: 0, scale: 3.0), (frame: 1, scale: 0.05), (frame: 5, scale: 0.05), (frame: 6, scale: 3.0)])"),
            "geometry[1].motion.keys[2].scale",
            "at frame 2",
        ),
        (base(", motion: (keys: [(frame: 0, fov_y: 200.0)])", ""), "camera.motion.keys[0].fov_y", "(0, 180)"),
    ];
    for (k, (text, field, words)) in cases.iter().enumerate() {
        let (err, out) = play_refused(&dir, &format!("bad{k}"), text);
        assert!(err.contains(field) && err.contains(words), "case {k}: wanted `{field}` and `{words}` in: {err}");
        assert!(!out.exists(), "case {k}: wrote {}", out.display());
    }
}

#[test]
fn a_camera_without_moving_keys_renders_the_static_cameras_bytes() {
    // One key equal to the camera, or keys that do not change: not a moving camera (the
    // plan keeps the once-only primary rays) and the same bytes as no motion at all.
    let text = r#"Scene(name: "still",
        camera: (eye: (4.0, 3.0, 6.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 24, height: 16MOTION),
        geometry: [ Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
            Box(min: (-1.0, 0.0, -1.0), max: (1.0, 1.5, 1.0), albedo: (0.7, 0.3, 0.2)) ],
        environment: SunSky(width: 32, height: 16, frames: 3, sun_path: [(90.0, 20.0)]),
        output: (formats: [Exr]),
        schedule: (seed: 2, sampler: Importance(samples: 16), clusterer: KMeans(k: 8)))"#;
    let dir = temp_dir("motion-still");
    let mut outputs = Vec::new();
    for (k, motion) in
        ["", ", motion: (keys: [(frame: 1)])", ", motion: (keys: [(frame: 0, fov_y: 40.0), (frame: 2, eye: (4.0, 3.0, 6.0))])"]
            .iter()
            .enumerate()
    {
        let scene = dir.join(format!("still{k}.ron"));
        std::fs::write(&scene, text.replace("MOTION", motion)).unwrap();
        assert!(!Scene::load(&scene).unwrap().camera_moves(), "{motion}");
        let out = dir.join(format!("out{k}"));
        play(&scene, &out, &[], "2");
        outputs.push((0..3).map(|t| std::fs::read(out.join(format!("frames/{t:04}.exr"))).unwrap()).collect::<Vec<_>>());
    }
    assert!(outputs[0] == outputs[1] && outputs[1] == outputs[2]);
}

#[test]
fn catmull_rom_keys_that_do_not_move_pose_the_same_in_every_shard() {
    // Equal Catmull-Rom keys, for a mesh and for the camera: not moving, so posed once at
    // the shard's start; every shard must hold the pose the full run holds.
    let text = r#"Scene(name: "cr-still",
        camera: (eye: (6.0, 3.0, 6.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 40, height: 30,
            motion: (interpolation: CatmullRom, keys: [(frame: 0, eye: (6.1, 3.3, 5.7)), (frame: 5, eye: (6.1, 3.3, 5.7))])),
        geometry: [
            Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
            Box(min: (-1.0, 0.0, -1.0), max: (1.0, 1.5, 1.0), albedo: (0.7, 0.3, 0.2),
                motion: (interpolation: CatmullRom, keys: [(frame: 0, translate: (3.0, 0.0, 0.0), rotate: (0.0, 15.0, 0.0), scale: 0.7),
                    (frame: 5, translate: (3.0, 0.0, 0.0), rotate: (0.0, 15.0, 0.0), scale: 0.7)])),
        ],
        environment: SunSky(width: 64, height: 32, frames: 6, sun_path: [(90.0, 25.0), (200.0, 45.0)]),
        output: (exposure: -3.0, formats: [Exr]),
        schedule: (seed: 2, sampler: Importance(samples: 32), clusterer: KMeans(k: 12)))"#;
    let dir = temp_dir("motion-cr-still");
    let scene = dir.join("still.ron");
    std::fs::write(&scene, text).unwrap();
    let s = Scene::load(&scene).unwrap();
    assert!(s.holds_still(), "equal keys do not move");
    let full = dir.join("full");
    play(&scene, &full, &[], "2");
    let lights = full.join("lights.ron");
    let shards = dir.join("shards");
    for range in ["0..1", "1..2", "2..6"] {
        play(&scene, &shards, &["--lights", lights.to_str().unwrap(), "--frames", range], "2");
    }
    for t in 0..6 {
        let name = format!("frames/{t:04}.exr");
        assert!(std::fs::read(full.join(&name)).unwrap() == std::fs::read(shards.join(&name)).unwrap(), "{name}: the shard differs");
    }
    // And the pose itself is the keys' value, exactly, at every frame.
    for t in 0..6 {
        assert_eq!(s.camera.at(t).eye, [6.1, 3.3, 5.7], "frame {t}");
    }
}

#[test]
fn triangles_moved_or_placed_beyond_reach_exit_2_naming_the_entry_or_key() {
    // Finite but huge: the BVH builder's extents would overflow f32 (it panicked before).
    let dir = temp_dir("motion-reach");
    let base = |extra: &str, box_motion: &str| {
        format!(
            r#"Scene(name: "far",
            camera: (eye: (0.0, 0.0, 5.0), target: (0.0, 0.0, 0.0), fov_y: 40.0, width: 8, height: 8),
            geometry: [ Plane(center: (0.0, -1.0, 0.0), normal: (0.0, 1.0, 0.0), size: 10.0, albedo: (0.5, 0.5, 0.5)),
                Box(min: (-1.0, -1.0, -1.0), max: (1.0, 1.0, 1.0), albedo: (0.5, 0.5, 0.5){box_motion}){extra} ],
            environment: Constant(radiance: (1.0, 1.0, 1.0), frames: 8),
            output: (formats: [Exr]),
            schedule: (sampler: Importance(samples: 4), clusterer: PerFrame))"#
        )
    };
    let cases = [
        (base("", ", motion: (keys: [(frame: 0), (frame: 4, translate: (3e38, 0.0, 0.0))])"), "geometry[1].motion.keys[1]", "at frame 1"),
        (base("", ", motion: (keys: [(frame: 0), (frame: 7, scale: 1e30)])"), "geometry[1].motion.keys[1]", "at frame"),
        (
            base("", ", motion: (pivot: (1e19, 0.0, 0.0), keys: [(frame: 0, rotate: (0.0, 90.0, 0.0))])"),
            "geometry[1].motion.keys[0]",
            "at frame 0",
        ),
        (
            base(", Quad(corner: (3e38, 0.0, 0.0), edge_u: (0.0, 1.0, 0.0), edge_v: (0.0, 0.0, 1.0), albedo: (0.5, 0.5, 0.5))", ""),
            "geometry[2]",
            "within ±1e18",
        ),
    ];
    for (k, (text, field, words)) in cases.iter().enumerate() {
        let (err, out) = play_refused(&dir, &format!("far{k}"), text);
        assert!(err.contains(&format!("`{field}`")) && err.contains(words), "case {k}: wanted `{field}` and `{words}` in: {err}");
        assert!(!out.join("frames").exists(), "case {k}: wrote frames");
    }
}

#[test]
fn a_rotated_smooth_obj_shades_with_its_rotated_normals() {
    // A quad with tilted vertex normals, turned 90° about y by its motion, against the same
    // quad with corners and normals turned by hand in the file; and against one whose
    // normals were left unturned, which must look different (so the test can fail).
    let dir = temp_dir("motion-smooth");
    let corners = [[-1.0f32, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]];
    let normals = [[-0.6f32, -0.3, 1.0], [0.6, -0.3, 1.0], [0.6, 0.3, 1.0], [-0.6, 0.3, 1.0]];
    let obj = |ps: &[[f32; 3]], ns: &[[f32; 3]]| {
        let mut s = String::new();
        for p in ps {
            s += &format!("v {:?} {:?} {:?}\n", p[0], p[1], p[2]);
        }
        for n in ns {
            s += &format!("vn {:?} {:?} {:?}\n", n[0], n[1], n[2]);
        }
        s + "f 1//1 2//2 3//3\nf 1//1 3//3 4//4\n"
    };
    let scene_text = |file: &str, motion: &str| {
        format!(
            r#"Scene(name: "smooth",
            camera: (eye: (5.0, 0.5, 0.3), target: (0.0, 0.0, 0.0), fov_y: 40.0, width: 32, height: 32),
            geometry: [ Obj(path: "{file}", smooth: true, albedo: Some((0.8, 0.8, 0.8)){motion}) ],
            environment: SunSky(width: 64, height: 32, frames: 1, sun_path: [(60.0, 30.0)]),
            output: (formats: [Exr]),
            schedule: (seed: 3, sampler: Importance(samples: 64), clusterer: PerFrame))"#
        )
    };
    std::fs::write(dir.join("quad.obj"), obj(&corners, &normals)).unwrap();
    let moving = dir.join("moving.ron");
    std::fs::write(&moving, scene_text("quad.obj", ", motion: (keys: [(frame: 0, rotate: (0.0, 90.0, 0.0))])")).unwrap();
    let s = Scene::load(&moving).unwrap();
    let t = s.geometry[0].motion().unwrap().at(0);
    let turned: Vec<[f32; 3]> = corners.iter().map(|p| t.point(Vec3::from(*p)).to_array()).collect();
    let turned_n: Vec<[f32; 3]> = normals.iter().map(|n| t.normal(Vec3::from(*n).normalize()).to_array()).collect();
    std::fs::write(dir.join("turned.obj"), obj(&turned, &turned_n)).unwrap();
    std::fs::write(dir.join("stale.obj"), obj(&turned, &normals)).unwrap();
    let mut images = Vec::new();
    for (name, file, motion) in [("moving", "quad.obj", true), ("turned", "turned.obj", false), ("stale", "stale.obj", false)] {
        let path = dir.join(format!("{name}.ron"));
        if !motion {
            std::fs::write(&path, scene_text(file, "")).unwrap();
        }
        let out = dir.join(format!("out-{name}"));
        play(&path, &out, &[], "2");
        images.push(frame(&out, 0).0);
    }
    let diff = |a: &[Vec3], b: &[Vec3]| a.iter().zip(b).map(|(x, y)| (*x - *y).abs().max_element() as f64).sum::<f64>() / a.len() as f64;
    let mean = images[1].iter().map(|c| c.y as f64).sum::<f64>() / images[1].len() as f64;
    let (same, stale) = (diff(&images[0], &images[1]), diff(&images[1], &images[2]));
    assert!(same <= 1e-4 * mean, "the moved quad differs from the hand-turned one by {same} (mean {mean})");
    assert!(stale > 0.02 * mean, "unturned normals should shade differently: {stale} (mean {mean})");
}
