//! The frames of a video environment map, made on demand: a run holds a frame only while a
//! system uses it, so its memory does not grow with the length of the sequence.
//!
//! [`Vem::check`] runs before anything is written: every file of the frames a run touches
//! is looked at up front (a missing one, or one of another size than the first, is named);
//! with `decode` every such frame is decoded once as well (and dropped), so a truncated or
//! corrupt file is named before the first frame is written even when no sampler reads the
//! frames ahead of the renderer. Procedural sources (`SunSky`, `Constant`) and the one file
//! of `Static`/`Rotating` (decoded once and kept) have nothing to check per frame.

use super::io::dimensions;
use super::source::{finish_frame, load_unturned, pattern_path, Loaded};
use super::EnvMap;
use crate::scene::{Assets, EnvironmentConfig, InputConfig};
use crate::{Error, Result};
use rayon::prelude::*;
use std::sync::{Arc, Mutex, OnceLock};

/// The frames of a scene's environment, each made when asked for.
pub struct Vem {
    cfg: EnvironmentConfig,
    input: InputConfig,
    assets: Assets,
    /// The decoded file of `Static` and `Rotating` (shared by every frame, turned per frame).
    base: OnceLock<std::result::Result<Loaded, String>>,
    /// The last frame [`Vem::frame`] made: the per-frame systems of one frame share it.
    last: Mutex<Option<(u32, Arc<EnvMap>)>>,
}

impl Vem {
    /// The frames of `cfg`, decoded under `input`, files read from `assets`. Nothing is read yet.
    pub fn new(cfg: EnvironmentConfig, input: InputConfig, assets: Assets) -> Vem {
        Vem { cfg, input, assets, base: OnceLock::new(), last: Mutex::new(None) }
    }

    /// Make frame `t` (read, generated or turned), with the number of texels the input's
    /// `Zero` policy replaced in the file it read (0 for the kept file of `Static` and
    /// `Rotating` once it has been read). Not kept: the caller drops it when done.
    pub fn load(&self, t: u32) -> Result<Loaded> {
        let mut fresh = false;
        let (map, changed) = match &self.cfg {
            EnvironmentConfig::Static { path, .. } | EnvironmentConfig::Rotating { path, .. } => {
                let base = self.base.get_or_init(|| {
                    fresh = true;
                    load_unturned(&self.cfg, &self.input, &self.assets, 0).map_err(|e| e.to_string())
                });
                match base {
                    Ok((m, c)) => (m.clone(), if fresh { *c } else { 0 }),
                    Err(message) => return Err(Error::image(self.assets.display_path(path), message.clone())),
                }
            }
            _ => load_unturned(&self.cfg, &self.input, &self.assets, t)?,
        };
        Ok((finish_frame(&self.cfg, &self.assets, t, map)?, changed))
    }

    /// Frame `t`, shared with the other systems of the same frame: the last frame asked
    /// for is kept (one map), any other is made and replaces it.
    pub fn frame(&self, t: u32) -> Result<Arc<EnvMap>> {
        let mut last = self.last.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((k, m)) = last.as_ref() {
            if *k == t {
                return Ok(m.clone());
            }
        }
        // Drop the held frame first: at most one map is held beside the one being made.
        *last = None;
        let map = Arc::new(self.load(t)?.0);
        *last = Some((t, map.clone()));
        Ok(map)
    }

    /// Check the frames `range` before a run writes anything: every file exists and has the
    /// size of the first (headers only), and with `decode` every frame decodes (each made
    /// and dropped, in parallel). Errors name the file. Returns the frames' size and the
    /// texels the `Zero` policy replaced in what was decoded (the one file of `Static` and
    /// `Rotating`; with `decode`, every frame of a sequence).
    pub fn check(&self, range: std::ops::Range<u32>, decode: bool) -> Result<((usize, usize), u64)> {
        let first = range.start;
        let size = match &self.cfg {
            EnvironmentConfig::Sequence { pattern, start, .. } => {
                let name = |t: u32| pattern_path(pattern, start + t);
                let header = |t: u32| -> Result<(usize, usize)> {
                    let rel = name(t);
                    let shown = self.assets.display_path(&rel);
                    dimensions(&shown, &self.assets.read(&rel)?)
                };
                let size = header(first)?;
                let sizes: Vec<(u32, (usize, usize))> =
                    range.clone().into_par_iter().map(|t| header(t).map(|s| (t, s))).collect::<Result<_>>()?;
                if let Some((t, s)) = sizes.iter().find(|(_, s)| *s != size) {
                    return Err(Error::image(
                        self.assets.display_path(&name(*t)),
                        format!("frame {t} is {}×{} but frame {first} is {}×{}", s.0, s.1, size.0, size.1),
                    ));
                }
                size
            }
            _ => {
                let (m, changed) = self.load(first)?;
                return Ok(((m.width, m.height), changed));
            }
        };
        let mut changed = 0;
        if decode {
            changed = range.into_par_iter().map(|t| self.load(t).map(|l| l.1)).collect::<Result<Vec<u64>>>()?.iter().sum();
        }
        Ok((size, changed))
    }
}
