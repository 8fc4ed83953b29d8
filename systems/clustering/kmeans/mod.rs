//! `cluster_kmeans` — the paper's spatio-temporal light clustering (paper §3.2–3.3):
//! k-means over all samples of all frames together with
//! `D(u,v) = α·P + β·L + γ·T`, then one light per cluster.
//!
//! | parameter | type | default | effect |
//! |---|---|---|---|
//! | `k` | u32 | — | number of clusters; the paper uses 512 for 1024 samples/frame. `k ≥` samples makes every sample its own light |
//! | `alpha` | f32 | `3.0` | α, weight of the position term `P = angle/π` |
//! | `beta` | f32 | `3.0` | β, weight of the luminance term `L = ΔLum / max Lum` |
//! | `gamma` | f32 | `1.0` | γ, weight of the time term `T = Δframe / F`; larger → shorter-lived lights |
//! | `max_iterations` | u32 | `300` | cap on assignment steps (the mean update need not converge; the paper-sized sun-sky run converges in ~110) |
//! | `seed` | `Option<u64>` | `None` = the schedule's seed | seed of the initial centres |
//! | `init` | `Random` \| `PlusPlus` | `Random` | `Random`: k distinct samples (the paper); `PlusPlus`: k-means++ (∝ D²) seeding |
//! | `luminance` | `Linear` \| `Log` | `Linear` | `Linear`: Lum/max (the paper); `Log`: ln(1+Lum/ref)/ln(1+max/ref), ref = smallest positive sample Lum — try it when a sun flattens `L` |
//! | `radiance` | `SpanAverage` \| `PerFrame` \| `Exact` \| `Moment` | `SpanAverage` | `SpanAverage`: Eq. 8, energy spread evenly over the lifetime; `PerFrame`: each frame gets its own members' Σc (unbiased per frame), as a [`RadianceTrack`]; `Exact`: each frame gets the exact integral of its map over the light's Voronoi cell among the lights alive then; `Moment`: moment lights on those cells (see [`exact_energy`](super::exact_energy)) |
//! | `accelerate` | bool | `true` | Hamerly's triangle-inequality bounds plus a sorted-neighbour ball search (identical result, ~100× fewer distances); `false` = brute force, for comparison |
//! | `track` | `Option<Track>` | `None` | tracked lights ([`track`]): `retrace_degrees` ∈ [0, 45], each light's direction follows its members' per-frame mean, held within that angle and jumping beyond it, as a [`DirectionTrack`]; `co_moving` (default `false`) measures the angle term against each cluster's direction at the sample's frame. Energy stays as `radiance` says (`PerFrame` for per-frame energy). `retrace_degrees: 0` makes `lights_move()` true (no shadow reuse) |
//!
//! ```ron
//! clusterer: KMeans(k: 512, alpha: 3.0, beta: 3.0, gamma: 1.0),
//! clusterer: KMeans(k: 512, init: PlusPlus, luminance: Log, radiance: PerFrame, max_iterations: 200, seed: Some(7)),
//! clusterer: KMeans(k: 512, radiance: PerFrame, track: (retrace_degrees: 0.5, co_moving: true)),
//! ```
//!
//! Output: one [`Cluster`] entity per non-empty cluster, a [`ClusterId`] on every sample,
//! and one light per cluster ([`Light`], [`Lifetime`], and with `PerFrame` a
//! [`RadianceTrack`]): direction = normalised mean of the member directions (Eq. 7),
//! lifetime = [min, max] member frame, radiance `R = Σc / (end − start + 1)` (Eq. 8), so
//! `Σ R·(end − start + 1) = Σ c` exactly (up to f32 rounding of each `R`). Light and cluster
//! ids are dense, `0..n`, in the order of each cluster's smallest member sample id.
//! `res.reports["cluster_kmeans"]` records iterations, why it stopped (`converged`,
//! `cycle`, `max_iterations`, `trivial`), the final Σ D, distance evaluations and re-seeds, and with `Exact` or `Moment`
//! radiance the seconds of the Voronoi passes (`exact_energy_seconds`).
//!
//! Rules for the corner cases:
//! - `k ≥` number of samples: no iteration; every sample is its own light.
//! - An empty cluster after an assignment step is re-seeded with the sample farthest from
//!   its own centroid (ties → lowest sample id) among clusters that keep a member; counted
//!   as `empty_reseeds`. No light is ever empty.
//! - A mean direction shorter than 1e-6 (members on opposite sides) is replaced by the
//!   member direction most aligned with it (ties → lowest sample id): never NaN, and it
//!   depends only on the members, so a repeated assignment really is a cycle.
//! - `max Lum = 0` → the luminance term is 0 for every pair; one frame → the time term is 0.
//! - Ties in the assignment go to the lowest centroid index.
//!
//! Speed (`cargo bench --bench clustering`, 2 threads, measured figures in README): at the
//! paper's size — 100 frames × 1024 sun-sky samples, k = 512 — the run converges in 113
//! iterations in under 2 s with 136× fewer distance evaluations than brute force. `P` is evaluated as `atan2(|u×v|, u·v)/π`, equal to
//! `arccos(u·v)/π` but accurate near 0 and π, which the bound tests need.
//!
//! Samples are sorted by [`Sample::id`] first (hecs order is arbitrary); all parallel work is
//! over fixed chunks with f64 sums reduced in order, so lights are identical on any number
//! of threads.

