//! The iteration (paper §3.2, steps 1–4): assign every point to its nearest centroid, move
//! each centroid to the mean of its members, repeat until nothing changes, an assignment
//! repeats (a cycle), or `max_iterations`.
//!
//! The assignment step (brute force or Hamerly) is in `assign.rs`; both give the same
//! assignments, and centroids are a function of the assignment only, so both also run the
//! same iterations.
//!
//! All parallel work is over fixed chunks of [`CHUNK`] points and every float sum is
//! either per point or sequential in point order, so results do not depend on threads.

use super::assign::{step_brute, step_hamerly, Drift, Neighbours, Slot, NONE};
use super::metric::{Metric, Point};
use super::{init, KMeans, KMeansInit, CHUNK};
use crate::rng::mix64;
use glam::DVec3;
use rayon::prelude::*;
use std::collections::HashMap;

/// Relative safety margin of the bound tests, times `α + β + γ`.
pub const MARGIN: f64 = 1e-9;

/// A mean of unit vectors shorter than this is treated as degenerate: the members sit on
/// opposite sides of the sphere and cancel, and their mean points nowhere in particular.
pub const DEGENERATE_MEAN: f64 = 1e-6;

/// The centroids' sorted neighbour lists cost `k²/2` distances per iteration; they are
/// built only while `k ≤ n / NEIGHBOUR_BUDGET` (at most an eighth of a brute-force step),
/// beyond which Hamerly runs with its lower bounds alone and full rescans.
const NEIGHBOUR_BUDGET: usize = 4;

/// Why the iteration stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// `k ≥ n`: every point is its own cluster; no iteration ran.
    Trivial,
    /// An iteration changed no assignment.
    Converged,
    /// The assignment of iteration `first + period` equals that of iteration `first`: the
    /// mean update does not minimise unsquared distances, so this can loop forever.
    Cycle {
        /// The earlier iteration.
        first: u32,
        /// Iterations per cycle (≥ 2; a period of 1 is convergence).
        period: u32,
    },
    /// `max_iterations` steps ran without convergence or a cycle.
    MaxIterations,
}

impl StopReason {
    /// `trivial`, `converged`, `cycle` or `max_iterations`, as in `run.json`.
    pub fn as_str(&self) -> &'static str {
        match self {
            StopReason::Trivial => "trivial",
            StopReason::Converged => "converged",
            StopReason::Cycle { .. } => "cycle",
            StopReason::MaxIterations => "max_iterations",
        }
    }
}

/// The outcome of [`kmeans`].
#[derive(Clone, Debug, PartialEq)]
pub struct KMeansResult {
    /// Cluster of each point, in `0..k`; no cluster is empty.
    pub assignment: Vec<u32>,
    /// Centroid of each cluster under the final assignment (the lights' directions).
    pub centroids: Vec<Point>,
    /// Assignment steps run (0 when trivial).
    pub iterations: u32,
    /// Why it stopped.
    pub stop: StopReason,
    /// Points whose cluster changed, per iteration (the first counts every point).
    pub changes: Vec<u64>,
    /// `Σ_x D(x, centroid of x)` under the final assignment and centroids.
    pub distance_sum: f64,
    /// Point–centroid distances evaluated by the assignment steps.
    pub distance_evals: u64,
    /// Centroid–centroid distances evaluated for the bounds (drifts and `s(j)`; Hamerly only).
    pub bound_evals: u64,
    /// Distances evaluated by the initialisation (k-means++ only).
    pub init_evals: u64,
    /// Distances evaluated to re-seed empty clusters.
    pub reseed_evals: u64,
    /// Empty clusters re-seeded, over all iterations.
    pub reseeds: u64,
    /// Centroids of the final assignment whose mean direction was degenerate.
    pub degenerate_means: u64,
}

impl KMeansResult {
    /// Every distance evaluation, of any kind.
    pub fn total_evals(&self) -> u64 {
        self.distance_evals + self.bound_evals + self.init_evals + self.reseed_evals
    }
}

/// Remembers a fingerprint of every assignment seen, to detect a repeat.
#[derive(Clone, Debug, Default)]
pub struct CycleDetector {
    seen: HashMap<[u64; 2], u32>,
}

