//! Range checks of a parsed scene. Each failure names the dotted field path and the rule.

use super::file::*;
use super::motion::{self, CameraMotion, MeshMotion};

/// A failed check: `(field path, message)`.
pub type Invalid = (String, String);

/// Largest image or map side accepted, pixels.
pub const MAX_SIDE: u32 = 1 << 15;

fn fail<T>(field: impl Into<String>, message: impl Into<String>) -> Result<T, Invalid> {
    Err((field.into(), message.into()))
}

/// Check `x` is finite.
pub fn finite(field: &str, x: f32) -> Result<(), Invalid> {
    if x.is_finite() {
        Ok(())
    } else {
        fail(field, format!("must be finite, got {x}"))
    }
}

/// Check `x > 0` and finite.
pub fn positive(field: &str, x: f32) -> Result<(), Invalid> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        fail(field, format!("must be a finite number > 0, got {x}"))
    }
}

/// Check `x ≥ 0` and finite.
pub fn non_negative(field: &str, x: f32) -> Result<(), Invalid> {
    if x.is_finite() && x >= 0.0 {
        Ok(())
    } else {
        fail(field, format!("must be a finite number ≥ 0, got {x}"))
    }
}

/// Check every component is finite.
pub fn finite3(field: &str, v: V3) -> Result<(), Invalid> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        fail(field, format!("must be finite, got {v:?}"))
    }
}

/// Check a non-zero finite vector.
pub fn direction(field: &str, v: V3) -> Result<(), Invalid> {
    finite3(field, v)?;
    if glam::Vec3::from(v).length_squared() > 0.0 {
        Ok(())
    } else {
        fail(field, "must be a non-zero vector")
    }
}

/// Check an albedo in [0, 1]³.
pub fn albedo(field: &str, v: V3) -> Result<(), Invalid> {
    if v.iter().all(|x| (0.0..=1.0).contains(x)) {
        Ok(())
    } else {
        fail(field, format!("albedo components must be in [0, 1], got {v:?}"))
    }
}

/// Check an integer count in `[lo, hi]`.
pub fn count(field: &str, n: u64, lo: u64, hi: u64) -> Result<(), Invalid> {
    if (lo..=hi).contains(&n) {
        Ok(())
    } else {
        fail(field, format!("must be in [{lo}, {hi}], got {n}"))
    }
}

/// Validate a whole scene file.
pub fn validate(f: &SceneFile) -> Result<(), Invalid> {
    name("name", &f.name)?;
    camera(&f.camera)?;
    for (k, g) in f.geometry.iter().enumerate() {
        geometry(&format!("geometry[{k}]"), g)?;
    }
    environment(&f.environment)?;
    let frames = f.environment.frame_count() as u64;
    // Motion keys are checked against the VEM's frames, at every frame.
    if let Some(m) = &f.camera.motion {
        camera_motion("camera.motion", &f.camera, m, frames as u32)?;
    }
    for (k, g) in f.geometry.iter().enumerate() {
        if let Some(m) = g.motion() {
            mesh_motion(&format!("geometry[{k}].motion"), m, frames as u32)?;
        }
    }
    finite("output.exposure", f.output.exposure)?;
    if f.output.exposure.abs() > 64.0 {
        return fail("output.exposure", format!("must be within ±64 stops, got {}", f.output.exposure));
    }
    count("input.max_texels", f.input.max_texels, 1, 1 << 34)?;
    count("output.gif_delay_ms", f.output.gif_delay_ms as u64, 1, 60_000)?;
    schedule("schedule", &f.schedule, frames)?;
    let mut names = std::collections::BTreeSet::new();
    for (k, v) in f.variants.iter().enumerate() {
        let field = format!("variants[{k}]");
        name(&format!("{field}.name"), &v.name)?;
        if v.name == "default" || !names.insert(v.name.as_str()) {
            return fail(format!("{field}.name"), format!("`{}` must be unique and not `default`", v.name));
        }
        schedule(&format!("{field}.schedule"), &v.schedule, frames)?;
    }
    Ok(())
}

