//! Triangle meshes: built-in primitives and OBJ files, turned into one plain-data [`Mesh`]
//! per scene entry.

pub mod obj;
pub mod primitives;

use crate::scene::{Assets, GeometryConfig, RigidTransform};
use crate::Result;
use glam::Vec3;

/// A triangle soup with per-triangle albedo and optional per-corner shading normals.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Triangle corners (world space), counter-clockwise seen from the front.
    pub triangles: Vec<[Vec3; 3]>,
    /// Lambertian albedo (linear RGB in [0, 1]) per triangle.
    pub albedo: Vec<Vec3>,
    /// Per-corner unit normals for smooth shading; `None` means flat normals.
    pub normals: Option<Vec<[Vec3; 3]>>,
}

impl Mesh {
    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// True when the mesh has no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// Append a triangle of one albedo.
    pub fn push(&mut self, tri: [Vec3; 3], albedo: Vec3) {
        self.triangles.push(tri);
        self.albedo.push(albedo);
    }

    /// Append the quad `a b c d` (counter-clockwise) as two triangles.
    pub fn push_quad(&mut self, [a, b, c, d]: [Vec3; 4], albedo: Vec3) {
        self.push([a, b, c], albedo);
        self.push([a, c, d], albedo);
    }

    /// Drop triangles of zero area or non-finite corners (they cannot be hit and have no
    /// normal); returns how many were dropped.
    pub fn drop_degenerate(&mut self) -> usize {
        let keep: Vec<bool> = self
            .triangles
            .iter()
            .map(|t| {
                let n = (t[1] - t[0]).cross(t[2] - t[0]);
                t.iter().all(|v| v.is_finite()) && n.length_squared() > 0.0 && n.is_finite()
            })
            .collect();
        let before = self.triangles.len();
        let mut k = 0;
        self.triangles.retain(|_| {
            k += 1;
            keep[k - 1]
        });
        let mut k = 0;
        self.albedo.retain(|_| {
            k += 1;
            keep[k - 1]
        });
        if let Some(n) = &mut self.normals {
            let mut k = 0;
            n.retain(|_| {
                k += 1;
                keep[k - 1]
            });
        }
        before - self.triangles.len()
    }
}

/// The largest coordinate (scene units) a triangle corner may have, in every frame: the
/// BVH builder squares extents (surface areas), and 1e18² stays far inside f32's range
/// (3.4e38), where 3e38 would overflow it.
pub const MAX_COORDINATE: f32 = 1e18;

/// The largest |coordinate| of `mesh` moved by `t` (by `t` = identity when `None`): that of
/// the corners of its bounding box moved by `t`, since a rigid motion maps the box onto a
/// convex set holding the moved mesh. NaN when a coordinate is not finite; 0 when empty.
pub fn reach(mesh: &Mesh, t: Option<&RigidTransform>) -> f32 {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for p in mesh.triangles.iter().flatten() {
        if !p.is_finite() {
            return f32::NAN;
        }
        (lo, hi) = (lo.min(*p), hi.max(*p));
    }
    if mesh.is_empty() {
        return 0.0;
    }
    let mut reach = 0.0f32;
    for k in 0..8 {
        let c = Vec3::new(if k & 1 == 0 { lo.x } else { hi.x }, if k & 2 == 0 { lo.y } else { hi.y }, if k & 4 == 0 { lo.z } else { hi.z });
        let c = t.map_or(c, |t| t.point(c));
        if !c.is_finite() {
            return f32::NAN;
        }
        reach = reach.max(c.abs().max_element());
    }
    reach
}

/// `mesh` moved by a rigid transform: corners by [`RigidTransform::point`], shading
/// normals by its rotation; triangles that rounding made degenerate are dropped (as on load).
pub fn transformed(mesh: &Mesh, t: &RigidTransform) -> Mesh {
    let mut out = Mesh {
        triangles: mesh.triangles.iter().map(|tri| tri.map(|p| t.point(p))).collect(),
        albedo: mesh.albedo.clone(),
        normals: mesh.normals.as_ref().map(|ns| ns.iter().map(|n| n.map(|v| t.normal(v))).collect()),
    };
    out.drop_degenerate();
    out
}

/// Build the mesh of one scene geometry entry; also returns how many degenerate triangles
/// were dropped.
pub fn load(g: &GeometryConfig, assets: &Assets) -> Result<(Mesh, usize)> {
    let mut mesh = match g {
        GeometryConfig::Obj { path, albedo, scale, translate, smooth, .. } => {
            obj::load(assets, path, albedo.map(|a| Vec3::from(a.0)), *scale, Vec3::from(*translate), *smooth)?
        }
        GeometryConfig::Plane { center, normal, size, albedo, .. } => {
            primitives::plane(Vec3::from(*center), Vec3::from(*normal), *size, Vec3::from(*albedo))
        }
        GeometryConfig::Quad { corner, edge_u, edge_v, albedo, .. } => {
            primitives::quad(Vec3::from(*corner), Vec3::from(*edge_u), Vec3::from(*edge_v), Vec3::from(*albedo))
        }
        GeometryConfig::Sphere { center, radius, albedo, segments, .. } => {
            primitives::sphere(Vec3::from(*center), *radius, *segments, Vec3::from(*albedo))
        }
        GeometryConfig::Box { min, max, albedo, .. } => primitives::cuboid(Vec3::from(*min), Vec3::from(*max), Vec3::from(*albedo)),
    };
    let dropped = mesh.drop_degenerate();
    Ok((mesh, dropped))
}

/// The mesh of one scene geometry entry at frame `t`: [`load`], then moved by the entry's
/// motion at `t` (if it has one).
pub fn load_at(g: &GeometryConfig, assets: &Assets, t: u32) -> Result<(Mesh, usize)> {
    let (mesh, dropped) = load(g, assets)?;
    Ok(match g.motion() {
        Some(m) => (transformed(&mesh, &m.at(t)), dropped),
        None => (mesh, dropped),
    })
}
