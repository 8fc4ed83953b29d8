//! Ray casting against the scene's triangles through an `obvhs` CWBVH (8-wide, compressed).
//!
//! The triangles are stored in the BVH's leaf order, so a leaf's primitive id indexes them
//! directly.
//!
//! The BVH lives in a normalised frame: the scene is centred and scaled to a radius of
//! [`LOCAL_RADIUS`]. obvhs's node test clamps the entry distance to an absolute 10⁻⁴
//! (`cwbvh/node.rs`), so in world units any surface closer than 10⁻⁴ to a ray's origin would
//! be skipped: contact shadows of a scene modelled in metres would leak, and a scene scaled
//! by 10⁻⁴ would lose all its occlusion. In the normalised frame 10⁻⁴ is below the float
//! resolution of the coordinates, whatever the scene's size. Every method here takes and
//! returns world units.

use crate::geometry::Mesh;
use glam::{Vec3, Vec3A};
use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;
use std::time::Duration;

/// Radius of the scene in the BVH's normalised frame.
pub const LOCAL_RADIUS: f32 = 1024.0;

/// The acceleration structure and the triangle data shading needs at a hit.
pub struct Accel {
    /// The BVH, over the triangles in the normalised frame.
    pub bvh: CwBvh,
    /// Triangles in leaf order, in the normalised frame (`(p − centre) · scale`).
    pub triangles: Vec<Triangle>,
    /// Centre of the scene's bounding box (world).
    pub centre: Vec3A,
    /// World-to-normalised scale.
    pub scale: f32,
    /// Lambertian albedo per triangle, leaf order.
    pub albedo: Vec<Vec3>,
    /// Per-corner shading normals per triangle (leaf order) where the mesh has them.
    pub normals: Vec<Option<[Vec3; 3]>>,
    /// Half the extent of the scene's bounding box's diagonal (world units), the scale of
    /// ray offsets.
    pub scene_radius: f32,
    /// World-space bounding box `(min, max)` of each mesh, for [`Accel::beam_clear`].
    pub mesh_boxes: Vec<(Vec3A, Vec3A)>,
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
        let mut mesh_boxes = Vec::new();
        for m in meshes {
            let first = tris.len();
            for (k, t) in m.triangles.iter().enumerate() {
                tris.push(Triangle { v0: t[0].into(), v1: t[1].into(), v2: t[2].into() });
                albedo.push(m.albedo[k]);
                normals.push(m.normals.as_ref().map(|n| n[k]));
            }
            if tris.len() > first {
                mesh_boxes.push(tris[first..].iter().fold((Vec3A::splat(f32::MAX), Vec3A::splat(f32::MIN)), |(lo, hi), t| {
                    (lo.min(t.v0).min(t.v1).min(t.v2), hi.max(t.v0).max(t.v1).max(t.v2))
                }));
            }
        }
        if tris.is_empty() {
            return None;
        }
        let (lo, hi) = tris.iter().fold((Vec3A::splat(f32::MAX), Vec3A::splat(f32::MIN)), |(lo, hi), t| {
            (lo.min(t.v0).min(t.v1).min(t.v2), hi.max(t.v0).max(t.v1).max(t.v2))
        });
        let (centre, scene_radius) = (0.5 * (lo + hi), 0.5 * (hi - lo).length());
        let scale = if scene_radius > 0.0 && scene_radius.is_finite() { LOCAL_RADIUS / scene_radius } else { 1.0 };
        for t in &mut tris {
            for v in [&mut t.v0, &mut t.v1, &mut t.v2] {
                *v = (*v - centre) * scale;
            }
        }
        let bvh = obvhs::cwbvh::builder::build_cwbvh_from_tris(&tris, BvhBuildParams::medium_build(), &mut Duration::default());
        let order: Vec<usize> = bvh.primitive_indices.iter().map(|&i| i as usize).collect();
        Some(Accel {
            triangles: order.iter().map(|&i| tris[i]).collect(),
            albedo: order.iter().map(|&i| albedo[i]).collect(),
            normals: order.iter().map(|&i| normals[i]).collect(),
            centre,
            scale,
            scene_radius,
            mesh_boxes,
            bvh,
        })
    }

    /// Closest hit along the unit ray `origin + t·dir`, `t ∈ [0, ∞)` (world units).
    #[inline]
    pub fn intersect(&self, origin: Vec3A, dir: Vec3A) -> Option<Hit> {
        let mut hit = RayHit::none();
        let ray = Ray::new_inf(self.to_local(origin), dir);
        if self.bvh.ray_traverse(ray, &mut hit, |r, id| intersect(&self.triangles[id], r)) {
            Some(Hit { t: hit.t / self.scale, triangle: hit.primitive_id as usize })
        } else {
            None
        }
    }

    /// True when anything lies along `origin + t·dir`, `t ≥ 0` (any-hit, early out).
    #[inline]
    pub fn occluded(&self, origin: Vec3A, dir: Vec3A) -> bool {
        self.occluded_local(self.to_local(origin), dir)
    }

    /// [`Accel::occluded`] for an origin already in the normalised frame (see
    /// [`Accel::to_local`]).
    #[inline]
    pub fn occluded_local(&self, origin: Vec3A, dir: Vec3A) -> bool {
        let ray = Ray::new_inf(origin, dir);
        !self.bvh.ray_traverse_miss(ray, |r, id| intersect(&self.triangles[id], r))
    }

    /// True when no ray `o + t·dir` with `o` in the box `[lo, hi]` and `t ≥ 0` can reach any
    /// mesh's bounding box — so none of those shadow rays is occluded, and none need be
    /// traced. Exact as a cull: a ray from `c + δ` (`c` the box centre, `|δ| ≤ h` its
    /// half-extent) meets a box `B` only if the central ray meets `B` grown by `h`, so a
    /// `true` here never changes a ray's answer. The grown boxes also get a margin of
    /// 4·10⁻⁶ · scene radius, above the slack of the widened triangle test ([`EDGE_EPSILON`]
    /// of an edge at most 2 radii long) and below the 10⁻⁵ · radius that shadow-ray origins
    /// are lifted off their surface ([`Accel::offset_scale`]), so rays leaving a flat floor
    /// upwards are not taken for hits on it. A tile's shadow rays towards one
    /// light are such a parallel bundle; most that leave the ground away from an object's
    /// shadow are cleared without traversal.
    pub fn beam_clear(&self, lo: Vec3A, hi: Vec3A, dir: Vec3A) -> bool {
        let (c, h) = (0.5 * (lo + hi), 0.5 * (hi - lo) + Vec3A::splat(4e-6 * self.scene_radius));
        self.mesh_boxes.iter().all(|&(blo, bhi)| {
            let (elo, ehi) = (blo - h, bhi + h);
            let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
            for a in 0..3 {
                if dir[a] == 0.0 {
                    // Parallel to this slab: inside it for every t, or never.
                    if c[a] < elo[a] || c[a] > ehi[a] {
                        return true;
                    }
                } else {
                    let (ta, tb) = ((elo[a] - c[a]) / dir[a], (ehi[a] - c[a]) / dir[a]);
                    t0 = t0.max(ta.min(tb));
                    t1 = t1.min(ta.max(tb));
                }
            }
            !(t0 <= t1) // NaN (non-finite input) counts as a possible hit
        })
    }

    /// A world point in the BVH's normalised frame.
    #[inline]
    pub fn to_local(&self, p: Vec3A) -> Vec3A {
        (p - self.centre) * self.scale
    }

    /// The corners of a triangle (leaf order) in world units.
    #[inline]
    pub fn world_vertices(&self, triangle: usize) -> [Vec3A; 3] {
        let t = &self.triangles[triangle];
        [t.v0, t.v1, t.v2].map(|v| v / self.scale + self.centre)
    }

    /// Geometric unit normal of a triangle (leaf order); its sign follows the winding.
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

