//! `measure` — scores each rendered frame against the reference in `res.truth` as it is
//! rendered, in memory: RMSE and relMSE of both intensities, E(t) of the pair it closes,
//! and the brightness ratio over the pixels that see geometry in that frame ([`FrameScore`], appended to
//! `res.scores`). The definitions are those of the family's module doc.

use super::{brightness, inconsistency, FrameError, Look};
use crate::resources::Resources;
use crate::scene::Scene;
use crate::schedule::{Role, System};
use crate::scoring::{FrameScore, Thumb};
use crate::{Error, Result};
use hecs::World;

/// Scores the current frame against the reference.
pub struct Measure {
    look: Look,
    previews: Vec<u32>,
    /// The previous frame and its intensities, for E.
    prev: Option<(u32, [Vec<f32>; 2])>,
}

impl Measure {
    /// The system for a method run of `scene`, keeping the images of `previews`.
    pub fn new(scene: &Scene, previews: Vec<u32>) -> Self {
        Measure { look: Look::of(scene), previews, prev: None }
    }
}

impl System for Measure {
    fn name(&self) -> &'static str {
        "measure"
    }

    fn role(&self) -> Role {
        Role::Metrics
    }

    fn params(&self) -> serde_json::Value {
        serde_json::json!({ "previews": self.previews })
    }

    fn run(&mut self, _world: &mut World, res: &mut Resources) -> Result<()> {
        let t = res.frame;
        let fail = |m: String| Error::System { system: "measure", message: m };
        let truth = res.truth.clone().ok_or_else(|| fail("no reference to score against".into()))?;
        let refs = truth.intensities.get(t as usize).ok_or_else(|| fail(format!("the reference has no frame {t}")))?;
        if refs[0].len() != res.framebuffer.len() {
            return Err(fail(format!("{} pixels, the reference has {}", res.framebuffer.len(), refs[0].len())));
        }
        let x = self.look.both(&res.framebuffer);
        let err = [0, 1].map(|k| FrameError::of(&x[k], &refs[k]));
        if let Some((pt, px)) = &self.prev {
            if let (true, Some(last)) = (*pt + 1 == t, res.scores.last_mut()) {
                let r0 = &truth.intensities[*pt as usize];
                last.e = Some([0, 1].map(|k| inconsistency(&px[k], &x[k], &r0[k], &refs[k])));
            }
        }
        res.scores.push(FrameScore {
            frame: t,
            rmse: err.map(|e| e.rmse),
            rel_mse: err.map(|e| e.rel_mse),
            e: None,
            brightness: brightness(&x[0], &refs[0], Some(truth.mask(t))),
        });
        let (w, h) = (res.camera.width as usize, res.camera.height as usize);
        res.score_thumbs.push(Thumb::of(t, &res.framebuffer, w, h, self.look.exposure, self.look.tone_map));
        if self.previews.contains(&t) {
            res.score_previews.push((t, res.framebuffer.clone()));
        }
        self.prev = Some((t, x));
        Ok(())
    }
}
