//! Ray casting against the scene's triangles through a BVH that `obvhs` builds (8-wide,
//! compressed; its slow builder, which splits large triangles first) and that [`wide`]
//! decodes to float boxes for the CPU, traversed by our own loops ([`wide`]): any-hit for
//! shadow rays, with an 8-lane AVX node test where the CPU has it and a leaf's triangles
//! tested 4 at a time; closest hit nearest child first, ties in distance to the lowest
//! triangle index (so the answer does not depend on the walk); and both for packets of
//! [`PACKET`] coherent rays that walk the tree together, with the single ray's answers.
//!
//! A triangle is named by its index in the order the meshes were given: the BVH's leaves
//! store their triangles' geometry for the tests and that index (a triangle split over
//! several leaves keeps its one index), and the data shading reads at a hit (corners,
//! albedo, normals) is kept once per triangle in that order.
//!
//! The BVH lives in a normalised frame: the scene is centred and scaled to a radius of
//! [`LOCAL_RADIUS`], so absolute tolerances in the BVH code behave alike for scenes of 10⁻⁴
//! and 10⁴ units. (obvhs's own node test clamps the entry distance to an absolute 10⁻⁴,
//! `cwbvh/node.rs`, which in world units skipped surfaces near a ray's origin; the frame was
//! introduced against that, and our node tests have no clamp at all.) Every method here
//! takes and returns world units.

pub mod wide;

use crate::geometry::Mesh;
use glam::{Vec3, Vec3A};
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;
use std::time::Duration;
use wide::{SlabRay, WideBvh, WideNode};

/// Rays per packet of [`Accel::occluded_packets`] and [`Accel::intersect_packets`]: 16, the
/// pixels of a row of a 16-pixel tile (or a 4×4 block), few enough that a packet's rays
/// stay coherent deep into the tree.
pub const PACKET: usize = 16;

/// Radius of the scene in the BVH's normalised frame.
pub const LOCAL_RADIUS: f32 = 1024.0;

/// The acceleration structure and the triangle data shading needs at a hit.
pub struct Accel {
    /// The BVH, over the triangles in the normalised frame.
    pub bvh: WideBvh,
    /// Triangles in mesh order, in the normalised frame (`(p − centre) · scale`).
    pub triangles: Vec<EdgeTriangle>,
    /// Centre of the scene's bounding box (world).
    pub centre: Vec3A,
    /// World-to-normalised scale.
    pub scale: f32,
    /// Lambertian albedo per triangle, mesh order.
    pub albedo: Vec<Vec3>,
    /// Per-corner shading normals per triangle (mesh order) where the mesh has them.
    pub normals: Vec<Option<[Vec3; 3]>>,
    /// Half the extent of the scene's bounding box's diagonal (world units), the scale of
    /// ray offsets.
    pub scene_radius: f32,
    /// World-space bounding box `(min, max)` of each mesh, for [`Accel::beam_clear`].
    pub mesh_boxes: Vec<(Vec3A, Vec3A)>,
    /// Triangle references in the BVH's leaves (a split triangle counts once per leaf).
    references: usize,
    /// The CPU runs the x86-64-v3 (AVX2) traversal; asked once at build. Private: it is
    /// what makes calling the AVX code sound.
    v3: bool,
}

/// What an [`Accel`] holds, in bytes (lengths, not capacities).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AccelBytes {
    /// The tree's nodes.
    pub nodes: usize,
    /// The leaves: their triangles' geometry (the traversals test) and mesh indices.
    pub leaves: usize,
    /// Per-triangle data shading reads at a hit (corners, albedo, shading normals).
    pub shading: usize,
    /// Triangle references in the leaves (a split triangle counts once per leaf).
    pub references: usize,
}

impl AccelBytes {
    /// All of it.
    pub fn total(&self) -> usize {
        self.nodes + self.leaves + self.shading
    }
}

