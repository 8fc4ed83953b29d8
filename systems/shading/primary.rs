//! `trace_primary` — the primary rays: one through each pixel centre, or
//! `camera.pixel_samples` jittered ones per pixel (one per stratum of an s × s grid); the
//! hits form the [`GBuffer`]. Scheduled once (preprocess) when camera and geometry are
//! static, so every frame reuses it, and per frame when either moves. Without geometry every
//! sample is a miss and no ray is traced. No parameters of its own.

use crate::resources::{GBuffer, PrimaryHit, Resources};
use crate::schedule::{Role, System};
use crate::Result;
use glam::{Vec3, Vec3A};
use hecs::World;
use rayon::prelude::*;
use std::f32::consts::FRAC_1_PI;

/// Traces the primary rays into the G-buffer.
pub struct TracePrimary;

impl System for TracePrimary {
    fn name(&self) -> &'static str {
        "trace_primary"
    }

    fn role(&self) -> Role {
        Role::Setup
    }

    fn params(&self) -> serde_json::Value {
        "camera.pixel_samples per pixel (1: the centre)".into()
    }

    fn run(&mut self, _world: &mut World, res: &mut Resources) -> Result<()> {
        let cam = res.camera;
        let accel = res.accel.as_ref();
        let s = cam.sub as usize;
        let (w, h) = (cam.width as usize * s, cam.height as usize * s);
        let eye = Vec3A::from(cam.eye);
        let mut pixels = crate::budget::try_vec(w * h, PrimaryHit::Miss { dir: Vec3::Z }, "the G-buffer")?;
        let hit_of = |k: usize| -> PrimaryHit {
            {
                let (gx, gy) = ((k % w) as u32, (k / w) as u32);
                let (x, y) = cam.sample_position(gx / s as u32, gy / s as u32, gx % s as u32, gy % s as u32);
                let dir = cam.ray_dir(x, y);
                let Some((accel, hit)) = accel.and_then(|a| a.intersect(eye, dir.into()).map(|h| (a, h))) else {
                    return PrimaryHit::Miss { dir };
                };
                let d = Vec3A::from(dir);
                let p = eye + hit.t * d;
                // Two-sided: the geometric normal faces the viewer.
                let mut ng = accel.geometric_normal(hit.triangle);
                if ng.dot(d) > 0.0 {
                    ng = -ng;
                }
                let normal = match accel.normals[hit.triangle] {
                    Some(ns) => {
                        let [a, b, c] = accel.world_vertices(hit.triangle);
                        let b = barycentric(p, a, b, c);
                        let n = Vec3A::from(b.x * ns[0] + b.y * ns[1] + b.z * ns[2]).normalize_or_zero();
                        if n == Vec3A::ZERO {
                            ng
                        } else if n.dot(ng) < 0.0 {
                            -n
                        } else {
                            n
                        }
                    }
                    None => ng,
                };
                // Off the surface along the normal, and back along the primary ray: the segment
                // from the eye is free space, whereas at an edge of a closed mesh the normal
                // offset alone can leave a point (rounded onto the edge) outside the
                // neighbouring face, and its shadow rays would escape the mesh.
                let off = accel.offset_scale(p);
                let origin = p + off * (ng - d);
                PrimaryHit::Hit { origin, normal, brdf: accel.albedo[hit.triangle] * FRAC_1_PI }
            }
        };
        pixels.par_iter_mut().enumerate().with_min_len(256).for_each(|(k, px)| *px = hit_of(k));
        let hits = pixels.iter().filter(|p| matches!(p, PrimaryHit::Hit { .. })).count();
        // Summed over the runs: once for a static scene, once per frame for a moving one.
        res.stats.primary_rays += if accel.is_some() { (w * h) as u64 } else { 0 };
        let generation = res.gbuffer.as_ref().map_or(0, |g| g.generation + 1);
        res.gbuffer = Some(GBuffer { pixels, hits, width: w, height: h, sub: s, generation });
        Ok(())
    }
}

/// Barycentric weights of `p` (assumed in the triangle's plane) for corners `a b c`.
fn barycentric(p: Vec3A, a: Vec3A, b: Vec3A, c: Vec3A) -> Vec3 {
    let (v0, v1, v2) = (b - a, c - a, p - a);
    let (d00, d01, d11, d20, d21) = (v0.dot(v0), v0.dot(v1), v1.dot(v1), v2.dot(v0), v2.dot(v1));
    let den = d00 * d11 - d01 * d01;
    if den == 0.0 {
        return Vec3::new(1.0, 0.0, 0.0);
    }
    let v = (d11 * d20 - d01 * d21) / den;
    let w = (d00 * d21 - d01 * d20) / den;
    Vec3::new(1.0 - v - w, v, w)
}
