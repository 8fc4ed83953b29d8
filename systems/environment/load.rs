//! `load_environment`: spawns one frame entity ([`EnvFrame`]) per VEM frame.
//!
//! No parameters: the source is the scene's `environment` (files, static, rotating,
//! procedural sun and sky, constant).

use crate::components::EnvFrame;
use crate::envmap::source::load_frames;
use crate::resources::Resources;
use crate::schedule::System;
use crate::Result;
use hecs::World;
use std::sync::Arc;

/// Loads (or generates) every VEM frame and spawns it as an entity.
pub struct LoadEnvironment;

impl System for LoadEnvironment {
    fn name(&self) -> &'static str {
        "load_environment"
    }

    fn params(&self) -> String {
        "source=scene.environment".into()
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let frames = load_frames(&res.scene.file.environment, &res.scene.assets)?;
        world.spawn_batch(frames.into_iter().enumerate().map(|(t, map)| (EnvFrame { index: t as u32, map: Arc::new(map) },)));
        Ok(())
    }
}
