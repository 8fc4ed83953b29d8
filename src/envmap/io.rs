//! Reading and writing lat-long frames: OpenEXR (any channel type, converted to f32) and
//! Radiance HDR in, OpenEXR (f32 RGB) out.

use super::EnvMap;
use crate::{Error, Result};
use glam::Vec3;
use std::io::Cursor;
use std::path::Path;

/// Largest map accepted by default, in texels (2²⁸ ≈ 268 M, 3 GiB as f32 RGB). Checked
/// against the file's header before any pixel storage is allocated.
pub const DEFAULT_MAX_TEXELS: u64 = 1 << 28;

/// Decode an environment frame from the bytes of an `.exr` or `.hdr` file; `path` names it
/// in errors and picks the format by extension.
pub fn decode_env(path: &Path, bytes: &[u8], max_texels: u64) -> Result<EnvMap> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let map = match ext.as_str() {
        "exr" => decode_exr(path, bytes, max_texels)?,
        "hdr" | "pic" | "rgbe" => decode_hdr(path, bytes, max_texels)?,
        _ => return Err(Error::image(path, format!("unknown environment format `.{ext}` (expected .exr or .hdr)"))),
    };
    if map.width == 0 || map.height == 0 {
        return Err(Error::image(path, "image has no pixels"));
    }
    Ok(map)
}

struct Pixels {
    width: usize,
    height: usize,
    texels: Vec<Vec3>,
}

/// Width and height of an `.exr` or `.hdr` map from its header alone (no pixel is decoded).
pub fn dimensions(path: &Path, bytes: &[u8]) -> Result<(usize, usize)> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "exr" => {
            let meta =
                exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false).map_err(|e| Error::image(path, format!("EXR: {e}")))?;
            let size = meta.headers.first().map(|h| h.layer_size).ok_or_else(|| Error::image(path, "EXR: no layer"))?;
            Ok((size.width(), size.height()))
        }
        _ => {
            let d = image::codecs::hdr::HdrDecoder::new(Cursor::new(bytes)).map_err(|e| Error::image(path, e))?;
            let m = d.metadata();
            Ok((m.width as usize, m.height as usize))
        }
    }
}

fn decode_exr(path: &Path, bytes: &[u8], max_texels: u64) -> Result<EnvMap> {
    use exr::prelude::{ReadChannels as _, ReadLayers as _};
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            move |size: exr::math::Vec2<usize>, _channels: &exr::image::RgbaChannels| {
                let (w, h) = (size.width(), size.height());
                // Refuse a huge header before allocating: leave the storage empty and report below.
                let texels = if (w as u64).saturating_mul(h as u64) <= max_texels {
                    // An allocation that fails leaves the storage empty, reported below.
                    crate::budget::try_vec(w * h, Vec3::ZERO, "an EXR map").unwrap_or_default()
                } else {
                    Vec::new()
                };
                Pixels { width: w, height: h, texels }
            },
            |px: &mut Pixels, pos: exr::math::Vec2<usize>, (r, g, b, _a): (f32, f32, f32, f32)| {
                if !px.texels.is_empty() {
                    px.texels[pos.y() * px.width + pos.x()] = Vec3::new(r, g, b);
                }
            },
        )
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_buffered(Cursor::new(bytes))
        .map_err(|e| Error::image(path, format!("EXR: {e}")))?;
    let px = image.layer_data.channel_data.pixels;
    check_size(path, px.width, px.height, max_texels)?;
    if px.texels.len() != px.width * px.height {
        return Err(Error::OutOfMemory { bytes: (px.width * px.height * 12) as u64, what: format!("the map {}", path.display()) });
    }
    Ok(EnvMap::new(px.width, px.height, px.texels))
}

fn decode_hdr(path: &Path, bytes: &[u8], max_texels: u64) -> Result<EnvMap> {
    use image::ImageDecoder;
    let decoder = image::codecs::hdr::HdrDecoder::new(Cursor::new(bytes)).map_err(|e| Error::image(path, format!("HDR: {e}")))?;
    let (w, h) = decoder.dimensions();
    check_size(path, w as usize, h as usize, max_texels)?;
    let img = image::DynamicImage::from_decoder(decoder).map_err(|e| Error::image(path, format!("HDR: {e}")))?.into_rgb32f();
    let texels = img.pixels().map(|p| Vec3::new(p.0[0], p.0[1], p.0[2])).collect();
    Ok(EnvMap::new(w as usize, h as usize, texels))
}

fn check_size(path: &Path, w: usize, h: usize, max_texels: u64) -> Result<()> {
    let n = (w as u64).saturating_mul(h as u64);
    if n > max_texels {
        return Err(Error::image(
            path,
            format!("{w}×{h} = {n} texels exceeds the limit of {max_texels} (raise `input.max_texels` in the scene file to accept it)"),
        ));
    }
    Ok(())
}

/// Write linear RGB as a 32-bit float OpenEXR file, atomically. Refuses non-finite values.
pub fn write_exr(path: &Path, width: usize, height: usize, rgb: &[Vec3]) -> Result<()> {
    if let Some(k) = rgb.iter().position(|c| !c.is_finite()) {
        return Err(Error::NonFinite { what: format!("{} at pixel ({}, {})", path.display(), k % width, k / width) });
    }
    crate::io::write_atomic(path, |tmp| {
        use exr::prelude::{Image, SpecificChannels, WritableImage};
        let channels = SpecificChannels::rgb(|exr::math::Vec2(x, y): exr::math::Vec2<usize>| {
            let c: Vec3 = rgb[y * width + x];
            (c.x, c.y, c.z)
        });
        Image::from_channels((width, height), channels)
            .write()
            .non_parallel()
            .to_file(tmp)
            .map_err(|e| Error::image(path, format!("EXR: {e}")))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exr_round_trip_is_exact() {
        let dir = std::env::temp_dir().join(format!("dibl-exr-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.exr");
        let texels: Vec<Vec3> = (0..12).map(|k| Vec3::new(k as f32, 1e6 * k as f32, 1.0 / (k + 1) as f32)).collect();
        write_exr(&path, 4, 3, &texels).unwrap();
        let map = decode_env(&path, &std::fs::read(&path).unwrap(), DEFAULT_MAX_TEXELS).unwrap();
        assert_eq!((map.width, map.height), (4, 3));
        assert_eq!(map.texels, texels);
        let err = decode_env(&path, &std::fs::read(&path).unwrap(), 11).unwrap_err();
        assert!(err.to_string().contains("exceeds the limit"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn non_finite_is_refused() {
        let path = std::env::temp_dir().join("dibl-never-written.exr");
        let err = write_exr(&path, 1, 1, &[Vec3::new(f32::NAN, 0.0, 0.0)]).unwrap_err();
        assert!(matches!(err, Error::NonFinite { .. }));
        assert!(!path.exists());
    }
}
