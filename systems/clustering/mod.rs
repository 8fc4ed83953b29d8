//! The clustering family: turns samples into lights ([`Light`](crate::components::Light),
//! [`Lifetime`](crate::components::Lifetime)). Activation and shading do not know which
//! clusterer made the lights.
//!
//! | RON | system | file |
//! |---|---|---|
//! | `PerFrame` | `cluster_per_frame` | `per_frame.rs` |
//! | `KMeans(k: 512, alpha: 3.0, beta: 3.0, gamma: 1.0, ..)` | `cluster_kmeans` | `kmeans/` |
//! | `FrameKMeans(k: 64)` | `cluster_frame_kmeans` | `frame_kmeans.rs` |
//! | `Coherent(before: 2, after: 0)` | `cluster_coherent` | `coherent.rs` |
//!
//! **The contract every clusterer keeps** (checked for every [`ClustererConfig::presets`]
//! entry by the contract tests, through the path users take):
//! - light ids are unique over the sequence; a light's direction is a finite unit vector;
//!   its lifetime lies inside the sequence; `members ≥ 1` and the members of all lights add
//!   up to the samples drawn;
//! - energy as [`ClustererConfig::energy`] says: exactly each frame's samples' Σc among
//!   that frame's alive lights ([`Energy::PerFrame`]), or each light's samples' Σc spread
//!   over its lifetime ([`Energy::OverLifetime`], paper Eq. 8), exactly each frame's power
//!   `∫ L dω` among that frame's alive lights ([`Energy::Exact`]), at most it with moment
//!   lights ([`Energy::Moment`]), or the box mean of the frames' Σc over a window about each
//!   frame ([`Energy::Windowed`]);
//! - a clusterer that links samples by their index must be given the same points in every
//!   frame ([`ClustererConfig::needs_same_points_every_frame`], checked when the scene is read);
//! - lights that live one frame only say so ([`ClustererConfig::lights_persist`]), so the
//!   schedule leaves out shadow reuse for them;
//! - the lights depend only on the samples and seed, not on the thread count.

mod coherent;
pub mod exact_energy;
mod frame_kmeans;
pub mod kmeans;
mod per_frame;

pub use coherent::{ClusterCoherent, Coherent};
pub use frame_kmeans::{ClusterFrameKMeans, FrameKMeans};
pub use kmeans::{ClusterKMeans, KMeans, KMeansInit, LuminanceScale, Metric, RadianceMode, Track};
pub use per_frame::ClusterPerFrame;

use crate::scene::validate::{count, Invalid};
use crate::schedule::System;
use serde::{Deserialize, Serialize};

/// Which clusterer runs, with its parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ClustererConfig {
    /// The paper's baseline: every sample is a light for its own frame only.
    PerFrame,
    /// The paper's method: k-means over direction, luminance and time of all samples of all
    /// frames (see [`kmeans`] for the parameter table).
    KMeans(KMeans),
    /// k-means of each frame's samples on their own (direction and luminance): k lights per
    /// frame, each for one frame. The paper's clustering without its time dimension.
    FrameKMeans(FrameKMeans),
    /// Temporally coherent light sets after Havran et al. 2005: sample `k` of every frame
    /// (the same ξ warped by each frame's CDF) is one light `k` that moves with the map,
    /// its power box-filtered over time (see [`Coherent`]).
    Coherent(Coherent),
}

/// Where the energy of the samples goes, per frame or over a light's life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Energy {
    /// In every frame the alive lights carry exactly that frame's samples' Σc.
    PerFrame,
    /// Each light carries its members' Σc spread evenly over its lifetime (paper Eq. 8):
    /// exact over the sequence, not per frame.
    OverLifetime,
    /// In every frame the alive lights carry exactly that frame's power `∫ L(ω, t) dω`
    /// (the integral of the map, not an estimate from samples).
    Exact,
    /// In every frame each alive light carries the component of its cell's first moment along
    /// its direction, per channel and at most the cell's power: the alive lights carry at most
    /// the frame's power.
    Moment,
    /// In every frame `t` the alive lights carry exactly the mean of the samples' Σc of the
    /// frames `[t − before, t + after]` inside the sequence (a box filter of the frames'
    /// power): per frame only where the power is constant over the window.
    Windowed {
        /// Past frames in the window.
        before: u32,
        /// Future frames in it.
        after: u32,
    },
}