mod assign;
mod init;
mod lloyd;
mod metric;
pub mod track;
pub mod window;

pub use lloyd::{fingerprint, kmeans, kmeans_with_progress, CycleDetector, KMeansResult, StopReason, DEGENERATE_MEAN, MARGIN};
pub use metric::{angle_term, points, LuminanceNorm, Metric, Point, Terms};
pub use track::Track;
pub use window::{cluster_windows, Window, WindowStats};

use super::exact_energy::FrameMaps;
use crate::components::{Cluster, ClusterId, DirectionTrack, Lifetime, Light, RadianceTrack, Sample};
use crate::resources::Resources;
use crate::scene::validate::{count, non_negative, Invalid};
use crate::schedule::{params_with_seed, Role, System};
use crate::{Error, Result};
use glam::{DVec3, Vec3};
use hecs::{Entity, World};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Points per parallel work item. Fixed, so partitions — and results — do not depend on
/// the thread count.
pub const CHUNK: usize = 4096;

/// The parameters of `cluster_kmeans`, as written in RON (the table above).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KMeans {
    /// Number of clusters (= lights).
    pub k: u32,
    /// Weight α of the position term.
    #[serde(default = "default_alpha")]
    pub alpha: f32,
    /// Weight β of the luminance term.
    #[serde(default = "default_beta")]
    pub beta: f32,
    /// Weight γ of the time term.
    #[serde(default = "default_gamma")]
    pub gamma: f32,
    /// Cap on assignment steps.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: u32,
    /// Seed of the initial centres; `None` uses the schedule's seed.
    #[serde(default)]
    pub seed: Option<u64>,
    /// How the first centres are chosen.
    #[serde(default)]
    pub init: KMeansInit,
    /// Linear or log luminance in the metric.
    #[serde(default)]
    pub luminance: LuminanceScale,
    /// Eq. 8 span average, or per-frame sums.
    #[serde(default)]
    pub radiance: RadianceMode,
    /// Hamerly's bounds (`true`) or brute force; the result is the same.
    #[serde(default = "default_accelerate")]
    pub accelerate: bool,
    /// Tracked lights: each light's direction follows its members frame by frame, held
    /// within `retrace_degrees` (see [`track`]); `None` = one fixed direction per light.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track: Option<Track>,
    /// Windowed clustering ([`window`]): overlapping windows of `frames` frames sharing
    /// `overlap`, clusters carried across; `None` = one clustering of the whole sequence.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
}

