//! `write_frame` — writes the current framebuffer as `frames/NNNN.exr` and
//! `frames/NNNN.png` (the formats the scene's `output.formats` lists) and keeps an 8-bit
//! preview for the GIF. PNG = linear × 2^exposure, tone-mapped, sRGB-encoded.

use crate::color::srgb8_image;
use crate::envmap::io::write_exr;
use crate::io::{create_dir, write_atomic};
use crate::resources::Resources;
use crate::schedule::{Role, System};
use crate::{Error, Result};
use hecs::World;
use std::path::{Path, PathBuf};

/// Writes the current frame.
pub struct WriteFrame {
    /// Write `frames/NNNN.exr`.
    pub exr: bool,
    /// Write `frames/NNNN.png`.
    pub png: bool,
    /// Keep the 8-bit preview in [`Resources::previews`] for the GIF.
    pub keep_preview: bool,
}

/// `dir/frames/NNNN.ext` for frame `t`.
pub fn frame_path(dir: &Path, t: u32, ext: &str) -> PathBuf {
    dir.join("frames").join(format!("{t:04}.{ext}"))
}

impl System for WriteFrame {
    fn name(&self) -> &'static str {
        "write_frame"
    }

    fn role(&self) -> Role {
        Role::Output
    }

    fn params(&self) -> serde_json::Value {
        serde_json::json!({ "exr": self.exr, "png": self.png, "preview": self.keep_preview })
    }

    fn run(&mut self, _world: &mut World, res: &mut Resources) -> Result<()> {
        let (w, h) = (res.camera.width, res.camera.height);
        let t = res.frame;
        if let Some(k) = res.framebuffer.iter().position(|c| !c.is_finite()) {
            return Err(Error::NonFinite {
                what: format!("frame {t}, pixel ({}, {}): {}", k % w as usize, k / w as usize, res.framebuffer[k]),
            });
        }
        if self.exr || self.png {
            create_dir(&res.out_dir.join("frames"))?;
        }
        if self.exr {
            let p = frame_path(&res.out_dir, t, "exr");
            write_exr(&p, w as usize, h as usize, &res.framebuffer)?;
            res.written.push(p);
        }
        if !(self.png || self.keep_preview) {
            return Ok(());
        }
        let out = &res.scene.output;
        let rgb = srgb8_image(&res.framebuffer, out.exposure, out.tone_map);
        if self.png {
            let p = frame_path(&res.out_dir, t, "png");
            write_atomic(&p, |tmp| {
                image::save_buffer_with_format(tmp, &rgb, w, h, image::ExtendedColorType::Rgb8, image::ImageFormat::Png)
                    .map_err(|e| Error::image(&p, e))
            })?;
            res.written.push(p);
        }
        if self.keep_preview {
            let mut rgba = Vec::new();
            rgba.try_reserve_exact(4 * (w * h) as usize)
                .map_err(|_| Error::OutOfMemory { bytes: 4 * (w * h) as u64, what: "a GIF preview".into() })?;
            rgba.extend(rgb.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]));
            res.previews.push(rgba);
        }
        Ok(())
    }
}
