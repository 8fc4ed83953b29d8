//! The reference pass of `compare`: render every ground-truth frame, or read it from the
//! on-disk cache keyed by a hash of everything that changes its pixels, and measure the
//! reference's own noise.

use super::*;

/// Reference intensities kept for scoring the methods, plus what the report needs.
pub(super) struct Truth {
    pub(super) summary: ReferenceSummary,
    /// Per frame: [linear, display] intensities.
    pub(super) intensities: Vec<[Vec<f32>; 2]>,
    /// Linear RGB of the preview frames.
    pub(super) previews: Vec<Vec<Vec3>>,
    /// Pixels that see geometry.
    pub(super) mask: Vec<bool>,
}

/// Per-frame reference statistics stored beside the cached images.
#[derive(Serialize, serde::Deserialize)]
struct CachedFrame {
    seconds: f64,
    shadow_rays: u64,
}

/// Render (or read from the cache) every reference frame and measure its own noise.
pub(super) fn reference_pass(
    scene: &Scene,
    p: &ReferenceParams,
    cache_root: &Path,
    opts: &CompareOptions,
    shown: &[u32],
    look: Look,
) -> Result<Truth> {
    let key = cache_key(scene, p)?;
    let dir = cache_root.join(format!("{:016x}", fnv1a(key.as_bytes())));
    create_dir(&dir)?;
    write_bytes_atomic(&dir.join("key.json"), key.as_bytes())?;
    // The G-buffer and BVH, as `play` makes them.
    let mut world = World::new();
    let mut res = Resources::new(Arc::new(scene.clone()), dir.clone());
    if !scene.file.geometry.is_empty() {
        for s in [&mut LoadGeometry as &mut dyn System, &mut shading::BuildBvh] {
            s.run(&mut world, &mut res)?;
        }
    }
    shading::TracePrimary.run(&mut world, &mut res)?;
    let gbuffer = res.gbuffer.take().ok_or_else(|| fail("trace_primary made no G-buffer"))?;
    let mask: Vec<bool> = gbuffer.pixels.iter().map(|h| matches!(h, PrimaryHit::Hit { .. })).collect();
    let (w, n) = (res.camera.width as usize, res.camera.pixel_count());
    let frames = scene.file.environment.frame_count();
    let bar = app::frames_bar(opts.progress, frames, "reference");
    let mut summary = ReferenceSummary {
        params: *p,
        pixel_filter: PIXEL_FILTER.into(),
        cache_dir: dir.clone(),
        frames_rendered: 0,
        seconds: 0.0,
        shadow_rays: 0,
        noise_rmse: [0.0; 2],
        noise_e: [0.0; 2],
        per_frame: Vec::new(),
    };
    let (mut intensities, mut previews) = (Vec::new(), Vec::new());
    let mut prev_d: Option<[Vec<f32>; 2]> = None;
    for t in 0..frames {
        let (mean_p, diff_p, stats_p) =
            (dir.join(format!("{t:04}.exr")), dir.join(format!("{t:04}-halfdiff.exr")), dir.join(format!("{t:04}.json")));
        let cached = if opts.no_cache { None } else { read_cached(&mean_p, &diff_p, &stats_p, n) };
        let (mean, diff, stats, was_cached) = match cached {
            Some((m, d, s)) => (m, d, s, true),
            None => {
                let env = load_frame(&scene.file.environment, &scene.file.input, &scene.assets, t)?.0;
                let t0 = Instant::now();
                let dist = Distribution2D::new(&env);
                let img = render_reference(&gbuffer, &env, &dist, res.accel.as_ref(), w, p, t);
                let stats = CachedFrame { seconds: t0.elapsed().as_secs_f64(), shadow_rays: img.shadow_rays };
                write_exr(&mean_p, w, n / w.max(1), &img.mean)?;
                write_exr(&diff_p, w, n / w.max(1), &img.half_diff)?;
                write_bytes_atomic(&stats_p, &serde_json::to_vec(&stats).map_err(|e| fail(e.to_string()))?)?;
                summary.frames_rendered += 1;
                (img.mean, img.half_diff, stats, false)
            }
        };
        // Own noise from the half-sample estimates A = F + D, B = F − D, per intensity.
        let a: Vec<Vec3> = mean.iter().zip(&diff).map(|(f, d)| *f + *d).collect();
        let b: Vec<Vec3> = mean.iter().zip(&diff).map(|(f, d)| *f - *d).collect();
        let (ia, ib) = (look.both(&a), look.both(&b));
        let d: [Vec<f32>; 2] = [0, 1].map(|k| ia[k].iter().zip(&ib[k]).map(|(x, y)| 0.5 * (x - y)).collect());
        let noise_rmse = [0, 1].map(|k| (d[k].iter().map(|&x| x as f64 * x as f64).sum::<f64>() / n.max(1) as f64).sqrt());
        if let Some(pd) = &prev_d {
            let e = [0, 1].map(|k| inconsistency(&pd[k], &d[k], &vec![0.0; n], &vec![0.0; n]));
            if let Some(last) = summary.per_frame.last_mut() {
                last.noise_e = Some(e);
            }
        }
        prev_d = Some(d);
        summary.seconds += stats.seconds;
        summary.shadow_rays += stats.shadow_rays;
        summary.per_frame.push(ReferenceFrame {
            frame: t,
            seconds: stats.seconds,
            cached: was_cached,
            shadow_rays: stats.shadow_rays,
            noise_rmse,
            noise_e: None,
        });
        if shown.contains(&t) {
            previews.push(mean.clone());
        }
        intensities.push(look.both(&mean));
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let f = summary.per_frame.len().max(1) as f64;
    summary.noise_rmse = [0, 1].map(|k| summary.per_frame.iter().map(|r| r.noise_rmse[k]).sum::<f64>() / f);
    let pairs: Vec<[f64; 2]> = summary.per_frame.iter().filter_map(|r| r.noise_e).collect();
    summary.noise_e = mean_pairs(&pairs);
    Ok(Truth { summary, intensities, previews, mask })
}

/// A cached reference frame, if all three files are there and the images have `n` pixels.
fn read_cached(mean: &Path, diff: &Path, stats: &Path, n: usize) -> Option<(Vec<Vec3>, Vec<Vec3>, CachedFrame)> {
    let read =
        |p: &Path| -> Option<EnvMap> { decode_env(p, &std::fs::read(p).ok()?, DEFAULT_MAX_TEXELS).ok().filter(|m| m.texels.len() == n) };
    let s: CachedFrame = serde_json::from_slice(&std::fs::read(stats).ok()?).ok()?;
    Some((read(mean)?.texels, read(diff)?.texels, s))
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
    for g in &scene.file.geometry {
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
    match &scene.file.environment {
        EnvironmentConfig::Sequence { pattern, start, end } => names.extend((*start..=*end).map(|n| pattern_path(pattern, n))),
        EnvironmentConfig::Static { path } | EnvironmentConfig::Rotating { path, .. } => names.push(path.clone()),
        _ => {}
    }
    let files = names
        .into_iter()
        .map(|n| Ok((format!("{:016x}", fnv1a(&scene.assets.read(&n).unwrap_or_default())), n)))
        .collect::<Result<Vec<_>>>()?;
    let key = Key {
        version: REFERENCE_CACHE_VERSION,
        camera: &scene.file.camera,
        geometry: &scene.file.geometry,
        environment: &scene.file.environment,
        input: &scene.file.input,
        params: p,
        files,
    };
    serde_json::to_string_pretty(&key).map_err(|e| fail(e.to_string()))
}

/// FNV-1a, 64 bit: a stable hash for cache names (not for security).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}
