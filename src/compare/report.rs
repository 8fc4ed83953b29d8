//! The files `compare` writes: `report.md`, `report.csv`, `report-frames.csv`,
//! `report.json`, the plots and the preview strips.

use super::{plot, CompareReport, Interval, ReferenceSource, VariantSummary};
use crate::color::to_srgb8;
use crate::io::{write_atomic, write_bytes_atomic};
use crate::systems::metrics::REL_MSE_EPSILON;
use crate::{Error, Result};
use glam::Vec3;
use std::fmt::Write as _;
use std::path::Path;

/// The metric definitions, one sentence each (copied into `report.md` and `report.json`),
/// with how the values over `seeds` runs are summarised.
pub fn definitions(seeds: u32) -> Vec<String> {
    let mut d: Vec<String> = vec![
        "Intensity `lin` = 2^exposure · luminance(linear RGB); `disp` = luminance of the display-referred [0, 1] image after the scene's exposure and tone map (before sRGB encoding). Luminance is Rec. 709.".into(),
        "RMSE = √((1/N) Σ_i (X_i − X̂_i)²) over all N pixels, background included; mean over frames.".into(),
        format!("relMSE = (1/N) Σ_i (X_i − X̂_i)² / (X̂_i² + ε), ε = {REL_MSE_EPSILON}; mean over frames."),
        "E(t) = (1/N) Σ_i w_i |ΔX_i(t) − ΔX̂_i(t)|, ΔX(t) = X(t) − X(t+1), w_i = |X_i(t) − X̂_i(t)| + 1 (Wan et al. 2011, paper Eq. 9); mean over the F − 1 frame pairs.".into(),
        "Brightness = Σ lin / Σ lin of the reference over the pixels that see geometry: 1 means the frame carries the reference's total light.".into(),
        "Reference noise: A and B are the estimates from two halves of the reference's samples, D = (A − B)/2 per intensity; its RMSE ≈ RMS(D), and a perfect method would still score E ≈ (1/N) Σ (|D(t)| + 1)|D(t) − D(t+1)| (the E floor).".into(),
        "Cost: preprocess = the method's own preprocess systems (sampling, clustering), per frame = activation + shading, total = preprocess + Σ per frame; shared setup (environment, geometry, BVH, primary rays) and file writing are not counted.".into(),
    ];
    if seeds > 1 {
        d.push(format!("Seeds: a variant whose run depends on its seed ran n = {seeds} times, run k with seed hash(seed, k) (run 0 with the schedule's own seed); one that does not ran once (n = 1). Each value is the mean over the n runs ± the half-width of its 95% Student-t interval on the mean, t_(0.975, n−1) · s/√n (s the standard deviation over runs); n = 1: no interval."));
        d.push("Ratios between variants (E disp ÷ baseline): runs paired by seed index (a variant run once is paired with every run of the other), reported as the geometric mean of the per-run ratios [95% interval], the interval exp(m ± t_(0.975, n−1) · s/√n) of their logs.".into());
    } else {
        d.push("Seeds: one run per variant (n = 1, no interval); `--seeds N` runs each variant that depends on its seed N times and gives every value a 95% Student-t interval.".into());
    }
    d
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

/// `mean ± half-width` (the Student-t interval is symmetric), or the mean alone without an
/// interval; values scaled by `k`, each formatted by `fmt`.
fn pm_with(i: &Interval, k: f64, fmt: &dyn Fn(f64) -> String) -> String {
    match (i.lo, i.hi) {
        (Some(lo), Some(hi)) => format!("{} ± {}", fmt(k * i.mean), fmt(k * (hi - lo) / 2.0)),
        _ => fmt(k * i.mean),
    }
}

fn pm(i: &Interval) -> String {
    pm_with(i, 1.0, &f)
}

/// A ratio's geometric mean `[lo, hi]`, or the ratio alone.
fn ratio(i: &Interval) -> String {
    match (i.lo, i.hi) {
        (Some(lo), Some(hi)) => format!("{} [{}, {}]", f(i.mean), f(lo), f(hi)),
        _ => f(i.mean),
    }
}

fn csv(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        String::new()
    }
}

/// An interval's ends for the CSV files (empty without one).
fn csv_ends(i: &Interval) -> [String; 2] {
    [i.lo.map_or(String::new(), csv), i.hi.map_or(String::new(), csv)]
}

/// The variant whose E the others are divided by: `default` if compared, else the first.
pub(super) fn baseline(variants: &[VariantSummary]) -> Option<&VariantSummary> {
    variants.iter().find(|v| v.name == "default").or(variants.first())
}

