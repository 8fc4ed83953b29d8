//! `sample_importance` — per-frame importance sampling of the lat-long map.
//!
//! Parameters: [`Draw`] (the family's table in `sampling/mod.rs`).
//!
//! ```ron
//! sampler: Importance(samples: 1024, xi: Stratified, same_every_frame: false),
//! ```
//!
//! Each frame's distribution is `p(u,v) ∝ luminance · sin θ` with f64 CDFs, piecewise
//! constant or bilinear as the frame's interpolation is ([`Distribution2D::new`]); a sample
//! in direction ω gets the weight `c = L(ω,t) / (N · p(ω,t))` (paper Eq. 2), `L` the map's
//! own radiance at the drawn point ([`EnvMap::sample_radiance`]). An all-black frame
//! yields no samples. The random stream of sample k of frame t is keyed by
//! (seed, t, k) — or (seed, 0, k) with `same_every_frame` — so results do not depend on
//! thread count or order.

use super::{sample_frames, xi_points, Draw};
use crate::color::luminance;
use crate::components::Sample;
use crate::envmap::{Distribution2D, EnvMap};
use crate::resources::Resources;
use crate::schedule::{params_with_seed, Role, System};
use crate::Result;
use hecs::World;

/// Importance-samples every frame and spawns its [`Sample`]s; each frame's distribution is
/// built, drawn from and dropped here.
pub struct SampleImportance {
    /// The parameters.
    pub params: Draw,
    /// The schedule's seed.
    pub seed: u64,
}

/// Draw the `N` samples of frame `t` (ids `t·N + k`). A black frame yields none.
pub fn draw_frame(map: &EnvMap, dist: &Distribution2D, t: u32, p: &Draw, seed: u64) -> Vec<Sample> {
    if dist.is_black() {
        return Vec::new();
    }
    let n = p.samples;
    let key_t = if p.same_every_frame { 0 } else { t };
    xi_points(p.xi, seed, key_t, n)
        .into_iter()
        .zip(0..n)
        .filter_map(|(xi, k)| {
            let s = dist.sample(xi)?;
            let l = map.sample_radiance(&s);
            let weight = (l.as_dvec3() / (n as f64 * s.pdf)).as_vec3();
            if !weight.is_finite() {
                return None; // pdf underflow at a texel of vanishing weight: never reached in practice
            }
            Some(Sample { id: t * n + k, frame: t, dir: s.dir, weight, env_luminance: luminance(l) })
        })
        .collect()
}

impl System for SampleImportance {
    fn name(&self) -> &'static str {
        "sample_importance"
    }

    fn role(&self) -> Role {
        Role::Sampler
    }

    fn params(&self) -> serde_json::Value {
        params_with_seed(&self.params, self.seed)
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        // A frame's distribution (≈ 1.3× the frame's own bytes in f64) lives only while
        // its samples are drawn: nothing after sampling reads it, and holding one per
        // frame dominated peak memory on long sequences.
        sample_frames(world, res, self.name(), |map, t| {
            let dist = Distribution2D::new(map);
            (dist.is_black(), draw_frame(map, &dist, t, &self.params, self.seed))
        })
    }
}
