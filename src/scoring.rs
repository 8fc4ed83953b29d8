//! What `compare` scores against and what it records, as plain data shared by the shading
//! family (which renders and caches the reference), the metrics family (which keeps the
//! reference and scores each method's frames as they are rendered) and `compare` (which
//! reports them). All of it lives in [`Resources`](crate::resources::Resources).

use crate::envmap::io::{decode_env, write_exr, DEFAULT_MAX_TEXELS};
use crate::io::write_bytes_atomic;
use crate::{Error, Result};
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Reference frames cached on disk, `dir/NNNN.exr` (the estimate), `NNNN-halfdiff.exr` (half
/// the difference of its two half-sample estimates) and `NNNN.json` (seconds and shadow
/// rays when it was rendered); `dir` is named by a hash of everything that changes the
/// pixels (chosen by `compare`). Each frame read or written is logged.
#[derive(Clone, Debug)]
pub struct ReferenceCache {
    /// The folder of this reference's frames.
    pub dir: PathBuf,
    /// Ignore cached frames (and overwrite them).
    pub refresh: bool,
    /// One entry per frame rendered or read, in run order.
    pub log: Vec<ReferenceFrameLog>,
}

/// How one reference frame was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceFrameLog {
    /// Frame.
    pub frame: u32,
    /// Seconds it took to render (when it was rendered, also for a cached frame).
    pub seconds: f64,
    /// Shadow rays it traced.
    pub shadow_rays: u64,
    /// Read from the cache.
    pub cached: bool,
}

/// A reference frame read from the cache.
#[derive(Clone, Debug, PartialEq)]
pub struct CachedReference {
    /// The estimate, linear RGB.
    pub mean: Vec<Vec3>,
    /// Half the difference of the two half-sample estimates.
    pub half_diff: Vec<Vec3>,
    /// Shadow rays it traced when rendered.
    pub shadow_rays: u64,
}

/// Seconds and rays of a cached frame, stored beside its images.
#[derive(Serialize, Deserialize)]
struct CachedStats {
    seconds: f64,
    shadow_rays: u64,
}

impl ReferenceCache {
    /// A cache in `dir` (created when the first frame is written).
    pub fn new(dir: PathBuf, refresh: bool) -> ReferenceCache {
        ReferenceCache { dir, refresh, log: Vec::new() }
    }

    fn paths(&self, t: u32) -> [PathBuf; 3] {
        [self.dir.join(format!("{t:04}.exr")), self.dir.join(format!("{t:04}-halfdiff.exr")), self.dir.join(format!("{t:04}.json"))]
    }

    /// Frame `t`, if all three of its files are there and its images have `pixels` pixels
    /// (and the cache is not being refreshed).
    pub fn read(&mut self, t: u32, pixels: usize) -> Option<CachedReference> {
        if self.refresh {
            return None;
        }
        let [mean, diff, stats] = self.paths(t);
        let read = |p: &Path| -> Option<Vec<Vec3>> {
            decode_env(p, &std::fs::read(p).ok()?, DEFAULT_MAX_TEXELS).ok().filter(|m| m.texels.len() == pixels).map(|m| m.texels)
        };
        let s: CachedStats = serde_json::from_slice(&std::fs::read(stats).ok()?).ok()?;
        let frame = CachedReference { mean: read(&mean)?, half_diff: read(&diff)?, shadow_rays: s.shadow_rays };
        self.log.push(ReferenceFrameLog { frame: t, seconds: s.seconds, shadow_rays: s.shadow_rays, cached: true });
        Some(frame)
    }

    /// Store frame `t` (`width` pixels per row), rendered in `seconds` with `shadow_rays`.
    pub fn write(&mut self, t: u32, width: usize, mean: &[Vec3], half_diff: &[Vec3], shadow_rays: u64, seconds: f64) -> Result<()> {
        let [mean_p, diff_p, stats_p] = self.paths(t);
        crate::io::create_dir(&self.dir)?;
        let height = mean.len() / width.max(1);
        write_exr(&mean_p, width, height, mean)?;
        write_exr(&diff_p, width, height, half_diff)?;
        let stats = serde_json::to_vec(&CachedStats { seconds, shadow_rays })
            .map_err(|e| Error::System { system: "reference_cache", message: e.to_string() })?;
        write_bytes_atomic(&stats_p, &stats)?;
        self.log.push(ReferenceFrameLog { frame: t, seconds, shadow_rays, cached: false });
        Ok(())
    }
}

