//! The reference of `compare`: ground truth played through the schedule like any
//! shading, each frame rendered or read from the on-disk cache keyed by a hash of
//! everything that changes its pixels, and kept in memory with its own noise; or frames
//! another renderer made, read from EXR files, without a noise estimate.

use super::*;
use crate::camera::PIXEL_FILTER;
use crate::envmap::io::decode_env;
use crate::envmap::source::pattern_path;
use crate::io::write_bytes_atomic;
use crate::resources::{ReferenceCache, Resources};
use crate::scene::{EnvironmentConfig, GeometryConfig};
use crate::schedule::System;
use crate::systems::metrics::Look;
use std::path::{Path, PathBuf};

/// Play the scene's reference schedule over every frame (frames from the cache where they
/// are there) and return what `measure` scores against, with the report's summary of it.
pub(super) fn reference_run(
    scene: &Scene,
    out_dir: &Path,
    cache_root: &Path,
    opts: &CompareOptions,
    shown: &[u32],
) -> Result<(Arc<GroundTruth>, ReferenceSummary)> {
    let mut s = scene.clone().with_variant("reference")?;
    let params = s
        .schedule
        .shading
        .ground_truth_params(s.schedule.seed)
        .ok_or_else(|| fail("the reference schedule's shading is not ground truth"))?;
    let key = cache_key(scene, &params)?;
    let dir = cache_root.join(format!("{:016x}", crate::fingerprint::fnv1a(key.as_bytes())));
    create_dir(&dir)?;
    write_bytes_atomic(&dir.join("key.json"), key.as_bytes())?;
    s.run.frames = 0..scene.frame_count;
    s.run.scoring = Scoring::Record { previews: shown.to_vec() };
    s.output.formats.clear();
    let cache = ReferenceCache::new(dir.clone(), opts.no_cache);
    let played = app::play(
        s,
        &PlayOptions {
            out: Some(out_dir.join("reference")),
            progress: opts.progress,
            truth: None,
            reference_cache: Some(cache),
            label: Some(format!("reference ({} spp)", params.config.spp)),
            after_seconds: None,
            replace: true,
        },
    )?;
    crate::interrupt::note_complete(format!("the reference's {} frames are cached in {}", scene.frame_count, dir.display()));
    let mut res = played.resources;
    let truth = res.truth.take().ok_or_else(|| fail("the reference run recorded nothing"))?;
    let log = res.reference_cache.take().map(|c| c.log).unwrap_or_default();
    if log.len() != truth.noise.len() {
        return Err(fail(format!("{} reference frames logged, {} recorded", log.len(), truth.noise.len())));
    }
    let unknown = noise_unknown(scene, &params, &truth);
    if let Some(why) = &unknown {
        eprintln!("warning: compare: the reference's own noise is unknown: {why}");
    }
    let per_frame: Vec<ReferenceFrame> = log
        .iter()
        .zip(&truth.noise)
        .map(|(l, n)| ReferenceFrame {
            frame: l.frame,
            seconds: l.seconds,
            cached: l.cached,
            shadow_rays: l.shadow_rays,
            noise_rmse: if unknown.is_some() { [f64::NAN; 2] } else { n.rmse },
            noise_e: if unknown.is_some() { n.e.map(|_| [f64::NAN; 2]) } else { n.e },
        })
        .collect();
    let f = per_frame.len().max(1) as f64;
    let pairs: Vec<[f64; 2]> = per_frame.iter().filter_map(|r| r.noise_e).collect();
    let summary = ReferenceSummary {
        source: ReferenceSource::Rendered {
            params,
            pixel_filter: PIXEL_FILTER.into(),
            cache_dir: dir,
            frames_rendered: log.iter().filter(|l| !l.cached).count() as u32,
        },
        seconds: log.iter().map(|l| l.seconds).sum(),
        shadow_rays: log.iter().map(|l| l.shadow_rays).sum(),
        noise_rmse: [0, 1].map(|k| per_frame.iter().map(|r| r.noise_rmse[k]).sum::<f64>() / f),
        noise_e: mean_pairs(&pairs),
        noise_unknown: unknown,
        per_frame,
    };
    Ok((truth, summary))
}

/// Why the half-sample difference of this reference does not estimate its noise, if it
/// does not: fewer than two samples per half (and primary ray), or halves that agree
/// exactly on pixels that see geometry (they are then not independent estimates, and a
/// noise of 0 would claim a noiseless reference).
fn noise_unknown(scene: &Scene, params: &ReferenceParams, truth: &GroundTruth) -> Option<String> {
    let s = scene.camera.pixel_samples.isqrt().max(1);
    let (env, cos) = params.config.split(s * s);
    let per_half = (env + cos) / 2;
    if per_half < 2 {
        return Some(format!(
            "{per_half} sample per half-estimate and primary ray (at --reference-spp {}): at least 2 are needed for the two halves to estimate its noise; raise the spp",
            params.config.spp
        ));
    }
    let surface = truth.masks.iter().flatten().any(|&m| m);
    let zero: Vec<usize> = truth.noise.iter().enumerate().filter(|(_, n)| n.rmse == [0.0; 2]).map(|(t, _)| t).collect();
    (surface && !zero.is_empty()).then(|| {
        format!(
            "its two half-sample estimates agree exactly in {} of {} frames (first: frame {}), so they are not independent",
            zero.len(),
            truth.noise.len(),
            zero[0]
        )
    })
}

