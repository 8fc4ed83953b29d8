//! The sampling family: draws candidate lights ([`Sample`] entities) from every frame of
//! the VEM.
//!
//! | RON | system | file |
//! |---|---|---|
//! | `Importance(samples: N, xi: .., same_every_frame: ..)` | `sample_importance` | `importance.rs` |
//! | `Uniform(samples: N, xi: .., same_every_frame: ..)` | `sample_uniform` | `uniform.rs` |
//! | `MedianCut(lights: N)` | `sample_median_cut` | `median_cut.rs` (and `regions.rs`) |
//! | `VarianceMin(lights: N)` | `sample_variance_min` | `variance_min.rs` (and `regions.rs`) |
//!
//! `Importance` and `Uniform` take the same parameters ([`Draw`]):
//!
//! | parameter | type | default | effect |
//! |---|---|---|---|
//! | `samples` | u32 | — | N, samples per frame, in [1, 2²⁰] |
//! | `xi` | `Independent` \| `Stratified` \| `Halton` | `Independent` | how the points ξ ∈ [0,1)² are made |
//! | `same_every_frame` | bool | `false` | common random numbers: the same ξ in every frame |
//!
//! `MedianCut` and `VarianceMin` split each frame into N regions and make one light per
//! region with its exact power, deterministically ([`Regions`]):
//!
//! | parameter | type | default | effect |
//! |---|---|---|---|
//! | `lights` | u32 | — | N, regions (lights) per frame: a power of two in [1, 2¹⁶] |
//!
//! **The contract every sampler keeps** (checked for every [`SamplerConfig::presets`] entry
//! by the contract tests, through the path users take):
//! - sample `k` of frame `t` has id `t · N + k` with `k < N` and `N =`
//!   [`SamplerConfig::samples_per_frame`] (a sampler may skip a `k`, e.g. for a black
//!   texel, but never reuses one), so ids are unique over the sequence and tell the frame;
//! - weights are finite and > 0, and their sum over a frame is an unbiased estimate of the
//!   frame's power `∫ L(ω) dω` (RGB × sr) — or, where [`SamplerConfig::exact_energy`] says
//!   so, that power itself up to rounding;
//! - directions follow [`SamplerConfig::bin_probabilities`] where it gives them: the
//!   probability of each cell of the map's [`EnvMap::cells`] (its texels, or for a
//!   `Bilinear` map the cells between texel centres), chi-square tested with directions
//!   binned by [`BinProbabilities::bin_of`] (the region samplers have none: their placement
//!   is tested against their split rules instead);
//! - the samples depend only on the scene and seed, not on the thread count.

mod importance;
mod median_cut;
mod regions;
mod uniform;
mod variance_min;
mod xi;

pub use importance::{draw_frame, SampleImportance};
pub use median_cut::{median_cut_regions, SampleMedianCut};
pub use regions::{Axis, Cut, Region};
pub use uniform::SampleUniform;
pub use variance_min::{variance_min_regions, SampleVarianceMin};
pub use xi::{xi_points, XiPattern};

use crate::color::luminance;
use crate::components::Sample;
use crate::envmap::{CellGrid, Distribution2D, EnvMap};
use crate::resources::Resources;
use crate::scene::validate::{count, Invalid};
use crate::schedule::System;
use hecs::World;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Which sampler runs, with its parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum SamplerConfig {
    /// Per-frame importance sampling of the lat-long map, `p ∝ luminance · sin θ`.
    Importance(Draw),
    /// Directions uniform over the sphere, `p = 1/4π`: a baseline that ignores the map.
    Uniform(Draw),
    /// Debevec's median cut: each frame split into N regions of about equal energy, one
    /// light per region with its exact power (`median_cut.rs`).
    MedianCut(Regions),
    /// Viriyothai and Debevec's variance minimisation: median cut's recursion with each cut
    /// minimising the larger child's energy-weighted variance (`variance_min.rs`).
    VarianceMin(Regions),
}

/// The parameters of the region samplers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Regions {
    /// N, regions and so lights per frame: a power of two (2ⁿ after n levels of splits).
    pub lights: u32,
}

/// The bins a sampler's directions are counted in, with the probability of each: what the
/// contract's chi-square test compares drawn directions against.
#[derive(Clone, Debug, PartialEq)]
pub struct BinProbabilities {
    /// The bins: the cells of the map ([`EnvMap::cells`]).
    pub cells: CellGrid,
    /// Probability of cell `(i, j)` at `j · columns + i`; they sum to 1.
    pub probabilities: Vec<f64>,
}

impl BinProbabilities {
    /// The bin (index into `probabilities`) a unit direction falls in.
    pub fn bin_of(&self, d: glam::Vec3) -> usize {
        let (i, j) = self.cells.cell_of(d);
        j * self.cells.columns + i
    }
}

