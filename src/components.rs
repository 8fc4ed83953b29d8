//! Components: the plain data that lives in the [`hecs::World`].
//!
//! Entities come in four kinds, told apart by their components (the VEM's frames are not
//! entities: they are made on demand, see [`Vem`](crate::envmap::Vem));
//! - a **sample** drawn from a frame: [`Sample`] (+ [`ClusterId`] once clustered);
//! - a **cluster** of samples: [`Cluster`];
//! - a **light** made from samples: [`Light`], [`Lifetime`], optionally [`RadianceTrack`]
//!   and [`DirectionTrack`];
//!   the lights alive in the current frame are listed in
//!   [`ActiveLights`](crate::resources::ActiveLights);
//! - a **mesh** of the scene: [`MeshInstance`] (posed for the current frame), plus
//!   [`RestMesh`] when it moves.
//!
//! hecs iterates entities in arbitrary order, so every kind that is summed or written
//! carries a stable integer id; systems sort by it before any float reduction.

use crate::geometry::Mesh;
use glam::Vec3;
use std::sync::Arc;

/// One importance sample of one frame: a candidate virtual directional light (paper §3.1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Stable id `frame · N + k`, `N` the sampler's samples per frame
    /// (`SamplerConfig::samples_per_frame`) and `k < N` the sample's index in its frame:
    /// unique over the sequence, and `id / N` is the frame. Every sampler keeps this rule.
    pub id: u32,
    /// Frame the sample was drawn from.
    pub frame: u32,
    /// Unit direction towards the environment.
    pub dir: Vec3,
    /// Radiance weight `c = L(ω, t) / (N · p(ω, t))` (paper Eq. 2): RGB radiance × sr, so
    /// that `Σ f · c · cos θ` estimates outgoing radiance.
    pub weight: Vec3,
    /// Luminance of the environment `L(ω, t)` at the sample (not of `c`), for the
    /// luminance term of the clustering metric (paper Eq. 5).
    pub env_luminance: f32,
}

/// The cluster a sample belongs to (index of its [`Cluster`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ClusterId(pub u32);

/// A cluster of samples in direction, luminance and time (paper §3.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cluster {
    /// Stable id, equal to the [`ClusterId`] of its members.
    pub id: u32,
    /// Centroid direction (unit).
    pub dir: Vec3,
    /// Centroid environment luminance.
    pub luminance: f32,
    /// Centroid frame (mean member frame).
    pub time: f32,
    /// Number of member samples.
    pub members: u32,
}

/// A virtual directional light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Stable id; lights are shaded and written in id order.
    pub id: u32,
    /// Unit direction towards the light.
    pub dir: Vec3,
    /// Radiance weight in the units of [`Sample::weight`], used in every frame of the
    /// lifetime unless the light has a [`RadianceTrack`].
    pub radiance: Vec3,
    /// Number of samples the light was made from (≥ 1).
    pub members: u32,
}

/// The frames a light lives in, inclusive: `start ≤ t ≤ end`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Lifetime {
    /// First frame.
    pub start: u32,
    /// Last frame (inclusive).
    pub end: u32,
}

impl Lifetime {
    /// True when frame `t` is in `[start, end]`.
    #[inline]
    pub fn contains(&self, t: u32) -> bool {
        self.start <= t && t <= self.end
    }

    /// Number of frames, `end − start + 1`.
    #[inline]
    pub fn frames(&self) -> u32 {
        self.end - self.start + 1
    }
}

/// Per-frame radiance of a light over its lifetime, `values[t − start]`; overrides
/// [`Light::radiance`] (used by the per-frame radiance mode of clustering).
#[derive(Clone, Debug, PartialEq)]
pub struct RadianceTrack(pub Vec<Vec3>);

/// Per-frame direction of a light over its lifetime, `values[t − start]` (unit vectors);
/// overrides [`Light::dir`] (lights that follow what they were made of). Shadow masks are
/// kept only while a light's direction stays bit-identical, so a track that holds each
/// direction for a run of frames (moving a light only when it has drifted far enough) is
/// what makes moving lights cheap to shade.
#[derive(Clone, Debug, PartialEq)]
pub struct DirectionTrack(pub Vec<Vec3>);

/// The mesh of a moving geometry entry as its own fields place it, before its motion:
/// what `pose_meshes` moves into the entry's [`MeshInstance`] each frame.
#[derive(Clone, Debug)]
pub struct RestMesh(pub Arc<Mesh>);

/// One geometry entry of the scene.
#[derive(Clone, Debug)]
pub struct MeshInstance {
    /// Position in the scene's `geometry` list (stable order for the BVH).
    pub index: u32,
    /// The triangles.
    pub mesh: Arc<Mesh>,
}
