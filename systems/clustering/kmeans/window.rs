//! Windowed clustering (`window: (frames: W, overlap: O)`): the paper's clustering run over
//! overlapping windows of W frames instead of the whole sequence at once, so its cost grows
//! linearly with the sequence and its working state with W.
//!
//! - **Windows.** Window `i` covers frames `[i·(W − O), i·(W − O) + W)`; the last one is
//!   moved back to end at the last frame (so it has W frames and overlaps its predecessor by
//!   at least O). A sequence of at most W frames is one window.
//! - **Each window** is the global clustering of its own frames: the same metric (α·P + β·L
//!   + γ·T with `T = Δframe / W` and `L` normalised over the window's samples), the same
//!   exact accelerated assignment, the same stop rules (converged, cycle, cap), with
//!   `k_w = round(k · W / F)` clusters, at least 1: **k per frame of window**, so the
//!   number of lights per frame is the global clustering's (`k` is the count the global
//!   clustering of all F frames would make). Window `i` seeds with `seed + i`.
//! - **Carried clusters.** The clusters of window `i` with members in the frames it shares
//!   with window `i + 1` start window `i + 1` as its first centres, each at the centroid of
//!   those shared members (in window `i + 1`'s coordinates); the rest are seeded by `init`.
//!   A cluster of window `i + 1` that started as a carried one continues its light: a light
//!   is a chain of clusters across windows, its life continuous across the boundary.
//! - **Ownership.** Every frame belongs to one window: the shared frames of two windows are
//!   cut in the middle, the first half going to the earlier window. A sample takes the light
//!   of its cluster in the window that owns its frame; a light's direction (Eq. 7),
//!   lifetime and radiance (Eq. 8, or the chosen `radiance` mode) are made from all its
//!   samples, as in the global clustering.
//! - **Parallelism.** Each window's assignment runs in parallel over fixed chunks of points,
//!   as the global clustering's does; the windows themselves form a chain (window `i + 1`
//!   starts from window `i`'s final clusters), so they run one after another. Windows that
//!   carry nothing could run at once, but a carry is what keeps the lights continuous.
//! - **Equivalence.** With one window (`W ≥ F`) nothing is carried, `k_w = k`, `T` divides
//!   by F and ownership is the whole sequence: the result is the global clustering's, bit
//!   for bit.

use super::lloyd::{kmeans_carried, KMeansResult, StopReason, DEGENERATE_MEAN};
use super::metric::{points, LuminanceNorm, Point};
use super::{build_lights, ClusteringOutput, KMeans};
use crate::components::Sample;
use crate::scene::validate::{count, Invalid};
use crate::Result;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::ops::Range;

/// The windows of windowed clustering, as written in RON: `window: (frames: 100, overlap: 20)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    /// W, frames per window, ≥ 2.
    pub frames: u32,
    /// O, frames two consecutive windows share, `< W`; their clusters are carried across.
    pub overlap: u32,
}

/// What one window's clustering did (`windows` in the report).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WindowStats {
    /// Frames `[start, end)` of the window.
    pub frames: [u32; 2],
    /// Frames `[start, end)` it owns.
    pub owned: [u32; 2],
    /// Its samples.
    pub samples: u64,
    /// `k_w`, its clusters.
    pub k: u32,
    /// Clusters carried in from the previous window.
    pub carried: u32,
    /// Assignment steps.
    pub iterations: u32,
    /// Why it stopped (`converged`, `cycle`, `max_iterations`, `trivial`).
    pub stop: &'static str,
    /// Point–centroid distances evaluated.
    pub distance_evals: u64,
    /// What brute force would have evaluated: iterations × samples × k_w.
    pub brute_force_evals: u64,
}

impl Window {
    /// Range checks, naming `field` on failure.
    pub fn validate(&self, field: &str) -> Result<(), Invalid> {
        count(&format!("{field}.frames"), self.frames as u64, 2, 1 << 24)?;
        if self.overlap >= self.frames {
            return Err((format!("{field}.overlap"), format!("must be less than `frames` ({}), got {}", self.frames, self.overlap)));
        }
        Ok(())
    }

    /// The windows over `count` frames, in order (see the module doc).
    pub fn spans(&self, count: u32) -> Vec<Range<u32>> {
        let w = self.frames.min(count).max(1);
        let stride = (self.frames - self.overlap).max(1);
        let mut out = Vec::new();
        let mut a = 0u32;
        loop {
            if a + w >= count {
                out.push(count.saturating_sub(w)..count);
                return out;
            }
            out.push(a..a + w);
            a += stride;
        }
    }

    /// The frames each window owns: consecutive windows' shared frames cut in the middle.
    pub fn owned(spans: &[Range<u32>]) -> Vec<Range<u32>> {
        let cuts: Vec<u32> = spans.windows(2).map(|p| (p[1].start + p[0].end) / 2).collect();
        (0..spans.len())
            .map(|i| {
                let a = if i == 0 { spans[0].start } else { cuts[i - 1] };
                let b = cuts.get(i).copied().unwrap_or(spans[i].end);
                a..b
            })
            .collect()
    }