/// How many points a sampler draws per frame and how (the parameters of every sampler).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Draw {
    /// Samples per frame, N.
    pub samples: u32,
    /// How the uniform numbers ξ are made.
    #[serde(default)]
    pub xi: XiPattern,
    /// Use the same ξ in every frame (common random numbers): samples then move with
    /// the map instead of jumping, a cheap temporally coherent baseline.
    #[serde(default)]
    pub same_every_frame: bool,
}

impl SamplerConfig {
    /// N, the samples drawn per frame (at most; the id rule's stride).
    pub fn samples_per_frame(&self) -> u32 {
        match self {
            SamplerConfig::Importance(d) | SamplerConfig::Uniform(d) => d.samples,
            SamplerConfig::MedianCut(r) | SamplerConfig::VarianceMin(r) => r.lights,
        }
    }

    /// The scene field that sets [`SamplerConfig::samples_per_frame`], for messages:
    /// `schedule.sampler.samples`, or `.lights` for the region samplers.
    pub fn count_field(&self) -> &'static str {
        match self {
            SamplerConfig::Importance(_) | SamplerConfig::Uniform(_) => "schedule.sampler.samples",
            SamplerConfig::MedianCut(_) | SamplerConfig::VarianceMin(_) => "schedule.sampler.lights",
        }
    }

    /// The same sampler drawing `n` samples per frame (budget sweeps, tests).
    pub fn with_samples_per_frame(&self, n: u32) -> SamplerConfig {
        let mut c = self.clone();
        match &mut c {
            SamplerConfig::Importance(d) | SamplerConfig::Uniform(d) => d.samples = n,
            SamplerConfig::MedianCut(r) | SamplerConfig::VarianceMin(r) => r.lights = n,
        }
        c
    }

    /// True when every frame is drawn with the same points ξ (`same_every_frame`), so that
    /// sample `k` of consecutive frames is the same point warped by each frame's CDF.
    /// Region samplers (`MedianCut`, `VarianceMin`) draw no points: false.
    pub fn same_every_frame(&self) -> bool {
        match self {
            SamplerConfig::Importance(d) | SamplerConfig::Uniform(d) => d.same_every_frame,
            SamplerConfig::MedianCut(_) | SamplerConfig::VarianceMin(_) => false,
        }
    }

    /// Range checks, naming `field` on failure; `frames` is the VEM's length (sample ids
    /// `t · N + k` must fit in a u32).
    pub fn validate(&self, field: &str, frames: u64) -> Result<(), Invalid> {
        let n = self.samples_per_frame() as u64;
        let field = match self {
            SamplerConfig::Importance(_) | SamplerConfig::Uniform(_) => {
                let field = format!("{field}.samples");
                count(&field, n, 1, 1 << 20)?;
                field
            }
            SamplerConfig::MedianCut(_) | SamplerConfig::VarianceMin(_) => {
                let field = format!("{field}.lights");
                count(&field, n, 1, 1 << 16)?;
                if !n.is_power_of_two() {
                    return Err((field, format!("must be a power of two (2ⁿ regions after n splits), got {n}")));
                }
                field
            }
        };
        if frames * n > u32::MAX as u64 {
            return Err((field, format!("{n} samples × {frames} frames exceeds 2³² samples (sample ids are u32)")));
        }
        Ok(())
    }

    /// True when the samples depend on the schedule's seed (so another seed draws other
    /// samples). `Importance` and `Uniform` draw their ξ from the seed: `Independent` and
    /// `Stratified` points, and `Halton` through its random shift per frame;
    /// `same_every_frame` makes the frames share one set, still drawn from the seed. The
    /// region samplers draw nothing: their lights are a function of the map alone.
    pub fn uses_seed(&self) -> bool {
        match self {
            SamplerConfig::Importance(_) | SamplerConfig::Uniform(_) => true,
            SamplerConfig::MedianCut(_) | SamplerConfig::VarianceMin(_) => false,
        }
    }

    /// True when every frame's Σ weights is the frame's power `∫ L dω` itself (up to
    /// rounding), not only its expectation: the region samplers, whose lights carry their
    /// regions' exact integrals.
    pub fn exact_energy(&self) -> bool {
        match self {
            SamplerConfig::Importance(_) | SamplerConfig::Uniform(_) => false,
            SamplerConfig::MedianCut(_) | SamplerConfig::VarianceMin(_) => true,
        }
    }

    /// The probability that a drawn sample's direction falls in each cell of the map's
    /// [`EnvMap::cells`] (the texels, or the cells between texel centres of a `Bilinear`
    /// map: the bins inside which the density is smooth), for samplers with a closed-form
    /// density; `None` otherwise (the region samplers, whose directions are a function of the
    /// map) and for a black map.
    pub fn bin_probabilities(&self, map: &EnvMap) -> Option<BinProbabilities> {
        let cells = map.cells();
        let c = cells.columns;
        let probabilities: Vec<f64> = match self {
            SamplerConfig::Importance(_) => {
                let dist = Distribution2D::new(map);
                if dist.is_black() {
                    return None;
                }
                (0..cells.len()).map(|k| dist.cell_probability(k % c, k / c)).collect()
            }
            SamplerConfig::Uniform(_) => {
                // Uniform in solid angle over the cells that carry light (the others' samples
                // are skipped); inside a bilinear cell the radiance is > 0 wherever one of its
                // corners is.
                let lit = |i: usize, j: usize| map.cell_texels(i, j).iter().any(|&(a, b)| luminance(map.texel(a, b)) > 0.0);
                let p: Vec<f64> = (0..cells.len()).map(|k| if lit(k % c, k / c) { cells.solid_angle(k / c) } else { 0.0 }).collect();
                let sum: f64 = p.iter().sum();
                if !(sum > 0.0) {
                    return None;
                }
                p.iter().map(|x| x / sum).collect()
            }
            SamplerConfig::MedianCut(_) | SamplerConfig::VarianceMin(_) => return None,
        };
        Some(BinProbabilities { cells, probabilities })
    }

    /// One small configuration of every variant (and of its options worth testing): the
    /// contract tests run each through the user's path.
    pub fn presets() -> Vec<(&'static str, SamplerConfig)> {
        let d = |samples, xi, same_every_frame| Draw { samples, xi, same_every_frame };
        vec![
            ("importance", SamplerConfig::Importance(d(64, XiPattern::Independent, false))),
            ("importance-stratified", SamplerConfig::Importance(d(64, XiPattern::Stratified, false))),
            ("importance-halton-crn", SamplerConfig::Importance(d(64, XiPattern::Halton, true))),
            ("uniform", SamplerConfig::Uniform(d(64, XiPattern::Independent, false))),
            ("uniform-stratified", SamplerConfig::Uniform(d(64, XiPattern::Stratified, false))),
            ("median-cut", SamplerConfig::MedianCut(Regions { lights: 64 })),
            ("variance-min", SamplerConfig::VarianceMin(Regions { lights: 64 })),
        ]
    }

    /// The system for this config; `seed` is the schedule's.
    pub fn build(&self, seed: u64) -> Box<dyn System> {
        match *self {
            SamplerConfig::Importance(params) => Box::new(SampleImportance { params, seed }),
            SamplerConfig::Uniform(params) => Box::new(SampleUniform { params, seed }),
            SamplerConfig::MedianCut(params) => Box::new(SampleMedianCut { params }),
            SamplerConfig::VarianceMin(params) => Box::new(SampleVarianceMin { params }),
        }
    }
}