impl KMeans {
    /// The paper's setting with `k` clusters: α=3, β=3, γ=1, random init, linear luminance,
    /// Eq. 8 radiance, Hamerly assignment, at most [`DEFAULT_MAX_ITERATIONS`] steps, the
    /// schedule's seed.
    pub const fn paper(k: u32) -> KMeans {
        KMeans {
            k,
            alpha: default_alpha(),
            beta: default_beta(),
            gamma: default_gamma(),
            max_iterations: default_max_iterations(),
            seed: None,
            init: KMeansInit::Random,
            luminance: LuminanceScale::Linear,
            radiance: RadianceMode::SpanAverage,
            accelerate: default_accelerate(),
            track: None,
            window: None,
        }
    }

    /// The metric weights α, β, γ.
    pub fn metric(&self) -> Metric {
        Metric { alpha: self.alpha as f64, beta: self.beta as f64, gamma: self.gamma as f64 }
    }

    /// Range checks, naming `field` on failure.
    pub fn validate(&self, field: &str) -> Result<(), Invalid> {
        count(&format!("{field}.k"), self.k as u64, 1, 1 << 26)?;
        non_negative(&format!("{field}.alpha"), self.alpha)?;
        non_negative(&format!("{field}.beta"), self.beta)?;
        non_negative(&format!("{field}.gamma"), self.gamma)?;
        if self.alpha + self.beta + self.gamma <= 0.0 {
            return Err((format!("{field}.alpha"), "at least one of alpha, beta, gamma must be > 0".into()));
        }
        count(&format!("{field}.max_iterations"), self.max_iterations as u64, 1, 1_000_000)?;
        if self.track.is_some() && self.radiance == RadianceMode::Moment {
            return Err((format!("{field}.track"), "`radiance: Moment` gives each light one direction; it cannot follow a track".into()));
        }
        if self.track.is_some() && self.window.is_some() {
            return Err((
                format!("{field}.window"),
                "windowed clustering does not make tracked lights; leave out `track` or `window`".into(),
            ));
        }
        if let Some(w) = &self.window {
            w.validate(&format!("{field}.window"))?;
        }
        self.track.as_ref().map_or(Ok(()), |t| t.validate(&format!("{field}.track")))
    }
}

/// How the first k centroids are chosen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum KMeansInit {
    /// k distinct samples uniformly at random (the paper's step 1).
    #[default]
    Random,
    /// k-means++: each next centre with probability ∝ D² to the nearest chosen one.
    PlusPlus,
}

/// How environment luminance enters the luminance term.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum LuminanceScale {
    /// `Lum / max Lum` (paper Eq. 5).
    #[default]
    Linear,
    /// `ln(1 + Lum/ref) / ln(1 + max/ref)` with `ref` the smallest positive sample luminance.
    Log,
}

/// How a cluster's energy is spread over the frames of its lifetime.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum RadianceMode {
    /// Evenly: `R = Σc / (end − start + 1)` in every frame (paper Eq. 8; biased per frame).
    #[default]
    SpanAverage,
    /// Frame `t` gets the Σc of the members drawn in frame `t` (0 if none): unbiased per
    /// frame, with the cluster's stable direction. `Light::radiance` still holds Eq. 8.
    PerFrame,
    /// Frame `t` gets the exact integral of frame `t`'s map over the light's spherical
    /// Voronoi cell among the lights alive at `t` (see [`exact_energy`](super::exact_energy)):
    /// no sampling noise, and every frame's power exact. `Light::radiance` holds the mean
    /// over the lifetime.
    Exact,
    /// Moment lights on the same cells ([`moment_lights`](super::exact_energy::moment_lights)):
    /// each light turned once to the first moment of its cells over its life, and each frame
    /// lit by the component of that frame's cell moment along it, per channel (exact for the
    /// normals that see its whole cell as far as the moment points along the light).
    /// `Light::radiance` holds the mean.
    Moment,
}

