//! Built-in primitives, so scenes need no files. All are closed or single-sided surfaces
//! wound counter-clockwise seen from outside; shading is two-sided anyway.

use super::Mesh;
use glam::Vec3;
use std::f32::consts::PI;

/// The parallelogram `corner + s·u + t·v`, `s, t ∈ [0, 1]`, facing `u × v`.
pub fn quad(corner: Vec3, u: Vec3, v: Vec3, albedo: Vec3) -> Mesh {
    let mut m = Mesh::default();
    m.push_quad([corner, corner + u, corner + u + v, corner + v], albedo);
    m
}

/// A square of side `size` centred at `center` facing `normal`.
pub fn plane(center: Vec3, normal: Vec3, size: f32, albedo: Vec3) -> Mesh {
    let n = normal.normalize();
    let (t, b) = n.any_orthonormal_pair();
    // any_orthonormal_pair gives (t, b) with t × b = n, so the quad faces n.
    let (u, v) = (t * size, b * size);
    quad(center - 0.5 * (u + v), u, v, albedo)
}

/// An axis-aligned box from `min` to `max`.
pub fn cuboid(min: Vec3, max: Vec3, albedo: Vec3) -> Mesh {
    let c =
        |x: bool, y: bool, z: bool| Vec3::new(if x { max.x } else { min.x }, if y { max.y } else { min.y }, if z { max.z } else { min.z });
    let mut m = Mesh::default();
    let faces = [
        [c(true, false, false), c(true, true, false), c(true, true, true), c(true, false, true)], // +X
        [c(false, false, false), c(false, false, true), c(false, true, true), c(false, true, false)], // −X
        [c(false, true, false), c(false, true, true), c(true, true, true), c(true, true, false)], // +Y
        [c(false, false, false), c(true, false, false), c(true, false, true), c(false, false, true)], // −Y
        [c(false, false, true), c(true, false, true), c(true, true, true), c(false, true, true)], // +Z
        [c(false, false, false), c(false, true, false), c(true, true, false), c(true, false, false)], // −Z
    ];
    for f in faces {
        m.push_quad(f, albedo);
    }
    m
}

/// A UV sphere with `segments` around the equator and `segments / 2` (at least 2) rings.
pub fn sphere(center: Vec3, radius: f32, segments: u32, albedo: Vec3) -> Mesh {
    let (ns, nr) = (segments.max(3), (segments / 2).max(2));
    let p = |s: u32, r: u32| {
        let theta = PI * r as f32 / nr as f32;
        let phi = 2.0 * PI * (s % ns) as f32 / ns as f32;
        center + radius * Vec3::new(theta.sin() * phi.cos(), theta.cos(), -theta.sin() * phi.sin())
    };
    let mut m = Mesh::default();
    for r in 0..nr {
        for s in 0..ns {
            let (a, b, c, d) = (p(s, r), p(s, r + 1), p(s + 1, r + 1), p(s + 1, r));
            // The pole rings collapse one edge; emit only the non-degenerate triangle there.
            if r != 0 {
                m.push([a, b, d], albedo);
            }
            if r != nr - 1 {
                m.push([b, c, d], albedo);
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signed_volume(m: &Mesh) -> f32 {
        m.triangles.iter().map(|t| t[0].dot(t[1].cross(t[2])) / 6.0).sum()
    }

    #[test]
    fn closed_primitives_wind_outward() {
        let b = cuboid(Vec3::splat(-1.0), Vec3::splat(1.0), Vec3::ONE);
        assert!((signed_volume(&b) - 8.0).abs() < 1e-5);
        let s = sphere(Vec3::ZERO, 1.0, 64, Vec3::ONE);
        let v = signed_volume(&s);
        assert!(v > 0.98 * 4.0 / 3.0 * PI && v < 4.0 / 3.0 * PI, "{v}");
        let mut s2 = s.clone();
        assert_eq!(s2.drop_degenerate(), 0);
    }

    #[test]
    fn plane_faces_its_normal() {
        let m = plane(Vec3::ZERO, Vec3::Y, 2.0, Vec3::ONE);
        for t in &m.triangles {
            let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
            assert!((n - Vec3::Y).length() < 1e-6);
        }
    }
}
