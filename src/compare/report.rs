//! The files `compare` writes: `report.md`, `report.csv`, `report-frames.csv`,
//! `report.json`, the plots and the preview strips.

use super::{plot, CompareReport, VariantSummary};
use crate::color::to_srgb8;
use crate::io::{write_atomic, write_bytes_atomic};
use crate::systems::metrics::REL_MSE_EPSILON;
use crate::{Error, Result};
use glam::Vec3;
use std::fmt::Write as _;
use std::path::Path;

/// The metric definitions, one sentence each (copied into `report.md` and `report.json`).
pub fn definitions() -> Vec<String> {
    vec![
        "Intensity `lin` = 2^exposure · luminance(linear RGB); `disp` = luminance of the display-referred [0, 1] image after the scene's exposure and tone map (before sRGB encoding). Luminance is Rec. 709.".into(),
        "RMSE = √((1/N) Σ_i (X_i − X̂_i)²) over all N pixels, background included; mean over frames.".into(),
        format!("relMSE = (1/N) Σ_i (X_i − X̂_i)² / (X̂_i² + ε), ε = {REL_MSE_EPSILON}; mean over frames."),
        "E(t) = (1/N) Σ_i w_i |ΔX_i(t) − ΔX̂_i(t)|, ΔX(t) = X(t) − X(t+1), w_i = |X_i(t) − X̂_i(t)| + 1 (Wan et al. 2011, paper Eq. 9); mean over the F − 1 frame pairs.".into(),
        "Brightness = Σ lin / Σ lin of the reference over the pixels that see geometry: 1 means the frame carries the reference's total light.".into(),
        "Reference noise: A and B are the estimates from two halves of the reference's samples, D = (A − B)/2 per intensity; its RMSE ≈ RMS(D), and a perfect method would still score E ≈ (1/N) Σ (|D(t)| + 1)|D(t) − D(t+1)| (the E floor).".into(),
        "Cost: preprocess = the method's own preprocess systems (sampling, clustering), per frame = activation + shading, total = preprocess + Σ per frame; shared setup (environment, geometry, BVH, primary rays) and file writing are not counted.".into(),
    ]
}

fn f(x: f64) -> String {
    if !x.is_finite() {
        "—".into()
    } else if x == 0.0 {
        "0".into()
    } else if x.abs() >= 1e4 || x.abs() < 1e-3 {
        format!("{x:.3e}")
    } else {
        format!("{x:.4}")
    }
}

fn csv(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        String::new()
    }
}

/// The variant whose E the others are divided by: `default` if compared, else the first.
fn baseline(r: &CompareReport) -> Option<&VariantSummary> {
    r.variants.iter().find(|v| v.name == "default").or(r.variants.first())
}