    /// `k_w = round(k · W / F)`, at least 1, for a window of `len` frames of `count`.
    pub fn clusters(k: u32, len: u32, count: u32) -> u32 {
        ((k as u64 * len as u64 + count as u64 / 2) / count.max(1) as u64).max(1) as u32
    }
}

/// A running centroid in the rule of the Lloyd update: the f64 sum of member directions,
/// luminance and time coordinates in member order; a mean direction shorter than
/// [`DEGENERATE_MEAN`] falls back to the member most aligned with it.
#[derive(Clone, Copy, Default)]
struct Sum {
    dir: DVec3,
    lum: f64,
    time: f64,
    n: u32,
}

impl Sum {
    fn add(&mut self, p: &Point) {
        self.dir += p.dir;
        self.lum += p.lum;
        self.time += p.time;
        self.n += 1;
    }

    fn degenerate(&self) -> bool {
        (self.dir / self.n as f64).length() < DEGENERATE_MEAN
    }

    /// The centroid; `fallback` is the member direction most aligned with the sum (used
    /// when the mean is degenerate).
    fn centroid(&self, fallback: DVec3) -> Point {
        let n = self.n as f64;
        let dir = if self.degenerate() { fallback } else { self.dir.normalize() };
        Point { dir, lum: self.lum / n, time: self.time / n }
    }
}

