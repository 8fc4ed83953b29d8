//! Text on 8-bit RGB figures (`compare`'s plots, preview strips and animation, the output
//! family's `lights.png`): the built-in DejaVu Sans registered with plotters once, text
//! measured before it is placed (so captions are sized to fit, never cut), and drawn onto
//! an RGB8 buffer.

use plotters::prelude::*;
use plotters::style::FontStyle;
use std::sync::OnceLock;

/// The family name the built-in font is registered under.
pub const FONT: &str = "sans-serif";

/// Register the built-in font once; every figure calls this before drawing text.
pub fn register_font() -> Result<(), String> {
    static DONE: OnceLock<bool> = OnceLock::new();
    if *DONE.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()) {
        Ok(())
    } else {
        Err("the built-in font could not be loaded".into())
    }
}

/// Width and height in pixels of `text` drawn at `px` pixels (the font's size), as
/// plotters lays it out. Requires [`register_font`].
pub fn text_size(text: &str, px: f64) -> (u32, u32) {
    (FONT, px).into_font().box_size(text).unwrap_or((0, 0))
}

/// Draw `text` with its top-left corner at `(x, y)`, `px` pixels high, in `colour`, onto the
/// RGB8 image `rgb` of `size` pixels (anything outside the image is dropped).
pub fn draw_text(rgb: &mut [u8], size: (u32, u32), text: &str, (x, y): (i32, i32), px: f64, colour: [u8; 3]) -> Result<(), String> {
    register_font()?;
    let root = BitMapBackend::with_buffer(rgb, size).into_drawing_area();
    let style = (FONT, px).into_font().color(&RGBColor(colour[0], colour[1], colour[2]));
    root.draw(&Text::new(text.to_string(), (x, y), style)).map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// Fill the rectangle `[x0, x0 + w) × [y0, y0 + h)` of an RGB8 image `width` pixels wide
/// (clipped to the image) with `colour`.
pub fn fill_rect(rgb: &mut [u8], width: usize, (x0, y0): (usize, usize), (w, h): (usize, usize), colour: [u8; 3]) {
    let height = rgb.len() / 3 / width.max(1);
    for y in y0..(y0 + h).min(height) {
        for x in x0..(x0 + w).min(width) {
            rgb[(y * width + x) * 3..][..3].copy_from_slice(&colour);
        }
    }
}
