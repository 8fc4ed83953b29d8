//! Where the frames of a video environment map come from: numbered files, one static map,
//! a rotating map, the procedural sun-and-sky (with a time-keyed sun gain), or a constant;
//! any of them with lamps switched on and off by frame.

use super::io::decode_env;
use super::rotate::shift_columns;
use super::sky::{direction_deg, render_sky, splat_disc, Disc, SkyParams};
use super::{EnvMap, Interpolation};
use crate::color::luminance_f64;
use crate::scene::{Assets, EnvironmentConfig, InputConfig, InvalidTexels};
use crate::{Error, Result};
use glam::Vec3;

/// The file name of frame number `n` in a `#`-pattern: the first run of `#` becomes `n`
/// zero-padded to the run's length (`sky_####.exr`, 7 → `sky_0007.exr`); a pattern without
/// `#` names the same file for every `n`.
pub fn pattern_path(pattern: &str, n: u32) -> String {
    let Some(start) = pattern.find('#') else {
        return pattern.to_string(); // one file for every frame
    };
    let len = pattern[start..].chars().take_while(|&c| c == '#').count();
    format!("{}{:0width$}{}", &pattern[..start], n, &pattern[start + len..], width = len)
}

/// Sky parameters of frame `t` of `frames`: the sun's (azimuth, elevation) keys are spread
/// evenly over the sequence and interpolated linearly between.
pub fn sky_params(cfg: &EnvironmentConfig, t: u32) -> Option<SkyParams> {
    let EnvironmentConfig::SunSky { frames, sun_path, turbidity, sun_diameter, sun_to_sky, scale, ground_albedo, sun_gain, .. } = cfg
    else {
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
        // The disc's luminance is `sun_to_sky × scale`: the gain scales the sun alone.
        sun_to_sky: *sun_to_sky * keyed_gain(sun_gain, t),
        scale: *scale,
        ground_albedo: *ground_albedo,
    })
}

/// The gain of frame `t` under `keys` (`(frame, gain)`, frames ascending): linear between
/// keys, held constant before the first and after the last; 1 without keys.
pub fn keyed_gain(keys: &[(u32, f32)], t: u32) -> f32 {
    let (Some(first), Some(last)) = (keys.first(), keys.last()) else { return 1.0 };
    if t <= first.0 {
        return first.1;
    }
    if t >= last.0 {
        return last.1;
    }
    let k = keys.partition_point(|&(f, _)| f <= t) - 1;
    let ((f0, g0), (f1, g1)) = (keys[k], keys[k + 1]);
    let s = (t - f0) as f32 / (f1 - f0) as f32;
    g0 + (g1 - g0) * s
}

/// Add the lamps of `cfg` that are on in frame `t` into `map` (world directions: after the
/// turn), each splatted with its exact power.
pub fn add_lamps(cfg: &EnvironmentConfig, t: u32, map: &mut EnvMap) {
    for lamp in cfg.lamps().iter().filter(|l| l.is_on(t)) {
        let disc = Disc {
            center: direction_deg(lamp.azimuth, lamp.elevation),
            diameter_deg: lamp.diameter,
            color: Vec3::from(lamp.radiance).as_dvec3(),
            radiance: 1.0,
        };
        // The splat keeps the disc's power under texel-constant lookup; a bilinear map
        // spreads each texel over its neighbours with other weights (most unevenly beside
        // the poles), so there the lamp's texels are rescaled to keep its power.
        let mut lamp = vec![Vec3::ZERO; map.texels.len()];
        splat_disc(&disc, false, map.width, map.height, &mut lamp);
        if map.interpolation == Interpolation::Bilinear {
            let nearest = luminance_f64(EnvMap::new(map.width, map.height, lamp.clone()).power().as_vec3());
            let bilinear = luminance_f64(
                EnvMap::new(map.width, map.height, lamp.clone()).with_interpolation(Interpolation::Bilinear).power().as_vec3(),
            );
            if bilinear > 0.0 {
                let scale = (nearest / bilinear) as f32;
                lamp.iter_mut().for_each(|c| *c *= scale);
            }
        }
        for (t, l) in map.texels.iter_mut().zip(lamp) {
            *t += l;
        }
    }
}

/// A loaded frame and how many of its texels the `Zero` policy replaced.
pub type Loaded = (EnvMap, u64);

