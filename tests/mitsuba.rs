//! Cross-check against an independent renderer: dibl-ecs's reference and Mitsuba 3's
//! `direct` integrator render the same exported scene (camera, meshes, albedos, two-sided
//! Lambertian, the environment frame with bilinear interpolation, a box filter over 16
//! jittered sub-pixel samples) and must agree within their combined noise.
//!
//! Needs Python with the `mitsuba` package (`python3 -m pip install -r
//! tests/requirements.txt`; `tests/run.sh`, which CI runs, installs it into a virtual
//! environment and points `DIBL_PYTHON` at it). Without it the test fails and says how to install it.

use crate::common::{scene_in, temp_dir, world_for};
use dibl_ecs::envmap::io::{decode_env, write_exr, DEFAULT_MAX_TEXELS};
use dibl_ecs::export::export_mitsuba;
use dibl_ecs::resources::PrimaryHit;
use dibl_ecs::systems::build_schedule;
use glam::Vec3;
use std::path::Path;
use std::process::Command;

/// Samples per pixel of either renderer.
const SPP: u32 = 2048;

/// A sky map: a blue gradient, a brighter horizon band and a small, very bright sun.
fn write_sky(path: &Path) {
    let (w, h) = (64, 32);
    let mut texels = vec![Vec3::ZERO; w * h];
    for j in 0..h {
        let v = (j as f32 + 0.5) / h as f32;
        for i in 0..w {
            let sky = if v < 0.5 { Vec3::new(0.3, 0.5, 1.0) * (0.4 + v) } else { Vec3::new(0.25, 0.22, 0.2) };
            let sun = if (9..11).contains(&j) && (20..23).contains(&i) { Vec3::new(900.0, 850.0, 800.0) } else { Vec3::ZERO };
            let band = if i % 16 < 3 { Vec3::splat(0.6) } else { Vec3::ZERO };
            texels[j * w + i] = sky + sun + band;
        }
    }
    write_exr(path, w, h, &texels).expect("sky.exr");
}

/// Play the scene's reference schedule over frame 0: `(F, D)` per pixel, the image width,
/// and per pixel whether it is an *edge*: a background pixel, or one whose primary samples
/// straddle a silhouette or faces of different normals.
fn dibl_reference(text: &str, dir: &Path) -> (Vec<Vec3>, Vec<Vec3>, usize, Vec<bool>) {
    let scene = scene_in(text, dir);
    let width = scene.camera.width as usize;
    let mut sched = build_schedule(&scene);
    let (mut world, mut res) = world_for(scene, &dir.join("out"));
    sched.run_preprocess(&mut world, &mut res).expect("preprocess");
    sched.run_frame(&mut world, &mut res, 0).expect("frame 0");
    let gb = res.gbuffer.as_ref().expect("G-buffer");
    let s = gb.sub;
    let edge = (0..res.framebuffer.len())
        .map(|k| {
            let (i, j) = (k % width, k / width);
            let kind = |q: usize| match gb.pixels[(j * s + q / s) * gb.width + i * s + q % s] {
                PrimaryHit::Hit { normal, .. } => Some(normal.to_array().map(|x| (x * 1e4).round() as i32)),
                PrimaryHit::Miss { .. } => None,
            };
            kind(0).is_none() || (1..s * s).any(|q| kind(q) != kind(0))
        })
        .collect();
    (res.framebuffer.clone(), res.half_diff.clone().expect("the reference's half difference"), width, edge)
}