impl CycleDetector {
    /// An empty detector.
    pub fn new() -> CycleDetector {
        CycleDetector::default()
    }

    /// Record the assignment of `iteration`; returns the earlier iteration that had the same
    /// assignment, if any (the earliest one when it repeats more than once).
    pub fn observe(&mut self, iteration: u32, assignment: &[u32]) -> Option<u32> {
        match self.seen.entry(fingerprint(assignment)) {
            std::collections::hash_map::Entry::Occupied(e) => Some(*e.get()),
            std::collections::hash_map::Entry::Vacant(e) => {
                e.insert(iteration);
                None
            }
        }
    }
}

/// A 128-bit, order-sensitive fingerprint of an assignment: two independent SplitMix
/// chains per chunk of [`CHUNK`] entries (in parallel), folded in chunk order, so it is a
/// function of the sequence alone. Storing fingerprints instead of whole assignments keeps
/// the memory at 16 bytes per iteration; a false repeat needs a ~2⁻¹²⁸ collision.
pub fn fingerprint(assignment: &[u32]) -> [u64; 2] {
    let chunks: Vec<[u64; 2]> = assignment
        .par_chunks(CHUNK)
        .map(|chunk| {
            let (mut a, mut b) = (0x243f_6a88_85a3_08d3u64, 0x1319_8a2e_0370_7344u64);
            for &c in chunk {
                a = mix64(a ^ c as u64);
                b = mix64(b.wrapping_add((c as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)) ^ 0x5bd1_e995);
            }
            [a, b]
        })
        .collect();
    let (mut a, mut b) = (mix64(assignment.len() as u64), 0xa409_3822_299f_31d0u64);
    for [x, y] in chunks {
        a = mix64(a ^ x);
        b = mix64(b.wrapping_add(y) ^ 0x082e_fa98_ec4e_6c89);
    }
    [a, b]
}

/// Points grouped by cluster, in point order within each: `members[start[j]..start[j+1]]`.
fn members(slots: &[Slot], k: usize) -> (Vec<usize>, Vec<u32>) {
    let mut start = vec![0usize; k + 1];
    for s in slots {
        start[s.cluster as usize + 1] += 1;
    }
    for j in 0..k {
        start[j + 1] += start[j];
    }
    let mut fill = start.clone();
    let mut members = vec![0u32; slots.len()];
    for (i, s) in slots.iter().enumerate() {
        let c = s.cluster as usize;
        members[fill[c]] = i as u32;
        fill[c] += 1;
    }
    (start, members)
}

/// Rule for empty clusters: each one, in index order, takes the point farthest from its
/// own centroid (ties → lowest index) among clusters that keep at least one member. With
/// `k < n` there are always enough such points. Returns (re-seeds, distance evaluations).
fn reseed_empty(points: &[Point], slots: &mut [Slot], centroids: &[Point], metric: &Metric) -> (u64, u64) {
    let k = centroids.len();
    let mut count = vec![0u32; k];
    for s in slots.iter() {
        count[s.cluster as usize] += 1;
    }
    let empty: Vec<usize> = (0..k).filter(|&j| count[j] == 0).collect();
    if empty.is_empty() {
        return (0, 0);
    }
    let dist: Vec<f64> = points.par_iter().zip(slots.par_iter()).map(|(x, s)| metric.distance(x, &centroids[s.cluster as usize])).collect();
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    order.par_sort_unstable_by(|&a, &b| dist[b as usize].total_cmp(&dist[a as usize]).then(a.cmp(&b)));
    let mut candidates = order.into_iter();
    let mut reseeds = 0;
    for j in empty {
        for i in candidates.by_ref() {
            let s = &mut slots[i as usize];
            if count[s.cluster as usize] > 1 {
                count[s.cluster as usize] -= 1;
                count[j] = 1;
                // Bounds of a moved point are unknown: force an exact evaluation next time.
                *s = Slot { cluster: j as u32, upper: f64::INFINITY, lower: 0.0 };
                reseeds += 1;
                break;
            }
        }
    }
    (reseeds, points.len() as u64)
}