const fn default_alpha() -> f32 {
    3.0
}
const fn default_beta() -> f32 {
    3.0
}
const fn default_gamma() -> f32 {
    1.0
}
/// Default cap on assignment steps: k-means with this metric converges slowly on a moving
/// sun (≈110 steps at 100 frames × 1024 samples, k = 512), and Hamerly steps are cheap.
pub const DEFAULT_MAX_ITERATIONS: u32 = 300;

const fn default_max_iterations() -> u32 {
    DEFAULT_MAX_ITERATIONS
}
const fn default_accelerate() -> bool {
    true
}

/// A light made from one cluster, before it is spawned.
#[derive(Clone, Debug, PartialEq)]
pub struct MadeLight {
    /// Direction and span-average radiance (Eq. 7, Eq. 8).
    pub light: Light,
    /// `[min, max]` member frame.
    pub lifetime: Lifetime,
    /// Per-frame radiance (`PerFrame` mode only).
    pub track: Option<RadianceTrack>,
    /// Per-frame direction (with `track` only).
    pub dirs: Option<DirectionTrack>,
}

/// Everything [`cluster_samples`] makes.
#[derive(Clone, Debug, PartialEq)]
pub struct ClusteringOutput {
    /// The iteration's outcome (its `assignment` indexes `0..k`, before compaction).
    pub result: KMeansResult,
    /// The luminance normaliser used.
    pub norm: LuminanceNorm,
    /// F, the frame count the time term divides by.
    pub frames: u32,
    /// Dense cluster (= light) id of each input sample, in input order.
    pub ids: Vec<u32>,
    /// One per non-empty cluster, by id.
    pub clusters: Vec<Cluster>,
    /// One per cluster, by id.
    pub lights: Vec<MadeLight>,
    /// What each window did, with `window` (empty for one clustering of the sequence).
    pub windows: Vec<WindowStats>,
}

/// Cluster `samples` (any order; they are sorted by id first) into lights, the initial
/// centres drawn with `seed`. `frame_count` is F; a sample from a later frame raises it to
/// `max frame + 1` so `T` stays in [0, 1).
pub fn cluster_samples(samples: &[Sample], frame_count: u32, params: &KMeans, seed: u64) -> Result<ClusteringOutput> {
    cluster_samples_with_progress(samples, frame_count, params, seed, &|_, _| {})
}

/// [`cluster_samples`], calling `progress(iteration, samples that changed cluster)` after
/// every assignment step.
pub fn cluster_samples_with_progress(
    samples: &[Sample],
    frame_count: u32,
    params: &KMeans,
    seed: u64,
    progress: &(dyn Fn(u32, u64) + Sync),
) -> Result<ClusteringOutput> {
    if let Some(w) = params.window {
        let (mut out, windows) = cluster_windows(samples, frame_count, params, w, seed, progress)?;
        out.windows = windows;
        return Ok(out);
    }
    let mut order: Vec<usize> = (0..samples.len()).collect();
    order.sort_by_key(|&i| samples[i].id);
    let sorted: Vec<Sample> = order.iter().map(|&i| samples[i]).collect();
    let frames = sorted.iter().map(|s| s.frame.saturating_add(1)).max().unwrap_or(1).max(frame_count).max(1);
    let norm = LuminanceNorm::new(&sorted, params.luminance);
    let pts = points(&sorted, frames, &norm)?;
    let frame_of: Vec<u32> = sorted.iter().map(|s| s.frame).collect();
    let result = match params.track {
        Some(Track { co_moving: true, .. }) => track::kmeans_co_moving(&pts, &frame_of, frames as usize, params, seed, progress),
        _ => kmeans_with_progress(&pts, params, seed, progress),
    };

    // Dense ids in order of first member: samples are in id order, so the first sample seen
    // of a cluster is its smallest id.
    const NONE: u32 = u32::MAX;
    let mut dense = vec![NONE; result.centroids.len()];
    let mut source: Vec<usize> = Vec::new();
    let mut sorted_ids = Vec::with_capacity(sorted.len());
    for &c in &result.assignment {
        if dense[c as usize] == NONE {
            dense[c as usize] = source.len() as u32;
            source.push(c as usize);
        }
        sorted_ids.push(dense[c as usize]);
    }
    let centroids: Vec<Point> = source.iter().map(|&c| result.centroids[c]).collect();
    let (clusters, lights) = build_lights(&sorted, &sorted_ids, &centroids, &norm, frames, params, Some((&pts, &frame_of)));
    let mut ids = vec![0u32; samples.len()];
    for (&i, &id) in order.iter().zip(&sorted_ids) {
        ids[i] = id;
    }
    Ok(ClusteringOutput { result, norm, frames, ids, clusters, lights, windows: Vec::new() })
}

