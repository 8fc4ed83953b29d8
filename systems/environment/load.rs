//! `load_environment`: spawns one frame entity ([`EnvFrame`]) per VEM frame.
//!
//! The source is the scene's `environment` (files, static, rotating, procedural sun and
//! sky, constant). With `all_frames: false` (lights from a file: nothing is sampled) only
//! the frames the run renders are loaded.

use crate::components::EnvFrame;
use crate::envmap::source::load_frames;
use crate::resources::Resources;
use crate::schedule::{Role, System};
use crate::Result;
use hecs::World;
use std::sync::Arc;

/// Loads (or generates) the VEM frames and spawns each as an entity.
pub struct LoadEnvironment {
    /// Load every frame (sampling needs them all), or only `Resources::frames`.
    pub all_frames: bool,
}

impl System for LoadEnvironment {
    fn name(&self) -> &'static str {
        "load_environment"
    }

    fn role(&self) -> Role {
        Role::Setup
    }

    fn params(&self) -> serde_json::Value {
        serde_json::json!({ "source": "scene.environment", "frames": if self.all_frames { "all" } else { "rendered" } })
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let range = if self.all_frames { 0..res.frame_count } else { res.frames.clone() };
        let first = range.start;
        let scene = res.scene.clone();
        let frames = load_frames(&scene.environment, &scene.input, &scene.assets, range)?;
        let (loaded, sanitized) = (frames.len(), frames.iter().map(|f| f.1).sum::<u64>());
        world.spawn_batch(frames.into_iter().enumerate().map(|(k, (map, _))| (EnvFrame { index: first + k as u32, map: Arc::new(map) },)));
        res.reports.insert(self.name().into(), serde_json::json!({ "frames_loaded": loaded, "texels_sanitized": sanitized }));
        Ok(())
    }
}
