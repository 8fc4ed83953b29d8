//! What a run will cost before it pays: an estimate of its peak memory by its main terms,
//! the limit it is held to (`input.max_memory`), and fallible allocation for the large
//! buffers, so that running out of memory is an error like any other, never an abort; and
//! an estimate of the shadow rays ([`rays`]).

pub mod rays;

pub use rays::{estimate_rays, RayEstimate};

use crate::components::{Lifetime, Light, Sample};
use crate::envmap::io::dimensions;
use crate::envmap::source::pattern_path;
use crate::resources::PrimaryHit;
use crate::scene::{Assets, EnvironmentConfig, Format, GeometryConfig, Scene, Scoring};
use crate::{Error, Result};
use glam::Vec3;
use std::mem::size_of;

/// Bytes per sample of `shade_tiles`'s sum over lights: exact sums `3 × f64`, the shaded
/// value `3 × f32`, the block normal `3 × f32` and a miss's `(u, v)` `2 × f64`.
const SUM_BYTES_PER_SAMPLE: u64 = 24 + 12 + 12 + 16;

/// The default limit as a fraction of the machine's physical memory: leaves room for the
/// operating system, other programs and what the estimate does not count (the BVH, the
/// binary, allocator slack).
pub const DEFAULT_MEMORY_FRACTION: f64 = 0.4;

/// Bytes per sample of a clusterer that holds every sample's working state at once (the
/// k-means points, bounds, assignments and a sorted copy of the samples), measured on the
/// paper-sized sun-sky run (≈ 224 bytes per sample in all, sample and light included).
pub const CLUSTERING_BYTES_PER_SAMPLE: u64 = 160;

/// The process itself once it has run (binary, thread pool, allocator arenas, I/O
/// buffers): the peak of a bundled scene less its counted buffers is 10 MiB on `studio`
/// (one frame from a file) and 14 MiB on `compare-quick` (24 generated sky frames, whose
/// transient per-frame work is not a term of its own); the middle of the two is taken.
pub const RUNTIME_BYTES: u64 = 12 << 20;

/// Peak bytes per triangle of the meshes and the BVH while it is built (obvhs's builder
/// state, our decoded nodes and leaf packs, the mesh): measured on a 1 M-triangle sphere
/// (413 MiB peak).
pub const BVH_BYTES_PER_TRIANGLE: u64 = 400;

/// Peak bytes per triangle of a moving mesh beyond [`BVH_BYTES_PER_TRIANGLE`]: the mesh
/// at rest that every frame is posed from, and the last frame's posed mesh while the next
/// is made (corners, albedo and corner normals, 84 bytes each).
pub const MOVING_BYTES_PER_TRIANGLE: u64 = 2 * 84;

/// One term of the estimate.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Term {
    /// What is held.
    pub what: String,
    /// Bytes.
    pub bytes: u64,
    /// The scene field that drives it.
    pub field: &'static str,
}

/// A run's estimated peak memory, by term.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// The terms, largest first.
    pub terms: Vec<Term>,
}

