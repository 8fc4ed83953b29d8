//! `load_geometry`: spawns one [`MeshInstance`] per entry of the scene's `geometry` list,
//! posed for the first rendered frame (an entry with a constant `motion` is placed once
//! here); an entry that moves keeps its unmoved mesh too ([`RestMesh`]) for `pose_meshes`.

use crate::components::{MeshInstance, RestMesh};
use crate::geometry;
use crate::resources::Resources;
use crate::schedule::{Role, System};
use crate::Result;
use hecs::World;
use std::sync::Arc;

/// Loads OBJ files and builds primitives; degenerate triangles are dropped and counted.
pub struct LoadGeometry;

impl System for LoadGeometry {
    fn name(&self) -> &'static str {
        "load_geometry"
    }

    fn role(&self) -> Role {
        Role::Setup
    }

    fn params(&self) -> serde_json::Value {
        "source=scene.geometry".into()
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let scene = res.scene.clone();
        let (mut triangles, mut dropped) = (0, 0);
        // A missing MTL is not fatal (its faces get the default albedo) but is said, on
        // stderr and in run.json, unless the scene overrides the albedo anyway.
        let mut missing_mtl = Vec::new();
        for g in &scene.geometry {
            if let crate::scene::GeometryConfig::Obj { path, albedo: None, .. } = g {
                for m in geometry::obj::missing_material_files(&scene.assets, path)? {
                    eprintln!("warning: {m} (named by {path}) cannot be read: its faces get the default albedo 0.8");
                    missing_mtl.push(m);
                }
            }
        }
        for (k, g) in scene.geometry.iter().enumerate() {
            let (rest, d) = geometry::load(g, &scene.assets)?;
            triangles += rest.len();
            dropped += d;
            let index = k as u32;
            match g.motion() {
                None => {
                    world.spawn((MeshInstance { index, mesh: Arc::new(rest) },));
                }
                Some(m) => {
                    let mesh = Arc::new(geometry::transformed(&rest, &m.at(res.frames.start)));
                    if g.moves() {
                        world.spawn((MeshInstance { index, mesh }, RestMesh(Arc::new(rest))));
                    } else {
                        world.spawn((MeshInstance { index, mesh },));
                    }
                }
            }
        }
        res.reports.insert(
            self.name().into(),
            serde_json::json!({ "triangles": triangles, "degenerate_dropped": dropped, "missing_mtl": missing_mtl }),
        );
        Ok(())
    }
}