/// The report as Markdown (what `report.md` holds and the CLI prints).
pub fn summary(r: &CompareReport) -> String {
    let mut s = String::new();
    let p = &r.reference.params;
    let _ = writeln!(s, "# compare: {}\n", r.name);
    let _ = writeln!(
        s,
        "Scene `{}`: {} frames, {}×{} pixels ({} see geometry), exposure {} stops, tone map {:?}.\n",
        r.scene, r.frames, r.width, r.height, r.surface_pixels, r.exposure, r.tone_map
    );
    let _ = writeln!(
        s,
        "Reference: per-pixel importance sampling, {} spp, mis {}, {} random numbers in every frame, seed {}; pixel filter: {}. It took {} s to render ({} shadow rays); {} of its {} frames were rendered in this run, the others read from the cache `{}`.\n",
        p.config.spp,
        p.config.mis,
        if p.config.same_every_frame { "the same" } else { "fresh" },
        p.seed,
        r.reference.pixel_filter,
        f(r.reference.seconds),
        r.reference.shadow_rays,
        r.reference.frames_rendered,
        r.frames,
        r.reference.cache_dir.display()
    );
    let base = baseline(r);
    let _ = writeln!(
        s,
        "| variant | lights/frame | preprocess s | ms/frame | total s | shadow rays | RMSE lin | RMSE disp | relMSE lin | relMSE disp | E lin | E disp | E disp ÷ {} | brightness mean [min, max] |",
        base.map_or("—", |b| b.name.as_str())
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|");
    for v in &r.variants {
        let ratio = base.map_or(f64::NAN, |b| v.e[1] / b.e[1]);
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} [{}, {}] |",
            v.name,
            v.lights_alive.map_or("—".into(), |l| format!("{l:.1}")),
            f(v.preprocess_seconds),
            f(1e3 * v.per_frame_seconds),
            f(v.total_seconds),
            v.shadow_rays,
            f(v.rmse[0]),
            f(v.rmse[1]),
            f(v.rel_mse[0]),
            f(v.rel_mse[1]),
            f(v.e[0]),
            f(v.e[1]),
            f(ratio),
            f(v.brightness[0]),
            f(v.brightness[1]),
            f(v.brightness[2])
        );
    }
    let ref_ms = 1e3 * r.reference.seconds / r.frames.max(1) as f64;
    let _ = writeln!(
        s,
        "| *reference's own noise* | — | — | {} | {} | {} | {} | {} | — | — | {} | {} | — | 1 |\n",
        f(ref_ms),
        f(r.reference.seconds),
        r.reference.shadow_rays,
        f(r.reference.noise_rmse[0]),
        f(r.reference.noise_rmse[1]),
        f(r.reference.noise_e[0]),
        f(r.reference.noise_e[1])
    );
    let _ = writeln!(s, "A method's RMSE or E is resolved only where it is well above the reference's own noise (last row); otherwise raise the reference's spp.\n");
    let _ = writeln!(s, "Definitions:\n");
    for d in &r.definitions {
        let _ = writeln!(s, "- {d}");
    }
    s
}

fn summary_csv(r: &CompareReport) -> String {
    let mut s = String::from(
        "variant,group,lights_alive,preprocess_s,per_frame_s,total_s,shadow_rays,rmse_lin,rmse_disp,rel_mse_lin,rel_mse_disp,e_lin,e_disp,brightness_mean,brightness_min,brightness_max\n",
    );
    for v in &r.variants {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            v.name,
            v.group,
            v.lights_alive.map_or(String::new(), csv),
            csv(v.preprocess_seconds),
            csv(v.per_frame_seconds),
            csv(v.total_seconds),
            v.shadow_rays,
            csv(v.rmse[0]),
            csv(v.rmse[1]),
            csv(v.rel_mse[0]),
            csv(v.rel_mse[1]),
            csv(v.e[0]),
            csv(v.e[1]),
            csv(v.brightness[0]),
            csv(v.brightness[1]),
            csv(v.brightness[2])
        );
    }
    let rr = &r.reference;
    let _ = writeln!(
        s,
        "reference_noise,reference,,,{},{},{},{},{},,,{},{},1,1,1",
        csv(rr.seconds / r.frames.max(1) as f64),
        csv(rr.seconds),
        rr.shadow_rays,
        csv(rr.noise_rmse[0]),
        csv(rr.noise_rmse[1]),
        csv(rr.noise_e[0]),
        csv(rr.noise_e[1])
    );
    s
}

