//! The pinhole camera: image x grows to the viewer's right, y downward, pixel
//! centres at +0.5, vertical field of view in degrees.

use crate::scene::CameraConfig;
use glam::Vec3;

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
}

impl Camera {
    /// Build from a validated camera config.
    pub fn new(c: &CameraConfig) -> Camera {
        let eye = Vec3::from(c.eye);
        let forward = (Vec3::from(c.target) - eye).normalize();
        let right = forward.cross(Vec3::from(c.up)).normalize();
        let up = right.cross(forward);
        Camera { eye, forward, right, up, tan_half_fov: (c.fov_y.to_radians() * 0.5).tan(), width: c.width, height: c.height }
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
        let cam =
            Camera::new(&CameraConfig { eye: [0.0; 3], target: [0.0, 0.0, -1.0], up: [0.0, 1.0, 0.0], fov_y: 90.0, width: 4, height: 2 });
        assert!(cam.ray_dir(3.5, 1.0).x > 0.0);
        assert!(cam.ray_dir(2.0, 0.5).y > 0.0, "row 0 is the top");
        assert!((cam.ray_dir(2.0, 1.0) - Vec3::NEG_Z).length() < 1e-6);
    }
}