/// Export the scene, render it with Mitsuba: `(F, D)` per pixel.
fn mitsuba(text: &str, dir: &Path) -> (Vec<Vec3>, Vec<Vec3>) {
    let scene = scene_in(text, dir);
    let out = dir.join("mitsuba");
    let exported = export_mitsuba(&scene, 0, SPP, &out).expect("export");
    assert!(exported.triangles > 0);
    let python = std::env::var("DIBL_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/mitsuba/render.py");
    let (mean, diff) = (out.join("mean.exr"), out.join("diff.exr"));
    let run = Command::new(&python).arg(script).arg(&exported.xml).arg(SPP.to_string()).arg(&mean).arg(&diff).output();
    let run = run.unwrap_or_else(|e| panic!("cannot run {python} ({e}): the Mitsuba cross-check needs Python 3 with `mitsuba` (pip install -r tests/requirements.txt; set DIBL_PYTHON)"));
    assert!(
        run.status.success(),
        "Mitsuba failed ({python} {script}): {}\nThe cross-check needs Python 3 with `mitsuba`: pip install -r tests/requirements.txt, or set DIBL_PYTHON.",
        String::from_utf8_lossy(&run.stderr)
    );
    let read = |p: &Path| decode_env(p, &std::fs::read(p).expect("Mitsuba's output"), DEFAULT_MAX_TEXELS).expect("EXR").texels;
    (read(&mean), read(&diff))
}

/// Per 8 × 8 block and channel, over the pixels that are not edges, `z = (mean F₁ − mean
/// F₂) / σ`, with σ² the sum over those pixels of both renderers' `D²` (each pixel's
/// error variance), over their number².
///
/// Edge pixels are left out because dibl-ecs's `D` does not see their error: its two halves
/// share the primary rays (every schedule of a scene traces the same sub-pixel positions, so
/// that methods and reference differ by lighting only), so the coverage error of 16 jittered
/// samples at a silhouette, or over the sky's gradient in a background pixel, is not in
/// `D`; Mitsuba's two renders draw fresh positions. Edge pixels are tested separately, by
/// the spread of their differences. (A shadow edge inside a face has the same kind of
/// unseen error; it is why the mean z² is allowed somewhat above 1.)
fn block_z(a: &(Vec<Vec3>, Vec<Vec3>), b: &(Vec<Vec3>, Vec<Vec3>), edge: &[bool], width: usize, scale: f32) -> Vec<f64> {
    let height = a.0.len() / width;
    let mut z = Vec::new();
    for by in (0..height).step_by(8) {
        for bx in (0..width).step_by(8) {
            for c in 0..3 {
                let (mut diff, mut var, mut n) = (0.0f64, 0.0f64, 0.0f64);
                for y in by..(by + 8).min(height) {
                    for x in bx..(bx + 8).min(width) {
                        let k = y * width + x;
                        if edge[k] {
                            continue;
                        }
                        diff += (a.0[k][c] * scale - b.0[k][c]) as f64;
                        var += (a.1[k][c] as f64 * scale as f64).powi(2) + (b.1[k][c] as f64).powi(2);
                        n += 1.0;
                    }
                }
                if var > 0.0 {
                    z.push(diff / var.sqrt());
                } else {
                    assert!(diff.abs() <= 1e-4 * n, "a noiseless block differs by {diff}");
                }
            }
        }
    }
    z
}