/// The clusters and lights of an assignment: `sorted` the samples in id order, `sorted_ids`
/// the dense cluster id of each (`0..m`, numbered in order of first member), `centroids`
/// the centroid of each dense cluster in the coordinates of `norm` and `frames`; `follow`
/// the points and frames a direction track follows (with `params.track`).
pub(crate) fn build_lights(
    sorted: &[Sample],
    sorted_ids: &[u32],
    centroids: &[Point],
    norm: &LuminanceNorm,
    frames: u32,
    params: &KMeans,
    follow: Option<(&[Point], &[u32])>,
) -> (Vec<Cluster>, Vec<MadeLight>) {
    let m = centroids.len();
    let (mut sum, mut start, mut end, mut count) = (vec![DVec3::ZERO; m], vec![u32::MAX; m], vec![0u32; m], vec![0u32; m]);
    for (s, &id) in sorted.iter().zip(sorted_ids) {
        let id = id as usize;
        sum[id] += s.weight.as_dvec3();
        start[id] = start[id].min(s.frame);
        end[id] = end[id].max(s.frame);
        count[id] += 1;
    }
    let mut tracks: Option<Vec<Vec<DVec3>>> =
        (params.radiance == RadianceMode::PerFrame).then(|| (0..m).map(|j| vec![DVec3::ZERO; (end[j] - start[j] + 1) as usize]).collect());
    if let Some(tracks) = tracks.as_mut() {
        for (s, &id) in sorted.iter().zip(sorted_ids) {
            let id = id as usize;
            tracks[id][(s.frame - start[id]) as usize] += s.weight.as_dvec3();
        }
    }
    let dirs: Option<Vec<Vec<Vec3>>> = params.track.zip(follow).map(|(tr, (pts, frame_of))| {
        let followed = track::follow(pts, frame_of, sorted_ids, &start, &end);
        followed.iter().map(|f| track::quantise(f, tr.tolerance())).collect()
    });
    let mut clusters = Vec::with_capacity(m);
    let mut lights = Vec::with_capacity(m);
    for j in 0..m {
        let c = &centroids[j];
        let dir = c.dir.as_vec3().normalize();
        let lifetime = Lifetime { start: start[j], end: end[j] };
        clusters.push(Cluster {
            id: j as u32,
            dir,
            luminance: norm.luminance(c.lum) as f32,
            time: (c.time * frames as f64) as f32,
            members: count[j],
        });
        lights.push(MadeLight {
            light: Light { id: j as u32, dir, radiance: (sum[j] / lifetime.frames() as f64).as_vec3(), members: count[j] },
            lifetime,
            track: tracks.as_ref().map(|t| RadianceTrack(t[j].iter().map(|v| v.as_vec3()).collect())),
            dirs: dirs.as_ref().map(|d| DirectionTrack(d[j].clone())),
        });
    }
    (clusters, lights)
}