/// Centroids of an assignment: normalised mean direction (paper Eq. 7), mean luminance and
/// time coordinates. A degenerate mean direction falls back to the member direction most
/// aligned with the (tiny) mean, ties → lowest index, which depends only on the members,
/// so a centroid stays a function of the assignment (cycle detection relies on that).
/// An empty cluster keeps `previous` (it cannot happen after [`reseed_empty`]).
fn update(points: &[Point], slots: &[Slot], previous: &[Point]) -> (Vec<Point>, u64) {
    let (start, members) = members(slots, previous.len());
    let out: Vec<(Point, bool)> = (0..previous.len())
        .into_par_iter()
        .map(|j| {
            let m = &members[start[j]..start[j + 1]];
            if m.is_empty() {
                return (previous[j], false);
            }
            let (mut dir, mut lum, mut time) = (DVec3::ZERO, 0.0, 0.0);
            for &i in m {
                let p = &points[i as usize];
                dir += p.dir;
                lum += p.lum;
                time += p.time;
            }
            let n = m.len() as f64;
            let degenerate = (dir / n).length() < DEGENERATE_MEAN;
            let dir = if degenerate {
                let mut best = (f64::NEG_INFINITY, points[m[0] as usize].dir);
                for &i in m {
                    let d = points[i as usize].dir;
                    if d.dot(dir) > best.0 {
                        best = (d.dot(dir), d);
                    }
                }
                best.1
            } else {
                dir.normalize()
            };
            (Point { dir, lum: lum / n, time: time / n }, degenerate)
        })
        .collect();
    let degenerate = out.iter().filter(|o| o.1).count() as u64;
    (out.into_iter().map(|o| o.0).collect(), degenerate)
}

fn distance_sum(points: &[Point], slots: &[Slot], centroids: &[Point], metric: &Metric) -> f64 {
    let partial: Vec<f64> = points
        .par_chunks(CHUNK)
        .zip(slots.par_chunks(CHUNK))
        .map(|(p, s)| p.iter().zip(s).map(|(x, s)| metric.distance(x, &centroids[s.cluster as usize])).sum())
        .collect();
    partial.iter().sum()
}

/// Cluster `points` into `cfg.k` clusters (`k = 0` acts as 1), the initial centres drawn
/// with `seed`. With `k ≥ n` each point is its own cluster (no iteration; `stop` is
/// [`StopReason::Trivial`]).
pub fn kmeans(points: &[Point], cfg: &KMeans, seed: u64) -> KMeansResult {
    kmeans_with_progress(points, cfg, seed, &|_, _| {})
}

/// The stop rules every Lloyd iteration shares, after assignment step `it` moved `changes`
/// points to `assignment`: no point moved (converged), an assignment seen before (a cycle),
/// or the cap on steps (`cap`, at least 1).
pub(super) fn stop_after(it: u32, changes: u64, assignment: &[u32], detector: &mut CycleDetector, cap: u32) -> Option<StopReason> {
    if changes == 0 {
        return Some(StopReason::Converged);
    }
    if let Some(first) = detector.observe(it, assignment) {
        return Some(StopReason::Cycle { first, period: it - first });
    }
    (it >= cap.max(1)).then_some(StopReason::MaxIterations)
}

/// The start every Lloyd iteration shares: an empty result and the k seed points, or (`Err`)
/// the finished result when `k ≥ n` makes every point its own cluster.
pub(super) fn begin(points: &[Point], cfg: &KMeans, seed: u64) -> std::result::Result<(KMeansResult, Vec<usize>), KMeansResult> {
    let (n, k) = (points.len(), cfg.k.max(1) as usize);
    let mut result = KMeansResult {
        assignment: Vec::new(),
        centroids: Vec::new(),
        iterations: 0,
        stop: StopReason::Trivial,
        changes: Vec::new(),
        distance_sum: 0.0,
        distance_evals: 0,
        bound_evals: 0,
        init_evals: 0,
        reseed_evals: 0,
        reseeds: 0,
        degenerate_means: 0,
    };
    if k >= n {
        result.assignment = (0..n as u32).collect();
        result.centroids = points.to_vec();
        return Err(result);
    }
    let seeds = match cfg.init {
        KMeansInit::Random => init::random(n, k, seed),
        // (For the co-moving iteration too: a constant track is the point itself, so seeding
        // with the fixed metric is the co-moving metric's seeding.)
        KMeansInit::PlusPlus => {
            let (seeds, evals) = init::plus_plus(points, k, &cfg.metric(), seed);
            result.init_evals = evals;
            seeds
        }
    };
    Ok((result, seeds))
}

