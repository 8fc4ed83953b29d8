//! Colour: luminance, exposure, tone mapping and sRGB encoding for previews.

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Rec. 709 / sRGB luminance weights of linear R, G, B: the one definition of luminance
/// (metrics, sampling pdfs, the clustering metric, figures).
pub const LUMINANCE_WEIGHTS: [f64; 3] = [0.2126, 0.7152, 0.0722];

/// Rec. 709 / sRGB luminance of linear RGB ([`LUMINANCE_WEIGHTS`]), in f32.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    let w = LUMINANCE_WEIGHTS.map(|x| x as f32);
    w[0] * c.x + w[1] * c.y + w[2] * c.z
}

/// Rec. 709 / sRGB luminance of linear RGB ([`LUMINANCE_WEIGHTS`]), in f64: texels near
/// `f32::MAX` would overflow an f32 sum.
#[inline]
pub fn luminance_f64(c: Vec3) -> f64 {
    let w = LUMINANCE_WEIGHTS;
    w[0] * c.x as f64 + w[1] * c.y as f64 + w[2] * c.z as f64
}

/// The curve that maps exposed linear radiance to display [0, 1] for previews.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ToneMap {
    /// Clamp to [0, 1]: what the linear image holds, cut at white.
    Clamp,
    /// Reinhard's `x / (1 + x)` per channel.
    Reinhard,
    /// Narkowicz's fit of the ACES filmic curve, per channel.
    Aces,
}

impl ToneMap {
    /// Map one exposed linear channel value to [0, 1]. NaN maps to 0; +Inf to 1.
    #[inline]
    pub fn apply(self, x: f32) -> f32 {
        let x = if x.is_nan() { 0.0 } else { x.max(0.0) };
        let y = match self {
            ToneMap::Clamp => x,
            ToneMap::Reinhard => {
                if x.is_infinite() {
                    1.0
                } else {
                    x / (1.0 + x)
                }
            }
            ToneMap::Aces => {
                if x > 1e4 {
                    1.0 // the rational curve tends to 2.51/2.43 > 1 and overflows for huge x
                } else {
                    (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)
                }
            }
        };
        y.clamp(0.0, 1.0)
    }
}

/// sRGB transfer function (IEC 61966-2-1) of a [0, 1] value.
#[inline]
pub fn srgb_encode(x: f32) -> f32 {
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// Display-referred RGB in [0, 1]: linear × 2^exposure, tone-mapped, not yet sRGB-encoded.
#[inline]
pub fn display(c: Vec3, exposure: f32, tone_map: ToneMap) -> Vec3 {
    let k = exposure.exp2();
    Vec3::new(tone_map.apply(c.x * k), tone_map.apply(c.y * k), tone_map.apply(c.z * k))
}

/// 8-bit sRGB of linear RGB after exposure (stops) and tone map.
#[inline]
pub fn to_srgb8(c: Vec3, exposure: f32, tone_map: ToneMap) -> [u8; 3] {
    let d = display(c, exposure, tone_map);
    [d.x, d.y, d.z].map(|v| (srgb_encode(v) * 255.0 + 0.5).clamp(0.0, 255.0) as u8)
}

/// A linear RGB image as 8-bit sRGB bytes (R, G, B per pixel, row-major) after exposure
/// (stops) and tone map: what `write_frame` saves as PNG and `view` serves, so both show the
/// same pixels.
pub fn srgb8_image(pixels: &[Vec3], exposure: f32, tone_map: ToneMap) -> Vec<u8> {
    pixels.iter().flat_map(|&c| to_srgb8(c, exposure, tone_map)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tone_maps_stay_in_unit_range_for_extremes() {
        for tm in [ToneMap::Clamp, ToneMap::Reinhard, ToneMap::Aces] {
            for x in [0.0, 1e-30, 0.5, 1.0, 1e3, 1e30, f32::MAX, f32::INFINITY, f32::NAN, -1.0] {
                let y = tm.apply(x);
                assert!((0.0..=1.0).contains(&y), "{tm:?}({x}) = {y}");
            }
        }
        assert_eq!(ToneMap::Aces.apply(f32::INFINITY), 1.0);
    }

    #[test]
    fn srgb_endpoints() {
        assert_eq!(to_srgb8(Vec3::ZERO, 0.0, ToneMap::Clamp), [0, 0, 0]);
        assert_eq!(to_srgb8(Vec3::ONE, 0.0, ToneMap::Clamp), [255, 255, 255]);
        assert_eq!(to_srgb8(Vec3::splat(0.25), 2.0, ToneMap::Clamp), [255, 255, 255]);
    }
}