/// Load frame `t` of the VEM, turned by its [`frame_shift`] and carrying the source's
/// interpolation. Files are checked for negative, NaN and infinite texels under `input`'s
/// policy, and refused past `input.max_texels`.
pub fn load_frame(cfg: &EnvironmentConfig, input: &InputConfig, assets: &Assets, t: u32) -> Result<Loaded> {
    let (map, changed) = load_unturned(cfg, input, assets, t)?;
    Ok((finish_frame(cfg, assets, t, map)?, changed))
}

/// Frame `t` made of its source's unturned map: the source's interpolation, its turn, its
/// lamps (the part of [`load_frame`] after reading).
pub(crate) fn finish_frame(cfg: &EnvironmentConfig, assets: &Assets, t: u32, mut map: EnvMap) -> Result<EnvMap> {
    map.interpolation = cfg.interpolation();
    let shift = frame_shift(cfg, t, map.width);
    // No resample at all without a turn: the texels stay bit-identical.
    if shift != 0.0 {
        map = shift_columns(&map, shift);
    }
    add_lamps(cfg, t, &mut map);
    // Only sources with lamps pay for the scan (the others were checked as they were made).
    if let Some(k) = if cfg.lamps().is_empty() { None } else { map.first_invalid() } {
        // Only reachable when a lamp's radiance overflows f32 once splatted into a texel.
        return Err(Error::image(
            assets.display_path("environment"),
            format!(
                "frame {t}: texel ({}, {}) is {} with the lamps added; lower their `radiance`",
                k % map.width,
                k / map.width,
                map.texels[k]
            ),
        ));
    }
    Ok(map)
}

/// The turn of frame `t` about +Y as a shift in texel columns of a map `width` wide (see
/// [`super::rotate`]): `rotation_y · W / 360`, plus `turns · t · W / frames` for `Rotating`.
/// Products of whole numbers first, one division last, so whole-texel steps come out whole.
pub fn frame_shift(cfg: &EnvironmentConfig, t: u32, width: usize) -> f64 {
    let w = width as f64;
    let fixed = cfg.rotation_y() as f64 * w / 360.0;
    match cfg {
        EnvironmentConfig::Rotating { frames, turns, .. } => *turns as f64 * t as f64 * w / *frames as f64 + fixed,
        _ => fixed,
    }
}

