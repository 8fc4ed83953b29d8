//! The assignment step: every point to its nearest centroid, ties → lowest index.
//!
//! - Brute force: all `k` distances per point.
//! - Hamerly (2010, "Making k-means even faster"): per point an upper bound
//!   `u ≥ D(x, c_a)` on the distance to its own centroid and a lower bound
//!   `l ≤ min_{j≠a} D(x, c_j)` on the distance to any other, both moved by the centroids'
//!   drifts after each update, and per centroid `s(a)` = half the distance to its nearest
//!   other centroid. When `u < max(s(a), l)` the triangle inequality says `a` is still
//!   strictly nearest and nothing is evaluated. When a point has to be re-examined, only
//!   centroids `j` with `D(c_a, c_j) ≤ u + d_best` can beat `a` (again the triangle
//!   inequality); walking `a`'s neighbours sorted by distance finds them without looking at
//!   the rest (the ball search of Newling & Fleuret's Exponion, 2016). With `k = 512`
//!   centroids, most of them on a sun that moves, that search is what makes it fast: the
//!   bounds alone fail for most points whenever one sky centroid moves a lot.
//!
//! The result equals brute force exactly: distances are f64; a bound test only skips when
//! it holds with a margin (`MARGIN · (α+β+γ)`, far above the rounding of the bounds and far
//! below any real gap), so borderline cases are evaluated; every evaluated distance is the
//! same function of the same arguments as in brute force; and the best of the examined
//! centroids is taken by (distance, index), which is brute force's tie rule.

use super::metric::{Metric, Point};
use super::CHUNK;
use rayon::prelude::*;

/// Cluster of a point not assigned yet.
pub(super) const NONE: u32 = u32::MAX;

/// Per-point state: cluster and, for Hamerly, the two bounds.
#[derive(Clone, Copy, Debug)]
pub(super) struct Slot {
    pub cluster: u32,
    pub upper: f64,
    pub lower: f64,
}

impl Slot {
    /// Not assigned; bounds unknown.
    pub const UNSET: Slot = Slot { cluster: NONE, upper: f64::INFINITY, lower: 0.0 };
}

/// How far each centroid moved in the last update, with the two largest moves (a point's
/// lower bound drops by the largest move among the *other* centroids).
pub(super) struct Drift {
    moved: Vec<f64>,
    argmax: usize,
    max: f64,
    second: f64,
}

impl Drift {
    pub fn zero(k: usize) -> Drift {
        Drift { moved: vec![0.0; k], argmax: 0, max: 0.0, second: 0.0 }
    }

    pub fn between(old: &[Point], new: &[Point], metric: &Metric) -> Drift {
        let moved: Vec<f64> = old.iter().zip(new).map(|(a, b)| metric.distance(a, b)).collect();
        let (mut argmax, mut max, mut second) = (0, 0.0, 0.0);
        for (j, &m) in moved.iter().enumerate() {
            if m > max {
                (second, max, argmax) = (max, m, j);
            } else if m > second {
                second = m;
            }
        }
        Drift { moved, argmax, max, second }
    }
}

/// For each centroid, the others sorted by (distance, index): `k·(k−1)` entries.
pub(super) struct Neighbours {
    k: usize,
    rows: Vec<(f64, u32)>,
}

impl Neighbours {
    /// Sorted neighbour lists of `centroids`, and the number of distances evaluated
    /// (`k(k−1)/2`: the metric is symmetric bit for bit, so each pair is evaluated once).
    pub fn new(centroids: &[Point], metric: &Metric) -> (Neighbours, u64) {
        let k = centroids.len();
        let upper: Vec<Vec<f64>> =
            (0..k).into_par_iter().map(|a| centroids[a + 1..].iter().map(|c| metric.distance(&centroids[a], c)).collect()).collect();
        let w = k.saturating_sub(1);
        let mut rows = vec![(0.0, 0u32); k * w];
        rows.par_chunks_mut(w.max(1)).enumerate().take(k).for_each(|(a, row)| {
            let mut n = 0;
            for j in 0..k {
                if j != a {
                    row[n] = (if j < a { upper[j][a - j - 1] } else { upper[a][j - a - 1] }, j as u32);
                    n += 1;
                }
            }
            row.sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        });
        (Neighbours { k, rows }, (k * w / 2) as u64)
    }

