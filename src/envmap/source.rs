//! Where the frames of a video environment map come from: numbered files, one static map,
//! a rotating map, the procedural sun-and-sky, or a constant.

use super::io::decode_env;
use super::sky::{render_sky, SkyParams};
use super::{dir_to_uv, texel_center_dir, texel_of, EnvMap};
use crate::scene::{Assets, EnvironmentConfig, InputConfig, InvalidTexels};
use crate::{Error, Result};
use glam::{Mat3, Vec3};
use rayon::prelude::*;

/// The file name of frame number `n` in a `#`-pattern: the first run of `#` becomes `n`
/// zero-padded to the run's length (`sky_####.exr`, 7 → `sky_0007.exr`).
pub fn pattern_path(pattern: &str, n: u32) -> String {
    let start = pattern.find('#').unwrap_or(pattern.len());
    let len = pattern[start..].chars().take_while(|&c| c == '#').count();
    format!("{}{:0width$}{}", &pattern[..start], n, &pattern[start + len..], width = len)
}

/// Sky parameters of frame `t` of `frames`: the sun's (azimuth, elevation) keys are spread
/// evenly over the sequence and interpolated linearly between.
pub fn sky_params(cfg: &EnvironmentConfig, t: u32) -> Option<SkyParams> {
    let EnvironmentConfig::SunSky { frames, sun_path, turbidity, sun_diameter, sun_to_sky, scale, ground_albedo, .. } = cfg else {
        return None;
    };
    let s = if *frames > 1 { t as f32 / (*frames - 1) as f32 * (sun_path.len() - 1) as f32 } else { 0.0 };
    let k = (s.floor() as usize).min(sun_path.len() - 1);
    let (a, b) = (sun_path[k], sun_path[(k + 1).min(sun_path.len() - 1)]);
    let f = s - k as f32;
    Some(SkyParams {
        turbidity: *turbidity,
        sun_azimuth: a.0 + (b.0 - a.0) * f,
        sun_elevation: a.1 + (b.1 - a.1) * f,
        sun_diameter: *sun_diameter,
        sun_to_sky: *sun_to_sky,
        scale: *scale,
        ground_albedo: *ground_albedo,
    })
}

/// A loaded frame and how many of its texels the `Zero` policy replaced.
pub type Loaded = (EnvMap, u64);

/// Load frame `t` of the VEM, carrying the source's interpolation. Files are checked for
/// negative, NaN and infinite texels under `input`'s policy, and refused past
/// `input.max_texels`.
pub fn load_frame(cfg: &EnvironmentConfig, input: &InputConfig, assets: &Assets, t: u32) -> Result<Loaded> {
    let (mut map, changed) = load_source(cfg, input, assets, t)?;
    map.interpolation = cfg.interpolation();
    Ok((map, changed))
}

fn load_source(cfg: &EnvironmentConfig, input: &InputConfig, assets: &Assets, t: u32) -> Result<Loaded> {
    match cfg {
        EnvironmentConfig::Sequence { pattern, start, .. } => read_checked(assets, &pattern_path(pattern, start + t), input),
        EnvironmentConfig::Static { path, .. } => read_checked(assets, path, input),
        EnvironmentConfig::Rotating { path, frames, turns, .. } => {
            let (map, changed) = read_checked(assets, path, input)?;
            let angle = turns * std::f32::consts::TAU * t as f32 / *frames as f32;
            Ok((rotate_y(&map, angle), changed))
        }
        EnvironmentConfig::SunSky { width, height, .. } => {
            let p = sky_params(cfg, t).expect("SunSky has sky params");
            let (w, h) = (*width as usize, *height as usize);
            let map = EnvMap::new(w, h, render_sky(&p, w, h));
            if let Some(k) = map.first_invalid() {
                // Only reachable when sun_to_sky · scale overflows f32 once splatted into a texel.
                return Err(Error::image(
                    assets.display_path("environment"),
                    format!("SunSky frame {t}: texel ({}, {}) is {}; lower `sun_to_sky` or `scale`", k % w, k / w, map.texels[k]),
                ));
            }
            Ok((map, 0))
        }
        EnvironmentConfig::Constant { radiance, width, height, .. } => {
            Ok((EnvMap::constant(*width as usize, *height as usize, Vec3::from(*radiance)), 0))
        }
    }
}