/// A closest hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the unit ray.
    pub t: f32,
    /// Triangle index in the order the meshes were given to [`Accel::build`].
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
        let bvh = obvhs::cwbvh::builder::build_cwbvh_from_tris(&tris, BvhBuildParams::slow_build(), &mut Duration::default());
        let triangles: Vec<EdgeTriangle> = tris.iter().map(EdgeTriangle::new).collect();
        let wide = WideBvh::from_cwbvh(&bvh.nodes, &triangles, &bvh.primitive_indices);
        Some(Accel {
            references: bvh.primitive_indices.len(),
            triangles,
            albedo,
            normals,
            centre,
            scale,
            scene_radius,
            mesh_boxes,
            bvh: wide,
            v3: x86_64_v3(),
        })
    }

    /// Closest hit along the unit ray `origin + t·dir`, `t ∈ [0, ∞)` (world units).
    #[inline]
    pub fn intersect(&self, origin: Vec3A, dir: Vec3A) -> Option<Hit> {
        let o = self.to_local(origin);
        #[cfg(target_arch = "x86_64")]
        if self.v3 {
            // SAFETY: the CPU has the features the function is compiled for (checked above).
            return unsafe { self.intersect_v3(o, dir) }.map(|(t, triangle)| Hit { t: t / self.scale, triangle });
        }
        self.intersect_portable(o, dir).map(|(t, triangle)| Hit { t: t / self.scale, triangle })
    }

    /// The closest hit `(t, triangle)` from an origin in the normalised frame, compiled for
    /// x86-64-v3 (see [`Accel::occluded_v3`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn intersect_v3(&self, origin: Vec3A, dir: Vec3A) -> Option<(f32, usize)> {
        let slab = SlabRay::new(origin, dir);
        // SAFETY: this function only runs on CPUs with AVX (see `x86_64_v3`).
        self.bvh.closest_hit(&slab, |n, tmax| unsafe { n.hit_children_entry_avx(&slab, tmax) })
    }

    /// The closest hit `(t, triangle)` from an origin in the normalised frame, for any CPU.
    #[inline(always)]
    pub fn intersect_portable(&self, origin: Vec3A, dir: Vec3A) -> Option<(f32, usize)> {
        let slab = SlabRay::new(origin, dir);
        self.bvh.closest_hit(&slab, |n, tmax| n.hit_children_entry(&slab, tmax))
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
        #[cfg(target_arch = "x86_64")]
        if self.v3 {
            // SAFETY: the CPU has the features the function is compiled for (checked above).
            return unsafe { self.occluded_v3(origin, dir) };
        }
        self.occluded_portable(origin, dir)
    }

    /// [`Accel::occluded_local`] compiled for x86-64-v3 (AVX2, BMI, POPCNT). No FMA
    /// contraction happens without fast-math, so both paths compute the same floats.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn occluded_v3(&self, origin: Vec3A, dir: Vec3A) -> bool {
        let slab = SlabRay::new(origin, dir);
        // SAFETY: this function only runs on CPUs with AVX (see `x86_64_v3`).
        let test = |n: &WideNode| unsafe { n.hit_children_avx(&slab) };
        self.bvh.any_hit(&slab, test)
    }

    /// [`Accel::occluded_local`] for any CPU.
    #[inline(always)]
    pub fn occluded_portable(&self, origin: Vec3A, dir: Vec3A) -> bool {
        let slab = SlabRay::new(origin, dir);
        let test = |n: &WideNode| n.hit_children(&slab, f32::INFINITY);
        self.bvh.any_hit(&slab, test)
    }

    /// [`Accel::occluded`] of every ray `rays[k] = (origin, dir)` (world units) into
    /// `out[k]`: the same answers, computed [`PACKET`] rays at a time walking the tree
    /// together ([`wide::WideBvh::any_hit_packet`]), which pays when the rays of a packet
    /// are coherent (a tile's shadow rays towards one light).
    ///
    /// # Panics
    /// If `out` is shorter than `rays`.
    pub fn occluded_packets(&self, rays: &[(Vec3A, Vec3A)], out: &mut [bool]) {
        assert!(out.len() >= rays.len(), "occluded_packets: {} answers for {} rays", out.len(), rays.len());
        for (chunk, out) in rays.chunks(PACKET).zip(out.chunks_mut(PACKET)) {
            let mut slabs: [SlabRay; PACKET] = std::array::from_fn(|_| SlabRay::new(Vec3A::ZERO, Vec3A::X));
            for (s, &(o, d)) in slabs.iter_mut().zip(chunk) {
                *s = SlabRay::new(self.to_local(o), d);
            }
            let hits = self.occluded_packet_local(&slabs[..chunk.len()]);
            for (k, o) in out.iter_mut().enumerate().take(chunk.len()) {
                *o = hits >> k & 1 == 1;
            }
        }
    }

    /// Bit `k` set when `rays[k]` (normalised frame, at most 32) is occluded.
    #[inline]
    fn occluded_packet_local(&self, rays: &[SlabRay]) -> u32 {
        #[cfg(target_arch = "x86_64")]
        if self.v3 {
            // SAFETY: the CPU has the features the function is compiled for (checked above).
            return unsafe { self.occluded_packet_v3(rays) };
        }
        self.bvh.any_hit_packet(rays, |n, r| n.hit_children(r, f32::INFINITY))
    }

    /// [`Accel::occluded_packet_local`] compiled for x86-64-v3.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn occluded_packet_v3(&self, rays: &[SlabRay]) -> u32 {
        // SAFETY: this function only runs on CPUs with AVX (see `x86_64_v3`).
        self.bvh.any_hit_packet(rays, |n, r| unsafe { n.hit_children_avx(r) })
    }

    /// [`Accel::intersect`] of every ray `rays[k] = (origin, dir)` (world units) into
    /// `out[k]`: the same hits, computed [`PACKET`] rays at a time walking the tree together
    /// ([`wide::WideBvh::closest_hit_packet`]), which pays when the rays of a packet are
    /// coherent (neighbouring pixels' primary rays).
    ///
    /// # Panics
    /// If `out` is shorter than `rays`.
    pub fn intersect_packets(&self, rays: &[(Vec3A, Vec3A)], out: &mut [Option<Hit>]) {
        assert!(out.len() >= rays.len(), "intersect_packets: {} answers for {} rays", out.len(), rays.len());
        for (chunk, out) in rays.chunks(PACKET).zip(out.chunks_mut(PACKET)) {
            let mut slabs: [SlabRay; PACKET] = std::array::from_fn(|_| SlabRay::new(Vec3A::ZERO, Vec3A::X));
            for (s, &(o, d)) in slabs.iter_mut().zip(chunk) {
                *s = SlabRay::new(self.to_local(o), d);
            }
            let mut best = [None; PACKET];
            #[cfg(target_arch = "x86_64")]
            if self.v3 {
                // SAFETY: the CPU has the features the function is compiled for (checked above).
                unsafe { self.intersect_packet_v3(&slabs[..chunk.len()], &mut best) };
            } else {
                self.bvh.closest_hit_packet(&slabs[..chunk.len()], &mut best, |n, r, tmax| n.hit_children_entry(r, tmax));
            }
            #[cfg(not(target_arch = "x86_64"))]
            self.bvh.closest_hit_packet(&slabs[..chunk.len()], &mut best, |n, r, tmax| n.hit_children_entry(r, tmax));
            for (o, b) in out.iter_mut().zip(best) {
                *o = b.map(|(t, triangle)| Hit { t: t / self.scale, triangle });
            }
        }
    }

    /// [`wide::WideBvh::closest_hit_packet`] with the AVX node test, compiled for x86-64-v3.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn intersect_packet_v3(&self, rays: &[SlabRay], best: &mut [Option<(f32, usize)>]) {
        // SAFETY: this function only runs on CPUs with AVX (see `x86_64_v3`).
        self.bvh.closest_hit_packet(rays, best, |n, r, tmax| unsafe { n.hit_children_entry_avx(r, tmax) })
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

    /// Bytes held, by part (see [`AccelBytes`]).
    pub fn bytes(&self) -> AccelBytes {
        use std::mem::size_of_val;
        AccelBytes {
            nodes: size_of_val(&self.bvh.nodes[..]),
            leaves: size_of_val(&self.bvh.leaves[..]) + size_of_val(&self.bvh.ids[..]),
            shading: size_of_val(&self.triangles[..]) + size_of_val(&self.albedo[..]) + size_of_val(&self.normals[..]),
            references: self.references,
        }
    }

    /// A world point in the BVH's normalised frame.
    #[inline]
    pub fn to_local(&self, p: Vec3A) -> Vec3A {
        (p - self.centre) * self.scale
    }

    /// The corners of a triangle (mesh order) in world units (`v1`, `v2` rebuilt as `v0 + e`,
    /// which can differ from the mesh's corners by an ulp of the normalised frame).
    #[inline]
    pub fn world_vertices(&self, triangle: usize) -> [Vec3A; 3] {
        let t = &self.triangles[triangle];
        [t.v0, t.v0 + t.e1, t.v0 + t.e2].map(|v| v / self.scale + self.centre)
    }

    /// Geometric unit normal of a triangle (mesh order); its sign follows the winding.
    #[inline]
    pub fn geometric_normal(&self, triangle: usize) -> Vec3A {
        let t = &self.triangles[triangle];
        t.e1.cross(t.e2).normalize_or_zero()
    }

    /// How far to move a point `p` off the surface so a ray leaving it does not hit the
    /// surface again: a fixed fraction of the scene's size plus a few ulps of `p`'s largest
    /// coordinate, so the offset scales with the scene (10⁻⁴ or 10⁴ units alike).
    #[inline]
    pub fn offset_scale(&self, p: Vec3A) -> f32 {
        1e-5 * self.scene_radius + 64.0 * f32::EPSILON * p.abs().max_element()
    }
}