    fn row(&self, a: usize) -> &[(f64, u32)] {
        let w = self.k - 1;
        &self.rows[a * w..(a + 1) * w]
    }

    /// `s(a)`: half the distance from centroid `a` to its nearest other one (∞ when k = 1).
    fn half_separation(&self, a: usize) -> f64 {
        self.row(a).first().map_or(f64::INFINITY, |n| 0.5 * n.0)
    }
}

/// The nearest centroid of `x` over all of them, with the two smallest distances. `known`
/// supplies the distance to one centroid already evaluated (bitwise what evaluating it
/// again gives). Ties → lowest index.
#[inline]
fn nearest(x: &Point, centroids: &[Point], metric: &Metric, known: Option<(usize, f64)>) -> (u32, f64, f64) {
    let (mut best, mut d1, mut d2) = (0u32, f64::INFINITY, f64::INFINITY);
    for (j, c) in centroids.iter().enumerate() {
        let d = match known {
            Some((a, u)) if a == j => u,
            _ => metric.distance(x, c),
        };
        if d < d1 {
            (d2, d1, best) = (d1, d, j as u32);
        } else if d < d2 {
            d2 = d;
        }
    }
    (best, d1, d2)
}

/// The nearest centroid of `x`, searching outward from centroid `g` at distance `u`
/// (exact): a centroid `j` with `D(c_g, c_j) > u + d_best` is farther than the best found,
/// so the sorted walk stops there. Returns (best, its distance, a lower bound on the
/// distance to every other centroid, distances evaluated).
#[inline]
fn ball_search(x: &Point, g: usize, u: f64, centroids: &[Point], nb: &Neighbours, metric: &Metric, margin: f64) -> (u32, f64, f64, u64) {
    let (mut best, mut d1, mut d2, mut evals) = (g as u32, u, f64::INFINITY, 0u64);
    for &(gap, j) in nb.row(g) {
        if gap > u + d1 + margin {
            // Every centroid from here on is at least `gap − u` from x.
            d2 = d2.min(gap - u);
            break;
        }
        let d = metric.distance(x, &centroids[j as usize]);
        evals += 1;
        if d < d1 || (d == d1 && j < best) {
            (d2, d1, best) = (d1, d, j);
        } else if d < d2 {
            d2 = d;
        }
    }
    (best, d1, d2, evals)
}

/// Brute-force assignment; returns the distances evaluated (`n·k`).
pub(super) fn step_brute(points: &[Point], slots: &mut [Slot], centroids: &[Point], metric: &Metric) -> u64 {
    points
        .par_chunks(CHUNK)
        .zip(slots.par_chunks_mut(CHUNK))
        .map(|(pts, sl)| {
            for (x, s) in pts.iter().zip(sl) {
                s.cluster = nearest(x, centroids, metric, None).0;
            }
            (pts.len() * centroids.len()) as u64
        })
        .sum()
}