/// Draw every frame's samples with `draw(map, t) → (frame is black, samples)`, frames in
/// parallel, each frame made from `res.vem`, drawn from and dropped (at most one frame per
/// thread is held), and spawn them in frame order; files `{samples, black_frames,
/// texels_sanitized}` as the report of `system`. The shared body of every sampler's `run`.
pub(crate) fn sample_frames(
    world: &mut World,
    res: &mut Resources,
    system: &'static str,
    draw: impl Fn(&EnvMap, u32) -> (bool, Vec<Sample>) + Sync,
) -> crate::Result<()> {
    let done = std::sync::atomic::AtomicU32::new(0);
    let total = res.frame_count;
    let progress = res.progress.clone();
    let vem = res.vem.clone();
    let drawn: Vec<(bool, Vec<Sample>, u64)> = (0..total)
        .into_par_iter()
        .map(|t| {
            let (map, sanitized) = vem.load(t)?;
            let out = draw(&map, t);
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if let Some(p) = &progress {
                p(&format!("{system}: frame {k} of {total}"));
            }
            Ok((out.0, out.1, sanitized))
        })
        .collect::<crate::Result<_>>()?;
    // hecs's storage grows without a fallible path: check the samples' bytes can be had
    // (twice, for the storage's growth by doubling) before spawning them.
    let count: usize = drawn.iter().map(|d| d.1.len()).sum();
    crate::budget::ensure_available(2 * (count * std::mem::size_of::<Sample>()) as u64, "the samples")?;
    let (mut black, mut sanitized) = (0u32, 0u64);
    for (is_black, samples, changed) in drawn {
        black += is_black as u32;
        sanitized += changed;
        res.stats.samples += samples.len() as u64;
        world.spawn_batch(samples.into_iter().map(|s| (s,)));
    }
    res.reports
        .insert(system.into(), serde_json::json!({ "samples": res.stats.samples, "black_frames": black, "texels_sanitized": sanitized }));
    Ok(())
}