/// Relative slack of the barycentric inside test (see [`intersect`]).
pub const EDGE_EPSILON: f32 = 1e-6;

/// Ray–triangle distance (Möller–Trumbore), `∞` for a miss, with the barycentric inside
/// test widened by [`EDGE_EPSILON`]. obvhs's own test rejects a ray that lands exactly on an
/// edge shared by two triangles from both sides (a −0.0 barycentric counts as outside), so
/// closed meshes leak light and show holes along edges and quad diagonals; the slack closes
/// them at the cost of triangles 10⁻⁶ larger than drawn.
#[inline(always)]
pub fn intersect(tri: &Triangle, ray: &Ray) -> f32 {
    let e1 = tri.v1 - tri.v0;
    let e2 = tri.v2 - tri.v0;
    let p = ray.direction.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 || !det.is_finite() {
        return f32::INFINITY;
    }
    let inv = 1.0 / det;
    let s = ray.origin - tri.v0;
    let u = s.dot(p) * inv;
    let q = s.cross(e1);
    let v = ray.direction.dot(q) * inv;
    if u < -EDGE_EPSILON || v < -EDGE_EPSILON || u + v > 1.0 + EDGE_EPSILON {
        return f32::INFINITY;
    }
    let t = e2.dot(q) * inv;
    if t >= ray.tmin && t <= ray.tmax {
        t
    } else {
        f32::INFINITY
    }
}
