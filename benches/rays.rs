//! Ray-tracing benchmark: primary and shadow rays per second through `Accel` (our traversal
//! of an obvhs-built BVH), one ray at a time and in packets of `PACKET` consecutive rays
//! (`intersect_packets`, `occluded_packets`; checked ray by ray to give the single-ray
//! answers), on the bundled church scene and on a generated ≥ 1 M-triangle mesh, with 1
//! and 2 threads, beside Embree on the same triangles and rays when the Python package
//! `embreex` is installed (`python3 -m venv V && V/bin/pip install embreex numpy`, then
//! `DIBL_PYTHON=V/bin/python`; `benches/embree_rays.py` is the measuring stick, not a
//! dependency). Embree runs its single-ray calls (all embreex binds).
//!
//! `cargo bench --bench rays` prints a markdown table of medians over 3 runs, the memory
//! of the built `Accel` per triangle, and ends with one line per mesh and ray kind:
//! `<mesh> <primary|shadow>: <X>x Embree` (our packets against Embree's single rays).

use dibl_ecs::accel::{Accel, PACKET};
use dibl_ecs::camera::Camera;
use dibl_ecs::geometry::{self, Mesh};
use dibl_ecs::scene::{CameraConfig, Scene};
use glam::{Vec3, Vec3A};
use rayon::prelude::*;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

/// A displaced height-field grid of `n × n` quads (2n² triangles) over [−50, 50]².
fn grid(n: usize) -> Mesh {
    let h = |i: usize, j: usize| {
        let (x, z) = (i as f32 / n as f32 * 100.0 - 50.0, j as f32 / n as f32 * 100.0 - 50.0);
        Vec3::new(x, 2.0 * (0.3 * x).sin() * (0.2 * z).cos() + 0.5 * (1.7 * x + 0.9 * z).sin(), z)
    };
    let mut m = Mesh::default();
    for j in 0..n {
        for i in 0..n {
            m.push_quad([h(i, j), h(i, j + 1), h(i + 1, j + 1), h(i + 1, j)], Vec3::splat(0.5));
        }
    }
    m
}

struct Rays {
    primary: Vec<(Vec3A, Vec3A)>,
    shadow: Vec<(Vec3A, Vec3A)>,
}