impl Estimate {
    /// The estimate for `scene` as it will run (its schedule, frames and formats). Headers
    /// of the map files and the OBJ files are read (no pixels are decoded); a file that
    /// cannot be read drops its term, and the run reports the file.
    pub fn of(scene: &Scene) -> Estimate {
        let (w, h) = (scene.camera.width as u64, scene.camera.height as u64);
        let pixels = w * h;
        let n_sub = scene.camera.pixel_samples.max(1) as u64;
        // The G-buffer, the shaders' sample grid and the masks hold one entry per primary sample.
        let grid = pixels * n_sub;
        let rendered = scene.run.frames.end.saturating_sub(scene.run.frames.start) as u64;
        let geometry = !scene.geometry.is_empty();
        let lights = geometry && scene.schedule.shading.uses_lights();
        let sampled = lights && scene.run.lights.is_none();
        let mut terms = vec![
            Term { what: "the process (binary, threads, allocator)".into(), bytes: RUNTIME_BYTES, field: "" },
            Term {
                what: format!("framebuffer ({w}×{h} RGB f32)"), bytes: pixels * size_of::<Vec3>() as u64, field: "camera.width/height"
            },
            Term {
                what: format!("G-buffer ({w}×{h}×{n_sub} primary hits)"),
                bytes: grid * size_of::<PrimaryHit>() as u64,
                field: "camera.width/height/pixel_samples",
            },
        ];
        if n_sub > 1 {
            terms.push(Term {
                what: format!("the sample grid before the box filter ({w}×{h}×{n_sub} RGB f32)"),
                bytes: grid * size_of::<Vec3>() as u64,
                field: "camera.pixel_samples",
            });
        }
        if lights {
            // `shade_tiles`'s sum over lights on 8×8 blocks: per sample its exact sums (3 f64),
            // the shaded value (RGB f32), the normal (3 f32) and a miss's (u, v) (2 f64).
            let s = n_sub.isqrt();
            let samples = (w * s).div_ceil(8) * (h * s).div_ceil(8) * 64;
            terms.push(Term {
                what: format!("the sum over lights ({samples} samples in 8×8 blocks, {SUM_BYTES_PER_SAMPLE} bytes each)"),
                bytes: samples * SUM_BYTES_PER_SAMPLE,
                field: "camera.width/height/pixel_samples",
            });
        }
        if scene.output.formats.contains(&Format::Gif) {
            terms.push(Term {
                what: format!("GIF previews ({rendered} frames of {w}×{h} RGBA)"),
                bytes: rendered * pixels * 4,
                field: "camera.width/height",
            });
        }
        // Frames are made on demand (`Vem`): sampling and the Voronoi passes hold one per
        // thread, the per-frame stage one (plus the one being made).
        let held = (rayon::current_num_threads() as u64).max(2).min(scene.frame_count as u64);
        if scene.run.scoring != Scoring::None {
            let f = scene.frame_count as u64;
            terms.push(Term {
                what: format!("the reference's intensities ({f} frames × 2 of {w}×{h} f32)"),
                bytes: f * 2 * pixels * 4,
                field: "camera.width/height",
            });
            // The pixels that see geometry: one mask per frame when the scene moves.
            let m = if scene.holds_still() { 1 } else { f };
            terms.push(Term {
                what: format!("the reference's surface masks ({m} of {w}×{h} bool)"),
                bytes: m * pixels,
                field: "camera.width/height",
            });
            // Every frame shrunk for compare's animation: the reference's and this run's.
            let (tw, th) = crate::scoring::Thumb::size(w as usize, h as usize);
            terms.push(Term {
                what: format!("frames shrunk for compare.gif (2 × {f} of {tw}×{th} RGB8)"),
                bytes: 2 * f * (tw * th * 3) as u64,
                field: "camera.width/height",
            });
        }
        if geometry && scene.schedule.shading.samples_per_pixel().is_some() {
            // Two half-sample sums (RGB f64) per primary sample, and the estimate and its
            // half difference (RGB f32) on the sample grid.
            terms.push(Term {
                what: format!("the per-pixel estimator's sums ({w}×{h}×{n_sub} samples)"),
                bytes: grid * (2 * 24 + 2 * size_of::<Vec3>() as u64),
                field: "shading",
            });
        }
        if geometry {
            let tris: u64 = scene.geometry.iter().map(|g| triangles(g, &scene.assets)).sum();
            terms.push(Term {
                what: format!("meshes and BVH ({tris} triangles)"),
                bytes: tris * BVH_BYTES_PER_TRIANGLE,
                field: "geometry",
            });
            let moving: u64 = scene.moving_geometry().iter().map(|&k| triangles(&scene.geometry[k], &scene.assets)).sum();
            if moving > 0 {
                terms.push(Term {
                    what: format!("moving meshes at rest and posed ({moving} triangles)"),
                    bytes: moving * MOVING_BYTES_PER_TRIANGLE,
                    field: "geometry[k].motion",
                });
            }
        }
        if let Some((texels, source)) = texels(&scene.environment, &scene.assets) {
            terms.push(Term {
                what: format!("VEM frames held at once ({held} of {texels} texels{source}, made on demand)"),
                bytes: held * texels * size_of::<Vec3>() as u64,
                field: "environment",
            });
        }
        let reuse = lights
            && scene.schedule.shading.reads_visibility_masks()
            && scene.run.reuse_visibility
            && scene.holds_still()
            && (scene.run.lights.is_some()
                || scene.schedule.shading.masks_up_front()
                || (scene.schedule.clusterer().lights_persist() && !scene.schedule.clusterer().lights_move()));
        if reuse && sampled {
            // At most every light alive at once: the bound, whatever lifetimes the clustering
            // finds (and what masks traced up front hold: every light of the run).
            let n = scene.schedule.clusterer().lights_made(scene.frame_count, scene.schedule.sampler().samples_per_frame(), 1.0) as u64;
            let s = scene.camera.pixel_samples.max(1).isqrt() as u64;
            let words = (w * s).div_ceil(8) * (h * s).div_ceil(8);
            terms.push(Term {
                what: format!("visibility masks (at most {n} lights alive)"),
                bytes: n * words * 8,
                field: "camera.width/height",
            });
        }
        if sampled {
            let n = scene.frame_count as u64 * scene.schedule.sampler().samples_per_frame() as u64;
            let light = (size_of::<Light>() + size_of::<Lifetime>()) as u64;
            let per = size_of::<Sample>() as u64
                + light
                + if scene.schedule.clusterer().lights_persist() { CLUSTERING_BYTES_PER_SAMPLE } else { 0 };
            terms.push(Term {
                what: format!("samples and lights ({n} samples, {per} bytes each)"),
                bytes: n * per,
                field: scene.schedule.sampler().count_field(),
            });
        }
        terms.sort_by(|a, b| b.bytes.cmp(&a.bytes));
        Estimate { terms }
    }