/// The reference read from EXR frames another renderer made: frame t is
/// `pattern_path(pattern, t)` (relative to the working directory), linear RGB of the
/// camera's size, every pixel finite and ≥ 0. Every frame is read and checked before
/// anything is scored; a missing, unreadable, wrong-sized or invalid file is an error that
/// names it. Its own noise is unknown (NaN).
pub(super) fn external_reference(scene: &Scene, pattern: &str, shown: &[u32]) -> Result<(Arc<GroundTruth>, ReferenceSummary)> {
    let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
    let look = Look::of(scene);
    let mut truth = GroundTruth { masks: surface_masks(scene)?, ..Default::default() };
    let files = read_frames(scene, pattern, "--reference-frames", "reference frame", |t, texels| {
        truth.intensities.push(look.both(&texels));
        truth.thumbs.push(crate::scoring::Thumb::of(t, &texels, w, h, look.exposure, look.tone_map));
        if shown.contains(&t) {
            truth.previews.push((t, texels));
        }
    })?;
    let summary = ReferenceSummary {
        source: ReferenceSource::External { pattern: pattern.to_string(), files },
        seconds: f64::NAN,
        shadow_rays: 0,
        noise_rmse: [f64::NAN; 2],
        noise_e: [f64::NAN; 2],
        noise_unknown: None,
        per_frame: Vec::new(),
    };
    Ok((Arc::new(truth), summary))
}

/// Read every frame of `pattern` (frame t is `pattern_path(pattern, t)`, relative to the
/// working directory), each an OpenEXR file of linear RGB of the camera's size with every
/// pixel finite and ≥ 0, handing each to `visit` in frame order; return the files. A
/// missing, unreadable, wrong-sized or invalid file is an error that names it (`flag` is the
/// option the pattern came from, `what` names a frame in messages).
pub(super) fn read_frames(
    scene: &Scene,
    pattern: &str,
    flag: &str,
    what: &str,
    mut visit: impl FnMut(u32, Vec<Vec3>),
) -> Result<Vec<PathBuf>> {
    if !pattern.contains('#') && scene.frame_count > 1 {
        return Err(Error::value(
            &scene.path,
            flag,
            format!("`{pattern}` has no `#` for the frame number, and the scene has {} frames", scene.frame_count),
        ));
    }
    let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
    let mut files = Vec::new();
    for t in 0..scene.frame_count {
        let path = PathBuf::from(pattern_path(pattern, t));
        let is_exr = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr"));
        if !is_exr {
            return Err(Error::image(&path, format!("a {what} must be an OpenEXR file (.exr)")));
        }
        let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
        let map = decode_env(&path, &bytes, scene.input.max_texels)?;
        if (map.width, map.height) != (w, h) {
            return Err(Error::image(&path, format!("{what} {t} is {}×{} pixels; the camera's image is {w}×{h}", map.width, map.height)));
        }
        if let Some(k) = map.first_invalid() {
            return Err(Error::image(
                &path,
                format!(
                    "{what} {t}: pixel ({}, {}) is {}; its pixels must be finite and non-negative (linear RGB)",
                    k % w,
                    k / w,
                    map.texels[k]
                ),
            ));
        }
        visit(t, map.texels);
        files.push(path);
    }
    Ok(files)
}

/// The pixels whose primary ray hits the scene's geometry, as a reference run records
/// them: the setup systems that make the G-buffer, run on their own; once when the scene
/// holds still, else per frame with the camera and the moving meshes posed for it.
fn surface_masks(scene: &Scene) -> Result<Vec<Vec<bool>>> {
    let n = scene.camera.width as usize * scene.camera.height as usize;
    if scene.geometry.is_empty() {
        return Ok(vec![vec![false; n]]);
    }
    let mut s = scene.clone();
    s.run.frames = 0..scene.frame_count;
    let mut world = hecs::World::new();
    let mut res = Resources::new(Arc::new(s), std::env::temp_dir());
    crate::systems::geometry::LoadGeometry.run(&mut world, &mut res)?;
    let frames = if scene.holds_still() { 1 } else { scene.frame_count.max(1) };
    let mut masks = Vec::with_capacity(frames as usize);
    for t in 0..frames {
        res.frame = t;
        let mut systems: Vec<Box<dyn System>> = Vec::new();
        if scene.camera_moves() {
            systems.push(Box::new(crate::systems::camera::PoseCamera));
        }
        if !scene.moving_geometry().is_empty() {
            systems.push(Box::new(crate::systems::geometry::PoseMeshes));
        }
        if t == 0 || !scene.moving_geometry().is_empty() {
            systems.push(Box::new(crate::systems::shading::BuildBvh));
        }
        systems.push(Box::new(crate::systems::shading::TracePrimary));
        for sys in &mut systems {
            sys.run(&mut world, &mut res)?;
        }
        let g = res.gbuffer.as_ref().ok_or_else(|| fail("the primary rays made no G-buffer"))?;
        masks.push(g.surface_pixels());
    }
    Ok(masks)
}

/// The text whose hash names a reference: everything that changes its pixels.
fn cache_key(scene: &Scene, p: &ReferenceParams) -> Result<String> {
    #[derive(Serialize)]
    struct Key<'a> {
        version: u32,
        camera: &'a crate::scene::CameraConfig,
        geometry: &'a [GeometryConfig],
        environment: &'a EnvironmentConfig,
        input: &'a crate::scene::InputConfig,
        params: &'a ReferenceParams,
        files: Vec<(String, String)>,
    }
    let mut files = crate::fingerprint::geometry_files(scene)?;
    files.extend(crate::fingerprint::environment_files(scene));
    let key = Key {
        version: REFERENCE_CACHE_VERSION,
        camera: &scene.camera,
        geometry: &scene.geometry,
        environment: &scene.environment,
        input: &scene.input,
        params: p,
        files,
    };
    serde_json::to_string_pretty(&key).map_err(|e| fail(e.to_string()))
}