/// Frame `t` as the source makes it, before any turn.
pub(crate) fn load_unturned(cfg: &EnvironmentConfig, input: &InputConfig, assets: &Assets, t: u32) -> Result<Loaded> {
    match cfg {
        EnvironmentConfig::Sequence { pattern, start, .. } => read_checked(assets, &pattern_path(pattern, start + t), input),
        EnvironmentConfig::Static { path, .. } | EnvironmentConfig::Rotating { path, .. } => read_checked(assets, path, input),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_number_their_first_hash_run_and_plain_names_stay() {
        assert_eq!(pattern_path("sky_####.exr", 7), "sky_0007.exr");
        assert_eq!(pattern_path("a#b##.exr", 12), "a12b##.exr");
        assert_eq!(pattern_path("ref.exr", 0), "ref.exr");
        assert_eq!(pattern_path("ref.exr", 3), "ref.exr");
    }

    #[test]
    fn pattern_pads_the_hash_run() {
        assert_eq!(pattern_path("vem/sky_####.exr", 7), "vem/sky_0007.exr");
        assert_eq!(pattern_path("f#.hdr", 12), "f12.hdr");
    }

    #[test]
    fn rotating_shifts_are_whole_for_whole_texel_steps() {
        let rot = |turns: f32, frames: u32, rotation_y: f32| EnvironmentConfig::Rotating {
            path: String::new(),
            frames,
            turns,
            interpolation: Default::default(),
            rotation_y,
            lamps: Vec::new(),
        };
        // 1/3 of a turn of a 48-wide map is 16 texels exactly (not 1/3 · 48 = 15.999…).
        assert_eq!(frame_shift(&rot(1.0, 3, 0.0), 1, 48), 16.0);
        assert_eq!(frame_shift(&rot(0.5, 4, 90.0), 3, 64), 24.0 + 16.0);
        assert_eq!(frame_shift(&rot(1.0, 8, 0.0), 0, 64), 0.0);
        let stat =
            EnvironmentConfig::Static { path: String::new(), interpolation: Default::default(), rotation_y: -45.0, lamps: Vec::new() };
        assert_eq!(frame_shift(&stat, 7, 16), -2.0);
    }

    /// Parse an environment source as a scene file writes it.
    fn env(text: &str) -> EnvironmentConfig {
        crate::scene::parse_ron(text).unwrap_or_else(|e| panic!("{text}: {e}"))
    }

    fn load(cfg: &EnvironmentConfig, assets: &Assets, t: u32) -> EnvMap {
        load_frame(cfg, &InputConfig::default(), assets, t).unwrap_or_else(|e| panic!("{e}")).0
    }

    #[test]
    fn every_source_takes_its_interpolation_and_static_turn() {
        let dir = std::env::temp_dir().join(format!("dibl-source-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (w, h) = (16, 4);
        let texels: Vec<Vec3> = (0..w * h).map(|k| Vec3::new(k as f32, 1.0 + (k % w) as f32, 0.5)).collect();
        for name in ["m.exr", "f_0.exr"] {
            crate::envmap::io::write_exr(&dir.join(name), w, h, &texels).unwrap();
        }
        let assets = Assets::Dir(dir.clone());
        let sky = "width: 32, height: 16, frames: 2, sun_path: [(30.0, 40.0)]";
        for source in [
            r#"Sequence(pattern: "f_#.exr", start: 0, end: 0"#.to_string(),
            r#"Static(path: "m.exr""#.to_string(),
            r#"Rotating(path: "m.exr", frames: 4, turns: 0.0"#.to_string(),
            format!("SunSky({sky}"),
            "Constant(radiance: (0.5, 1.0, 2.0), width: 8, height: 4".to_string(),
        ] {
            let plain = load(&env(&format!("{source})")), &assets, 0);
            assert_eq!(plain.interpolation, crate::envmap::Interpolation::Nearest);
            let cfg = env(&format!("{source}, interpolation: Bilinear, rotation_y: 67.5)"));
            let turned = load(&cfg, &assets, 0);
            assert_eq!(turned.interpolation, crate::envmap::Interpolation::Bilinear, "{source}");
            // The same row-interpolated turn as `rotate_y_degrees`, for every source.
            let want = crate::envmap::rotate::rotate_y_degrees(&plain, 67.5);
            assert_eq!(turned.texels, want.texels, "{source}");
            assert_ne!(cfg.rotation_y(), 0.0);
            // rotation_y = 0 leaves the texels as loaded, bit for bit.
            let zero = load(&env(&format!("{source}, rotation_y: 0.0)")), &assets, 0);
            assert_eq!(zero.texels, plain.texels, "{source}");
        }
        // Rotating adds the static turn to its own: frame 1 of 4 at one turn is 90°, + 22.5°
        // = 5 texels of 16, copied exactly.
        let cfg = env(r#"Rotating(path: "m.exr", frames: 4, turns: 1.0, rotation_y: 22.5)"#);
        let f1 = load(&cfg, &assets, 1);
        for k in 0..w * h {
            assert_eq!(f1.texels[k].to_array().map(f32::to_bits), texels[(k / w) * w + (k % w + 5) % w].to_array().map(f32::to_bits));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_turned_sky_shows_its_sun_at_the_turned_direction() {
        // rotation_y = a: what the sky shows along d0 is seen along R_y(a)·d0 (right-handed).
        let sky = "width: 64, height: 32, frames: 1, sun_path: [(30.0, 40.0)], sun_diameter: 3.0";
        let brightest = |m: &EnvMap| {
            let k = (0..m.texels.len()).max_by(|&a, &b| m.texels[a].x.total_cmp(&m.texels[b].x)).unwrap();
            crate::envmap::texel_center_dir(k % m.width, k / m.width, m.width, m.height)
        };
        let cfg = env(&format!("SunSky({sky})"));
        let sun = crate::envmap::sky::sun_direction(&sky_params(&cfg, 0).unwrap());
        let plain = load(&cfg, &Assets::Embedded, 0);
        assert!(brightest(&plain).angle_between(sun) < 0.1);
        for a in [90.0f32, -33.75, 180.0] {
            let turned = load(&env(&format!("SunSky({sky}, rotation_y: {a})")), &Assets::Embedded, 0);
            let want = glam::Mat3::from_rotation_y(a.to_radians()) * sun;
            assert!(brightest(&turned).angle_between(want) < 0.1, "{a}°: sun at {} not {want}", brightest(&turned));
        }
    }
}