    /// The sum of the terms, bytes.
    pub fn total(&self) -> u64 {
        self.terms.iter().map(|t| t.bytes).sum()
    }

    /// One line per term, largest first, and the total.
    pub fn describe(&self) -> String {
        let mut s = String::from("estimated peak memory:\n");
        for t in &self.terms {
            let field = if t.field.is_empty() { String::new() } else { format!(" ({})", t.field) };
            s.push_str(&format!("  {:>10}  {}{field}\n", bytes(t.bytes), t.what));
        }
        s.push_str(&format!("  {:>10}  total\n", bytes(self.total())));
        s
    }
}

/// Texels of one environment frame, from the scene or from the first file's header, with
/// `", <file>"` naming the file it came from.
fn texels(env: &EnvironmentConfig, assets: &Assets) -> Option<(u64, String)> {
    let file = match env {
        EnvironmentConfig::SunSky { width, height, .. } | EnvironmentConfig::Constant { width, height, .. } => {
            return Some((*width as u64 * *height as u64, String::new()))
        }
        EnvironmentConfig::Sequence { pattern, start, .. } => pattern_path(pattern, *start),
        EnvironmentConfig::Static { path, .. } | EnvironmentConfig::Rotating { path, .. } => path.clone(),
    };
    let shown = assets.display_path(&file);
    let (w, h) = dimensions(&shown, &assets.read(&file).ok()?).ok()?;
    Some((w as u64 * h as u64, format!(", {}", shown.display())))
}

/// Triangles a geometry entry makes: counted from the OBJ's faces, or the primitive's
/// tessellation.
fn triangles(g: &GeometryConfig, assets: &Assets) -> u64 {
    match g {
        GeometryConfig::Obj { path, .. } => {
            let text = assets.read(path).map(|b| String::from_utf8_lossy(&b).into_owned()).unwrap_or_default();
            text.lines()
                .filter_map(|l| l.trim_start().strip_prefix("f "))
                .map(|f| f.split_whitespace().count().saturating_sub(2) as u64)
                .sum()
        }
        GeometryConfig::Plane { .. } | GeometryConfig::Quad { .. } => 2,
        GeometryConfig::Box { .. } => 12,
        GeometryConfig::Sphere { segments, .. } => {
            let (ns, nr) = (*segments.max(&3) as u64, (*segments as u64 / 2).max(2));
            ns * (2 * nr - 2)
        }
    }
}