/// Load the frames `range` (in parallel; the result is in frame order). All frames must
/// have the size of the first.
pub fn load_frames(cfg: &EnvironmentConfig, input: &InputConfig, assets: &Assets, range: std::ops::Range<u32>) -> Result<Vec<Loaded>> {
    let first = range.start;
    let loaded: Vec<Loaded> = range.into_par_iter().map(|t| load_frame(cfg, input, assets, t)).collect::<Result<_>>()?;
    let frames: Vec<&EnvMap> = loaded.iter().map(|l| &l.0).collect();
    if let Some((k, f)) = frames.iter().enumerate().find(|(_, f)| (f.width, f.height) != (frames[0].width, frames[0].height)) {
        let t = first as usize + k;
        let name = match cfg {
            EnvironmentConfig::Sequence { pattern, start, .. } => assets.display_path(&pattern_path(pattern, start + t as u32)),
            _ => assets.display_path("environment"),
        };
        return Err(Error::image(
            name,
            format!("frame {t} is {}×{} but frame {first} is {}×{}", f.width, f.height, frames[0].width, frames[0].height),
        ));
    }
    Ok(loaded)
}

fn read_checked(assets: &Assets, rel: &str, input: &InputConfig) -> Result<Loaded> {
    let shown = assets.display_path(rel);
    let mut map = decode_env(&shown, &assets.read(rel)?, input.max_texels)?;
    let Some(k) = map.first_invalid() else { return Ok((map, 0)) };
    match input.invalid_texels {
        InvalidTexels::Error => {
            let c = map.texels[k];
            Err(Error::image(
                shown,
                format!(
                    "texel ({}, {}) is {c} (negative, NaN or infinite); environment maps must hold finite radiance ≥ 0 \
                     (set `input: (invalid_texels: Zero)` in the scene to replace such texels by 0)",
                    k % map.width,
                    k / map.width
                ),
            ))
        }
        InvalidTexels::Zero => {
            let mut changed = 0;
            for c in &mut map.texels {
                if !(c.is_finite() && c.min_element() >= 0.0) {
                    *c = Vec3::ZERO;
                    changed += 1;
                }
            }
            Ok((map, changed))
        }
    }
}

/// The map turned by `angle` radians about +Y: texel centres look up the source along the
/// inversely rotated direction (nearest texel).
pub fn rotate_y(map: &EnvMap, angle: f32) -> EnvMap {
    let inv = Mat3::from_rotation_y(-angle);
    let (w, h) = (map.width, map.height);
    let texels = (0..w * h)
        .map(|k| {
            let d = inv * texel_center_dir(k % w, k / w, w, h);
            let (i, j) = texel_of(dir_to_uv(d), w, h);
            map.texel(i, j)
        })
        .collect();
    EnvMap { width: w, height: h, texels, interpolation: map.interpolation }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_pads_the_hash_run() {
        assert_eq!(pattern_path("vem/sky_####.exr", 7), "vem/sky_0007.exr");
        assert_eq!(pattern_path("f#.hdr", 12), "f12.hdr");
    }

    #[test]
    fn full_turn_is_identity_and_quarter_turn_shifts_columns() {
        let w = 8;
        let map = EnvMap::new(w, 4, (0..32).map(|k| Vec3::splat(k as f32)).collect());
        assert_eq!(rotate_y(&map, std::f32::consts::TAU), map);
        let q = rotate_y(&map, std::f32::consts::FRAC_PI_2);
        // A quarter turn about +Y moves every texel by W/4 columns, rows unchanged.
        for j in 0..4 {
            let row: Vec<f32> = (0..w).map(|i| q.texel(i, j).x).collect();
            let src: Vec<f32> = (0..w).map(|i| map.texel(i, j).x).collect();
            assert!((0..w).any(|s| (0..w).all(|i| row[i] == src[(i + s) % w])), "row {j} is not a column shift");
        }
    }
}