fn check(name: &str, text: &str) {
    let dir = temp_dir(&format!("mitsuba-{name}"));
    write_sky(&dir.join("sky.exr"));
    let (f, d, width, edge) = dibl_reference(text, &dir);
    let ours = (f, d);
    let theirs = mitsuba(text, &dir);
    // Beside Mitsuba's images, for a look when this fails.
    write_exr(&dir.join("mitsuba").join("dibl.exr"), width, ours.0.len() / width, &ours.0).expect("dibl.exr");
    assert_eq!(ours.0.len(), theirs.0.len(), "{name}: image sizes differ");
    assert!(theirs.0.iter().all(|c| c.is_finite()), "{name}: Mitsuba wrote a non-finite pixel");
    let z = block_z(&ours, &theirs, &edge, width, 1.0);
    let worst = z.iter().fold(0.0f64, |m, z| m.max(z.abs()));
    let mean_z = z.iter().sum::<f64>() / z.len() as f64;
    eprintln!(
        "{name}: {} blocks × channels, largest |z| {worst:.2}, mean z {mean_z:.3}, mean z² {:.3}",
        z.len(),
        z.iter().map(|z| z * z).sum::<f64>() / z.len() as f64
    );
    // 64 blocks × 3 channels; each z is close to a standard normal when the renderers agree:
    // |z| < 4.5 for all of them fails by chance with probability < 0.2 %.
    assert!(worst < 4.5, "{name}: largest block |z| between dibl-ecs and Mitsuba is {worst:.2}");
    let chi2: f64 = z.iter().map(|z| z * z).sum::<f64>() / z.len() as f64;
    assert!(chi2 < 1.6, "{name}: mean z² = {chi2:.2} (1 when the two agree within their noise)");
    // No bias over the whole image: the mean z is within 4 standard errors of 0.
    assert!(mean_z.abs() < 4.0 * (chi2 / z.len() as f64).sqrt(), "{name}: mean z = {mean_z:.3} over {} blocks", z.len());
    // The check has power: a 2 % difference in brightness is caught.
    let biased = block_z(&ours, &theirs, &edge, width, 1.02);
    let worst_biased = biased.iter().fold(0.0f64, |m, z| m.max(z.abs()));
    assert!(worst_biased > 4.5, "{name}: a 2 % bias goes unnoticed (largest |z| {worst_biased:.2})");
    // Edge pixels: the pixel-sampling errors of independent jitters average out, so the mean
    // difference over them is within 4 standard errors of 0 (their spread, per channel).
    let edges: Vec<usize> = (0..edge.len()).filter(|&k| edge[k]).collect();
    assert!(edges.len() >= 20, "{name}: only {} edge pixels", edges.len());
    for c in 0..3 {
        let diffs: Vec<f64> = edges.iter().map(|&k| (ours.0[k][c] - theirs.0[k][c]) as f64).collect();
        let n = diffs.len() as f64;
        let mean = diffs.iter().sum::<f64>() / n;
        let sd = (diffs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        assert!(mean.abs() <= 4.0 * sd / n.sqrt() + 1e-6, "{name}: edge pixels differ by {mean:.5} on average (sd {sd:.5}, {n} pixels)");
    }
}

#[test]
fn furnace_and_object_on_ground_agree_with_mitsuba() {
    // A white furnace: a box in a constant environment.
    check(
        "furnace",
        &format!(
            r#"Scene(name: "furnace",
            camera: (eye: (0.0, 0.0, 4.0), target: (0.0, 0.0, 0.0), fov_y: 40.0, width: 64, height: 64, pixel_samples: 16),
            geometry: [ Box(min: (-1.0, -1.0, -1.0), max: (1.0, 1.0, 1.0), albedo: (0.5, 0.5, 0.5)) ],
            environment: Constant(radiance: (1.0, 1.0, 1.0)),
            schedule: (sampler: Importance(samples: 1), clusterer: PerFrame, shading: Reference(spp: {SPP})))"#
        ),
    );
    // An object on the ground under the HDR sky with a sun: shadows, silhouettes, sky.
    check(
        "object-on-ground",
        &format!(
            r#"Scene(name: "ground",
            camera: (eye: (3.0, 2.2, 5.0), target: (0.0, 0.6, 0.0), fov_y: 45.0, width: 64, height: 64, pixel_samples: 16),
            geometry: [
                Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 12.0, albedo: (0.45, 0.42, 0.38)),
                Box(min: (-0.7, 0.0, -0.7), max: (0.7, 1.4, 0.7), albedo: (0.7, 0.3, 0.2)),
            ],
            environment: Static(path: "sky.exr", interpolation: Bilinear),
            schedule: (sampler: Importance(samples: 1), clusterer: PerFrame, shading: Reference(spp: {SPP})))"#
        ),
    );
}
