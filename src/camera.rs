//! The pinhole camera: image x grows to the viewer's right, y downward, pixel
//! centres at +0.5, vertical field of view in degrees.

use crate::scene::CameraConfig;
use glam::Vec3;

/// The pixel filter of every shading, as written into reports.
pub const PIXEL_FILTER: &str = "camera.pixel_samples primary rays per pixel (1: the pixel centre; s²: one jittered ray per stratum of an s × s grid, box filter), the same rays for reference and methods alike";

/// Hash tag of the sub-pixel jitter: fixed, not the schedule's seed, so every schedule of a
/// scene traces the same primary rays.
const JITTER_TAG: u64 = 0x9157_e1a7;

/// A pinhole camera with its orthonormal frame precomputed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye position.
    pub eye: Vec3,
    /// Unit view direction.
    pub forward: Vec3,
    /// Unit right vector (image +x).
    pub right: Vec3,
    /// Unit up vector (image −y).
    pub up: Vec3,
    /// `tan(fov_y / 2)`.
    pub tan_half_fov: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Sub-pixel strata per side, s: `camera.pixel_samples = s²` primary rays per pixel.
    pub sub: u32,
}

impl Camera {
    /// Build from a validated camera config.
    pub fn new(c: &CameraConfig) -> Camera {
        let eye = Vec3::from(c.eye);
        let forward = (Vec3::from(c.target) - eye).normalize();
        let right = forward.cross(Vec3::from(c.up)).normalize();
        let up = right.cross(forward);
        Camera {
            eye,
            forward,
            right,
            up,
            tan_half_fov: (c.fov_y.to_radians() * 0.5).tan(),
            width: c.width,
            height: c.height,
            sub: c.pixel_samples.isqrt().max(1),
        }
    }

    /// Unit direction of the ray through image point `(x, y)` in pixels (centre of pixel
    /// `(i, j)` is `(i + 0.5, j + 0.5)`).
    #[inline]
    pub fn ray_dir(&self, x: f32, y: f32) -> Vec3 {
        let aspect = self.width as f32 / self.height as f32;
        let px = (2.0 * x / self.width as f32 - 1.0) * self.tan_half_fov * aspect;
        let py = (1.0 - 2.0 * y / self.height as f32) * self.tan_half_fov;
        (self.forward + px * self.right + py * self.up).normalize()
    }

    /// Image point `(x, y)`, in pixels, of primary sample `(a, b)` of pixel `(i, j)`: the
    /// pixel centre for one sample per pixel; otherwise a fixed jittered point in stratum
    /// `(a, b)` of the pixel's `s × s` grid, the same for every frame, seed and shading (a
    /// hash of the sample's position only), so methods and reference see the same rays.
    #[inline]
    pub fn sample_position(&self, i: u32, j: u32, a: u32, b: u32) -> (f32, f32) {
        if self.sub <= 1 {
            return (i as f32 + 0.5, j as f32 + 0.5);
        }
        let h = crate::rng::hash_key([JITTER_TAG, i as u64 | (j as u64) << 32, a as u64, b as u64]);
        let (jx, jy) = ((h >> 40) as f32 / (1u64 << 24) as f32, ((h >> 16) & 0xff_ffff) as f32 / (1u64 << 24) as f32);
        let s = self.sub as f32;
        (i as f32 + (a as f32 + jx) / s, j as f32 + (b as f32 + jy) / s)
    }

    /// Number of pixels.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_of_image_is_plus_x_looking_down_minus_z() {
        let cam = Camera::new(&CameraConfig {
            eye: [0.0; 3],
            target: [0.0, 0.0, -1.0],
            up: [0.0, 1.0, 0.0],
            fov_y: 90.0,
            width: 4,
            height: 2,
            pixel_samples: 1,
            motion: None,
        });
        assert!(cam.ray_dir(3.5, 1.0).x > 0.0);
        assert!(cam.ray_dir(2.0, 0.5).y > 0.0, "row 0 is the top");
        assert!((cam.ray_dir(2.0, 1.0) - Vec3::NEG_Z).length() < 1e-6);
    }

    #[test]
    fn sub_pixel_samples_stay_in_their_strata() {
        let cam = Camera::new(&CameraConfig {
            eye: [0.0; 3],
            target: [0.0, 0.0, -1.0],
            up: [0.0, 1.0, 0.0],
            fov_y: 60.0,
            width: 8,
            height: 8,
            pixel_samples: 16,
            motion: None,
        });
        assert_eq!(cam.sub, 4);
        let mut distinct = std::collections::HashSet::new();
        for (i, j) in [(0, 0), (3, 5), (7, 7)] {
            for (a, b) in (0..4).flat_map(|a| (0..4).map(move |b| (a, b))) {
                let (x, y) = cam.sample_position(i, j, a, b);
                let (fx, fy) = ((x - i as f32) * 4.0, (y - j as f32) * 4.0);
                assert!(fx >= a as f32 && fx < a as f32 + 1.0 && fy >= b as f32 && fy < b as f32 + 1.0, "{x} {y}");
                distinct.insert(((fx.fract() * 1e4) as u32, (fy.fract() * 1e4) as u32));
            }
        }
        assert!(distinct.len() > 40, "jitter varies between samples");
    }
}
