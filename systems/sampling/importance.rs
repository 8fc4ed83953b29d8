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
use crate::components::{EnvFrame, FrameDistribution, Sample};
use crate::envmap::{Distribution2D, EnvMap};
use crate::resources::Resources;
use crate::rng::{hash_key, radical_inverse, stream, uniform_f64, unit_from_hash};
use crate::schedule::System;
use crate::Result;
use hecs::World;
use rayon::prelude::*;
use std::sync::Arc;

/// Importance-samples every frame; spawns [`Sample`]s and attaches each frame's
/// [`FrameDistribution`].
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

/// The ξ of sample `k` of `n` in frame `t` under `pattern`; deterministic in its arguments.
pub fn xi_point(pattern: XiPattern, seed: u64, t: u32, k: u32, n: u32) -> (f64, f64) {
    let mut rng = stream([TAG, seed, t as u64, k as u64]);
    match pattern {
        XiPattern::Independent => (uniform_f64(&mut rng), uniform_f64(&mut rng)),
        XiPattern::Stratified => {
            // Latin hypercube: stratum k on one axis, stratum perm(k) on the other, where perm
            // is a per-frame pseudo-random permutation (a keyed Feistel-free shuffle: rank of
            // the hash among all n, computed by sorting once per frame would be O(n log n) per
            // call; instead use a bijective affine map modulo n with a per-frame odd step).
            let (a, b) = affine_perm(seed, t, n);
            let pk = ((a as u128 * k as u128 + b as u128) % n as u128) as u64;
            let jitter = (uniform_f64(&mut rng), uniform_f64(&mut rng));
            ((k as f64 + jitter.0) / n as f64, (pk as f64 + jitter.1) / n as f64)
        }
        XiPattern::Halton => {
            let h = hash_key([TAG, seed, t as u64, u64::MAX]);
            let shift = (unit_from_hash(h), unit_from_hash(crate::rng::mix64(h)));
            let x = (radical_inverse(k as u64 + 1, 2) + shift.0).fract();
            let y = (radical_inverse(k as u64 + 1, 3) + shift.1).fract();
            (x, y)
        }
    }
}

/// A bijection `k ↦ (a·k + b) mod n` with `gcd(a, n) = 1`, chosen per (seed, frame).
fn affine_perm(seed: u64, t: u32, n: u32) -> (u64, u64) {
    let n = n.max(1) as u64;
    let h = hash_key([TAG ^ 0xa11e, seed, t as u64, 0]);
    let mut a = (h % n).max(1);
    while gcd(a, n) != 1 {
        a = a % n + 1;
    }
    (a, crate::rng::mix64(h) % n)
}

fn gcd(mut a: u64, mut b: u64) -> u64 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// Draw the `n` samples of frame `t` (ids `t·n + k`). Black frames and pole hits yield fewer.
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
    (0..n)
        .filter_map(|k| {
            let s = dist.sample(xi_point(pattern, seed, key_t, k, n))?;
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
        let mut frames: Vec<(hecs::Entity, u32, Arc<EnvMap>)> =
            world.query::<(hecs::Entity, &EnvFrame)>().iter().map(|(e, f)| (e, f.index, f.map.clone())).collect();
        frames.sort_by_key(|f| f.1);
        let drawn: Vec<(Arc<Distribution2D>, Vec<Sample>)> = frames
            .par_iter()
            .map(|(_, t, map)| {
                let dist = Arc::new(Distribution2D::new(map));
                let samples = draw_frame(map, &dist, *t, self.samples, self.xi, self.seed, self.same_every_frame);
                (dist, samples)
            })
            .collect();
        let mut black = 0u32;
        for ((entity, _, _), (dist, samples)) in frames.iter().zip(drawn) {
            black += dist.is_black() as u32;
            res.stats.samples += samples.len() as u64;
            world.insert_one(*entity, FrameDistribution(dist)).expect("frame entity exists");
            world.spawn_batch(samples.into_iter().map(|s| (s,)));
        }
        res.reports.insert(self.name().into(), serde_json::json!({ "samples": res.stats.samples, "black_frames": black }));
        Ok(())
    }
}