/// [`kmeans`], calling `progress(iteration, points that changed cluster)` after every
/// assignment step (for a long run's progress line).
pub fn kmeans_with_progress(points: &[Point], cfg: &KMeans, seed: u64, progress: &(dyn Fn(u32, u64) + Sync)) -> KMeansResult {
    kmeans_carried(points, cfg, seed, &[], progress)
}

/// [`kmeans_with_progress`] whose first centres are `carried` (clusters carried over from
/// another clustering, e.g. the previous window's), at most `k − 1` of them; the other
/// centres are chosen by `cfg.init` among the points as usual, so with nothing carried this
/// is [`kmeans_with_progress`] exactly. Cluster `j < carried.len()` starts at `carried[j]`.
pub fn kmeans_carried(points: &[Point], cfg: &KMeans, seed: u64, carried: &[Point], progress: &(dyn Fn(u32, u64) + Sync)) -> KMeansResult {
    let metric = &cfg.metric();
    let (n, k) = (points.len(), cfg.k.max(1) as usize);
    let carried = &carried[..carried.len().min(k - 1)];
    let fresh = KMeans { k: (k - carried.len()) as u32, ..*cfg };
    // `k ≥ n` is trivial whatever is carried: every point its own cluster.
    let start = if carried.is_empty() || k >= n { begin(points, cfg, seed) } else { begin(points, &fresh, seed) };
    let (mut result, seeds) = match start {
        Ok(started) => started,
        Err(trivial) => return trivial,
    };
    let mut centroids: Vec<Point> = carried.iter().copied().chain(seeds.iter().map(|&i| points[i])).collect();
    let mut slots = vec![Slot::UNSET; n];
    let mut previous = vec![NONE; n];
    let mut detector = CycleDetector::new();
    let hamerly = cfg.accelerate;
    let use_nb = hamerly && k.saturating_mul(NEIGHBOUR_BUDGET) <= n;
    let neighbours = |c: &[Point], result: &mut KMeansResult| {
        use_nb.then(|| {
            let (nb, evals) = Neighbours::new(c, metric);
            result.bound_evals += evals;
            nb
        })
    };
    let mut nb = neighbours(&centroids, &mut result);
    let mut drift = Drift::zero(k);
    let margin = MARGIN * metric.scale();
    for it in 1.. {
        result.distance_evals += if hamerly {
            step_hamerly(points, &mut slots, &centroids, metric, nb.as_ref(), &drift, margin)
        } else {
            step_brute(points, &mut slots, &centroids, metric)
        };
        let (reseeds, evals) = reseed_empty(points, &mut slots, &centroids, metric);
        result.reseeds += reseeds;
        result.reseed_evals += evals;
        let current: Vec<u32> = slots.par_iter().map(|s| s.cluster).collect();
        let changes: u64 = current
            .par_chunks(CHUNK)
            .zip(previous.par_chunks(CHUNK))
            .map(|(c, p)| c.iter().zip(p).filter(|(c, p)| c != p).count() as u64)
            .sum();
        result.changes.push(changes);
        progress(it, changes);
        result.iterations = it;
        if let Some(stop) = stop_after(it, changes, &current, &mut detector, cfg.max_iterations) {
            result.stop = stop;
            break;
        }
        let (next, _) = update(points, &slots, &centroids);
        if hamerly {
            drift = Drift::between(&centroids, &next, metric);
            result.bound_evals += k as u64;
            nb = neighbours(&next, &mut result);
        }
        centroids = next;
        previous = current;
    }
    let (centroids, degenerate) = update(points, &slots, &centroids);
    result.distance_sum = distance_sum(points, &slots, &centroids, metric);
    result.degenerate_means = degenerate;
    result.assignment = slots.iter().map(|s| s.cluster).collect();
    result.centroids = centroids;
    result
}