/// Hamerly assignment; `nb` (the centroids' sorted neighbours) is optional: without it a
/// re-examined point scans all centroids. Returns the distances evaluated.
pub(super) fn step_hamerly(
    points: &[Point],
    slots: &mut [Slot],
    centroids: &[Point],
    metric: &Metric,
    nb: Option<&Neighbours>,
    drift: &Drift,
    margin: f64,
) -> u64 {
    let k = centroids.len() as u64;
    let search = |x: &Point, g: usize, u: f64| -> (Slot, u64) {
        match nb {
            Some(nb) => {
                let (c, d1, d2, e) = ball_search(x, g, u, centroids, nb, metric, margin);
                (Slot { cluster: c, upper: d1, lower: d2 }, e)
            }
            None => {
                let (c, d1, d2) = nearest(x, centroids, metric, Some((g, u)));
                (Slot { cluster: c, upper: d1, lower: d2 }, k - 1)
            }
        }
    };
    points
        .par_chunks(CHUNK)
        .zip(slots.par_chunks_mut(CHUNK))
        .map(|(pts, sl)| {
            let mut evals = 0u64;
            // First assignment: search from the previous point's cluster (consecutive
            // samples are often close), which is exact from any start.
            let mut guess = 0usize;
            for (x, slot) in pts.iter().zip(sl) {
                if slot.cluster == NONE {
                    let (s, e) = search(x, guess, metric.distance(x, &centroids[guess]));
                    *slot = s;
                    evals += e + 1;
                    guess = s.cluster as usize;
                    continue;
                }
                let a = slot.cluster as usize;
                slot.upper += drift.moved[a];
                slot.lower -= if a == drift.argmax { drift.second } else { drift.max };
                let m = nb.map_or(0.0, |nb| nb.half_separation(a)).max(slot.lower);
                if slot.upper + margin < m {
                    continue;
                }
                slot.upper = metric.distance(x, &centroids[a]);
                evals += 1;
                if slot.upper + margin < m {
                    continue;
                }
                let (s, e) = search(x, a, slot.upper);
                *slot = s;
                evals += e;
            }
            evals
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream, uniform_f64};
    use glam::DVec3;

    fn random_points(n: usize, seed: u64, clumped: bool) -> Vec<Point> {
        let mut rng = stream([0xba11, seed, 0, 0]);
        (0..n)
            .map(|_| {
                let mut u = || uniform_f64(&mut rng);
                let z = 1.0 - 2.0 * u();
                let phi = std::f64::consts::TAU * u();
                let r = (1.0 - z * z).sqrt();
                // Clumped: a few tight groups, so many centroids are near-ties.
                let q = |x: f64| if clumped { (x * 4.0).round() / 4.0 } else { x };
                Point { dir: DVec3::new(r * phi.cos(), r * phi.sin(), z).normalize(), lum: q(u()), time: q(u()) }
            })
            .collect()
    }

    /// The ball search from any start finds exactly the brute-force nearest centroid, and
    /// its lower bound really bounds every other centroid's distance.
    #[test]
    fn ball_search_equals_full_scan_from_any_start() {
        let metric = Metric { alpha: 3.0, beta: 3.0, gamma: 1.0 };
        for (seed, clumped) in [(1, false), (2, true)] {
            let mut centroids = random_points(60, seed, clumped);
            let mut points = random_points(500, seed + 10, clumped);
            if clumped {
                // Exact ties: duplicated centroids, and points sitting on them.
                (centroids[7], centroids[30]) = (centroids[2], centroids[2]);
                (points[0], points[1], points[2]) = (centroids[2], centroids[30], centroids[59]);
            }
            let (nb, evals) = Neighbours::new(&centroids, &metric);
            assert_eq!(evals, 60 * 59 / 2);
            let mut examined = 0;
            for (i, x) in points.iter().enumerate() {
                let (best, d1, _) = nearest(x, &centroids, &metric, None);
                let g = i % centroids.len();
                let (b, e1, lower, e) = ball_search(x, g, metric.distance(x, &centroids[g]), &centroids, &nb, &metric, MARGIN_TEST);
                assert_eq!((b, e1), (best, d1), "point {i} from centroid {g}");
                for (j, c) in centroids.iter().enumerate() {
                    if j as u32 != b {
                        assert!(lower <= metric.distance(x, c) + 1e-12, "lower bound {lower} above centroid {j}");
                    }
                }
                examined += e;
            }
            assert!(examined < 500 * 59, "the ball search skipped nothing");
        }
    }

    const MARGIN_TEST: f64 = 1e-9 * 7.0;
}