impl ClustererConfig {
    /// Range checks, naming `field` on failure.
    pub fn validate(&self, field: &str) -> Result<(), Invalid> {
        match self {
            ClustererConfig::PerFrame => Ok(()),
            ClustererConfig::KMeans(p) => p.validate(field),
            ClustererConfig::FrameKMeans(p) => count(&format!("{field}.k"), p.k as u64, 1, 1 << 20),
            ClustererConfig::Coherent(p) => p.validate(field),
        }
    }

    /// True when the clusterer treats sample `k` of every frame as the same light, which is
    /// only meaningful when the sampler draws the same points ξ in every frame
    /// (`same_every_frame: true`); the scene is refused otherwise.
    pub fn needs_same_points_every_frame(&self) -> bool {
        match self {
            ClustererConfig::PerFrame | ClustererConfig::KMeans(_) | ClustererConfig::FrameKMeans(_) => false,
            ClustererConfig::Coherent(_) => true,
        }
    }

    /// True when a light can live more than one frame (then its shadow tests are worth
    /// keeping from frame to frame).
    pub fn lights_persist(&self) -> bool {
        match self {
            ClustererConfig::PerFrame | ClustererConfig::FrameKMeans(_) => false,
            ClustererConfig::KMeans(_) | ClustererConfig::Coherent(_) => true,
        }
    }

    /// True when lights may change direction in every frame of their life, so a shadow mask
    /// would usually be used once: `Coherent` (its lights follow the map; on a static
    /// stretch they stand still) and `KMeans` with `track` at `retrace_degrees: 0` (the
    /// schedule then leaves out `cache_visibility`). Tracked lights with a tolerance move only at a few
    /// jumps and answer false: `cache_visibility` keeps their masks and traces a light
    /// again in each frame its direction changes (see [`lights_jump`](Self::lights_jump)).
    pub fn lights_move(&self) -> bool {
        match self {
            ClustererConfig::PerFrame | ClustererConfig::FrameKMeans(_) => false,
            ClustererConfig::KMeans(p) => p.track.is_some_and(|t| t.retrace_degrees == 0.0),
            ClustererConfig::Coherent(_) => true,
        }
    }

    /// True when a light's direction can change during its life at all (tracked lights,
    /// with any tolerance): shadow reuse then traces such a light again at each change, so
    /// rays cannot be estimated as one trace per light.
    pub fn lights_jump(&self) -> bool {
        match self {
            ClustererConfig::PerFrame | ClustererConfig::FrameKMeans(_) => false,
            ClustererConfig::KMeans(p) => p.track.is_some(),
            ClustererConfig::Coherent(_) => true,
        }
    }

    /// True when the lights depend on the schedule's seed, beyond the samples they are made
    /// of (so another seed can give other lights from the same samples): `PerFrame` draws
    /// nothing; `KMeans` draws its initial centres from the schedule's seed unless its own
    /// `seed` is set; `FrameKMeans` draws each frame's centres from it; `Coherent` draws
    /// nothing.
    pub fn uses_seed(&self) -> bool {
        match self {
            ClustererConfig::PerFrame | ClustererConfig::Coherent(_) => false,
            ClustererConfig::KMeans(p) => p.seed.is_none(),
            ClustererConfig::FrameKMeans(_) => true,
        }
    }

    /// How many lights the clusterer makes from `frames` frames of `samples_per_frame`
    /// samples of which the share `kept` were drawn (the rest fell on black texels).
    pub fn lights_made(&self, frames: u32, samples_per_frame: u32, kept: f64) -> f64 {
        let per_frame = samples_per_frame as f64 * kept;
        match self {
            ClustererConfig::PerFrame => frames as f64 * per_frame,
            // Every cluster keeps a member (empty ones are re-seeded).
            ClustererConfig::KMeans(p) => (p.k as f64).min(frames as f64 * per_frame),
            ClustererConfig::FrameKMeans(p) => frames as f64 * (p.k as f64).min(per_frame),
            // One light per sample index over the sequence (more where an index vanishes
            // for longer than the filter's window and comes back), all alive in each frame.
            ClustererConfig::Coherent(_) => per_frame,
        }
    }

