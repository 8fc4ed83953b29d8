//! `compare.gif` (and `compare-2.gif`, … for more than [`METHODS_PER_GIF`] methods): the
//! whole sequence, frame by frame, as the reference beside each method (their run 0), with
//! each method's signed difference from the reference below it, so flicker is seen and not
//! only measured. Every tile has the scene's exposure and tone map; the difference is of
//! display intensity (Rec. 709 luminance of the display-referred image, as the metrics'
//! `disp`), method − reference, on a diverging scale (blue: darker than the reference,
//! red: brighter) whose range is the same for every frame and method of a GIF.
//!
//! The tiles are the [`Thumb`]s the metrics family keeps of every frame while scoring (at
//! most [`crate::scoring::THUMB_MAX_WIDTH`] pixels wide), so no frame file is written.

use super::plot::{self, StripLayout, Tile};
use super::CompareReport;
use crate::io::write_bytes_atomic;
use crate::scoring::Thumb;
use crate::{Error, Result};
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};
use std::path::PathBuf;

/// Methods shown in one GIF; more go into `compare-2.gif`, `compare-3.gif`, …
pub const METHODS_PER_GIF: usize = 4;

/// Diverging scale: negative, zero and positive ends (ColorBrewer RdBu).
const NEG: [f32; 3] = [33.0, 102.0, 172.0];
const ZERO: [f32; 3] = [247.0, 247.0, 247.0];
const POS: [f32; 3] = [178.0, 24.0, 43.0];

/// The colour of a signed difference `d` on the scale `±range`.
pub fn diverging(d: f32, range: f32) -> [u8; 3] {
    let t = (d / range.max(1e-12)).clamp(-1.0, 1.0);
    let end = if t < 0.0 { NEG } else { POS };
    let a = t.abs();
    [0, 1, 2].map(|k| (ZERO[k] + (end[k] - ZERO[k]) * a).round() as u8)
}

/// Display intensity of an 8-bit sRGB pixel: luminance of its display-referred value.
fn display_intensity(p: &[u8]) -> f32 {
    let lin = |v: u8| {
        let x = v as f32 / 255.0;
        if x <= 0.040_45 {
            x / 12.92
        } else {
            ((x + 0.055) / 1.055).powf(2.4)
        }
    };
    0.2126 * lin(p[0]) + 0.7152 * lin(p[1]) + 0.0722 * lin(p[2])
}

/// Per pixel, method − reference display intensity.
fn difference(method: &Thumb, reference: &Thumb) -> Vec<f32> {
    method.rgb.chunks_exact(3).zip(reference.rgb.chunks_exact(3)).map(|(m, r)| display_intensity(m) - display_intensity(r)).collect()
}

/// The scale's range: the 99th percentile of |difference| over every frame and method of a
/// GIF, rounded up to 1, 2 or 5 × 10^k (at least 0.01).
fn range_of(diffs: &[Vec<Vec<f32>>]) -> f32 {
    let mut all: Vec<f32> = diffs.iter().flatten().flatten().map(|d| d.abs()).collect();
    if all.is_empty() {
        return 0.01;
    }
    let k = (all.len() * 99 / 100).min(all.len() - 1);
    let (_, q, _) = all.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    let q = q.max(0.01);
    let e = q.log10().floor();
    let m = [1.0, 2.0, 5.0, 10.0].into_iter().find(|m| m * 10f32.powf(e) >= q * 0.999).unwrap_or(10.0);
    m * 10f32.powf(e)
}

/// The range as a short decimal (`0.05`, not `0.049999997`).
fn range_label(range: f32) -> String {
    let decimals = (-(range.log10().floor() as i32)).max(0) as usize;
    format!("{range:.decimals$}")
}

/// The tiles of GIF frame `j`: the first row the reference and each method, the second the
/// scale's key under the reference and each method's difference under it.
fn frame_tiles(
    r: &CompareReport,
    j: usize,
    reference: &Thumb,
    methods: &[(String, &Thumb, Vec<f32>)],
    range: f32,
    key: &[u8],
) -> Vec<Tile> {
    let colours = plot::variant_colours(r);
    let t = reference.frame;
    let mut row0 =
        vec![Tile { lines: vec!["reference".into(), format!("frame {t} of {}", r.frames)], swatch: None, rgb: reference.rgb.clone() }];
    let mut row1 = vec![Tile {
        // The second line is the widest, so the range's digits never change the layout.
        lines: vec![format!("difference ±{}", range_label(range)), "blue: darker, red: brighter".into()],
        swatch: None,
        rgb: key.to_vec(),
    }];
    for (name, thumb, diff) in methods {
        let rmse = r
            .variants
            .iter()
            .find(|v| &v.name == name)
            .and_then(|v| v.runs.first())
            .and_then(|run| run.per_frame.get(j))
            .map(|f| f.rmse[1]);
        let swatch = colours.iter().find(|c| &c.0 == name).map(|c| c.1);
        row0.push(Tile {
            lines: vec![name.clone(), rmse.map_or(String::new(), |e| format!("RMSE {e:.4}"))],
            swatch,
            rgb: thumb.rgb.clone(),
        });
        row1.push(Tile {
            lines: vec![format!("{name} − ref."), "display intensity".into()],
            swatch,
            rgb: diff.iter().flat_map(|&d| diverging(d, range)).collect(),
        });
    }
    row0.extend(row1);
    row0
}