/// The report `cluster_kmeans` files under `res.reports["cluster_kmeans"]`: the
/// parameters (with the seed used) and what the iteration did.
pub fn report(out: &ClusteringOutput, params: &KMeans, seed: u64, seconds: f64) -> serde_json::Value {
    let r = &out.result;
    let n = r.assignment.len() as u64;
    let (cycle_first, cycle_period) = match r.stop {
        StopReason::Cycle { first, period } => (Some(first), Some(period)),
        _ => (None, None),
    };
    let mut report = params_with_seed(params, seed);
    let results = serde_json::json!({
        "samples": n,
        "clusters": out.clusters.len(),
        "frames": out.frames,
        "iterations": r.iterations,
        "stop": r.stop.as_str(),
        "cycle_first": cycle_first,
        "cycle_period": cycle_period,
        "changes": r.changes,
        "distance_sum": r.distance_sum,
        "mean_distance": if n > 0 { r.distance_sum / n as f64 } else { 0.0 },
        "distance_evals": r.distance_evals,
        "brute_force_evals": if out.windows.is_empty() {
            r.iterations as u64 * n * r.centroids.len() as u64
        } else {
            out.windows.iter().map(|w| w.brute_force_evals).sum()
        },
        "bound_evals": r.bound_evals,
        "init_evals": r.init_evals,
        "reseed_evals": r.reseed_evals,
        "empty_reseeds": r.reseeds,
        "degenerate_means": r.degenerate_means,
        "max_luminance": out.norm.max,
        "log_reference_luminance": out.norm.reference,
        "seconds": seconds,
    });
    if let (Some(m), serde_json::Value::Object(results)) = (report.as_object_mut(), results) {
        m.extend(results);
        if !out.windows.is_empty() {
            // How each window stopped: the cap must not be the normal way out.
            let stops = |s: &str| out.windows.iter().filter(|w| w.stop == s).count();
            m.insert("windows".into(), out.windows.len().into());
            m.insert("windows_converged".into(), stops("converged").into());
            m.insert("windows_cycle".into(), stops("cycle").into());
            m.insert("windows_capped".into(), stops("max_iterations").into());
            m.insert("window_stats".into(), serde_json::to_value(&out.windows).unwrap_or_default());
        }
        if params.track.is_some() {
            // Frames in which a tracked light changes direction (each re-traces its shadows).
            let changes: usize =
                out.lights.iter().filter_map(|l| l.dirs.as_ref()).map(|d| d.0.windows(2).filter(|w| w[0] != w[1]).count()).sum();
            m.insert("direction_changes".into(), changes.into());
        }
    }
    report
}

/// Clusters every sample of every frame into lights (see the module doc).
pub struct ClusterKMeans {
    /// The parameters.
    pub params: KMeans,
    /// Seed of the initial centres (the parameters' own, else the schedule's).
    pub seed: u64,
}

impl System for ClusterKMeans {
    fn name(&self) -> &'static str {
        "cluster_kmeans"
    }

    fn role(&self) -> Role {
        Role::Clusterer
    }

    fn params(&self) -> serde_json::Value {
        params_with_seed(&self.params, self.seed)
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let t0 = Instant::now();
        let (entities, samples): (Vec<Entity>, Vec<Sample>) = world.query::<(Entity, &Sample)>().iter().map(|(e, s)| (e, *s)).unzip();
        let n = samples.len();
        crate::budget::ensure_available(n as u64 * crate::budget::CLUSTERING_BYTES_PER_SAMPLE, "the k-means working state")?;
        if self.params.track.is_some_and(|t| t.co_moving) {
            // Two generations of per-frame centroid tracks (k · F directions each).
            let tracks = 2 * self.params.k as u64 * res.frame_count.max(1) as u64 * 24;
            crate::budget::ensure_available(tracks, "the co-moving k-means centroid tracks")?;
        }
        let progress = res.progress.clone();
        let out = cluster_samples_with_progress(&samples, res.frame_count, &self.params, self.seed, &|it, moved| {
            if let Some(p) = &progress {
                p(&format!("k-means iteration {it}: {moved} of {n} samples moved"));
            }
        })?;
        // The samples' copy is not needed past here: a long sequence's is hundreds of MB.
        drop(samples);
        for (&e, &id) in entities.iter().zip(&out.ids) {
            world.insert_one(e, ClusterId(id)).map_err(|err| Error::System { system: "cluster_kmeans", message: err.to_string() })?;
        }
        world.spawn_batch(out.clusters.iter().map(|c| (*c,)));
        let mut lights = out.lights.clone();
        let mut exact_seconds = None;
        if matches!(self.params.radiance, RadianceMode::Exact | RadianceMode::Moment) {
            let t1 = Instant::now();
            let vem = res.vem.clone();
            let load = move |t: u32| vem.load(t).map(|l| std::sync::Arc::new(l.0));
            let maps = FrameMaps { count: res.frame_count, load: &load };
            exact_radiance(&mut lights, maps, self.params.radiance == RadianceMode::Moment)?;
            exact_seconds = Some(t1.elapsed().as_secs_f64());
        }
        spawn_lights(world, &lights);
        res.stats.lights += out.lights.len() as u64;
        let mut report = report(&out, &self.params, self.seed, t0.elapsed().as_secs_f64());
        if let (Some(x), Some(m)) = (exact_seconds, report.as_object_mut()) {
            // The Voronoi passes over every frame's map cells (cells × alive lights each).
            m.insert("exact_energy_seconds".into(), x.into());
        }
        res.reports.insert(self.name().into(), report);
        Ok(())
    }
}