/// A triangle as one corner and the two edges leaving it, the form the intersection test
/// reads (normalised frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeTriangle {
    /// First corner.
    pub v0: Vec3A,
    /// `v1 − v0`.
    pub e1: Vec3A,
    /// `v2 − v0`.
    pub e2: Vec3A,
}

impl EdgeTriangle {
    /// From three corners.
    pub fn new(t: &Triangle) -> EdgeTriangle {
        EdgeTriangle { v0: t.v0, e1: t.v1 - t.v0, e2: t.v2 - t.v0 }
    }
}

/// True when the CPU runs x86-64-v3 code.
fn x86_64_v3() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        has!("avx2") && has!("fma") && has!("bmi1") && has!("bmi2") && has!("lzcnt") && has!("popcnt")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// Relative slack of the barycentric inside test (see [`intersect`]).
pub const EDGE_EPSILON: f32 = 1e-6;

/// The one-triangle reference test that [`wide::TrianglePack`] computes four lanes at a
/// time (and the tests compare traversals with): distance `t ∈ [0, tmax]` along `o + t·d`
/// to a triangle (Möller–Trumbore), `∞` for a miss, with the barycentric inside
/// test widened by [`EDGE_EPSILON`]. obvhs's own test rejects a ray that lands exactly on an
/// edge shared by two triangles from both sides (a −0.0 barycentric counts as outside), so
/// closed meshes leak light and show holes along edges and quad diagonals; the slack closes
/// them at the cost of triangles 10⁻⁶ larger than drawn.
///
/// The tests run on the unnormalised barycentrics (`u·det`, `v·det`, `t·det` against
/// `±det`), so a miss costs no division; most triangles a ray is tested against are misses.
#[inline(always)]
pub fn intersect(tri: &EdgeTriangle, o: Vec3A, d: Vec3A, tmax: f32) -> f32 {
    let (e1, e2, d) = (tri.e1.to_array(), tri.e2.to_array(), d.to_array());
    let p = cross3(d, e2);
    let det = dot3(e1, p);
    if det == 0.0 || !det.is_finite() {
        return f32::INFINITY;
    }
    let (sign, abs_det) = (det.signum(), det.abs());
    let slack = EDGE_EPSILON * abs_det;
    let s = (o - tri.v0).to_array();
    let u = sign * dot3(s, p);
    if u < -slack || u > abs_det + slack {
        return f32::INFINITY;
    }
    let q = cross3(s, e1);
    let v = sign * dot3(d, q);
    if v < -slack || u + v > abs_det + slack {
        return f32::INFINITY;
    }
    let t = dot3(e2, q) / det;
    if t >= 0.0 && t <= tmax {
        t
    } else {
        f32::INFINITY
    }
}

