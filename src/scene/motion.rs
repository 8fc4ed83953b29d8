//! Motion over the frames: camera keys (eye, target, up, field of view) and rigid
//! transforms of geometry entries (translate, rotate, uniform scale), keyed at VEM frames
//! (numbered from 0, as everywhere) and interpolated per frame.
//!
//! Keys are held constant outside their range: before the first key the pose is the first
//! key's, after the last the last's. Between keys the value is linear in the frame number
//! (`Linear`) or a Catmull-Rom spline (`CatmullRom`: the cubic Hermite through the keys with
//! tangents `(v[i+1] − v[i−1]) / (t[i+1] − t[i−1])`, one-sided at the ends, so keys that
//! are unevenly spaced in frames still move smoothly). At a key's frame the pose is the
//! key's values exactly: the camera is then the static camera of those values, and a mesh
//! its rest mesh under that key's transform (with a non-zero pivot, not necessarily the
//! bits of the same mesh written with moved fields, which round differently).
//!
//! ```ron
//! camera: (eye: (15, 5.5, 19), target: (0, 3.5, 0), fov_y: 42, width: 128, height: 128,
//!     motion: (interpolation: CatmullRom, keys: [(frame: 0), (frame: 23, eye: (-19, 5.5, 15))])),
//! geometry: [ Box(min: (-1, 0, -1), max: (1, 1, 1), albedo: (0.5, 0.5, 0.5),
//!     motion: (pivot: (0, 0, 0), keys: [(frame: 0), (frame: 9, translate: (3, 0, 0), rotate: (0, 90, 0))])) ],
//! ```

use super::file::{CameraConfig, V3};
use glam::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

/// How values between keys are found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum KeyInterpolation {
    /// Straight lines between neighbouring keys.
    #[default]
    Linear,
    /// A Catmull-Rom spline through the keys (C¹; may overshoot between keys, which
    /// validation checks at every frame).
    CatmullRom,
}

/// Keyframes of the camera (`camera.motion`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraMotion {
    /// How poses between keys are found.
    #[serde(default)]
    pub interpolation: KeyInterpolation,
    /// At least one key, frames strictly ascending and inside the VEM.
    pub keys: Vec<CameraKey>,
}

/// The camera's pose at one frame; a field left out takes the camera's own value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraKey {
    /// VEM frame, from 0.
    pub frame: u32,
    /// Eye position (world units).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eye: Option<V3>,
    /// Point looked at.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<V3>,
    /// Up vector (not parallel to the view direction at any frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub up: Option<V3>,
    /// Vertical field of view, degrees, in (0, 180) at every frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fov_y: Option<f32>,
}

/// A rigid motion of one geometry entry (`geometry[k].motion`): at frame `t` the entry's
/// points `p` (as its own fields place them) move to `pivot + translate + R·(scale·(p − pivot))`,
/// and its normals turn by `R`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshMotion {
    /// The point rotation and scale are about (world units); default the origin.
    #[serde(default)]
    pub pivot: V3,
    /// How transforms between keys are found (each of translate, rotate, scale on its own).
    #[serde(default)]
    pub interpolation: KeyInterpolation,
    /// At least one key, frames strictly ascending and inside the VEM.
    pub keys: Vec<TransformKey>,
}

/// A rigid transform at one frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransformKey {
    /// VEM frame, from 0.
    pub frame: u32,
    /// Translation (world units), default none.
    #[serde(default)]
    pub translate: V3,
    /// Rotation angles about the world X, Y and Z axes through the pivot, degrees,
    /// right-handed, applied X first, then Y, then Z (`R = R_z·R_y·R_x`). Interpolated per
    /// angle, so `(0, 720, 0)` after `(0, 0, 0)` is two whole turns.
    #[serde(default)]
    pub rotate: V3,
    /// Uniform scale about the pivot, > 0 at every frame; default 1.
    #[serde(default = "one")]
    pub scale: f32,
}

fn one() -> f32 {
    1.0
}

/// A resolved rigid transform: `p ↦ pivot + translate + rotation·(scale·(p − pivot))`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidTransform {
    /// Pivot (world units).
    pub pivot: Vec3,
    /// Translation (world units).
    pub translate: Vec3,
    /// Rotation matrix `R_z·R_y·R_x`.
    pub rotation: Mat3,
    /// Uniform scale.
    pub scale: f32,
}