/// The reference as the metrics family keeps it: per frame the two intensities the metrics
/// use (linear, display), the pixels that see geometry, its own noise, and the linear
/// images of the preview frames.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GroundTruth {
    /// Per frame from 0: `[linear, display]` intensity images.
    pub intensities: Vec<[Vec<f32>; 2]>,
    /// Pixels whose primary ray hits geometry: one mask per frame from 0 when the camera or
    /// some geometry moves, else frame 0's alone (it then holds for every frame). Read it
    /// through [`GroundTruth::mask`].
    pub masks: Vec<Vec<bool>>,
    /// Per frame: the reference's own noise.
    pub noise: Vec<ReferenceNoise>,
    /// `(frame, linear RGB)` of the preview frames.
    pub previews: Vec<(u32, Vec<Vec3>)>,
    /// Every frame shrunk, in frame order, for `compare`'s animated strip.
    pub thumbs: Vec<Thumb>,
}

impl GroundTruth {
    /// The pixels whose primary ray hits geometry in frame `t`: its own mask, or the only
    /// one when the scene holds still; empty when none was recorded.
    pub fn mask(&self, t: u32) -> &[bool] {
        match self.masks.len() {
            1 => &self.masks[0],
            _ => self.masks.get(t as usize).map(Vec::as_slice).unwrap_or(&[]),
        }
    }
}

/// The reference's own noise in one frame, from its half-sample difference `D`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceNoise {
    /// RMS of `D`: estimated RMSE of the reference (linear, display).
    pub rmse: [f64; 2],
    /// The E(t) a perfect method would still score for the pair (t, t+1), from `D(t)` and
    /// `D(t+1)` (linear, display); `None` for the last frame.
    pub e: Option<[f64; 2]>,
}

/// The scores of one rendered frame against the reference.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameScore {
    /// Frame.
    pub frame: u32,
    /// RMSE: linear, display.
    pub rmse: [f64; 2],
    /// relMSE: linear, display.
    pub rel_mse: [f64; 2],
    /// E(t) of the pair (t, t+1): linear, display; `None` for the last frame.
    pub e: Option<[f64; 2]>,
    /// Brightness ratio over the pixels that see geometry.
    pub brightness: f64,
}

/// The widest a [`Thumb`] is, pixels: `compare`'s animation keeps one per frame of every
/// method, so they are kept small.
pub const THUMB_MAX_WIDTH: usize = 160;

/// One frame shrunk for `compare`'s animated strip: the linear image box-filtered by the
/// smallest whole factor that makes it at most [`THUMB_MAX_WIDTH`] wide, then exposed and
/// tone-mapped as the scene's previews are and encoded as 8-bit sRGB (RGB, row-major).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Thumb {
    /// Frame.
    pub frame: u32,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// 8-bit sRGB, 3 bytes per pixel.
    pub rgb: Vec<u8>,
}

impl Thumb {
    /// The size of the thumb of a `width × height` image, pixels.
    pub fn size(width: usize, height: usize) -> (usize, usize) {
        let f = width.div_ceil(THUMB_MAX_WIDTH).max(1);
        ((width / f).max(1), (height / f).max(1))
    }

    /// Frame `frame`'s linear image `img` (`width × height`, row-major) shrunk, with the
    /// preview look (`exposure` in stops, `tone_map`).
    pub fn of(frame: u32, img: &[Vec3], width: usize, height: usize, exposure: f32, tone_map: crate::color::ToneMap) -> Thumb {
        let f = width.div_ceil(THUMB_MAX_WIDTH).max(1);
        let (tw, th) = Thumb::size(width, height);
        let mut rgb = Vec::with_capacity(tw * th * 3);
        for y in 0..th {
            for x in 0..tw {
                // The mean of the f × f block, in linear light (clipped at the image's edge).
                let mut sum = Vec3::ZERO;
                let mut n = 0.0;
                for yy in y * f..((y + 1) * f).min(height) {
                    for xx in x * f..((x + 1) * f).min(width) {
                        if let Some(c) = img.get(yy * width + xx) {
                            sum += *c;
                            n += 1.0;
                        }
                    }
                }
                rgb.extend(crate::color::to_srgb8(sum / f32::max(n, 1.0), exposure, tone_map));
            }
        }
        Thumb { frame, width: tw, height: th, rgb }
    }
}