/// A name that is also a folder name: `[A-Za-z0-9._@-]+`, not `.` or `..`.
fn name(field: &str, n: &str) -> Result<(), Invalid> {
    let ok = !n.is_empty() && n != "." && n != ".." && n.chars().all(|c| c.is_ascii_alphanumeric() || "._@-".contains(c));
    if ok {
        Ok(())
    } else {
        fail(field, format!("`{n}` must be letters, digits and `._@-` only (it names an output folder), not `.` or `..`"))
    }
}

fn camera(c: &CameraConfig) -> Result<(), Invalid> {
    finite3("camera.eye", c.eye)?;
    finite3("camera.target", c.target)?;
    direction("camera.up", c.up)?;
    let fwd = glam::Vec3::from(c.target) - glam::Vec3::from(c.eye);
    if fwd.length_squared() == 0.0 || !fwd.length_squared().is_finite() {
        return fail("camera.target", "must differ from camera.eye, by a finite distance");
    }
    if fwd.normalize().cross(glam::Vec3::from(c.up).normalize()).length() < 1e-6 {
        return fail("camera.up", "must not be parallel to the view direction");
    }
    if !(c.fov_y > 0.0 && c.fov_y < 180.0) {
        return fail("camera.fov_y", format!("must be in (0, 180) degrees, got {}", c.fov_y));
    }
    count("camera.width", c.width as u64, 1, MAX_SIDE as u64)?;
    count("camera.height", c.height as u64, 1, MAX_SIDE as u64)?;
    count("camera.pixel_samples", c.pixel_samples as u64, 1, 1024)?;
    let s = c.pixel_samples.isqrt();
    if s * s != c.pixel_samples {
        return fail(
            "camera.pixel_samples",
            format!(
                "must be a square (1, 4, 9, 16, …: an s × s grid of strata), got {}; nearest: {} or {}",
                c.pixel_samples,
                s * s,
                (s + 1) * (s + 1)
            ),
        );
    }
    Ok(())
}

fn geometry(field: &str, g: &GeometryConfig) -> Result<(), Invalid> {
    match g {
        GeometryConfig::Obj { path, albedo: a, scale, translate, .. } => {
            if path.is_empty() {
                return fail(format!("{field}.path"), "must not be empty");
            }
            if let Some(a) = a {
                albedo(&format!("{field}.albedo"), a.0)?;
            }
            positive(&format!("{field}.scale"), *scale)?;
            finite3(&format!("{field}.translate"), *translate)
        }
        GeometryConfig::Plane { center, normal, size, albedo: a, .. } => {
            finite3(&format!("{field}.center"), *center)?;
            direction(&format!("{field}.normal"), *normal)?;
            positive(&format!("{field}.size"), *size)?;
            albedo(&format!("{field}.albedo"), *a)
        }
        GeometryConfig::Quad { corner, edge_u, edge_v, albedo: a, .. } => {
            finite3(&format!("{field}.corner"), *corner)?;
            direction(&format!("{field}.edge_u"), *edge_u)?;
            direction(&format!("{field}.edge_v"), *edge_v)?;
            albedo(&format!("{field}.albedo"), *a)
        }
        GeometryConfig::Sphere { center, radius, albedo: a, segments, .. } => {
            finite3(&format!("{field}.center"), *center)?;
            positive(&format!("{field}.radius"), *radius)?;
            count(&format!("{field}.segments"), *segments as u64, 3, 4096)?;
            albedo(&format!("{field}.albedo"), *a)
        }
        GeometryConfig::Box { min, max, albedo: a, .. } => {
            finite3(&format!("{field}.min"), *min)?;
            finite3(&format!("{field}.max"), *max)?;
            if (0..3).any(|k| min[k] >= max[k]) {
                return fail(format!("{field}.max"), format!("must exceed min in every axis: min {min:?}, max {max:?}"));
            }
            albedo(&format!("{field}.albedo"), *a)
        }
    }
}