/// The scale's key: a horizontal ramp from −range (left) to +range (right).
fn key_tile(w: usize, h: usize) -> Vec<u8> {
    (0..h).flat_map(|_| (0..w).flat_map(move |x| diverging(2.0 * (x as f32 + 0.5) / w as f32 - 1.0, 1.0))).collect()
}

/// The layout every frame of a GIF uses: wide enough for the widest caption of any frame.
fn layout(frames: &[Vec<Tile>], w: usize, h: usize, cols: usize) -> StripLayout {
    frames.iter().map(|f| StripLayout::of(f, w, h, cols)).fold(StripLayout::of(&[], w, h, cols), |a, b| StripLayout {
        cell_w: a.cell_w.max(b.cell_w),
        band_h: a.band_h.max(b.band_h),
        ..b
    })
}

/// The GIF files for `methods` (names in report order): `compare.gif`, `compare-2.gif`, …
pub fn file_names(r: &CompareReport, methods: usize) -> Vec<PathBuf> {
    (0..methods.div_ceil(METHODS_PER_GIF))
        .map(|k| r.out_dir.join(if k == 0 { "compare.gif".to_string() } else { format!("compare-{}.gif", k + 1) }))
        .collect()
}

/// Write the animated strips: `reference` the reference's thumbs, `methods` each method's
/// run-0 thumbs (every frame, in order), `delay_ms` per frame. Returns the files written.
pub(super) fn write_gifs(r: &CompareReport, reference: &[Thumb], methods: &[(String, Vec<Thumb>)], delay_ms: u32) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    let Some(first) = reference.first() else { return Ok(files) };
    let (w, h) = (first.width, first.height);
    let key = key_tile(w, h);
    for (chunk, path) in methods.chunks(METHODS_PER_GIF).zip(file_names(r, methods.len())) {
        for (name, thumbs) in chunk {
            if thumbs.len() != reference.len() || thumbs.iter().any(|t| (t.width, t.height) != (w, h)) {
                return Err(Error::image(
                    &path,
                    format!("variant `{name}`: {} frames shrunk, the reference has {}", thumbs.len(), reference.len()),
                ));
            }
        }
        let diffs: Vec<Vec<Vec<f32>>> =
            chunk.iter().map(|(_, th)| th.iter().zip(reference).map(|(m, rf)| difference(m, rf)).collect()).collect();
        let range = range_of(&diffs);
        let frames: Vec<Vec<Tile>> = (0..reference.len())
            .map(|j| {
                let ms: Vec<(String, &Thumb, Vec<f32>)> =
                    chunk.iter().zip(&diffs).map(|((name, th), d)| (name.clone(), &th[j], d[j].clone())).collect();
                frame_tiles(r, j, &reference[j], &ms, range, &key)
            })
            .collect();
        let lay = layout(&frames, w, h, chunk.len() + 1);
        let (sw, sh) = lay.size(h);
        let mut bytes = Vec::new();
        {
            let mut enc = GifEncoder::new_with_speed(&mut bytes, 10);
            enc.set_repeat(Repeat::Infinite).map_err(|e| Error::image(&path, e))?;
            for tiles in &frames {
                let mut buf = vec![255u8; sw * sh * 3];
                plot::draw_tiles(&mut buf, (sw, sh), tiles, w, h, &lay).map_err(|e| Error::image(&path, e))?;
                let rgba: Vec<u8> = buf.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect();
                let img = RgbaImage::from_raw(sw as u32, sh as u32, rgba).ok_or_else(|| Error::image(&path, "frame has the wrong size"))?;
                enc.encode_frame(Frame::from_parts(img, 0, 0, Delay::from_numer_denom_ms(delay_ms, 1)))
                    .map_err(|e| Error::image(&path, e))?;
            }
        }
        write_bytes_atomic(&path, &bytes)?;
        files.push(path);
    }
    Ok(files)
}

/// Where GIF frame images lie in `compare.gif` (the first GIF), for images `w × h` (the
/// thumbs' size) and the report's captions: `(name, x, y, width, height)` of each image,
/// the reference and methods first, then the key and the differences.
pub fn image_cells(r: &CompareReport, names: &[String], w: usize, h: usize) -> Vec<(String, [usize; 4])> {
    let chunk: Vec<String> = names.iter().take(METHODS_PER_GIF).cloned().collect();
    let blank = Thumb { frame: 0, width: w, height: h, rgb: vec![0; w * h * 3] };
    let frames: Vec<Vec<Tile>> = (0..r.frames as usize)
        .map(|j| {
            let reference = Thumb { frame: j as u32, ..blank.clone() };
            let ms: Vec<(String, &Thumb, Vec<f32>)> = chunk.iter().map(|n| (n.clone(), &blank, vec![0.0; w * h])).collect();
            frame_tiles(r, j, &reference, &ms, 0.01, &[])
        })
        .collect();
    let lay = layout(&frames, w, h, chunk.len() + 1);
    let s = lay.scale;
    let labels = std::iter::once("reference".to_string())
        .chain(chunk.iter().cloned())
        .chain(std::iter::once("key".into()))
        .chain(chunk.iter().map(|n| format!("{n} − ref.")));
    labels
        .enumerate()
        .map(|(k, name)| {
            let (x, y) = lay.cell(k, h);
            (name, [x + (lay.cell_w - w * s) / 2, y + lay.band_h, w * s, h * s])
        })
        .collect()
}
