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
    let dir = cache_root.join(format!("{:016x}", fnv1a(key.as_bytes())));
    create_dir(&dir)?;
    write_bytes_atomic(&dir.join("key.json"), key.as_bytes())?;
    s.run.frames = 0..scene.frame_count;
    s.run.scoring = Scoring::Record { previews: shown.to_vec() };
    s.output.formats.clear();
    if opts.progress {
        eprintln!("compare: reference ({} spp, {} frames)", params.config.spp, scene.frame_count);
    }
    let cache = ReferenceCache::new(dir.clone(), opts.no_cache);
    let played = app::play(
        s,
        &PlayOptions { out: Some(out_dir.join("reference")), progress: opts.progress, truth: None, reference_cache: Some(cache) },
    )?;
    let mut res = played.resources;
    let truth = res.truth.take().ok_or_else(|| fail("the reference run recorded nothing"))?;
    let log = res.reference_cache.take().map(|c| c.log).unwrap_or_default();
    if log.len() != truth.noise.len() {
        return Err(fail(format!("{} reference frames logged, {} recorded", log.len(), truth.noise.len())));
    }
    let per_frame: Vec<ReferenceFrame> = log
        .iter()
        .zip(&truth.noise)
        .map(|(l, n)| ReferenceFrame {
            frame: l.frame,
            seconds: l.seconds,
            cached: l.cached,
            shadow_rays: l.shadow_rays,
            noise_rmse: n.rmse,
            noise_e: n.e,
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
        per_frame,
    };
    Ok((truth, summary))
}

/// The reference read from EXR frames another renderer made: frame t is
/// `pattern_path(pattern, t)` (relative to the working directory), linear RGB of the
/// camera's size, every pixel finite and ≥ 0. Every frame is read and checked before
/// anything is scored; a missing, unreadable, wrong-sized or invalid file is an error that
/// names it. Its own noise is unknown (NaN).
pub(super) fn external_reference(scene: &Scene, pattern: &str, shown: &[u32]) -> Result<(Arc<GroundTruth>, ReferenceSummary)> {
    if !pattern.contains('#') && scene.frame_count > 1 {
        return Err(Error::value(
            &scene.path,
            "--reference-frames",
            format!("`{pattern}` has no `#` for the frame number, and the scene has {} frames", scene.frame_count),
        ));
    }
    let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
    let look = Look::of(scene);
    let mut truth = GroundTruth { mask: surface_mask(scene)?, ..Default::default() };
    let mut files = Vec::new();
    for t in 0..scene.frame_count {
        let path = PathBuf::from(pattern_path(pattern, t));
        let is_exr = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr"));
        if !is_exr {
            return Err(Error::image(&path, "a reference frame must be an OpenEXR file (.exr)"));
        }
        let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
        let map = decode_env(&path, &bytes, scene.input.max_texels)?;
        if (map.width, map.height) != (w, h) {
            return Err(Error::image(
                &path,
                format!("reference frame {t} is {}×{} pixels; the camera's image is {w}×{h}", map.width, map.height),
            ));
        }
        if let Some(k) = map.first_invalid() {
            return Err(Error::image(
                &path,
                format!(
                    "reference frame {t}: pixel ({}, {}) is {}; reference pixels must be finite and non-negative (linear RGB)",
                    k % w,
                    k / w,
                    map.texels[k]
                ),
            ));
        }
        truth.intensities.push(look.both(&map.texels));
        truth.thumbs.push(crate::scoring::Thumb::of(t, &map.texels, w, h, look.exposure, look.tone_map));
        if shown.contains(&t) {
            truth.previews.push((t, map.texels));
        }
        files.push(path);
    }
    let summary = ReferenceSummary {
        source: ReferenceSource::External { pattern: pattern.to_string(), files },
        seconds: f64::NAN,
        shadow_rays: 0,
        noise_rmse: [f64::NAN; 2],
        noise_e: [f64::NAN; 2],
        per_frame: Vec::new(),
    };
    Ok((Arc::new(truth), summary))
}

/// The pixels whose primary ray hits the scene's geometry (as a reference run records
/// them): the setup systems that make the G-buffer, run on their own.
fn surface_mask(scene: &Scene) -> Result<Vec<bool>> {
    let n = scene.camera.width as usize * scene.camera.height as usize;
    if scene.geometry.is_empty() {
        return Ok(vec![false; n]);
    }
    let mut world = hecs::World::new();
    let mut res = Resources::new(Arc::new(scene.clone()), std::env::temp_dir());
    let mut systems: Vec<Box<dyn System>> = vec![
        Box::new(crate::systems::geometry::LoadGeometry),
        Box::new(crate::systems::shading::BuildBvh),
        Box::new(crate::systems::shading::TracePrimary),
    ];
    for s in &mut systems {
        s.run(&mut world, &mut res)?;
    }
    let g = res.gbuffer.as_ref().ok_or_else(|| fail("the primary rays made no G-buffer"))?;
    Ok(g.surface_pixels())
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
    let mut names: Vec<String> = Vec::new();
    for g in &scene.geometry {
        if let GeometryConfig::Obj { path, .. } = g {
            names.push(path.clone());
            // The MTL files it names change its albedo.
            let text = String::from_utf8_lossy(&scene.assets.read(path)?).into_owned();
            let base = Path::new(path).parent().unwrap_or(Path::new(""));
            for line in text.lines().filter_map(|l| l.trim().strip_prefix("mtllib ")) {
                names.push(base.join(line.trim()).to_string_lossy().into_owned());
            }
        }
    }
    match &scene.environment {
        EnvironmentConfig::Sequence { pattern, start, end, .. } => names.extend((*start..=*end).map(|n| pattern_path(pattern, n))),
        EnvironmentConfig::Static { path, .. } | EnvironmentConfig::Rotating { path, .. } => names.push(path.clone()),
        _ => {}
    }
    let files = names
        .into_iter()
        .map(|n| Ok((format!("{:016x}", fnv1a(&scene.assets.read(&n).unwrap_or_default())), n)))
        .collect::<Result<Vec<_>>>()?;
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

/// FNV-1a, 64 bit: a stable hash for cache names (not for security).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}