fn environment(e: &EnvironmentConfig) -> Result<(), Invalid> {
    const F: &str = "environment";
    // Every source has it; a NaN or infinite turn would resample the map into NaN texels.
    finite(&format!("{F}.rotation_y"), e.rotation_y())?;
    // The source's own fields first: lamps and gain keys are checked against its frames.
    source(e)?;
    let frames = e.frame_count();
    for (k, lamp) in e.lamps().iter().enumerate() {
        self::lamp(&format!("{F}.lamps[{k}]"), lamp, frames)?;
    }
    if let EnvironmentConfig::SunSky { sun_gain, frames, .. } = e {
        gain_keys(&format!("{F}.sun_gain"), sun_gain, *frames)?;
    }
    Ok(())
}

fn source(e: &EnvironmentConfig) -> Result<(), Invalid> {
    const F: &str = "environment";
    match e {
        EnvironmentConfig::Sequence { pattern, start, end, .. } => {
            if !pattern.contains('#') {
                return fail(format!("{F}.pattern"), format!("`{pattern}` has no run of `#` for the frame number"));
            }
            if end < start {
                return fail(format!("{F}.end"), format!("frame range is reversed: start {start} > end {end}"));
            }
            count(&format!("{F}.end"), (end - start) as u64 + 1, 1, 1_000_000)
        }
        EnvironmentConfig::Static { path, .. } => {
            if path.is_empty() {
                return fail(format!("{F}.path"), "must not be empty");
            }
            Ok(())
        }
        EnvironmentConfig::Rotating { frames, turns, .. } => {
            count(&format!("{F}.frames"), *frames as u64, 1, 1_000_000)?;
            finite(&format!("{F}.turns"), *turns)
        }
        EnvironmentConfig::SunSky {
            width, height, frames, sun_path, turbidity, sun_diameter, sun_to_sky, scale, ground_albedo, ..
        } => {
            count(&format!("{F}.width"), *width as u64, 1, MAX_SIDE as u64)?;
            count(&format!("{F}.height"), *height as u64, 1, MAX_SIDE as u64)?;
            count(&format!("{F}.frames"), *frames as u64, 1, 1_000_000)?;
            if sun_path.is_empty() {
                return fail(format!("{F}.sun_path"), "needs at least one (azimuth, elevation) key");
            }
            for (k, (az, el)) in sun_path.iter().enumerate() {
                finite(&format!("{F}.sun_path[{k}].0"), *az)?;
                if !(-90.0..=90.0).contains(el) {
                    return fail(format!("{F}.sun_path[{k}].1"), format!("elevation must be in [-90, 90], got {el}"));
                }
            }
            if !(1.7..=10.0).contains(turbidity) {
                return fail(format!("{F}.turbidity"), format!("must be in [1.7, 10], got {turbidity}"));
            }
            positive(&format!("{F}.sun_diameter"), *sun_diameter)?;
            if *sun_diameter > 20.0 {
                return fail(format!("{F}.sun_diameter"), format!("must be ≤ 20 degrees, got {sun_diameter}"));
            }
            non_negative(&format!("{F}.sun_to_sky"), *sun_to_sky)?;
            positive(&format!("{F}.scale"), *scale)?;
            non_negative(&format!("{F}.ground_albedo"), *ground_albedo)
        }
        EnvironmentConfig::Constant { radiance, width, height, frames, .. } => {
            finite3(&format!("{F}.radiance"), *radiance)?;
            if radiance.iter().any(|x| *x < 0.0) {
                return fail(format!("{F}.radiance"), "must be ≥ 0");
            }
            count(&format!("{F}.width"), *width as u64, 1, MAX_SIDE as u64)?;
            count(&format!("{F}.height"), *height as u64, 1, MAX_SIDE as u64)?;
            count(&format!("{F}.frames"), *frames as u64, 1, 1_000_000)
        }
    }
}