impl RigidTransform {
    /// The image of point `p`.
    #[inline]
    pub fn point(&self, p: Vec3) -> Vec3 {
        self.pivot + self.translate + self.rotation * (self.scale * (p - self.pivot))
    }

    /// The image of a unit normal (a uniform scale does not turn normals).
    #[inline]
    pub fn normal(&self, n: Vec3) -> Vec3 {
        (self.rotation * n).normalize_or_zero()
    }
}

/// The value at frame `t` of keys `(frames[i], values[i])` (frames strictly ascending, at
/// least one key): constant outside the keys, the key's value exactly at a key's frame.
pub fn interpolate<const N: usize>(frames: &[u32], values: &[[f32; N]], how: KeyInterpolation, t: u32) -> [f32; N] {
    let n = frames.len();
    let i = frames.partition_point(|&f| f <= t);
    if i == 0 {
        return values[0];
    }
    if i == n || frames[i - 1] == t {
        return values[i - 1];
    }
    // t is strictly inside segment (a, b) = (i − 1, i).
    let (a, b) = (i - 1, i);
    let h = (frames[b] - frames[a]) as f32;
    let s = (t - frames[a]) as f32 / h;
    match how {
        KeyInterpolation::Linear => std::array::from_fn(|c| values[a][c] + (values[b][c] - values[a][c]) * s),
        KeyInterpolation::CatmullRom => {
            // Tangents per frame, central differences over the neighbouring keys.
            let tangent = |k: usize, c: usize| -> f32 {
                let (lo, hi) = (k.saturating_sub(1), (k + 1).min(n - 1));
                (values[hi][c] - values[lo][c]) / (frames[hi] - frames[lo]) as f32
            };
            let (s2, s3) = (s * s, s * s * s);
            let (h10, h01, h11) = (s3 - 2.0 * s2 + s, -2.0 * s3 + 3.0 * s2, s3 - s2);
            // The Hermite form with h00 = 1 − h01 folded in, as a difference from key a:
            // equal keys (zero tangents) then give key a's value exactly at every frame
            // (`h00·v + h01·v` is not `v` in f32), so a motion that does not move poses
            // the same in every shard.
            std::array::from_fn(|c| {
                let (va, vb) = (values[a][c], values[b][c]);
                va + h01 * (vb - va) + h * (h10 * tangent(a, c) + h11 * tangent(b, c))
            })
        }
    }
}

/// The key segment frame `t` falls in, for messages: `(k, None)` at key `k`'s frame or
/// outside the keys (`k` the nearest), `(k, Some(k + 1))` strictly between keys `k` and `k + 1`.
pub fn segment(frames: &[u32], t: u32) -> (usize, Option<usize>) {
    let i = frames.partition_point(|&f| f <= t);
    if i == 0 {
        (0, None)
    } else if i == frames.len() || frames[i - 1] == t {
        (i - 1, None)
    } else {
        (i - 1, Some(i))
    }
}

impl CameraMotion {
    /// True when the pose differs between some frames.
    pub fn moves(&self, base: &CameraConfig) -> bool {
        let v = self.values(base);
        v.windows(2).any(|w| w[0].map(f32::to_bits) != w[1].map(f32::to_bits))
    }

    /// Per key `[eye, target, up, fov_y]` as 10 floats, left-out fields from `base`.
    fn values(&self, base: &CameraConfig) -> Vec<[f32; 10]> {
        self.keys
            .iter()
            .map(|k| {
                let (e, t, u) = (k.eye.unwrap_or(base.eye), k.target.unwrap_or(base.target), k.up.unwrap_or(base.up));
                [e[0], e[1], e[2], t[0], t[1], t[2], u[0], u[1], u[2], k.fov_y.unwrap_or(base.fov_y)]
            })
            .collect()
    }

    /// The key frames.
    pub fn frames(&self) -> Vec<u32> {
        self.keys.iter().map(|k| k.frame).collect()
    }
}

impl CameraConfig {
    /// True when the camera's pose changes over the frames (`motion` with keys that differ).
    pub fn moves(&self) -> bool {
        self.motion.as_ref().is_some_and(|m| m.moves(self))
    }

