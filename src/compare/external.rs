//! Methods another renderer ran (`--extra-variant NAME=PATTERN`): their EXR frames read and
//! scored by the metrics family's own functions against the same reference, frame by frame
//! as `measure` scores a method, so they sit in the report beside the project's methods.

use super::reference::read_frames;
use super::*;
use crate::systems::metrics::{brightness, inconsistency, FrameError, Look};
use std::path::Path;

/// A method rendered elsewhere: its frames and the seconds it took.
#[derive(Clone, Debug, PartialEq)]
pub struct ExtraVariant {
    /// Its name in the report (as a variant's; `group@budget` names form one curve).
    pub name: String,
    /// Its frames: a path with a run of `#` replaced by the zero-padded frame number
    /// (relative to the working directory), linear RGB EXR of the camera's size.
    pub pattern: String,
    /// Its total seconds for every frame, as measured by whoever rendered it (`None`:
    /// unknown, then it has no place on the time axis).
    pub seconds: Option<f64>,
}

/// The `--extra-variant` flag, for messages.
const FLAG: &str = "--extra-variant";

/// Check the extra variants before anything is written: names unique and unlike the
/// scene's variants, seconds finite and ≥ 0, every frame readable and valid.
pub(super) fn check(scene: &Scene, extras: &[ExtraVariant]) -> Result<()> {
    for (k, x) in extras.iter().enumerate() {
        if x.name.is_empty() {
            return Err(Error::value(&scene.path, FLAG, format!("`{}`: the name before `=` is empty", x.pattern)));
        }
        // The rule of variant names: a name goes into tables, CSV columns and file names.
        let plain = x.name != "." && x.name != ".." && x.name.chars().all(|c| c.is_ascii_alphanumeric() || "._@-".contains(c));
        if !plain || x.name == "reference_noise" {
            return Err(Error::value(
                &scene.path,
                FLAG,
                format!("`{}` must be letters, digits and `._@-` only, not `.`, `..` or `reference_noise`", x.name),
            ));
        }
        if x.name == "reference" || scene.schedules.iter().any(|(n, _)| *n == x.name) {
            return Err(Error::value(&scene.path, FLAG, format!("`{}` is already a variant of the scene; name it otherwise", x.name)));
        }
        if extras[..k].iter().any(|y| y.name == x.name) {
            return Err(Error::value(&scene.path, FLAG, format!("`{}` is given twice", x.name)));
        }
        if let Some(s) = x.seconds.filter(|s| !(s.is_finite() && *s >= 0.0)) {
            return Err(Error::value(&scene.path, "--extra-seconds", format!("`{}`: {s} is not a finite number of seconds ≥ 0", x.name)));
        }
        read_frames(scene, &x.pattern, FLAG, &format!("frame of `{}`", x.name), |_, _| ())?;
    }
    Ok(())
}

/// Score one extra variant against `truth`: its summary (one run, marked external, no
/// shadow-ray count), the preview frames `shown` and every frame's thumb.
pub(super) fn score(
    scene: &Scene,
    x: &ExtraVariant,
    truth: &GroundTruth,
    shown: &[u32],
) -> Result<(VariantSummary, Vec<Vec<Vec3>>, Vec<crate::scoring::Thumb>)> {
    let look = Look::of(scene);
    let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
    let seconds = x.seconds.unwrap_or(f64::NAN);
    let per_frame_seconds = seconds / scene.frame_count.max(1) as f64;
    let (mut per_frame, mut shots, mut thumbs) = (Vec::<VariantFrame>::new(), Vec::new(), Vec::new());
    let mut prev: Option<[Vec<f32>; 2]> = None;
    read_frames(scene, &x.pattern, FLAG, &format!("frame of `{}`", x.name), |t, texels| {
        let refs = &truth.intensities[t as usize];
        let xs = look.both(&texels);
        let err = [0, 1].map(|k| FrameError::of(&xs[k], &refs[k]));
        // E of the pair (t − 1, t), as `measure` closes it on the frame before.
        if let (Some(px), Some(last)) = (&prev, per_frame.last_mut()) {
            let r0 = &truth.intensities[t as usize - 1];
            last.e = Some([0, 1].map(|k| inconsistency(&px[k], &xs[k], &r0[k], &refs[k])));
        }
        per_frame.push(VariantFrame {
            frame: t,
            lights_alive: None,
            shadow_rays: None,
            seconds: per_frame_seconds,
            rmse: err.map(|e| e.rmse),
            rel_mse: err.map(|e| e.rel_mse),
            e: None,
            brightness: brightness(&xs[0], &refs[0], Some(truth.mask(t))),
        });
        thumbs.push(crate::scoring::Thumb::of(t, &texels, w, h, look.exposure, look.tone_map));
        if shown.contains(&t) {
            shots.push(texels);
        }
        prev = Some(xs);
    })?;
    let f = per_frame.len().max(1) as f64;
    let mean = |g: &dyn Fn(&VariantFrame) -> f64| per_frame.iter().map(g).sum::<f64>() / f;
    let pairs: Vec<[f64; 2]> = per_frame.iter().filter_map(|r| r.e).collect();
    let bright: Vec<f64> = per_frame.iter().map(|r| r.brightness).filter(|b| b.is_finite()).collect();
    let dir = Path::new(&x.pattern).parent().map(Path::to_path_buf).unwrap_or_default();
    let run = VariantRun {
        index: 0,
        seed: 0,
        dir: dir.clone(),
        lights_alive: None,
        preprocess_seconds: 0.0,
        setup_seconds: f64::NAN,
        per_frame_seconds,
        total_seconds: seconds,
        shadow_rays: 0,
        rmse: [0, 1].map(|k| mean(&|r| r.rmse[k])),
        rel_mse: [0, 1].map(|k| mean(&|r| r.rel_mse[k])),
        e: mean_pairs(&pairs),
        brightness: brightness_summary(&bright),
        reuse_bound: None,
        reports: serde_json::json!({ "external": { "pattern": x.pattern, "seconds": x.seconds } }),
        per_frame,
    };
    let mut v = summarize(&x.name, None, false, dir, vec![run]);
    v.external = true;
    v.group = format!("{} (external)", v.group);
    // Rendered elsewhere: its shadow rays are unknown (—), not 0.
    v.shadow_rays = Interval::of(&[f64::NAN]);
    for fr in &mut v.per_frame {
        fr.shadow_rays = None;
    }
    Ok((v, shots, thumbs))
}