/// Bytes as a short human number (`12.9 GiB`).
pub fn bytes(n: u64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut x = n as f64;
    let mut u = 0;
    while x >= 1024.0 && u + 1 < units.len() {
        x /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{n} B")
    } else {
        format!("{x:.1} {}", units[u])
    }
}

/// Physical memory of the machine, bytes (`MemTotal`), where the OS tells it.
pub fn physical_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kb: u64 = s.lines().find(|l| l.starts_with("MemTotal:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// The limit a scene's runs are held to: `input.max_memory`, else
/// [`DEFAULT_MEMORY_FRACTION`] of the physical memory (`None`: unknown, no limit).
pub fn limit(scene: &Scene) -> Option<u64> {
    scene.input.max_memory.or_else(|| physical_memory().map(|m| (m as f64 * DEFAULT_MEMORY_FRACTION) as u64))
}

/// Refuse a run whose estimate exceeds the limit, naming its dominant term and field.
pub fn check(scene: &Scene, estimate: &Estimate) -> Result<()> {
    let Some(limit) = limit(scene) else { return Ok(()) };
    if estimate.total() <= limit {
        return Ok(());
    }
    let top = &estimate.terms[0];
    Err(Error::TooBig {
        path: scene.path.clone(),
        field: top.field.to_string(),
        message: format!(
            "the run needs ≈ {} (its largest term: {} for {}), over the limit of {}; lower {}, or raise `input.max_memory`, or pass --force",
            bytes(estimate.total()),
            bytes(top.bytes),
            top.what,
            bytes(limit),
            top.field
        ),
    })
}

/// Make sure `bytes` can be had before storage that cannot fail gracefully grows by about
/// that much (hecs's component storage): reserve them, and give them back. An
/// [`Error::OutOfMemory`] naming `what` if they cannot; honours `DIBL_ALLOC_LIMIT` too.
pub fn ensure_available(bytes: u64, what: &str) -> Result<()> {
    let oom = || Error::OutOfMemory { bytes, what: what.to_string() };
    if alloc_limit().is_some_and(|limit| bytes > limit) {
        return Err(oom());
    }
    // Reserved, not written: no page is touched, so the probe does not raise the peak.
    Vec::<u8>::new().try_reserve_exact(bytes as usize).map_err(|_| oom())
}

/// The test hook's limit on one allocation, bytes (`DIBL_ALLOC_LIMIT`).
fn alloc_limit() -> Option<u64> {
    std::env::var("DIBL_ALLOC_LIMIT").ok().and_then(|s| s.parse::<u64>().ok())
}

/// A vector of `n` copies of `value`, or [`Error::OutOfMemory`] naming `what` when the
/// allocation fails. The environment variable `DIBL_ALLOC_LIMIT` (bytes) makes larger
/// allocations fail, to test the error path.
pub fn try_vec<T: Clone>(n: usize, value: T, what: &str) -> Result<Vec<T>> {
    let need = (n as u64).saturating_mul(size_of::<T>() as u64);
    let oom = || Error::OutOfMemory { bytes: need, what: what.to_string() };
    if alloc_limit().is_some_and(|limit| need > limit) {
        return Err(oom());
    }
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| oom())?;
    v.resize(n, value);
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_print_short() {
        assert_eq!(bytes(512), "512 B");
        assert_eq!(bytes(3 << 20), "3.0 MiB");
        assert_eq!(bytes(51_539_607_552), "48.0 GiB");
    }

    #[test]
    fn an_impossible_allocation_is_an_error() {
        let e = try_vec(usize::MAX / 8, 0u64, "test buffer").unwrap_err();
        assert!(e.to_string().contains("out of memory allocating") && e.to_string().contains("test buffer"), "{e}");
    }
}