/// A lamp: a direction, a diameter in (0, 90], radiance ≥ 0, and `on < off ≤ frames`.
fn lamp(field: &str, l: &LampConfig, frames: u32) -> Result<(), Invalid> {
    finite(&format!("{field}.azimuth"), l.azimuth)?;
    if !(-90.0..=90.0).contains(&l.elevation) {
        return fail(format!("{field}.elevation"), format!("must be in [-90, 90] degrees, got {}", l.elevation));
    }
    if !(l.diameter > 0.0 && l.diameter <= 90.0) {
        return fail(format!("{field}.diameter"), format!("must be in (0, 90] degrees, got {}", l.diameter));
    }
    finite3(&format!("{field}.radiance"), l.radiance)?;
    if l.radiance.iter().any(|x| *x < 0.0) {
        return fail(format!("{field}.radiance"), format!("must be ≥ 0 in every channel, got {:?}", l.radiance));
    }
    if l.on >= frames {
        return fail(format!("{field}.on"), format!("must be a frame of the VEM (0..{frames}), got {}", l.on));
    }
    if let Some(off) = l.off {
        if off <= l.on {
            return fail(format!("{field}.off"), format!("must be after `on` ({}): the lamp is off from frame `off` on, got {off}", l.on));
        }
        if off > frames {
            return fail(format!("{field}.off"), format!("must be ≤ the frame count {frames} (omit it to stay on to the end), got {off}"));
        }
    }
    Ok(())
}

/// Time keys `[(frame, gain), …]`: frames strictly ascending and `< frames`, gains finite ≥ 0.
fn gain_keys(field: &str, keys: &[(u32, f32)], frames: u32) -> Result<(), Invalid> {
    for (k, &(t, g)) in keys.iter().enumerate() {
        if t >= frames {
            return fail(format!("{field}[{k}].0"), format!("frame must be in 0..{frames}, got {t}"));
        }
        if k > 0 && t <= keys[k - 1].0 {
            return fail(format!("{field}[{k}].0"), format!("frames must be strictly ascending: {t} after {}", keys[k - 1].0));
        }
        non_negative(&format!("{field}[{k}].1"), g)?;
    }
    Ok(())
}

fn schedule(field: &str, s: &ScheduleConfig, frames: u64) -> Result<(), Invalid> {
    for (name, given) in [("sampler", s.sampler_config.is_some()), ("clusterer", s.clusterer_config.is_some())] {
        if !given && s.shading.uses_lights() {
            return fail(
                format!("{field}.{name}"),
                format!("missing: a shading that uses lights needs a `{name}` (only `Reference` shading goes without)"),
            );
        }
    }
    if let Some(sampler) = &s.sampler_config {
        sampler.validate(&format!("{field}.sampler"), frames)?;
    }
    if let Some(clusterer) = &s.clusterer_config {
        clusterer.validate(&format!("{field}.clusterer"))?;
        if clusterer.needs_same_points_every_frame() && s.shading.uses_lights() && !s.sampler().same_every_frame() {
            return fail(
                format!("{field}.sampler.same_every_frame"),
                format!(
                    "must be true for this clusterer ({field}.clusterer links sample k of every frame into one light, which needs the same points ξ in every frame)"
                ),
            );
        }
    }
    s.shading.validate(&format!("{field}.shading"))
}

/// Key frames: at least one, each inside the VEM's `frames`, strictly ascending.
fn key_frames(field: &str, keys: &[u32], frames: u32) -> Result<(), Invalid> {
    if keys.is_empty() {
        return fail(format!("{field}.keys"), "needs at least one key (leave `motion` out for none)");
    }
    for (k, &t) in keys.iter().enumerate() {
        if t >= frames {
            return fail(format!("{field}.keys[{k}].frame"), format!("must be a frame of the VEM (0..{frames}, from 0), got {t}"));
        }
        if k > 0 && t <= keys[k - 1] {
            let what = if t == keys[k - 1] { "a duplicate of the key before" } else { "the keys must be in ascending frame order" };
            return fail(
                format!("{field}.keys[{k}].frame"),
                format!("frames must be strictly ascending: {t} after {} ({what})", keys[k - 1]),
            );
        }
    }
    Ok(())
}

