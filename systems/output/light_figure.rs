//! `write_light_figure` — the paper's Figures 4 and 5: for five consecutive frames, the
//! lat-long environment frame with a marker on each light alive in that frame, its radius
//! growing with the light's luminance. Written as one strip, `lights.png`, frames top to
//! bottom. Persistent (clustered) lights stay put from row to row; per-frame samples jump.
//!
//! Each row is exposed so its 99th-percentile luminance maps to white before the tone map,
//! so the sky stays visible beside a sun 10⁵ times brighter.

use crate::color::{luminance, to_srgb8, ToneMap};
use crate::components::{EnvFrame, Lifetime, Light};
use crate::envmap::{dir_to_uv, EnvMap};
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
        let mut maps: Vec<(u32, Arc<EnvMap>)> =
            world.query::<&EnvFrame>().iter().filter(|f| (first..first + n).contains(&f.index)).map(|f| (f.index, f.map.clone())).collect();
        maps.sort_by_key(|m| m.0);
        let lights: Vec<(Light, Lifetime)> = world.query::<(&Light, &Lifetime)>().iter().map(|(l, t)| (*l, *t)).collect();
        let max_lum = lights.iter().map(|(l, _)| luminance(l.radiance)).fold(0.0f32, f32::max);
        let Some((_, m0)) = maps.first() else { return Ok(()) };
        let (w, h) = (m0.width.max(64), m0.height.max(32));
        let mut img = image::RgbImage::new(w as u32, (h * maps.len()) as u32);
        for (row, (t, map)) in maps.iter().enumerate() {
            let mut lum: Vec<f32> = map.texels.iter().map(|&c| luminance(c)).collect();
            lum.sort_by(|x, y| x.total_cmp(y));
            let white = lum[(lum.len() * 99 / 100).min(lum.len() - 1)].max(1e-12);
            let exposure = -white.log2();
            for y in 0..h {
                for x in 0..w {
                    let c = map.texel(x * map.width / w, y * map.height / h);
                    img.put_pixel(x as u32, (row * h + y) as u32, image::Rgb(to_srgb8(c, exposure, ToneMap::Reinhard)));
                }
            }
            for (l, life) in lights.iter().filter(|(_, life)| life.contains(*t)) {
                let uv = dir_to_uv(l.dir);
                let r = if max_lum > 0.0 { 1.5 + 5.0 * (luminance(l.radiance) / max_lum).max(0.0).sqrt() } else { 2.0 };
                let long_lived = life.frames() > 1;
                let colour = if long_lived { [255, 40, 40] } else { [40, 255, 60] };
                ring(&mut img, uv.x * w as f32, (row * h) as f32 + uv.y * h as f32, r, colour, (row * h, (row + 1) * h));
            }
        }
        let path = res.run_file("lights", "png");
        write_atomic(&path, |tmp| img.save_with_format(tmp, image::ImageFormat::Png).map_err(|e| Error::image(&path, e)))?;
        res.written.push(path);
        Ok(())
    }
}

/// A one-pixel ring of radius `r` around `(cx, cy)`, wrapping in x, clipped to rows `ys`.
fn ring(img: &mut image::RgbImage, cx: f32, cy: f32, r: f32, colour: [u8; 3], ys: (usize, usize)) {
    let w = img.width() as i32;
    let steps = (r * 8.0).ceil() as i32;
    for s in 0..steps {
        let a = s as f32 / steps as f32 * std::f32::consts::TAU;
        let x = (cx + r * a.cos()).floor() as i32;
        let y = (cy + r * a.sin()).floor() as i32;
        if y >= ys.0 as i32 && y < ys.1 as i32 {
            img.put_pixel(x.rem_euclid(w) as u32, y as u32, image::Rgb(colour));
        }
    }
}
