//! Initial centres: `Random` (the paper's step 1) and `PlusPlus` (k-means++ seeding).
//! Both return `k` distinct point indices, deterministic in `(points, k, seed)` and
//! independent of the thread count.

use super::metric::{Metric, Point};
use super::CHUNK;
use crate::rng::{stream, uniform_f64};
use rand::RngExt;
use rayon::prelude::*;

/// Stream tag of the initialisation, so it draws numbers unrelated to the sampler's.
const TAG: u64 = 0xc105_7e25;

/// `k` distinct indices of `0..n`, uniformly at random: a partial Fisher–Yates shuffle
/// driven by `rng::stream([TAG, seed, 0, 0])`. Needs `k ≤ n`.
pub fn random(n: usize, k: usize, seed: u64) -> Vec<usize> {
    let mut rng = stream([TAG, seed, 0, 0]);
    let mut idx: Vec<usize> = (0..n).collect();
    for i in 0..k.min(n) {
        let j = i + rng.random_range(0..(n - i) as u64) as usize;
        idx.swap(i, j);
    }
    idx.truncate(k.min(n));
    idx
}

/// k-means++ seeding (Arthur & Vassilvitskii 2007): the first centre uniformly, each
/// further one with probability ∝ `D(x, nearest centre)²`. Squared, as published, although
/// `D` is not squared in the objective: the centroid update is a mean, which is what the
/// squared weighting is matched to. Needs `k ≤ n`.
///
/// When every remaining point is at distance 0 from a centre (duplicates, or a weight of 0
/// hiding their differences) the lowest index not yet chosen is taken, so the `k` indices
/// stay distinct. Returns the indices and the number of distance evaluations (`n` per centre).
pub fn plus_plus(points: &[Point], k: usize, metric: &Metric, seed: u64) -> (Vec<usize>, u64) {
    let n = points.len();
    let k = k.min(n);
    if k == 0 {
        return (Vec::new(), 0);
    }
    let mut rng = stream([TAG, seed, 0, 0]);
    let mut chosen = vec![false; n];
    let first = rng.random_range(0..n as u64) as usize;
    let mut centres = vec![first];
    chosen[first] = true;
    let mut nearest: Vec<f64> = points.par_iter().map(|p| metric.distance(p, &points[first])).collect();
    let mut evals = n as u64;
    while centres.len() < k {
        // Chunk totals are summed sequentially inside each chunk and then in chunk order, so
        // the total and the search below see the same numbers on any thread count.
        let totals: Vec<f64> = nearest.par_chunks(CHUNK).map(|c| c.iter().map(|d| d * d).sum()).collect();
        let total: f64 = totals.iter().sum();
        let next =
            if total > 0.0 { pick(&nearest, &totals, uniform_f64(&mut rng) * total) } else { chosen.iter().position(|c| !c).unwrap_or(0) };
        chosen[next] = true;
        centres.push(next);
        let c = points[next];
        nearest.par_iter_mut().zip(points.par_iter()).for_each(|(d, p)| *d = d.min(metric.distance(p, &c)));
        evals += n as u64;
    }
    (centres, evals)
}

/// The first index whose running sum of `nearest²` exceeds `r`. Points at distance 0 (the
/// centres themselves) never are: the sum does not grow at them.
fn pick(nearest: &[f64], totals: &[f64], r: f64) -> usize {
    let mut acc = 0.0;
    let last_chunk = totals.iter().rposition(|&t| t > 0.0).unwrap_or(0);
    for (c, &t) in totals.iter().enumerate() {
        if acc + t > r || c == last_chunk {
            let base = c * CHUNK;
            let chunk = &nearest[base..(base + CHUNK).min(nearest.len())];
            let (mut cum, local) = (0.0, r - acc);
            for (i, d) in chunk.iter().enumerate() {
                cum += d * d;
                if cum > local {
                    return base + i;
                }
            }
            // Rounding put r at the very end of the chunk: take its last positive entry.
            return base + chunk.iter().rposition(|&d| d > 0.0).unwrap_or(0);
        }
        acc += t;
    }
    // Not reached: the loop returns at the last chunk with positive weight at the latest.
    nearest.iter().rposition(|&d| d > 0.0).unwrap_or(0)
}