    /// The static camera of frame `t`: this camera with eye, target, up and fov_y at `t`
    /// and no motion. Without motion, the camera itself (bit for bit).
    pub fn at(&self, t: u32) -> CameraConfig {
        let Some(m) = &self.motion else { return self.clone() };
        let v = interpolate(&m.frames(), &m.values(self), m.interpolation, t);
        CameraConfig {
            eye: [v[0], v[1], v[2]],
            target: [v[3], v[4], v[5]],
            up: [v[6], v[7], v[8]],
            fov_y: v[9],
            motion: None,
            ..self.clone()
        }
    }
}

impl MeshMotion {
    /// True when the transform differs between some frames.
    pub fn moves(&self) -> bool {
        let v = self.values();
        v.windows(2).any(|w| w[0].map(f32::to_bits) != w[1].map(f32::to_bits))
    }

    /// Per key `[translate, rotate (degrees), scale]` as 7 floats.
    fn values(&self) -> Vec<[f32; 7]> {
        self.keys
            .iter()
            .map(|k| {
                let (t, r) = (k.translate, k.rotate);
                [t[0], t[1], t[2], r[0], r[1], r[2], k.scale]
            })
            .collect()
    }

    /// The key frames.
    pub fn frames(&self) -> Vec<u32> {
        self.keys.iter().map(|k| k.frame).collect()
    }

    /// The transform key of frame `t` (its angles in degrees), interpolated.
    pub fn key_at(&self, t: u32) -> TransformKey {
        let v = interpolate(&self.frames(), &self.values(), self.interpolation, t);
        TransformKey { frame: t, translate: [v[0], v[1], v[2]], rotate: [v[3], v[4], v[5]], scale: v[6] }
    }

    /// The transform of frame `t`.
    pub fn at(&self, t: u32) -> RigidTransform {
        let k = self.key_at(t);
        let [x, y, z] = k.rotate.map(f32::to_radians);
        RigidTransform {
            pivot: Vec3::from(self.pivot),
            translate: Vec3::from(k.translate),
            rotation: Mat3::from_rotation_z(z) * Mat3::from_rotation_y(y) * Mat3::from_rotation_x(x),
            scale: k.scale,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_keys_hold_outside_and_are_exact_at_keys() {
        let (f, v) = ([2u32, 6], [[1.0f32], [3.0]]);
        assert_eq!(interpolate(&f, &v, KeyInterpolation::Linear, 0), [1.0]);
        assert_eq!(interpolate(&f, &v, KeyInterpolation::Linear, 4), [2.0]);
        assert_eq!(interpolate(&f, &v, KeyInterpolation::Linear, 6), [3.0]);
        assert_eq!(interpolate(&f, &v, KeyInterpolation::Linear, 9), [3.0]);
    }

    #[test]
    fn catmull_rom_passes_through_keys_and_keeps_a_straight_line_straight() {
        // Evenly spaced keys on a line: the spline is the line.
        let (f, v) = ([0u32, 4, 8, 12], [[0.0f32], [4.0], [8.0], [12.0]]);
        for t in 0..=12 {
            let x = interpolate(&f, &v, KeyInterpolation::CatmullRom, t)[0];
            assert!((x - t as f32).abs() < 1e-5, "{t}: {x}");
        }
        // Through every key exactly, and smooth (not linear) between curved keys.
        let v2 = [[0.0f32], [1.0], [0.0], [1.0]];
        for (k, &t) in f.iter().enumerate() {
            assert_eq!(interpolate(&f, &v2, KeyInterpolation::CatmullRom, t), v2[k]);
        }
        let mid = interpolate(&f, &v2, KeyInterpolation::CatmullRom, 6)[0];
        assert!((mid - 0.5).abs() < 1e-6, "symmetric segment's middle: {mid}");
        let q = interpolate(&f, &v2, KeyInterpolation::CatmullRom, 5)[0];
        assert!(q > 0.75, "the spline bulges past the chord (linear gives 0.75): {q}");
    }

    #[test]
    fn rotation_turns_x_towards_minus_z_about_y() {
        let m = MeshMotion {
            pivot: [1.0, 0.0, 0.0],
            interpolation: KeyInterpolation::Linear,
            keys: vec![TransformKey { frame: 0, translate: [0.0, 2.0, 0.0], rotate: [0.0, 90.0, 0.0], scale: 2.0 }],
        };
        let p = m.at(0).point(Vec3::new(2.0, 0.0, 0.0));
        // Right-handed about +Y: +X turns to −Z; scaled 2× about the pivot, then lifted.
        assert!((p - Vec3::new(1.0, 2.0, -2.0)).length() < 1e-5, "{p}");
        assert!(!m.moves());
    }
}
