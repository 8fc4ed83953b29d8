//! `record_reference` — keeps each frame of a ground-truth run as the reference that
//! `measure` scores methods against: its two intensities, the pixels that see geometry (per frame when the scene moves),
//! its own noise, and the preview frames' images ([`GroundTruth`], in `res.truth`).
//!
//! The noise comes from the shader's half-sample difference `D` (`res.half_diff`): with
//! `A = F + D` and `B = F − D` the two half-sample estimates, `d = (X(A) − X(B))/2` per
//! intensity `X`; RMS(d) estimates the reference's RMSE, and
//! `(1/N) Σ (|d(t)| + 1)|d(t) − d(t+1)|` the E(t) a perfect method would still score.

use super::{inconsistency, Look};
use crate::resources::Resources;
use crate::scene::Scene;
use crate::schedule::{Role, System};
use crate::scoring::{ReferenceNoise, Thumb};
use crate::{Error, Result};
use glam::Vec3;
use hecs::World;
use std::sync::Arc;

/// Keeps the rendered frames as the reference.
pub struct RecordReference {
    look: Look,
    previews: Vec<u32>,
    /// True when what a pixel sees changes over the frames: a mask is then kept per frame.
    moving: bool,
    /// The previous frame's `d`, for the noise floor of E.
    prev_d: Option<[Vec<f32>; 2]>,
}

impl RecordReference {
    /// The system for a ground-truth run of `scene`, keeping the images of `previews`.
    pub fn new(scene: &Scene, previews: Vec<u32>) -> Self {
        RecordReference { look: Look::of(scene), previews, moving: !scene.holds_still(), prev_d: None }
    }
}

impl System for RecordReference {
    fn name(&self) -> &'static str {
        "record_reference"
    }

    fn role(&self) -> Role {
        Role::Metrics
    }

    fn params(&self) -> serde_json::Value {
        serde_json::json!({ "previews": self.previews })
    }

    fn run(&mut self, _world: &mut World, res: &mut Resources) -> Result<()> {
        let t = res.frame;
        let fail = |m: &str| Error::System { system: "record_reference", message: m.into() };
        let diff = res
            .half_diff
            .take()
            .ok_or_else(|| fail("the shader gave no half-sample difference (ground truth must estimate its own noise)"))?;
        let n = res.framebuffer.len();
        // A still scene's mask holds for every frame; a moving one's for its own frame only.
        let mask: Option<Vec<bool>> =
            (t == res.frames.start || self.moving).then(|| res.gbuffer.as_ref().map(|g| g.surface_pixels()).unwrap_or(vec![false; n]));
        let truth = Arc::make_mut(res.truth.get_or_insert_with(Default::default));
        if truth.intensities.len() != t as usize {
            return Err(fail("the reference must be rendered from frame 0, in order"));
        }
        if let Some(mask) = mask {
            truth.masks.push(mask);
        }
        let mean = &res.framebuffer;
        let a: Vec<Vec3> = mean.iter().zip(&diff).map(|(f, d)| *f + *d).collect();
        let b: Vec<Vec3> = mean.iter().zip(&diff).map(|(f, d)| *f - *d).collect();
        let (ia, ib) = (self.look.both(&a), self.look.both(&b));
        let d: [Vec<f32>; 2] = [0, 1].map(|k| ia[k].iter().zip(&ib[k]).map(|(x, y)| 0.5 * (x - y)).collect());
        let rmse = [0, 1].map(|k| (d[k].iter().map(|&x| x as f64 * x as f64).sum::<f64>() / n.max(1) as f64).sqrt());
        if let (Some(pd), Some(last)) = (&self.prev_d, truth.noise.last_mut()) {
            let zero = vec![0.0; n];
            last.e = Some([0, 1].map(|k| inconsistency(&pd[k], &d[k], &zero, &zero)));
        }
        self.prev_d = Some(d);
        truth.noise.push(ReferenceNoise { rmse, e: None });
        truth.intensities.push(self.look.both(mean));
        let (w, h) = (res.camera.width as usize, res.camera.height as usize);
        truth.thumbs.push(Thumb::of(t, mean, w, h, self.look.exposure, self.look.tone_map));
        if self.previews.contains(&t) {
            truth.previews.push((t, mean.clone()));
        }
        Ok(())
    }
}
