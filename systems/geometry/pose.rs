//! `pose_meshes` — moves every moving geometry entry to the current frame: its
//! [`RestMesh`] through the entry's motion at frame `res.frame` into its [`MeshInstance`].
//! Scheduled per frame only when some entry moves (`Scene::moving_geometry`); the BVH is
//! then rebuilt after it. No parameters of its own: the motion is the scene's.

use crate::components::{MeshInstance, RestMesh};
use crate::geometry;
use crate::resources::Resources;
use crate::schedule::{Role, System};
use crate::{Error, Result};
use hecs::World;
use std::sync::Arc;

/// Poses the moving meshes for the current frame.
pub struct PoseMeshes;

impl System for PoseMeshes {
    fn name(&self) -> &'static str {
        "pose_meshes"
    }

    fn role(&self) -> Role {
        Role::Setup
    }

    fn params(&self) -> serde_json::Value {
        "source=scene.geometry[k].motion, rigid (translate, rotate, uniform scale) per frame".into()
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let t = res.frame;
        for (instance, rest) in world.query_mut::<(&mut MeshInstance, &RestMesh)>() {
            let motion =
                res.scene.geometry.get(instance.index as usize).and_then(|g| g.motion()).ok_or_else(|| Error::System {
                    system: "pose_meshes",
                    message: format!("geometry[{}] has no motion", instance.index),
                })?;
            instance.mesh = Arc::new(geometry::transformed(&rest.0, &motion.at(t)));
        }
        Ok(())
    }
}
