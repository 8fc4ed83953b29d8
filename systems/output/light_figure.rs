//! `write_light_figure` — the paper's Figures 4 and 5: for five consecutive frames, the
//! lat-long environment frame with a marker on each light alive in that frame, its radius
//! growing with the light's luminance. Written as one strip, `lights.png`, frames top to
//! bottom. Persistent (clustered) lights stay put from row to row; per-frame samples jump.
//!
//! Each frame has a label band (frame, lights alive), and a legend under the frames says
//! what the colours and sizes mean. Small maps are drawn scaled up (panels at least
//! [`MIN_PANEL_W`] pixels wide), large ones scaled down (at most [`MAX_PANEL_W`]).
//!
//! Each row is exposed so its 99th-percentile luminance maps to white before the tone map,
//! so the sky stays visible beside a sun 10⁵ times brighter.

use crate::color::{luminance, to_srgb8, ToneMap};
use crate::components::{Lifetime, Light};
use crate::envmap::{dir_to_uv, EnvMap};
use crate::figure;
use crate::io::write_atomic;
use crate::resources::Resources;
use crate::schedule::{Role, System};
use crate::{Error, Result};
use hecs::World;
use std::sync::Arc;

/// Frames in the figure.
pub const FIGURE_FRAMES: u32 = 5;

/// Writes `lights.png`.
pub struct WriteLightFigure;

impl System for WriteLightFigure {
    fn name(&self) -> &'static str {
        "write_light_figure"
    }

    fn role(&self) -> Role {
        Role::Output
    }

    fn params(&self) -> serde_json::Value {
        format!("lights.png, {FIGURE_FRAMES} consecutive frames around the middle").into()
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let (a, b) = (res.frames.start, res.frames.end);
        let n = FIGURE_FRAMES.min(b - a);
        let first = (a + (b - a) / 2).saturating_sub(n / 2).max(a).min(b - n);
        // The figure's few frames, made again (no frame is held past its use).
        let maps: Vec<(u32, Arc<EnvMap>)> = (first..first + n).map(|t| Ok((t, Arc::new(res.vem.load(t)?.0)))).collect::<Result<_>>()?;
        let lights: Vec<(Light, Lifetime)> = world.query::<(&Light, &Lifetime)>().iter().map(|(l, t)| (*l, *t)).collect();
        let Some((_, m0)) = maps.first() else { return Ok(()) };
        let path = res.run_file("lights", "png");
        let (img, w, h) = draw(&maps, &lights, (m0.width, m0.height)).map_err(|e| Error::image(&path, e))?;
        write_atomic(&path, |tmp| {
            image::save_buffer_with_format(tmp, &img, w, h, image::ExtendedColorType::Rgb8, image::ImageFormat::Png)
                .map_err(|e| Error::image(&path, e))
        })?;
        res.written.push(path);
        Ok(())
    }
}

/// The width a frame's panel is drawn at for a map `w` texels wide: small maps scaled up by a
/// whole factor to at least [`MIN_PANEL_W`], large ones down to [`MAX_PANEL_W`].
pub fn panel_size(w: usize, h: usize) -> (usize, usize) {
    let (w, h) = (w.max(1), h.max(1));
    if w < MIN_PANEL_W {
        let k = MIN_PANEL_W.div_ceil(w);
        (w * k, h * k)
    } else if w > MAX_PANEL_W {
        (MAX_PANEL_W, (h * MAX_PANEL_W / w).max(1))
    } else {
        (w, h)
    }
}

/// Narrowest and widest panel, pixels.
pub const MIN_PANEL_W: usize = 512;
/// Widest panel, pixels.
pub const MAX_PANEL_W: usize = 1024;
/// Height of each frame's label band and of each legend line, pixels.
const BAND_H: usize = 24;
const TEXT_PX: f64 = 15.0;
const PERSISTENT: [u8; 3] = [255, 40, 40];
const ONE_FRAME: [u8; 3] = [40, 255, 60];
const LEGEND: [&str; 3] = [
    "persistent light (alive in more than one frame)",
    "one-frame light (a fresh sample of this frame)",
    "ring size grows with luminance: radius \u{221d} 1.5 + 5\u{b7}\u{221a}(luminance / brightest)",
];