/// Cluster `samples` (any order) window by window (see the module doc); `params.window`
/// must be set. `frame_count` is F.
pub fn cluster_windows(
    samples: &[Sample],
    frame_count: u32,
    params: &KMeans,
    window: Window,
    seed: u64,
    progress: &(dyn Fn(u32, u64) + Sync),
) -> Result<(ClusteringOutput, Vec<WindowStats>)> {
    // Samplers spawn in id order, so the copy is usually not needed.
    let sorted: Cow<[Sample]> = if samples.is_sorted_by_key(|s| s.id) {
        Cow::Borrowed(samples)
    } else {
        let mut v = samples.to_vec();
        v.sort_by_key(|s| s.id);
        Cow::Owned(v)
    };
    let sorted: &[Sample] = &sorted;
    let frames = sorted.iter().map(|s| s.frame.saturating_add(1)).max().unwrap_or(1).max(frame_count).max(1);
    let spans = window.spans(frames);
    let owned = Window::owned(&spans);
    // Ids are frame-major (`t · N + k`), so a frame range is a contiguous run of samples.
    let at = |t: u32| sorted.partition_point(|s| s.frame < t);
    const NONE: u32 = u32::MAX;
    let mut chain = vec![NONE; sorted.len()];
    let mut chains = 0u32;
    // Chain of each sample of the frames the previous window shares with this one, by its
    // cluster there (`(first sample index, chains)`).
    let mut shared: (usize, Vec<u32>) = (0, Vec::new());
    let mut stats = Vec::with_capacity(spans.len());
    let mut results: Vec<KMeansResult> = Vec::with_capacity(spans.len());
    for (i, span) in spans.iter().enumerate() {
        let (lo, hi) = (at(span.start), at(span.end));
        let len = span.end - span.start;
        let win: Vec<Sample> = sorted[lo..hi].iter().map(|s| Sample { frame: s.frame - span.start, ..*s }).collect();
        let norm = LuminanceNorm::new(&win, params.luminance);
        let pts = points(&win, len, &norm)?;
        drop(win);
        // Carried centres: the centroid of each carried chain's shared members, here.
        let (first, prev) = &shared;
        let mut carried_chains: Vec<u32> = Vec::new();
        let mut sums: Vec<Sum> = Vec::new();
        let mut slot_of = std::collections::HashMap::new();
        for (k, &c) in prev.iter().enumerate() {
            let idx = first + k;
            if idx < lo || idx >= hi {
                continue;
            }
            let j = *slot_of.entry(c).or_insert_with(|| {
                carried_chains.push(c);
                sums.push(Sum::default());
                sums.len() - 1
            });
            sums[j].add(&pts[idx - lo]);
        }
        let carried: Vec<Point> = sums
            .iter()
            .enumerate()
            .map(|(j, s)| {
                if !s.degenerate() {
                    return s.centroid(DVec3::Y);
                }
                let fallback = prev
                    .iter()
                    .enumerate()
                    .filter(|&(k, &c)| c == carried_chains[j] && (lo..hi).contains(&(first + k)))
                    .map(|(k, _)| pts[first + k - lo].dir)
                    .fold((f64::NEG_INFINITY, DVec3::Y), |b, d| if d.dot(s.dir) > b.0 { (d.dot(s.dir), d) } else { b });
                s.centroid(fallback.1)
            })
            .collect();
        let k_w = Window::clusters(params.k, len, frames);
        let cfg = KMeans { k: k_w, window: None, ..*params };
        let r = kmeans_carried(&pts, &cfg, seed.wrapping_add(i as u64), &carried, progress);
        let carried_n = carried.len().min(k_w.saturating_sub(1) as usize);
        // Cluster → chain: carried clusters continue theirs, the others start new ones in
        // order of first member.
        let mut cluster_chain = vec![NONE; r.centroids.len()];
        if r.stop != StopReason::Trivial {
            cluster_chain[..carried_n].copy_from_slice(&carried_chains[..carried_n]);
        }
        for &c in &r.assignment {
            if cluster_chain[c as usize] == NONE {
                cluster_chain[c as usize] = chains;
                chains += 1;
            }
        }
        let own = &owned[i];
        let (olo, ohi) = (at(own.start), at(own.end));
        for idx in olo..ohi {
            chain[idx] = cluster_chain[r.assignment[idx - lo] as usize];
        }
        // What the next window is carried: this window's clusters in the frames they share.
        let next_lo = spans.get(i + 1).map_or(hi, |n| at(n.start)).max(lo);
        shared = (next_lo, (next_lo..hi).map(|idx| cluster_chain[r.assignment[idx - lo] as usize]).collect());
        stats.push(WindowStats {
            frames: [span.start, span.end],
            owned: [own.start, own.end],
            samples: (hi - lo) as u64,
            k: k_w,
            carried: carried_n as u32,
            iterations: r.iterations,
            stop: r.stop.as_str(),
            distance_evals: r.distance_evals,
            brute_force_evals: r.iterations as u64 * (hi - lo) as u64 * r.centroids.len() as u64,
        });
        results.push(KMeansResult { assignment: Vec::new(), centroids: Vec::new(), ..r });
    }

    // Dense light ids in order of first member, as the global clustering numbers them.
    let mut dense = vec![NONE; chains as usize];
    let mut m = 0u32;
    let sorted_ids: Vec<u32> = chain
        .iter()
        .map(|&c| {
            if dense[c as usize] == NONE {
                dense[c as usize] = m;
                m += 1;
            }
            dense[c as usize]
        })
        .collect();
    drop(chain);
    // Centroids in the sequence's coordinates (T over F, L over every sample), a window's
    // owned samples at a time: the Lloyd update's sums in sample order.
    let norm = LuminanceNorm::new(sorted, params.luminance);
    let mut sums = vec![Sum::default(); m as usize];
    for own in &owned {
        let (a, b) = (at(own.start), at(own.end));
        for (k, p) in points(&sorted[a..b], frames, &norm)?.iter().enumerate() {
            sums[sorted_ids[a + k] as usize].add(p);
        }
    }
    let mut fallback: Vec<(f64, DVec3)> = vec![(f64::NEG_INFINITY, DVec3::Y); m as usize];
    if sums.iter().any(|s| s.degenerate()) {
        for own in &owned {
            let (a, b) = (at(own.start), at(own.end));
            for (k, p) in points(&sorted[a..b], frames, &norm)?.iter().enumerate() {
                let j = sorted_ids[a + k] as usize;
                if sums[j].degenerate() && p.dir.dot(sums[j].dir) > fallback[j].0 {
                    fallback[j] = (p.dir.dot(sums[j].dir), p.dir);
                }
            }
        }
    }
    let centroids: Vec<Point> = sums.iter().zip(&fallback).map(|(s, f)| s.centroid(f.1)).collect();
    let (clusters, lights) = build_lights(sorted, &sorted_ids, &centroids, &norm, frames, params, None);

    // The run as one result: summed work; stopped by the cap if any window was.
    let mut result = results.first().cloned().expect("at least one window");
    for r in &results[1..] {
        result.iterations += r.iterations;
        result.changes.extend(&r.changes);
        result.distance_sum += r.distance_sum;
        result.distance_evals += r.distance_evals;
        result.bound_evals += r.bound_evals;
        result.init_evals += r.init_evals;
        result.reseed_evals += r.reseed_evals;
        result.reseeds += r.reseeds;
        result.degenerate_means += r.degenerate_means;
        let rank = |s: &StopReason| match s {
            StopReason::MaxIterations => 3,
            StopReason::Cycle { .. } => 2,
            StopReason::Converged => 1,
            StopReason::Trivial => 0,
        };
        if rank(&r.stop) > rank(&result.stop) {
            result.stop = r.stop;
        }
    }
    result.centroids = centroids;
    // Ids of the input samples, in input order.
    let ids: Vec<u32> = if std::ptr::eq(sorted.as_ptr(), samples.as_ptr()) {
        sorted_ids
    } else {
        let pos: std::collections::HashMap<u32, u32> = sorted.iter().zip(&sorted_ids).map(|(s, &d)| (s.id, d)).collect();
        samples.iter().map(|s| pos[&s.id]).collect()
    };
    result.assignment = ids.clone();
    Ok((ClusteringOutput { result, norm, frames, ids, clusters, lights, windows: Vec::new() }, stats))
}