fn frames_csv(r: &CompareReport) -> String {
    let mut s = String::from(
        "variant,frame,lights_alive,shadow_rays,seconds,rmse_lin,rmse_disp,rel_mse_lin,rel_mse_disp,e_lin,e_disp,brightness\n",
    );
    for v in &r.variants {
        for fr in &v.per_frame {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{}",
                v.name,
                fr.frame,
                fr.lights_alive.map_or(String::new(), |l| l.to_string()),
                fr.shadow_rays.map_or(String::new(), |l| l.to_string()),
                csv(fr.seconds),
                csv(fr.rmse[0]),
                csv(fr.rmse[1]),
                csv(fr.rel_mse[0]),
                csv(fr.rel_mse[1]),
                fr.e.map_or(String::new(), |e| csv(e[0])),
                fr.e.map_or(String::new(), |e| csv(e[1])),
                csv(fr.brightness)
            );
        }
    }
    for fr in &r.reference.per_frame {
        let _ = writeln!(
            s,
            "reference_noise,{},,{},{},{},{},,,{},{},1",
            fr.frame,
            fr.shadow_rays,
            csv(fr.seconds),
            csv(fr.noise_rmse[0]),
            csv(fr.noise_rmse[1]),
            fr.noise_e.map_or(String::new(), |e| csv(e[0])),
            fr.noise_e.map_or(String::new(), |e| csv(e[1]))
        );
    }
    s
}

/// Save 8-bit RGB as a PNG, atomically.
pub(super) fn save_png(path: &Path, rgb: &[u8], w: u32, h: u32) -> Result<()> {
    write_atomic(path, |tmp| {
        image::save_buffer_with_format(tmp, rgb, w, h, image::ExtendedColorType::Rgb8, image::ImageFormat::Png)
            .map_err(|e| Error::image(path, e))
    })
}

/// One strip per shown frame: the reference and each variant side by side, labelled,
/// at most four per row.
fn write_previews(
    r: &CompareReport,
    shown: &[u32],
    images: &[(String, Vec<Vec<Vec3>>)],
    files: &mut Vec<std::path::PathBuf>,
) -> Result<()> {
    let (w, h) = (r.width as usize, r.height as usize);
    for (k, &t) in shown.iter().enumerate() {
        let tiles: Vec<(String, Vec<u8>)> = images
            .iter()
            .filter_map(|(name, frames)| {
                let img = frames.get(k)?;
                let label = match r.variants.iter().find(|v| &v.name == name).and_then(|v| v.per_frame.get(t as usize)) {
                    Some(fr) => format!("{name}  RMSE {}", f(fr.rmse[1])),
                    None => format!("{name}  frame {t}"),
                };
                Some((label, img.iter().flat_map(|&c| to_srgb8(c, r.exposure, r.tone_map)).collect()))
            })
            .collect();
        let path = r.out_dir.join(format!("preview_{t:04}.png"));
        let (rgb, sw, sh) = plot::strip(&tiles, w, h).map_err(|e| Error::image(&path, e))?;
        save_png(&path, &rgb, sw, sh)?;
        files.push(path);
    }
    Ok(())
}

/// Write every report file into `r.out_dir`, listing them in `r.files`.
pub(super) fn write_all(r: &mut CompareReport, shown: &[u32], previews: &[(String, Vec<Vec<Vec3>>)]) -> Result<()> {
    let dir = r.out_dir.clone();
    let mut files = Vec::new();
    for (name, text) in [("report.md", summary(r)), ("report.csv", summary_csv(r)), ("report-frames.csv", frames_csv(r))] {
        let p = dir.join(name);
        write_bytes_atomic(&p, text.as_bytes())?;
        files.push(p);
    }
    for (name, (png, svg, (w, h))) in [("error_vs_time", plot::error_vs_time(r)), ("inconsistency", plot::inconsistency(r))] {
        let p = dir.join(format!("{name}.png"));
        let (png, svg) = (png.map_err(|e| Error::image(&p, e))?, svg.map_err(|e| Error::image(&p, e))?);
        save_png(&p, &png, w, h)?;
        files.push(p);
        let p = dir.join(format!("{name}.svg"));
        write_bytes_atomic(&p, svg.as_bytes())?;
        files.push(p);
    }
    write_previews(r, shown, previews, &mut files)?;
    files.push(dir.join("report.json"));
    r.files = files;
    let json = serde_json::to_vec_pretty(r).map_err(|e| Error::System { system: "compare", message: e.to_string() })?;
    write_bytes_atomic(&dir.join("report.json"), &json)
}