/// Where frame `t` lies among the keys, for messages, and the key a failure there names.
fn at_frame(frames: &[u32], t: u32) -> (usize, String) {
    match motion::segment(frames, t) {
        (k, None) if frames[k] == t => (k, format!("at frame {t} (the key's frame)")),
        (k, None) => (k, format!("at frame {t} (held from keys[{k}] at frame {})", frames[k])),
        (k, Some(n)) => (n, format!("at frame {t} (between keys[{k}] at frame {} and keys[{n}] at frame {})", frames[k], frames[n])),
    }
}

/// Camera keys: frames, finite values, and at every frame of the VEM (not only at the keys:
/// a spline can swing between them) a valid pinhole: eye ≠ target, up not parallel to the
/// view direction, fov_y in (0, 180).
fn camera_motion(field: &str, base: &CameraConfig, m: &CameraMotion, frames: u32) -> Result<(), Invalid> {
    let keys = m.frames();
    key_frames(field, &keys, frames)?;
    for (k, key) in m.keys.iter().enumerate() {
        for (name, v) in [("eye", key.eye), ("target", key.target), ("up", key.up)] {
            if let Some(v) = v {
                finite3(&format!("{field}.keys[{k}].{name}"), v)?;
            }
        }
        if let Some(fov) = key.fov_y {
            finite(&format!("{field}.keys[{k}].fov_y"), fov)?;
        }
    }
    for t in 0..frames {
        let c = base.at(t);
        let fwd = glam::Vec3::from(c.target) - glam::Vec3::from(c.eye);
        let up = glam::Vec3::from(c.up);
        let (k, at) = at_frame(&keys, t);
        let key = format!("{field}.keys[{k}]");
        if !(fwd.length_squared() > 0.0 && fwd.length_squared().is_finite()) {
            return fail(
                format!("{key}.target"),
                format!("{at} the target {:?} does not differ from the eye {:?} by a finite distance: no view direction", c.target, c.eye),
            );
        }
        if !(up.length_squared() > 0.0 && up.is_finite()) || fwd.normalize().cross(up.normalize()).length() < 1e-6 {
            return fail(
                format!("{key}.up"),
                format!("{at} the up vector {:?} is zero or parallel to the view direction {:?}", c.up, fwd.normalize().to_array()),
            );
        }
        if !(c.fov_y > 0.0 && c.fov_y < 180.0) {
            return fail(format!("{key}.fov_y"), format!("{at} fov_y is {} degrees: it must be in (0, 180)", c.fov_y));
        }
    }
    Ok(())
}

/// Transform keys: frames, a finite pivot, translations and angles, and a finite scale > 0
/// at every frame of the VEM (a spline can dip below 0 between positive keys).
fn mesh_motion(field: &str, m: &MeshMotion, frames: u32) -> Result<(), Invalid> {
    let keys = m.frames();
    finite3(&format!("{field}.pivot"), m.pivot)?;
    key_frames(field, &keys, frames)?;
    for (k, key) in m.keys.iter().enumerate() {
        finite3(&format!("{field}.keys[{k}].translate"), key.translate)?;
        finite3(&format!("{field}.keys[{k}].rotate"), key.rotate)?;
        positive(&format!("{field}.keys[{k}].scale"), key.scale)?;
    }
    for t in 0..frames {
        let key = m.key_at(t);
        if !(key.scale > 0.0 && key.scale.is_finite()) {
            let (k, at) = at_frame(&keys, t);
            return fail(format!("{field}.keys[{k}].scale"), format!("{at} the scale is {}: it must be > 0 (finite)", key.scale));
        }
    }
    Ok(())
}
