//! Ray casting against the scene's triangles through an `obvhs` CWBVH (8-wide, compressed).
//!
//! The triangles are stored in the BVH's leaf order, so a leaf's primitive id indexes them
//! directly; `source` maps back to the scene's triangle order.

use crate::geometry::Mesh;
use glam::{Vec3, Vec3A};
use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;
use std::time::Duration;

/// The acceleration structure and the triangle data shading needs at a hit.
pub struct Accel {
    /// The BVH.
    pub bvh: CwBvh,
    /// Triangles in leaf order.
    pub triangles: Vec<Triangle>,
    /// Lambertian albedo per triangle, leaf order.
    pub albedo: Vec<Vec3>,
    /// Per-corner shading normals per triangle (leaf order) where the mesh has them.
    pub normals: Vec<Option<[Vec3; 3]>>,
    /// Half the extent of the scene's bounding box's diagonal (world units), the scale of
    /// ray offsets.
    pub scene_radius: f32,
}

/// A closest hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the unit ray.
    pub t: f32,
    /// Triangle index in leaf order.
    pub triangle: usize,
}

impl Accel {
    /// Build over the meshes' triangles (in the given order). `None` for no triangles.
    pub fn build<'a>(meshes: impl IntoIterator<Item = &'a Mesh>) -> Option<Accel> {
        let mut tris = Vec::new();
        let mut albedo = Vec::new();
        let mut normals = Vec::new();
        for m in meshes {
            for (k, t) in m.triangles.iter().enumerate() {
                tris.push(Triangle { v0: t[0].into(), v1: t[1].into(), v2: t[2].into() });
                albedo.push(m.albedo[k]);
                normals.push(m.normals.as_ref().map(|n| n[k]));
            }
        }
        if tris.is_empty() {
            return None;
        }
        let bvh = obvhs::cwbvh::builder::build_cwbvh_from_tris(&tris, BvhBuildParams::medium_build(), &mut Duration::default());
        let order: Vec<usize> = bvh.primitive_indices.iter().map(|&i| i as usize).collect();
        let (lo, hi) = tris.iter().fold((Vec3A::splat(f32::MAX), Vec3A::splat(f32::MIN)), |(lo, hi), t| {
            (lo.min(t.v0).min(t.v1).min(t.v2), hi.max(t.v0).max(t.v1).max(t.v2))
        });
        Some(Accel {
            triangles: order.iter().map(|&i| tris[i]).collect(),
            albedo: order.iter().map(|&i| albedo[i]).collect(),
            normals: order.iter().map(|&i| normals[i]).collect(),
            scene_radius: 0.5 * (hi - lo).length(),
            bvh,
        })
    }

    /// Closest hit along the ray `origin + t·dir`, `t ∈ (0, ∞)`.
    #[inline]
    pub fn intersect(&self, origin: Vec3A, dir: Vec3A) -> Option<Hit> {
        let mut hit = RayHit::none();
        let ray = Ray::new_inf(origin, dir);
        if self.bvh.ray_traverse(ray, &mut hit, |r, id| self.triangles[id].intersect(r)) {
            Some(Hit { t: hit.t, triangle: hit.primitive_id as usize })
        } else {
            None
        }
    }

    /// True when anything lies along `origin + t·dir`, `t > 0` (any-hit, early out).
    #[inline]
    pub fn occluded(&self, origin: Vec3A, dir: Vec3A) -> bool {
        let ray = Ray::new_inf(origin, dir);
        !self.bvh.ray_traverse_miss(ray, |r, id| self.triangles[id].intersect(r))
    }

    /// Geometric unit normal of a triangle (leaf order), unnormalised orientation as wound.
    #[inline]
    pub fn geometric_normal(&self, triangle: usize) -> Vec3A {
        let t = &self.triangles[triangle];
        (t.v1 - t.v0).cross(t.v2 - t.v0).normalize_or_zero()
    }

    /// How far to move a point `p` off the surface so a ray leaving it does not hit the
    /// surface again: a fixed fraction of the scene's size plus a few ulps of `p`'s largest
    /// coordinate, so the offset scales with the scene (10⁻⁴ or 10⁴ units alike).
    #[inline]
    pub fn offset_scale(&self, p: Vec3A) -> f32 {
        1e-5 * self.scene_radius + 64.0 * f32::EPSILON * p.abs().max_element()
    }
}
