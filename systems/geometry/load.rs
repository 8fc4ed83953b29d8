//! `load_geometry`: spawns one [`MeshInstance`] per entry of the scene's `geometry` list,
//! posed for the first rendered frame (an entry with a constant `motion` is placed once
//! here); an entry that moves keeps its unmoved mesh too ([`RestMesh`]) for `pose_meshes`.

use crate::components::{MeshInstance, RestMesh};
use crate::geometry;
use crate::resources::Resources;
use crate::schedule::{Role, System};
use crate::{Error, Result};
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
            within_reach(&scene, k, &rest)?;
            let (index, unmoved) = (k as u32, rest.len());
            let (mesh, rest) = match g.motion() {
                None => (Arc::new(rest), None),
                Some(m) => {
                    // A motion whose keys are all equal is posed at frame 0, whatever frame
                    // a shard starts at: every shard then holds the same mesh.
                    let t = if g.moves() { res.frames.start } else { 0 };
                    (Arc::new(geometry::transformed(&rest, &m.at(t))), g.moves().then(|| RestMesh(Arc::new(rest))))
                }
            };
            // The posed mesh's counts: posing can make a sliver degenerate (dropped).
            triangles += mesh.len();
            dropped += d + (unmoved - mesh.len());
            match rest {
                Some(rest) => world.spawn((MeshInstance { index, mesh }, rest)),
                None => world.spawn((MeshInstance { index, mesh },)),
            };
        }
        res.reports.insert(
            self.name().into(),
            serde_json::json!({ "triangles": triangles, "degenerate_dropped": dropped, "missing_mtl": missing_mtl }),
        );
        Ok(())
    }
}

/// Refuse an entry whose triangles leave ±[`geometry::MAX_COORDINATE`] in some frame (the
/// BVH builder's arithmetic would overflow), naming the entry, or the motion key that takes
/// it there.
fn within_reach(scene: &crate::scene::Scene, k: usize, rest: &geometry::Mesh) -> Result<()> {
    let max = geometry::MAX_COORDINATE;
    let beyond = |r: f32| !(r <= max);
    let Some(m) = scene.geometry[k].motion() else {
        let r = geometry::reach(rest, None);
        if beyond(r) {
            return Err(Error::value(
                &scene.path,
                format!("geometry[{k}]"),
                format!("its triangles reach a coordinate of {r:e}: every coordinate must be within ±{max:e}"),
            ));
        }
        return Ok(());
    };
    let keys = m.frames();
    for t in 0..scene.frame_count {
        let r = geometry::reach(rest, Some(&m.at(t)));
        if beyond(r) {
            let (j, between) = crate::scene::motion::segment(&keys, t);
            let key = between.unwrap_or(j);
            return Err(Error::value(
                &scene.path,
                format!("geometry[{k}].motion.keys[{key}]"),
                format!(
                    "at frame {t} the moved triangles reach a coordinate of {r:e}: every coordinate must be within ±{max:e} in every frame"
                ),
            ));
        }
    }
    Ok(())
}
