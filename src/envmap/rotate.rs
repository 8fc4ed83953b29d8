//! Turning a lat-long map about +Y. A rotation about the polar axis maps every row to itself
//! and shifts it in u, so it is resampled along rows only: linear interpolation between the
//! two texels either side, with texel centres at `u = (i + ½)/W` (the bilinear placement).
//!
//! Sense: the map turned by angle `a` (right-handed about +Y, Mitsuba's `rotate([0, 1, 0],
//! a)` as the emitter's to-world transform) shows along world direction `d` what the
//! original shows along `R_y(−a)·d`, so what sat at `d₀` is seen at `R_y(a)·d₀`, with
//! `R_y(a)·(x, y, z) = (x cos a + z sin a, y, −x sin a + z cos a)`. As `R_y(a)` lowers φ by
//! `a`, texel column `i` of the turned map is the original at column position
//! `i + a·W/2π`.

use super::bilinear::lerp;
use super::EnvMap;

/// Shifts within this many texels of a whole number are taken as whole: the parameters are
/// f32 (`turns: 0.1` is 0.100000001…), and a whole-texel shift copies texels bit for bit.
pub const WHOLE_TEXEL_TOLERANCE: f64 = 1e-6;

/// Column `i` of the result is the source row interpolated at column position `i + shift`
/// (texel units, any sign, wrapped), linearly between the two nearest texel centres. A whole
/// number of texels copies texels exactly; a shift of 0 (mod W) returns the map unchanged.
pub fn shift_columns(map: &EnvMap, shift: f64) -> EnvMap {
    let w = map.width;
    // f64 `%` is exact; `rem_euclid`'s `+ W` for a tiny negative remainder may round to W.
    let s = shift.rem_euclid(w as f64);
    let mut whole = s.floor();
    let mut frac = s - whole;
    if frac < WHOLE_TEXEL_TOLERANCE {
        frac = 0.0;
    } else if frac > 1.0 - WHOLE_TEXEL_TOLERANCE {
        whole += 1.0;
        frac = 0.0;
    }
    let k = (whole as usize) % w;
    if k == 0 && frac == 0.0 {
        return map.clone();
    }
    let texels = map
        .texels
        .chunks_exact(w)
        .flat_map(|row| {
            (0..w).map(move |i| {
                let a = row[(i + k) % w];
                if frac == 0.0 {
                    a
                } else {
                    lerp(a.as_dvec3(), row[(i + k + 1) % w].as_dvec3(), frac).as_vec3()
                }
            })
        })
        .collect();
    EnvMap { width: w, height: map.height, texels, interpolation: map.interpolation }
}

/// The map turned by `degrees` about +Y (the sense in the module doc), resampled along rows.
pub fn rotate_y_degrees(map: &EnvMap, degrees: f64) -> EnvMap {
    shift_columns(map, degrees / 360.0 * map.width as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envmap::{dir_to_uv, texel_center_dir, texel_of, Interpolation};
    use glam::{Mat3, Vec3};

    fn ramp(w: usize, h: usize) -> EnvMap {
        EnvMap::new(w, h, (0..w * h).map(|k| Vec3::new(k as f32, (k * k) as f32 * 0.1, 1.0 / (k + 1) as f32)).collect())
    }

    #[test]
    fn whole_texel_shifts_copy_texels_bit_for_bit() {
        let map = ramp(8, 3);
        for (shift, k) in [(0.0, 0), (8.0, 0), (-8.0, 0), (3.0, 3), (-1.0, 7), (11.0, 3), (3.0 + 1e-9, 3), (5.0 - 1e-9, 5)] {
            let out = shift_columns(&map, shift);
            for j in 0..3 {
                for i in 0..8 {
                    assert_eq!(
                        out.texel(i, j).to_array().map(f32::to_bits),
                        map.texel((i + k) % 8, j).to_array().map(f32::to_bits),
                        "shift {shift}"
                    );
                }
            }
        }
        // A full turn given as f32 radians (2π rounds up) is still the identity.
        assert_eq!(rotate_y_degrees(&map, (std::f32::consts::TAU as f64).to_degrees()), map);
        let bilinear = map.clone().with_interpolation(Interpolation::Bilinear);
        assert_eq!(shift_columns(&bilinear, 2.0).interpolation, Interpolation::Bilinear);
    }

    #[test]
    fn fractional_shifts_interpolate_along_rows_only() {
        let map = ramp(8, 3);
        let out = shift_columns(&map, 2.25);
        for j in 0..3 {
            for i in 0..8 {
                let want = 0.75 * map.texel((i + 2) % 8, j).as_dvec3() + 0.25 * map.texel((i + 3) % 8, j).as_dvec3();
                assert!((out.texel(i, j).as_dvec3() - want).abs().max_element() < 1e-4 * want.max_element().max(1.0));
            }
        }
        // Power is kept: a shift of a periodic linear interpolant keeps every row's mean.
        let sum = |m: &EnvMap| m.texels.iter().map(|c| c.as_dvec3()).sum::<glam::DVec3>();
        assert!((sum(&out) - sum(&map)).abs().max_element() < 1e-3);
        // A constant map stays constant, exactly.
        let c = EnvMap::constant(7, 2, Vec3::splat(0.3));
        assert_eq!(shift_columns(&c, 1.37), c);
    }

    #[test]
    fn rotation_sense_is_right_handed_about_plus_y() {
        // One bright texel at d₀; after rotation_y = a it is seen at R_y(a)·d₀, with R_y(a)
        // x' = x cos a + z sin a, z' = −x sin a + z cos a (glam's `from_rotation_y`).
        let (w, h) = (16, 8);
        for (i0, j0) in [(1, 3), (6, 5), (15, 2)] {
            let mut map = EnvMap::constant(w, h, Vec3::ZERO);
            map.texels[j0 * w + i0] = Vec3::ONE;
            let d0 = texel_center_dir(i0, j0, w, h);
            for degrees in [90.0f64, -45.0, 22.5, 180.0, 270.0] {
                let out = rotate_y_degrees(&map, degrees);
                let k = out.texels.iter().position(|c| c.x == 1.0).expect("the bright texel moved by whole texels");
                let a = degrees.to_radians() as f32;
                let want = Vec3::new(d0.x * a.cos() + d0.z * a.sin(), d0.y, -d0.x * a.sin() + d0.z * a.cos());
                assert!((Mat3::from_rotation_y(a) * d0 - want).length() < 1e-6);
                assert_eq!((k % w, k / w), texel_of(dir_to_uv(want), w, h), "{degrees}°: texel {i0}, {j0}");
                // And the lookup along R_y(a)·d₀ sees it.
                assert_eq!(out.lookup(want), Vec3::ONE);
            }
        }
    }
}