/// The report as Markdown (what `report.md` holds and the CLI prints).
pub fn summary(r: &CompareReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# compare: {}\n", r.name);
    let _ = writeln!(
        s,
        "Scene `{}`: {} frames, {}×{} pixels ({} see geometry), exposure {} stops, tone map {:?}.\n",
        r.scene, r.frames, r.width, r.height, r.surface_pixels, r.exposure, r.tone_map
    );
    match &r.reference.source {
        ReferenceSource::Rendered { params: p, pixel_filter, cache_dir, frames_rendered } => {
            let _ = writeln!(
                s,
                "Reference: per-pixel Monte Carlo, {} spp{} (rounded up to whole sample sets; the spp each frame used is in `reference/run.json`), {}, {:?} points, {} sample sets in every frame, seed {}; pixel filter: {}. It took {} s to render ({} shadow rays); {} of its {} frames were rendered in this run, the others read from the cache `{}`.\n",
                p.config.spp,
                p.config.noise.map_or(String::new(), |n| format!(" at most, until the relative noise is ≤ {n}")),
                if p.config.mis { "MIS of environment and cosine samples" } else { "environment samples only" },
                p.config.points,
                if p.config.same_every_frame { "the same" } else { "fresh" },
                p.seed,
                pixel_filter,
                f(r.reference.seconds),
                r.reference.shadow_rays,
                frames_rendered,
                r.frames,
                cache_dir.display()
            );
        }
        ReferenceSource::External { pattern, files } => {
            let _ = writeln!(
                s,
                "Reference: external reference: `{pattern}`, own noise unknown ({} EXR frames, linear RGB, read as given).\n",
                files.len()
            );
        }
    }
    if r.seeds > 1 {
        let once: Vec<&str> = r.variants.iter().filter(|v| !v.uses_seed).map(|v| v.name.as_str()).collect();
        let _ = writeln!(
            s,
            "Seeds: {} runs of each variant that depends on its seed{}; values are mean ± half-width of the 95% Student-t interval on the mean over the runs (n in the `runs` column); the E ratio is the geometric mean of per-seed ratios [95% interval], paired by seed index; brightness min and max are means over runs (their intervals are in report.csv).\n",
            r.seeds,
            if once.is_empty() { String::new() } else { format!(" (run once, as they do not: {})", once.join(", ")) }
        );
    } else {
        let _ = writeln!(s, "One run per variant (n = 1, no interval; `--seeds N` gives 95% intervals).\n");
    }
    let base = baseline(&r.variants);
    let runs = r.seeds > 1;
    let _ = writeln!(
        s,
        "| variant |{} lights/frame | preprocess s | ms/frame | total s | shadow rays | RMSE lin | RMSE disp | relMSE lin | relMSE disp | E lin | E disp | E disp ÷ {} | brightness mean [min, max] |",
        if runs { " runs |" } else { "" },
        base.map_or("—", |b| b.name.as_str())
    );
    let _ = writeln!(s, "|---|{}---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|", if runs { "---:|" } else { "" });
    let rays = |x: f64| if x.is_finite() { format!("{x:.0}") } else { "—".into() };
    let one_decimal = |x: f64| format!("{x:.1}");
    for v in &r.variants {
        let _ = writeln!(
            s,
            "| {}{} |{} {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} [{}, {}] |",
            v.name,
            if v.external { " (external)" } else { "" },
            if runs { format!(" {} |", v.runs.len()) } else { String::new() },
            v.lights_alive.as_ref().map_or("—".into(), |l| pm_with(l, 1.0, &one_decimal)),
            pm(&v.preprocess_seconds),
            pm_with(&v.per_frame_seconds, 1e3, &f),
            pm(&v.total_seconds),
            pm_with(&v.shadow_rays, 1.0, &rays),
            pm(&v.rmse[0]),
            pm(&v.rmse[1]),
            pm(&v.rel_mse[0]),
            pm(&v.rel_mse[1]),
            pm(&v.e[0]),
            pm(&v.e[1]),
            ratio(&v.e_disp_ratio),
            pm(&v.brightness[0]),
            f(v.brightness[1].mean),
            f(v.brightness[2].mean)
        );
    }
    if let ReferenceSource::Rendered { .. } = r.reference.source {
        let ref_ms = 1e3 * r.reference.seconds / r.frames.max(1) as f64;
        let _ = writeln!(
            s,
            "| *reference's own noise* |{} — | — | {} | {} | {} | {} | {} | — | — | {} | {} | — | 1 |\n",
            if runs { " 1 |" } else { "" },
            f(ref_ms),
            f(r.reference.seconds),
            r.reference.shadow_rays,
            f(r.reference.noise_rmse[0]),
            f(r.reference.noise_rmse[1]),
            f(r.reference.noise_e[0]),
            f(r.reference.noise_e[1])
        );
        let _ = writeln!(s, "A method's RMSE or E is resolved only where it is well above the reference's own noise (last row); otherwise raise the reference's spp.\n");
        if let Some(why) = &r.reference.noise_unknown {
            let _ = writeln!(s, "The reference's own noise is unknown (shown as —): {why}.\n");
        }
        for (k, name) in ["lin", "disp"].iter().enumerate() {
            if let Some(b) = &r.noise_to_best[k] {
                let _ = writeln!(
                    s,
                    "- Reference's RMSE noise ÷ the best method's RMSE ({name}): {} (best: `{}`, RMSE {}){}",
                    f(b.ratio),
                    b.variant,
                    f(b.best_rmse),
                    if b.ratio <= 0.25 { "" } else { " — above ¼: the best methods' RMSEs are partly the reference's noise" }
                );
            }
        }
        let _ = writeln!(s);
    } else {
        let _ = writeln!(s, "\nThe external reference's own noise is unknown: how much of a method's RMSE or E is the reference's cannot be told from these frames.\n");
    }
    let reuse: Vec<String> = r
        .variants
        .iter()
        .filter_map(|v| {
            let (sp, b) = (v.reuse_speedup.as_ref()?, v.reuse_bound?);
            Some(format!(
                "- `{}`: {}× faster per frame than `{}` ({:.1} lights/frame); reuse bound B = {}× ({:.0}% of it)",
                v.name,
                f(sp.speedup),
                sp.baseline,
                sp.baseline_lights,
                f(b),
                100.0 * sp.of_bound
            ))
        })
        .collect();
    if !reuse.is_empty() {
        let _ = writeln!(
            s,
            "Reuse of shadow tests (ms/frame of the per-frame baseline with about as many lights ÷ the variant's, both from this run), beside its bound B = Σ_t lights alive ÷ lights traced (born or moved), the mean life of a light in frames:\n\n{}\n",
            reuse.join("\n")
        );
    }
    let external: Vec<&str> = r.variants.iter().filter(|v| v.external).map(|v| v.name.as_str()).collect();
    if !external.is_empty() {
        let _ = writeln!(
            s,
            "*(external)*: rendered elsewhere and read from EXR frames (`--extra-variant`), scored here like the methods: one run, total seconds as given (`--extra-seconds`; — if not), shadow rays unknown (—): {}.\n",
            external.join(", ")
        );
    }
    // The methods no other beats in both flicker and error (what pareto.png draws).
    let points: Vec<(f64, f64)> = r.variants.iter().map(|v| (v.rel_mse[1].mean, v.e[1].mean)).collect();
    let front: Vec<String> = plot::pareto_front(&points).into_iter().map(|k| format!("`{}`", r.variants[k].name)).collect();
    if !front.is_empty() {
        let _ = writeln!(s, "Pareto front of mean relMSE and mean E (display; no other method lower in both): {}.\n", front.join(", "));
    }
    let _ = writeln!(s, "Definitions:\n");
    for d in &r.definitions {
        let _ = writeln!(s, "- {d}");
    }
    s
}

