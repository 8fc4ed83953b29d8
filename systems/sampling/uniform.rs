//! `sample_uniform` — directions uniform over the sphere, whatever the map holds.
//!
//! Parameters: [`Draw`] (the family's table in `sampling/mod.rs`).
//!
//! ```ron
//! sampler: Uniform(samples: 1024),
//! ```
//!
//! `ξ ∈ [0,1)²` maps to `z = 1 − 2ξ₀`, `φ = 2πξ₁` (equal-area, so stratified and Halton
//! points stay well spread on the sphere); the pdf is `1/4π` and a sample gets the weight
//! `c = L(ω,t) · 4π / N`. Directions where the map is black carry no light and are skipped
//! (their ids stay unused), as are weights that overflow f32. A baseline that shows what importance sampling buys: on a map
//! with a sun almost no sample finds it.

use super::{sample_frames, xi_points, Draw};
use crate::color::luminance;
use crate::components::Sample;
use crate::resources::Resources;
use crate::rng::hash_key;
use crate::schedule::{params_with_seed, Role, System};
use crate::Result;
use glam::DVec3;
use hecs::World;
use std::f64::consts::PI;

/// Samples every frame uniformly over the sphere and spawns its [`Sample`]s.
pub struct SampleUniform {
    /// The parameters.
    pub params: Draw,
    /// The schedule's seed.
    pub seed: u64,
}

/// Stream tag: the uniform sampler's points are keyed by (tag, seed), unrelated to
/// importance sampling's at any seed.
const TAG: u64 = 0x0_5f3e;

impl System for SampleUniform {
    fn name(&self) -> &'static str {
        "sample_uniform"
    }

    fn role(&self) -> Role {
        Role::Sampler
    }

    fn params(&self) -> serde_json::Value {
        params_with_seed(&self.params, self.seed)
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let p = self.params;
        let seed = hash_key([TAG, self.seed, 0, 0]);
        sample_frames(world, res, self.name(), |map, t| {
            let key_t = if p.same_every_frame { 0 } else { t };
            let scale = 4.0 * PI / p.samples as f64;
            let samples: Vec<Sample> = xi_points(p.xi, seed, key_t, p.samples)
                .into_iter()
                .zip(0..p.samples)
                .filter_map(|((a, b), k)| {
                    let z = 1.0 - 2.0 * a;
                    let r = (1.0 - z * z).max(0.0).sqrt();
                    let (s, c) = (2.0 * PI * b).sin_cos();
                    let dir = DVec3::new(r * c, z, r * s).normalize().as_vec3();
                    let l = map.lookup(dir);
                    let (lum, weight) = (luminance(l), (l.as_dvec3() * scale).as_vec3());
                    (lum > 0.0 && weight.is_finite()).then_some(Sample { id: t * p.samples + k, frame: t, dir, weight, env_luminance: lum })
                })
                .collect();
            (map.texels.iter().all(|&c| luminance(c) <= 0.0), samples)
        })
    }
}
