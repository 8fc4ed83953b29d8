//! `build_bvh` — builds the acceleration structure over every mesh, in scene order.
//! Scheduled only when the scene has geometry: once (preprocess) for static geometry, per
//! frame after `pose_meshes` when some entry moves (a full rebuild, not a refit: the tree is
//! then the one a static scene of that frame's poses gets, so a moving scene's frame is
//! bit for bit that static scene's). No parameters.

use crate::accel::Accel;
use crate::components::MeshInstance;
use crate::resources::Resources;
use crate::schedule::{Role, System};
use crate::Result;
use hecs::World;
use std::sync::Arc;

/// Builds [`Accel`] from the [`MeshInstance`]s.
pub struct BuildBvh;

impl System for BuildBvh {
    fn name(&self) -> &'static str {
        "build_bvh"
    }

    fn role(&self) -> Role {
        Role::Setup
    }

    fn params(&self) -> serde_json::Value {
        "builder=obvhs CWBVH slow_build (splits large triangles), decoded to float boxes".into()
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let mut meshes: Vec<(u32, Arc<crate::geometry::Mesh>)> =
            world.query::<&MeshInstance>().iter().map(|m| (m.index, m.mesh.clone())).collect();
        meshes.sort_by_key(|m| m.0);
        // Rebuilt per frame when geometry moves: the last frame's BVH goes first, so that
        // two are never held at once.
        res.accel = None;
        res.accel = Accel::build(meshes.iter().map(|m| m.1.as_ref()));
        // The scene's triangles, not the BVH's references (a split triangle has several).
        res.stats.triangles = if res.accel.is_some() { meshes.iter().map(|m| m.1.len() as u64).sum() } else { 0 };
        Ok(())
    }
}