/// The columns after `variant,group` of `report.csv` (and, lo/hi, after the means).
const SUMMARY_COLUMNS: [&str; 14] = [
    "lights_alive",
    "preprocess_s",
    "per_frame_s",
    "total_s",
    "shadow_rays",
    "rmse_lin",
    "rmse_disp",
    "rel_mse_lin",
    "rel_mse_disp",
    "e_lin",
    "e_disp",
    "brightness_mean",
    "brightness_min",
    "brightness_max",
];

/// `report.csv`: one row per variant, the means in the first columns (as a one-seed run
/// writes them), then `runs`, `uses_seed`, the E ratio and each column's interval ends.
fn summary_csv(r: &CompareReport) -> String {
    let mut s = format!("variant,group,{},runs,uses_seed,e_disp_ratio,e_disp_ratio_lo,e_disp_ratio_hi", SUMMARY_COLUMNS.join(","));
    for c in SUMMARY_COLUMNS {
        let _ = write!(s, ",{c}_lo,{c}_hi");
    }
    // Last, so the columns before keep their places.
    s.push_str(",external\n");
    for v in &r.variants {
        let missing = Interval::of(&[]);
        let cols: [&Interval; 14] = [
            v.lights_alive.as_ref().unwrap_or(&missing),
            &v.preprocess_seconds,
            &v.per_frame_seconds,
            &v.total_seconds,
            &v.shadow_rays,
            &v.rmse[0],
            &v.rmse[1],
            &v.rel_mse[0],
            &v.rel_mse[1],
            &v.e[0],
            &v.e[1],
            &v.brightness[0],
            &v.brightness[1],
            &v.brightness[2],
        ];
        let means: Vec<String> = cols.iter().map(|i| csv(i.mean)).collect();
        let [rlo, rhi] = csv_ends(&v.e_disp_ratio);
        let _ = write!(
            s,
            "{},{},{},{},{},{},{rlo},{rhi}",
            v.name,
            v.group,
            means.join(","),
            v.runs.len(),
            v.uses_seed,
            csv(v.e_disp_ratio.mean)
        );
        for i in cols {
            let [lo, hi] = csv_ends(i);
            let _ = write!(s, ",{lo},{hi}");
        }
        let _ = writeln!(s, ",{}", v.external);
    }
    let rr = &r.reference;
    if let ReferenceSource::Rendered { .. } = rr.source {
        let _ = writeln!(
            s,
            "reference_noise,reference,,,{},{},{},{},{},,,{},{},1,1,1,1,false{}",
            csv(rr.seconds / r.frames.max(1) as f64),
            csv(rr.seconds),
            rr.shadow_rays,
            csv(rr.noise_rmse[0]),
            csv(rr.noise_rmse[1]),
            csv(rr.noise_e[0]),
            csv(rr.noise_e[1]),
            // The E ratio with its ends, and every interval's ends: empty; not external.
            format!("{},false", ",".repeat(3 + 2 * SUMMARY_COLUMNS.len()))
        );
    }
    s
}