/// A radiance track, with `Light::radiance` its mean.
fn set_track(l: &mut MadeLight, track: &[DVec3]) {
    l.light.radiance = (track.iter().sum::<DVec3>() / track.len() as f64).as_vec3();
    l.track = Some(RadianceTrack(track.iter().map(|v| v.as_vec3()).collect()));
}

/// Replace every light's radiance by its exact per-frame energy
/// ([`exact_energy`](super::exact_energy)): a radiance track, and `Light::radiance` the mean
/// of it; with `moment`, moment lights instead, each turned once to its cells' moment.
/// `frames` makes frame `t`'s map; every lifetime must lie inside them.
pub fn exact_radiance(lights: &mut [MadeLight], frames: FrameMaps, moment: bool) -> Result<()> {
    use super::exact_energy::{exact_tracks, moment_lights, LightPath};
    if let Some(l) = lights.iter().find(|l| l.lifetime.end >= frames.count) {
        return Err(Error::System {
            system: "cluster_kmeans",
            message: format!("light {} lives to frame {} but the VEM has {} frames", l.light.id, l.lifetime.end, frames.count),
        });
    }
    let paths: Vec<LightPath> = lights
        .iter()
        .map(|l| LightPath {
            lifetime: l.lifetime,
            dirs: l.dirs.as_ref().map_or_else(|| vec![l.light.dir; l.lifetime.frames() as usize], |d| d.0.clone()),
        })
        .collect();
    if moment {
        for (l, (dir, track)) in lights.iter_mut().zip(moment_lights(frames, &paths)?) {
            // One direction over the life: a direction track would shade from others.
            l.light.dir = dir;
            l.dirs = None;
            set_track(l, &track);
        }
    } else {
        for (l, track) in lights.iter_mut().zip(exact_tracks(frames, &paths)?) {
            set_track(l, &track);
        }
    }
    Ok(())
}

/// Spawn made lights, each with its radiance track and direction track when it has them.
pub fn spawn_lights(world: &mut World, lights: &[MadeLight]) {
    let (moving, fixed): (Vec<&MadeLight>, Vec<&MadeLight>) = lights.iter().partition(|l| l.dirs.is_some());
    let (tracked, plain): (Vec<&MadeLight>, Vec<&MadeLight>) = fixed.into_iter().partition(|l| l.track.is_some());
    world.spawn_batch(plain.into_iter().map(|l| (l.light, l.lifetime)));
    world.spawn_batch(tracked.into_iter().map(|l| (l.light, l.lifetime, l.track.clone().unwrap_or(RadianceTrack(Vec::new())))));
    for l in moving {
        let mut b = hecs::EntityBuilder::new();
        b.add(l.light).add(l.lifetime);
        if let Some(t) = &l.track {
            b.add(t.clone());
        }
        if let Some(d) = &l.dirs {
            b.add(d.clone());
        }
        world.spawn(b.build());
    }
}