    /// Distances one brute-force assignment step evaluates over `samples` samples, and the
    /// cap on steps, for clusterers that iterate (the accelerated assignment evaluates a
    /// small share of them; the iteration usually stops well before the cap).
    pub fn work_per_iteration(&self, frames: u32, samples_per_frame: u32) -> Option<(u64, u32)> {
        let total = frames as u64 * samples_per_frame as u64;
        match self {
            ClustererConfig::PerFrame | ClustererConfig::Coherent(_) => None,
            ClustererConfig::KMeans(KMeans { window: Some(w), k, max_iterations, .. }) => {
                // Per window: its samples × its k.
                let len = w.frames.min(frames);
                let n = len as u64 * samples_per_frame as u64;
                Some((n * (kmeans::Window::clusters(*k, len, frames) as u64).min(n), *max_iterations))
            }
            ClustererConfig::KMeans(p) => Some((total * (p.k as u64).min(total), p.max_iterations)),
            ClustererConfig::FrameKMeans(p) => {
                Some((total * (p.k as u64).min(samples_per_frame as u64), KMeans::paper(p.k).max_iterations))
            }
        }
    }

    /// How the samples' energy is distributed over frames.
    pub fn energy(&self) -> Energy {
        match self {
            ClustererConfig::PerFrame | ClustererConfig::FrameKMeans(_) => Energy::PerFrame,
            ClustererConfig::KMeans(p) => match p.radiance {
                RadianceMode::SpanAverage => Energy::OverLifetime,
                RadianceMode::PerFrame => Energy::PerFrame,
                RadianceMode::Exact => Energy::Exact,
                RadianceMode::Moment => Energy::Moment,
            },
            ClustererConfig::Coherent(Coherent { before: 0, after: 0 }) => Energy::PerFrame,
            ClustererConfig::Coherent(p) => Energy::Windowed { before: p.before, after: p.after },
        }
    }

    /// One small configuration of every variant (and of its options worth testing): the
    /// contract tests run each through the user's path.
    pub fn presets() -> Vec<(&'static str, ClustererConfig)> {
        vec![
            ("per-frame", ClustererConfig::PerFrame),
            ("kmeans", ClustererConfig::KMeans(KMeans::paper(24))),
            (
                "kmeans-frame-pp-log",
                ClustererConfig::KMeans(KMeans {
                    radiance: RadianceMode::PerFrame,
                    init: KMeansInit::PlusPlus,
                    luminance: LuminanceScale::Log,
                    ..KMeans::paper(24)
                }),
            ),
            ("kmeans-brute", ClustererConfig::KMeans(KMeans { accelerate: false, ..KMeans::paper(24) })),
            ("kmeans-exact", ClustererConfig::KMeans(KMeans { radiance: RadianceMode::Exact, ..KMeans::paper(24) })),
            ("kmeans-moment", ClustererConfig::KMeans(KMeans { radiance: RadianceMode::Moment, ..KMeans::paper(24) })),
            (
                "kmeans-track",
                ClustererConfig::KMeans(KMeans {
                    radiance: RadianceMode::PerFrame,
                    track: Some(Track { retrace_degrees: 0.5, co_moving: false }),
                    ..KMeans::paper(24)
                }),
            ),
            (
                "kmeans-co-moving",
                ClustererConfig::KMeans(KMeans {
                    radiance: RadianceMode::PerFrame,
                    track: Some(Track { retrace_degrees: 1.0, co_moving: true }),
                    ..KMeans::paper(24)
                }),
            ),
            (
                "kmeans-follow",
                ClustererConfig::KMeans(KMeans {
                    track: Some(Track { retrace_degrees: 0.0, co_moving: true }),
                    accelerate: false,
                    ..KMeans::paper(24)
                }),
            ),
            (
                "kmeans-window",
                ClustererConfig::KMeans(KMeans { window: Some(kmeans::Window { frames: 2, overlap: 1 }), ..KMeans::paper(24) }),
            ),
            ("frame-kmeans", ClustererConfig::FrameKMeans(FrameKMeans { k: 32 })),
            ("coherent-causal", ClustererConfig::Coherent(Coherent { before: 2, after: 0 })),
            ("coherent-centred", ClustererConfig::Coherent(Coherent { before: 1, after: 1 })),
            ("coherent-unfiltered", ClustererConfig::Coherent(Coherent { before: 0, after: 0 })),
        ]
    }

    /// The system for this config; `seed` is the schedule's.
    pub fn build(&self, seed: u64) -> Box<dyn System> {
        match *self {
            ClustererConfig::PerFrame => Box::new(ClusterPerFrame),
            ClustererConfig::KMeans(params) => Box::new(ClusterKMeans { params, seed: params.seed.unwrap_or(seed) }),
            ClustererConfig::FrameKMeans(params) => Box::new(ClusterFrameKMeans { params, seed }),
            ClustererConfig::Coherent(params) => Box::new(ClusterCoherent { params }),
        }
    }
}