/// The columns after `variant,frame` of `report-frames.csv`.
const FRAME_COLUMNS: [&str; 10] =
    ["lights_alive", "shadow_rays", "seconds", "rmse_lin", "rmse_disp", "rel_mse_lin", "rel_mse_disp", "e_lin", "e_disp", "brightness"];

/// `report-frames.csv`: one row per variant and frame, the means over runs first, then
/// `runs` and each column's interval ends.
fn frames_csv(r: &CompareReport) -> String {
    let mut s = format!("variant,frame,{},runs", FRAME_COLUMNS.join(","));
    for c in FRAME_COLUMNS {
        let _ = write!(s, ",{c}_lo,{c}_hi");
    }
    s.push('\n');
    for v in &r.variants {
        for fr in &v.per_frame {
            let missing = Interval::of(&[]);
            let e = fr.e.as_ref();
            let cols: [&Interval; 10] = [
                fr.lights_alive.as_ref().unwrap_or(&missing),
                fr.shadow_rays.as_ref().unwrap_or(&missing),
                &fr.seconds,
                &fr.rmse[0],
                &fr.rmse[1],
                &fr.rel_mse[0],
                &fr.rel_mse[1],
                e.map_or(&missing, |e| &e[0]),
                e.map_or(&missing, |e| &e[1]),
                &fr.brightness,
            ];
            let means: Vec<String> = cols.iter().map(|i| csv(i.mean)).collect();
            let _ = write!(s, "{},{},{},{}", v.name, fr.frame, means.join(","), v.runs.len());
            for i in cols {
                let [lo, hi] = csv_ends(i);
                let _ = write!(s, ",{lo},{hi}");
            }
            s.push('\n');
        }
    }
    for fr in &r.reference.per_frame {
        let _ = writeln!(
            s,
            "reference_noise,{},,{},{},{},{},,,{},{},1,1{}",
            fr.frame,
            fr.shadow_rays,
            csv(fr.seconds),
            csv(fr.noise_rmse[0]),
            csv(fr.noise_rmse[1]),
            fr.noise_e.map_or(String::new(), |e| csv(e[0])),
            fr.noise_e.map_or(String::new(), |e| csv(e[1])),
            ",".repeat(2 * FRAME_COLUMNS.len())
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

/// One strip per shown frame: the reference and each variant side by side, each under its
/// caption (name, with the variant's colour in the figures, and its RMSE), at most four per
/// row.
fn write_previews(
    r: &CompareReport,
    shown: &[u32],
    images: &[(String, Vec<Vec<Vec3>>)],
    files: &mut Vec<std::path::PathBuf>,
) -> Result<()> {
    let (w, h) = (r.width as usize, r.height as usize);
    let colours = plot::variant_colours(r);
    for (k, &t) in shown.iter().enumerate() {
        let tiles: Vec<plot::Tile> = images
            .iter()
            .filter_map(|(name, frames)| {
                let img = frames.get(k)?;
                // The strip shows each variant's run 0, labelled with that run's RMSE.
                let run0 = r.variants.iter().find(|v| &v.name == name).and_then(|v| v.runs.first());
                let second = match run0.and_then(|run| run.per_frame.iter().find(|fr| fr.frame == t)) {
                    Some(fr) => format!("RMSE {}", f(fr.rmse[1])),
                    None => format!("frame {t}"),
                };
                Some(plot::Tile {
                    lines: vec![name.clone(), second],
                    swatch: colours.iter().find(|c| &c.0 == name).map(|c| c.1),
                    rgb: img.iter().flat_map(|&c| to_srgb8(c, r.exposure, r.tone_map)).collect(),
                })
            })
            .collect();
        let path = r.out_dir.join(format!("preview_{t:04}.png"));
        let (rgb, sw, sh) = plot::strip(&tiles, w, h).map_err(|e| Error::image(&path, e))?;
        save_png(&path, &rgb, sw, sh)?;
        files.push(path);
    }
    Ok(())
}

/// What the animated strips are made of: the reference's and each method's shrunk frames.
pub(super) struct Animation<'a> {
    /// The reference's, every frame.
    pub reference: &'a [crate::scoring::Thumb],
    /// Each method's run 0, every frame, in report order.
    pub methods: &'a [(String, Vec<crate::scoring::Thumb>)],
    /// Delay per GIF frame, milliseconds.
    pub delay_ms: u32,
}

/// Write every report file into `r.out_dir`, listing them in `r.files`.
pub(super) fn write_all(r: &mut CompareReport, shown: &[u32], previews: &[(String, Vec<Vec<Vec3>>)], animation: &Animation) -> Result<()> {
    let dir = r.out_dir.clone();
    let mut files = Vec::new();
    for (name, text) in [("report.md", summary(r)), ("report.csv", summary_csv(r)), ("report-frames.csv", frames_csv(r))] {
        let p = dir.join(name);
        write_bytes_atomic(&p, text.as_bytes())?;
        files.push(p);
    }
    for (name, (png, svg, (w, h))) in
        [("error_vs_time", plot::error_vs_time(r)), ("inconsistency", plot::inconsistency(r)), ("pareto", plot::pareto(r))]
    {
        let p = dir.join(format!("{name}.png"));
        let (png, svg) = (png.map_err(|e| Error::image(&p, e))?, svg.map_err(|e| Error::image(&p, e))?);
        save_png(&p, &png, w, h)?;
        files.push(p);
        let p = dir.join(format!("{name}.svg"));
        write_bytes_atomic(&p, svg.as_bytes())?;
        files.push(p);
    }
    write_previews(r, shown, previews, &mut files)?;
    files.extend(super::animation::write_gifs(r, animation.reference, animation.methods, animation.delay_ms)?);
    files.push(dir.join("report.json"));
    remove_stale(&dir, &files);
    r.files = files;
    let json = serde_json::to_vec_pretty(r).map_err(|e| Error::System { system: "compare", message: e.to_string() })?;
    write_bytes_atomic(&dir.join("report.json"), &json)
}

/// Remove the files an earlier report in `dir` listed that this one does not write (a
/// preview strip or `compare-N.gif` of a run with more previews or methods), so the folder
/// shows only the current comparison. Only plain files directly in `dir` are touched.
fn remove_stale(dir: &std::path::Path, written: &[std::path::PathBuf]) {
    let Ok(bytes) = std::fs::read(dir.join("report.json")) else { return };
    let Ok(old) = serde_json::from_slice::<serde_json::Value>(&bytes) else { return };
    let Some(listed) = old["files"].as_array() else { return };
    for f in listed.iter().filter_map(|f| f.as_str()).map(std::path::PathBuf::from) {
        let inside = f.parent() == Some(dir) && f.file_name().is_some();
        if inside && !written.contains(&f) && f.is_file() {
            let _ = std::fs::remove_file(&f);
        }
    }
}