/// The figure as RGB8 with its size: per frame a label band and the panel, then the legend.
fn draw(
    maps: &[(u32, Arc<EnvMap>)],
    lights: &[(Light, Lifetime)],
    native: (usize, usize),
) -> std::result::Result<(Vec<u8>, u32, u32), String> {
    figure::register_font()?;
    let (pw, ph) = panel_size(native.0, native.1);
    let legend_w = LEGEND.iter().map(|l| figure::text_size(l, TEXT_PX).0 as usize + 40).max().unwrap_or(0);
    let w = pw.max(legend_w);
    let height = maps.len() * (BAND_H + ph) + LEGEND.len() * BAND_H + 8;
    let mut img = vec![255u8; w * height * 3];
    let size = (w as u32, height as u32);
    let max_lum = lights.iter().map(|(l, _)| luminance(l.radiance)).fold(0.0f32, f32::max);
    // Rings grow with the panel, so they stay visible on a scaled-up map.
    let k = (pw as f32 / 256.0).max(1.0);
    for (row, (t, map)) in maps.iter().enumerate() {
        let y0 = row * (BAND_H + ph);
        figure::fill_rect(&mut img, w, (0, y0), (w, BAND_H), [30, 30, 30]);
        let alive: Vec<&(Light, Lifetime)> = lights.iter().filter(|(_, life)| life.contains(*t)).collect();
        let persistent = alive.iter().filter(|(_, life)| life.frames() > 1).count();
        let label = format!("frame {t}: {} lights ({persistent} persistent, {} one-frame)", alive.len(), alive.len() - persistent);
        figure::draw_text(&mut img, size, &label, (6, y0 as i32 + 4), TEXT_PX, [255, 255, 255])?;
        let mut lum: Vec<f32> = map.texels.iter().map(|&c| luminance(c)).collect();
        lum.sort_by(|x, y| x.total_cmp(y));
        let white = lum[(lum.len() * 99 / 100).min(lum.len() - 1)].max(1e-12);
        let exposure = -white.log2();
        let py = y0 + BAND_H;
        for y in 0..ph {
            for x in 0..pw {
                let c = map.texel(x * map.width / pw, y * map.height / ph);
                img[((py + y) * w + x) * 3..][..3].copy_from_slice(&to_srgb8(c, exposure, ToneMap::Reinhard));
            }
        }
        for (l, life) in alive {
            let uv = dir_to_uv(l.dir);
            let r = k * if max_lum > 0.0 { 1.5 + 5.0 * (luminance(l.radiance) / max_lum).max(0.0).sqrt() } else { 2.0 };
            let colour = if life.frames() > 1 { PERSISTENT } else { ONE_FRAME };
            for dr in 0..(k.round() as i32).max(1) {
                ring(&mut img, (w, pw), (uv.x * pw as f32, py as f32 + uv.y * ph as f32), r - dr as f32, colour, (py, py + ph));
            }
        }
    }
    let ly = maps.len() * (BAND_H + ph) + 4;
    for (i, text) in LEGEND.iter().enumerate() {
        let y = ly + i * BAND_H;
        let cy = (y + BAND_H / 2) as f32;
        let colour = [PERSISTENT, ONE_FRAME, [120, 120, 120]][i];
        let r = if i == 2 { 8.0 } else { 6.0 };
        for dr in 0..2 {
            ring(&mut img, (w, w), (16.0, cy), r - dr as f32, colour, (y, y + BAND_H));
        }
        if i == 2 {
            ring(&mut img, (w, w), (16.0, cy), 3.0, colour, (y, y + BAND_H));
        }
        figure::draw_text(&mut img, size, text, (32, y as i32 + 4), TEXT_PX, [0, 0, 0])?;
    }
    Ok((img, size.0, size.1))
}

/// A one-pixel ring of radius `r` around `(cx, cy)` on an RGB8 image `dims.0` wide,
/// wrapping in x at `dims.1` (the panel's width: longitude wraps), clipped to rows `ys`.
fn ring(img: &mut [u8], dims: (usize, usize), (cx, cy): (f32, f32), r: f32, colour: [u8; 3], ys: (usize, usize)) {
    let (w, wrap) = (dims.0, dims.1 as i32);
    let steps = (r * 8.0).ceil().max(8.0) as i32;
    for s in 0..steps {
        let a = s as f32 / steps as f32 * std::f32::consts::TAU;
        let x = (cx + r * a.cos()).floor() as i32;
        let y = (cy + r * a.sin()).floor() as i32;
        if y >= ys.0 as i32 && y < ys.1 as i32 {
            let x = x.rem_euclid(wrap) as usize;
            img[(y as usize * w + x) * 3..][..3].copy_from_slice(&colour);
        }
    }
}