/// `a × b` by components, for `f32` or 4 lanes of them alike: one formula, so the scalar
/// and the 4-lane triangle tests round identically (glam's own `cross` fuses to an FMA when
/// built for a CPU with one).
#[inline(always)]
pub fn cross3<T: Copy + std::ops::Mul<Output = T> + std::ops::Sub<Output = T>>(a: [T; 3], b: [T; 3]) -> [T; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// `a · b` summed as `(x + y) + z`, for `f32` or 4 lanes alike (see [`cross3`]).
#[inline(always)]
pub fn dot3<T: Copy + std::ops::Mul<Output = T> + std::ops::Add<Output = T>>(a: [T; 3], b: [T; 3]) -> T {
    (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream, uniform_f64};

    /// 3000 random small triangles in a cube and a ground quad, so rays meet many boxes.
    fn soup() -> Mesh {
        let mut rng = stream([7, 1, 2, 3]);
        let mut r = || uniform_f64(&mut rng) as f32;
        let mut m = Mesh::default();
        for _ in 0..3000 {
            let c = Vec3::new(r(), r(), r()) * 10.0 - 5.0;
            let corner = |r: &mut dyn FnMut() -> f32| c + Vec3::new(r(), r(), r()) - 0.5;
            let t = [corner(&mut r), corner(&mut r), corner(&mut r)];
            m.push(t, Vec3::splat(0.5));
        }
        m.push_quad(
            [Vec3::new(-8.0, -6.0, -8.0), Vec3::new(-8.0, -6.0, 8.0), Vec3::new(8.0, -6.0, 8.0), Vec3::new(8.0, -6.0, -8.0)],
            Vec3::ONE,
        );
        m
    }

    /// Rays from inside and outside the soup, some along the axes (zero direction terms),
    /// and axis-parallel rays whose origin shares a coordinate with a triangle's corner: they
    /// run exactly along the face planes of the boxes around it.
    fn rays(mesh: &Mesh) -> Vec<(Vec3A, Vec3A)> {
        let mut rng = stream([7, 4, 5, 6]);
        let mut r = || uniform_f64(&mut rng) as f32 * 2.0 - 1.0;
        let mut rays: Vec<(Vec3A, Vec3A)> = (0..4000)
            .map(|k| {
                let o = Vec3A::new(r(), r(), r()) * if k % 2 == 0 { 6.0 } else { 12.0 };
                let d = match k % 8 {
                    1 => Vec3A::X,
                    3 => -Vec3A::Y,
                    5 => Vec3A::new(r(), 0.0, r()),
                    _ => Vec3A::new(r(), r(), r()),
                };
                (o, d.normalize_or(Vec3A::Z))
            })
            .collect();
        for (k, t) in mesh.triangles.iter().enumerate().step_by(3) {
            let v = Vec3A::from(t[k % 3]);
            rays.push((Vec3A::new(v.x, -20.0, v.z), Vec3A::Y));
            rays.push((Vec3A::new(20.0, v.y, v.z), -Vec3A::X));
        }
        rays
    }

    /// Closest and any hit by testing every triangle, in the BVH's frame.
    fn brute(a: &Accel, o: Vec3A, d: Vec3A) -> Option<(f32, usize)> {
        let o = a.to_local(o);
        a.triangles
            .iter()
            .enumerate()
            .map(|(i, t)| (intersect(t, o, d, f32::INFINITY), i))
            .filter(|h| h.0.is_finite())
            .min_by(|x, y| x.0.total_cmp(&y.0))
    }

    #[test]
    fn traversal_finds_what_testing_every_triangle_finds() {
        let mesh = soup();
        let a = Accel::build([&mesh]).unwrap();
        let (mut hits, mut occluded) = (0, 0);
        for (o, d) in rays(&mesh) {
            let want = brute(&a, o, d);
            assert_eq!(a.occluded(o, d), want.is_some(), "any hit of {o} {d}");
            occluded += want.is_some() as usize;
            let got = a.intersect(o, d);
            // The same distance and triangle: the nearest, on a tie the lowest index (what
            // `min_by` keeps), whatever order the tree is walked in.
            assert_eq!(got, want.map(|(t, triangle)| Hit { t: t / a.scale, triangle }), "closest hit of {o} {d}");
            hits += got.is_some() as usize;
        }
        // Both answers occur often, or the comparison would prove little.
        assert!(occluded > 1500 && occluded < 4000 && hits == occluded, "{occluded} occluded, {hits} hits");
    }

    /// Parallel bundles: from a 4×4 grid of origins on a plane above and around the soup
    /// towards one direction each, as a tile's shadow rays towards one light.
    fn bundles() -> Vec<(Vec3A, Vec3A)> {
        let mut rng = stream([7, 8, 9, 10]);
        let mut r = || uniform_f64(&mut rng) as f32 * 2.0 - 1.0;
        let mut rays = Vec::new();
        for _ in 0..300 {
            let (c, d) = (Vec3A::new(r(), r(), r()) * 7.0, Vec3A::new(r(), r(), r()).normalize_or(Vec3A::Y));
            let step = 0.05 + 0.3 * (r() + 1.0);
            for k in 0..16 {
                rays.push((c + Vec3A::new((k % 4) as f32, 0.0, (k / 4) as f32) * step, d));
            }
        }
        rays
    }

    #[test]
    fn packets_answer_as_single_rays() {
        let mesh = soup();
        let a = Accel::build([&mesh]).unwrap();
        // Incoherent packets (random rays, 16 at a time, and a short last packet) and
        // coherent ones.
        for rays in [rays(&mesh), bundles()] {
            let mut out = vec![false; rays.len()];
            a.occluded_packets(&rays, &mut out);
            let single: Vec<bool> = rays.iter().map(|&(o, d)| a.occluded(o, d)).collect();
            assert_eq!(out, single);
            let hits = single.iter().filter(|&&h| h).count();
            assert!(hits > rays.len() / 5 && hits < rays.len() * 4 / 5, "{hits} of {} occluded", rays.len());
            let mut nearest = vec![None; rays.len()];
            a.intersect_packets(&rays, &mut nearest);
            for (k, &(o, d)) in rays.iter().enumerate() {
                assert_eq!(nearest[k], a.intersect(o, d), "ray {k}: {o} {d}");
            }
        }
    }

    #[test]
    fn every_triangle_meets_every_box_above_it() {
        // obvhs's slow builder splits large triangles first, so a leaf may hold a triangle
        // whose part inside the leaf's box is all that box must contain; what always holds
        // is that the triangle's bounds meet every box on the way down, and that every
        // triangle sits in some leaf.
        let mesh = soup();
        let a = Accel::build([&mesh]).unwrap();
        let mut seen = vec![false; mesh.len()];
        let local = |v: Vec3| a.to_local(Vec3A::from(v));
        let original: Vec<EdgeTriangle> =
            mesh.triangles.iter().map(|t| EdgeTriangle::new(&Triangle { v0: local(t[0]), v1: local(t[1]), v2: local(t[2]) })).collect();
        let mut todo: Vec<(u32, Vec<(Vec3A, Vec3A)>)> = vec![(0, Vec::new())];
        while let Some((i, above)) = todo.pop() {
            let n = &a.bvh.nodes[i as usize];
            for c in (0..8).filter(|&c| n.inner >> c & 1 == 1 || n.count[c] > 0) {
                let lane = |k: usize| n.planes[k][c / 4][c % 4];
                let mut chain = above.clone();
                chain.push((Vec3A::new(lane(0), lane(2), lane(4)), Vec3A::new(lane(1), lane(3), lane(5))));
                if n.inner >> c & 1 == 1 {
                    todo.push((n.child[c], chain));
                    continue;
                }
                let pack = a.bvh.pack(n.child[c], n.count[c] as usize);
                for (k, &id) in pack.ids.iter().enumerate() {
                    let id = id as usize;
                    let t = a.triangles[id];
                    // The index names the mesh's triangle, and the lane holds its geometry.
                    assert_eq!(t, original[id], "triangle {id}");
                    let lane = |part: usize| Vec3A::from_slice(&[0, 1, 2].map(|axis| pack.rows[(3 * part + axis) * pack.count + k]));
                    assert_eq!(EdgeTriangle { v0: lane(0), e1: lane(1), e2: lane(2) }, t, "lane {k} of triangle {id}");
                    let vs = [t.v0, t.v0 + t.e1, t.v0 + t.e2];
                    let (lo, hi) = (vs[0].min(vs[1]).min(vs[2]), vs[0].max(vs[1]).max(vs[2]));
                    assert!(chain.iter().all(|(blo, bhi)| lo.cmple(*bhi).all() && hi.cmpge(*blo).all()), "triangle {id} misses a box");
                    seen[id] = true;
                }
            }
        }
        assert!(seen.iter().all(|&s| s), "every triangle is in some leaf");
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx_and_portable_traversals_agree() {
        if !x86_64_v3() {
            eprintln!("avx_and_portable_traversals_agree: SKIPPED, this CPU lacks AVX2/FMA (x86-64-v3); only the portable traversal ran");
            return;
        }
        let mesh = soup();
        let a = Accel::build([&mesh]).unwrap();
        for (o, d) in rays(&mesh) {
            let o = a.to_local(o);
            // SAFETY: checked above.
            assert_eq!(unsafe { a.occluded_v3(o, d) }, a.occluded_portable(o, d));
            assert_eq!(unsafe { a.intersect_v3(o, d) }, a.intersect_portable(o, d));
        }
        for rays in [rays(&mesh), bundles()] {
            for chunk in rays.chunks(PACKET) {
                let slabs: Vec<SlabRay> = chunk.iter().map(|&(o, d)| SlabRay::new(a.to_local(o), d)).collect();
                let portable = a.bvh.any_hit_packet(&slabs, |n, r| n.hit_children(r, f32::INFINITY));
                // SAFETY: checked above.
                assert_eq!(unsafe { a.occluded_packet_v3(&slabs) }, portable);
                let mut best = [None; PACKET];
                a.bvh.closest_hit_packet(&slabs, &mut best, |n, r, tmax| n.hit_children_entry(r, tmax));
                let mut best_v3 = [None; PACKET];
                // SAFETY: checked above.
                unsafe { a.intersect_packet_v3(&slabs, &mut best_v3) };
                assert_eq!(best, best_v3);
            }
        }
    }
}
