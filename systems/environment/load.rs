//! `load_environment`: checks the VEM frames a run touches before anything is written, and
//! leaves them to be made on demand (`res.vem`): no frame is held beyond the systems that
//! use it, so a run's memory does not grow with the length of its sequence.
//!
//! The source is the scene's `environment` (files, static, rotating, procedural sun and
//! sky, constant). With `all_frames: true` (sampling reads every frame first) the files'
//! headers are checked here and the sampler's reading of every frame finds any truncated
//! file before a frame is written; with `all_frames: false` (lights from a file, or no
//! lights) only the rendered frames are checked, and decoded once each (then dropped), so a
//! broken file is named before the first frame is written all the same.

use crate::resources::Resources;
use crate::schedule::{Role, System};
use crate::Result;
use hecs::World;

/// Checks the VEM frames the run needs (see the module doc).
pub struct LoadEnvironment {
    /// Check every frame (sampling reads them all), or only `Resources::frames`.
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

    fn run(&mut self, _world: &mut World, res: &mut Resources) -> Result<()> {
        let range = if self.all_frames { 0..res.frame_count } else { res.frames.clone() };
        let checked = range.len();
        // Sampling decodes every frame before any is written; without it, decode here.
        let ((w, h), sanitized) = res.vem.check(range, !self.all_frames)?;
        // Texels the `Zero` policy replaced in what was decoded here (with sampling, the
        // sampler's report counts them for a sequence).
        res.reports.insert(
            self.name().into(),
            serde_json::json!({ "frames_checked": checked, "width": w, "height": h, "texels_sanitized": sanitized }),
        );
        Ok(())
    }
}
