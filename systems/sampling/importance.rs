//! `sample_importance` — per-frame importance sampling of the lat-long map.
//!
//! | parameter | type | default | effect |
//! |---|---|---|---|
//! | `samples` | u32 | — | N, samples per frame |
//! | `xi` | `Independent` \| `Stratified` \| `Halton` | `Independent` | how ξ ∈ [0,1)² is made |
//! | `same_every_frame` | bool | `false` | common random numbers: the same ξ in every frame |
//!
//! ```ron
//! sampler: Importance(samples: 1024, xi: Stratified, same_every_frame: false),
//! ```
//!
//! Each frame's distribution is `p(u,v) ∝ luminance · sin θ` with f64 CDFs; a sample in
//! direction ω gets the weight `c = L(ω,t) / (N · p(ω,t))` (paper Eq. 2). An all-black frame
//! yields no samples. The random stream of sample k of frame t is keyed by
//! (seed, t, k) — or (seed, 0, k) with `same_every_frame` — so results do not depend on
//! thread count or order.

use super::XiPattern;
use crate::color::luminance;
use crate::components::{EnvFrame, Sample};
use crate::envmap::{Distribution2D, EnvMap};
use crate::resources::Resources;
use crate::rng::{hash_key, radical_inverse, stream, uniform_f64, unit_from_hash};
use crate::schedule::System;
use crate::Result;
use hecs::World;
use rayon::prelude::*;
use std::sync::Arc;

/// Importance-samples every frame and spawns its [`Sample`]s; each frame's distribution is
/// built, drawn from and dropped here.
pub struct SampleImportance {
    /// Samples per frame, N.
    pub samples: u32,
    /// How ξ is made.
    pub xi: XiPattern,
    /// Common random numbers across frames.
    pub same_every_frame: bool,
    /// Scene seed.
    pub seed: u64,
}

/// Sampling stream tag, so other systems keyed by the same seed draw unrelated numbers.
const TAG: u64 = 0x5a3_91e;

/// The `n` points ξ ∈ [0, 1)² of frame `t` under `pattern`, in sample order;
/// deterministic in the arguments (point `k` uses the stream keyed by (seed, t, k)).
pub fn xi_points(pattern: XiPattern, seed: u64, t: u32, n: u32) -> Vec<(f64, f64)> {
    match pattern {
        XiPattern::Independent => (0..n)
            .map(|k| {
                let mut rng = stream([TAG, seed, t as u64, k as u64]);
                (uniform_f64(&mut rng), uniform_f64(&mut rng))
            })
            .collect(),
        XiPattern::Stratified => {
            // Latin hypercube: point k sits in stratum k of the first axis and stratum π(k) of
            // the second, π a uniformly random permutation of the frame (Fisher–Yates).
            let mut perm: Vec<u32> = (0..n).collect();
            let mut rng = stream([TAG ^ 0xa11e, seed, t as u64, 0]);
            for i in (1..n as usize).rev() {
                let j = (uniform_f64(&mut rng) * (i + 1) as f64) as usize;
                perm.swap(i, j.min(i));
            }
            (0..n)
                .map(|k| {
                    let mut rng = stream([TAG, seed, t as u64, k as u64]);
                    let jitter = (uniform_f64(&mut rng), uniform_f64(&mut rng));
                    ((k as f64 + jitter.0) / n as f64, (perm[k as usize] as f64 + jitter.1) / n as f64)
                })
                .collect()
        }
        XiPattern::Halton => {
            let h = hash_key([TAG, seed, t as u64, u64::MAX]);
            let shift = (unit_from_hash(h), unit_from_hash(crate::rng::mix64(h)));
            (0..n)
                .map(|k| ((radical_inverse(k as u64 + 1, 2) + shift.0).fract(), (radical_inverse(k as u64 + 1, 3) + shift.1).fract()))
                .collect()
        }
    }
}

/// Draw the `n` samples of frame `t` (ids `t·n + k`). A black frame yields none.
pub fn draw_frame(
    map: &EnvMap,
    dist: &Distribution2D,
    t: u32,
    n: u32,
    pattern: XiPattern,
    seed: u64,
    same_every_frame: bool,
) -> Vec<Sample> {
    if dist.is_black() {
        return Vec::new();
    }
    let key_t = if same_every_frame { 0 } else { t };
    xi_points(pattern, seed, key_t, n)
        .into_iter()
        .zip(0..n)
        .filter_map(|(xi, k)| {
            let s = dist.sample(xi)?;
            let l = map.texel(s.texel.0, s.texel.1);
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

    fn params(&self) -> String {
        format!("samples={} xi={:?} same_every_frame={} seed={}", self.samples, self.xi, self.same_every_frame, self.seed)
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let mut frames: Vec<(u32, Arc<EnvMap>)> = world.query::<&EnvFrame>().iter().map(|f| (f.index, f.map.clone())).collect();
        frames.sort_by_key(|f| f.0);
        // A frame's distribution (≈ 1.3× the frame's own bytes in f64) lives only while
        // its samples are drawn: nothing after sampling reads it, and holding one per
        // frame dominated peak memory on long sequences.
        let drawn: Vec<(bool, Vec<Sample>)> = frames
            .par_iter()
            .map(|(t, map)| {
                let dist = Distribution2D::new(map);
                (dist.is_black(), draw_frame(map, &dist, *t, self.samples, self.xi, self.seed, self.same_every_frame))
            })
            .collect();
        let mut black = 0u32;
        for (is_black, samples) in drawn {
            black += is_black as u32;
            res.stats.samples += samples.len() as u64;
            world.spawn_batch(samples.into_iter().map(|s| (s,)));
        }
        res.reports.insert(self.name().into(), serde_json::json!({ "samples": res.stats.samples, "black_frames": black }));
        Ok(())
    }
}