/// Primary rays through every pixel centre of `cam`, and from each hit, shadow rays towards
/// `lights` directions (grouped light by light per 16×16 tile, the order `shade_tiles` uses).
fn make_rays(accel: &Accel, cam: &Camera, lights: &[Vec3A]) -> Rays {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let primary: Vec<(Vec3A, Vec3A)> =
        (0..w * h).map(|k| (Vec3A::from(cam.eye), Vec3A::from(cam.ray_dir((k % w) as f32 + 0.5, (k / w) as f32 + 0.5)))).collect();
    let hits: Vec<Option<(Vec3A, Vec3A)>> = primary
        .par_iter()
        .map(|&(o, d)| {
            accel.intersect(o, d).map(|hit| {
                let p = o + hit.t * d;
                let mut n = accel.geometric_normal(hit.triangle);
                if n.dot(d) > 0.0 {
                    n = -n;
                }
                (p + accel.offset_scale(p) * (n - d), n)
            })
        })
        .collect();
    let mut shadow = Vec::new();
    for ty in (0..h).step_by(16) {
        for tx in (0..w).step_by(16) {
            for &l in lights {
                for y in ty..(ty + 16).min(h) {
                    for x in tx..(tx + 16).min(w) {
                        if let Some((o, n)) = hits[y * w + x] {
                            if n.dot(l) > 0.0 {
                                shadow.push((o, l));
                            }
                        }
                    }
                }
            }
        }
    }
    Rays { primary, shadow }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Million rays per second of `f` over `rays` in chunks of 4096 (`f` counts a chunk's
/// hits), median of 3.
fn mrays(threads: usize, rays: &[(Vec3A, Vec3A)], f: impl Fn(&[(Vec3A, Vec3A)]) -> usize + Sync) -> (f64, usize) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let mut hits = 0;
    let runs = (0..3)
        .map(|_| {
            let t0 = Instant::now();
            hits = pool.install(|| rays.par_chunks(4096).map(&f).sum());
            rays.len() as f64 / t0.elapsed().as_secs_f64() / 1e6
        })
        .collect();
    (median(runs), hits)
}

fn write_f32(path: &Path, values: impl Iterator<Item = f32>) {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    for v in values {
        f.write_all(&v.to_le_bytes()).unwrap();
    }
}

fn main() {
    let dir = std::env::temp_dir().join("dibl-bench-rays");
    std::fs::create_dir_all(&dir).unwrap();
    let church = {
        let s = Scene::embedded().unwrap();
        let meshes: Vec<Mesh> = s.geometry.iter().map(|g| geometry::load(g, &s.assets).unwrap().0).collect();
        let mut m = Mesh::default();
        for x in meshes {
            m.triangles.extend(x.triangles);
            m.albedo.extend(x.albedo);
        }
        (m, s.camera.clone())
    };
    let grid_cam = CameraConfig {
        eye: [0.0, 25.0, 60.0],
        target: [0.0, 0.0, 0.0],
        up: [0.0, 1.0, 0.0],
        fov_y: 50.0,
        width: 512,
        height: 512,
        pixel_samples: 1,
        motion: None,
    };
    let cases = [("church", church.0, CameraConfig { width: 512, height: 512, ..church.1 }), ("grid-1M", grid(708), grid_cam)];
    // 16 light directions over the upper hemisphere, like a set of active lights.
    let lights: Vec<Vec3A> = (0..16)
        .map(|k| {
            let phi = k as f32 * 2.399_963;
            let y = 0.15 + 0.8 * (k as f32 + 0.5) / 16.0;
            Vec3A::new((1.0 - y * y).sqrt() * phi.cos(), y, (1.0 - y * y).sqrt() * phi.sin())
        })
        .collect();
    let python = std::env::var("DIBL_PYTHON").unwrap_or_else(|_| "python3".into());
    let embree = std::process::Command::new(&python).args(["-c", "import embreex, numpy"]).status().is_ok_and(|s| s.success());
    println!("| scene | triangles | BVH build ms | rays | count | ours single rays, 1 thread M/s | 2 threads | ours packets of {PACKET}, 1 thread M/s | 2 threads | Embree single rays, 1 thread M/s | ours single / Embree | ours packets / Embree |");
    println!("|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut memory = Vec::new();
    let mut summary = Vec::new();
    for (name, mesh, cam) in cases {
        let t0 = Instant::now();
        let accel = Accel::build([&mesh]).unwrap();
        let build_ms = 1e3 * t0.elapsed().as_secs_f64();
        let rays = make_rays(&accel, &Camera::new(&cam), &lights);
        let b = accel.bytes();
        let per = |x: usize| x as f64 / mesh.len() as f64;
        memory.push(format!(
            "{name}: {:.1} MB, {:.0} bytes/triangle (nodes {:.0}, leaves {:.0}, shading data {:.0}); {} references for {} triangles",
            b.total() as f64 / 1e6,
            per(b.total()),
            per(b.nodes),
            per(b.leaves),
            per(b.shading),
            b.references,
            mesh.len()
        ));
        let mut embree_rates = (None, None);
        if embree {
            write_f32(&dir.join(format!("{name}_tris.f32")), mesh.triangles.iter().flat_map(|t| t.iter().flat_map(|v| v.to_array())));
            for (kind, r) in [("primary", &rays.primary), ("shadow", &rays.shadow)] {
                write_f32(&dir.join(format!("{name}_{kind}.f32")), r.iter().flat_map(|(o, d)| [o.x, o.y, o.z, d.x, d.y, d.z]));
            }
            let out = std::process::Command::new(&python).args(["benches/embree_rays.py", dir.to_str().unwrap(), name]).output().unwrap();
            let text = String::from_utf8_lossy(&out.stdout);
            let rate = |k: &str| text.lines().find_map(|l| l.strip_prefix(k)).and_then(|v| v.trim().parse::<f64>().ok());
            embree_rates = (rate("primary"), rate("shadow"));
        }
        // The packet kernels must answer exactly as the single-ray ones.
        let mut occ = vec![false; rays.shadow.len()];
        accel.occluded_packets(&rays.shadow, &mut occ);
        assert!(
            rays.shadow.iter().zip(&occ).all(|(&(o, d), &h)| accel.occluded(o, d) == h),
            "{name}: packet and single shadow rays differ"
        );
        let mut near = vec![None; rays.primary.len()];
        accel.intersect_packets(&rays.primary, &mut near);
        assert!(
            rays.primary.iter().zip(&near).all(|(&(o, d), h)| accel.intersect(o, d) == *h),
            "{name}: packet and single primary rays differ"
        );
        let single_primary = |c: &[(Vec3A, Vec3A)]| c.iter().filter(|r| accel.intersect(r.0, r.1).is_some()).count();
        let packet_primary = |c: &[(Vec3A, Vec3A)]| {
            let mut out = vec![None; c.len()];
            accel.intersect_packets(c, &mut out);
            out.iter().filter(|h| h.is_some()).count()
        };
        let single_shadow = |c: &[(Vec3A, Vec3A)]| c.iter().filter(|r| accel.occluded(r.0, r.1)).count();
        let packet_shadow = |c: &[(Vec3A, Vec3A)]| {
            let mut out = vec![false; c.len()];
            accel.occluded_packets(c, &mut out);
            out.iter().filter(|&&h| h).count()
        };
        let fmt = |e: Option<f64>| e.map_or("n/a".to_string(), |e| format!("{e:.2}"));
        let ratio = |ours: f64, e: Option<f64>| e.map_or("n/a".to_string(), |e| format!("{:.2}×", ours / e));
        for (kind, what, list, embree, single, packet) in [
            (
                "primary",
                "closest hit".to_string(),
                &rays.primary,
                embree_rates.0,
                &single_primary as &(dyn Fn(&[(Vec3A, Vec3A)]) -> usize + Sync),
                &packet_primary as &(dyn Fn(&[(Vec3A, Vec3A)]) -> usize + Sync),
            ),
            (
                "shadow",
                format!("any hit, {} occluded", occ.iter().filter(|&&h| h).count()),
                &rays.shadow,
                embree_rates.1,
                &single_shadow,
                &packet_shadow,
            ),
        ] {
            let (s1, _) = mrays(1, list, single);
            let (s2, _) = mrays(2, list, single);
            let (q1, _) = mrays(1, list, packet);
            let (q2, _) = mrays(2, list, packet);
            println!(
                "| {name} | {} | {} | {kind} ({what}) | {} | {s1:.2} | {s2:.2} | {q1:.2} | {q2:.2} | {} | {} | {} |",
                mesh.len(),
                if kind == "primary" { format!("{build_ms:.1}") } else { String::new() },
                list.len(),
                fmt(embree),
                ratio(s1, embree),
                ratio(q1, embree)
            );
            if let Some(e) = embree {
                summary.push((format!("{name} {kind}"), s1 / e, q1 / e));
            }
        }
    }
    println!("\nMemory of the built `Accel`:");
    for m in &memory {
        println!("- {m}");
    }
    if !embree {
        println!("\nEmbree columns: install the measuring stick with `pip install embreex numpy` (and point DIBL_PYTHON at that Python).");
        return;
    }
    println!(
        "\nEmbree through embreex traces one ray per call (rtcIntersect1 / rtcOccluded1, one thread); embreex does not bind\n\
         Embree's packet calls (rtcIntersect4/8/16, rtcOccluded4/8/16). The lines below are our packets of {PACKET}\n\
         against those single-ray calls. Like for like, our single rays against Embree's:"
    );
    for (what, single, _) in &summary {
        println!("- {what}, single rays: {single:.2}x Embree");
    }
    println!();
    for (what, _, packet) in &summary {
        println!("{what}: {packet:.2}x Embree");
    }
}
