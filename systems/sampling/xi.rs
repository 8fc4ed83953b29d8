//! The 2-D uniform points ξ a sampler turns into directions, per frame.

use crate::rng::{hash_key, radical_inverse, stream, uniform_f64, unit_from_hash};
use serde::{Deserialize, Serialize};

/// How the 2-D uniform points ξ of a frame are generated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum XiPattern {
    /// Independent uniform points.
    #[default]
    Independent,
    /// Latin hypercube: each of the N strata of either axis holds exactly one point.
    Stratified,
    /// The Halton (2, 3) sequence with a random (Cranley–Patterson) shift per frame.
    Halton,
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
