//! `pose_camera` — sets the camera of frame `res.frame` from the scene's camera keys
//! (`camera.motion`). Scheduled per frame only when the camera moves; a static camera is
//! set once, when the resources are made. No parameters of its own.

use crate::camera::Camera;
use crate::resources::Resources;
use crate::schedule::{Role, System};
use crate::Result;
use hecs::World;

/// Poses the camera for the current frame.
pub struct PoseCamera;

impl System for PoseCamera {
    fn name(&self) -> &'static str {
        "pose_camera"
    }

    fn role(&self) -> Role {
        Role::Setup
    }

    fn params(&self) -> serde_json::Value {
        "source=camera.motion, eye/target/up/fov_y per frame".into()
    }

    fn run(&mut self, _world: &mut World, res: &mut Resources) -> Result<()> {
        res.camera = Camera::new(&res.scene.camera.at(res.frame));
        Ok(())
    }
}
