//! `write_gif` — the frames' 8-bit previews as `preview.gif`, looping, with the scene's
//! `output.gif_delay_ms` per frame.

use crate::io::write_bytes_atomic;
use crate::resources::Resources;
use crate::schedule::{Role, System};
use crate::{Error, Result};
use hecs::World;
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};

/// Encodes the previews kept by `write_frame`.
pub struct WriteGif;

impl System for WriteGif {
    fn name(&self) -> &'static str {
        "write_gif"
    }

    fn role(&self) -> Role {
        Role::Output
    }

    fn params(&self) -> serde_json::Value {
        "preview.gif".into()
    }

    fn run(&mut self, _world: &mut World, res: &mut Resources) -> Result<()> {
        let path = res.run_file("preview", "gif");
        let (w, h) = (res.camera.width, res.camera.height);
        let delay = Delay::from_numer_denom_ms(res.scene.output.gif_delay_ms, 1);
        let mut bytes = Vec::new();
        {
            let mut enc = GifEncoder::new_with_speed(&mut bytes, 10);
            enc.set_repeat(Repeat::Infinite).map_err(|e| Error::image(&path, e))?;
            for rgba in std::mem::take(&mut res.previews) {
                let img = RgbaImage::from_raw(w, h, rgba).ok_or_else(|| Error::image(&path, "preview has the wrong size"))?;
                enc.encode_frame(Frame::from_parts(img, 0, 0, delay)).map_err(|e| Error::image(&path, e))?;
            }
        }
        write_bytes_atomic(&path, &bytes)?;
        res.written.push(path);
        Ok(())
    }
}
