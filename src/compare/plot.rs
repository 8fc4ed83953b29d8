//! The figures of `compare`, drawn with plotters into an RGB buffer (saved as PNG with
//! `image`) and as SVG, and the labelled preview strips. Text uses DejaVu Sans, built in.

use super::{CompareReport, Interval, VariantSummary};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// A figure as PNG pixels (RGB8) and as SVG text, with its size.
pub type Figure = (Result<Vec<u8>, String>, Result<String, String>, (u32, u32));

const FONT: &str = "sans-serif";

/// Tableau 10: distinct colours for up to ten curves, then repeated.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn color(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// Register the built-in font once.
fn fonts() -> Result<(), String> {
    static DONE: OnceLock<bool> = OnceLock::new();
    if *DONE.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()) {
        Ok(())
    } else {
        Err("the built-in font could not be loaded".into())
    }
}

/// Draw `draw` into a PNG buffer and into SVG text.
fn render(
    size: (u32, u32),
    draw: impl Fn(&DrawingArea<BitMapBackend, Shift>) -> Result<(), String>,
    draw_svg: impl Fn(&DrawingArea<SVGBackend, Shift>) -> Result<(), String>,
) -> Figure {
    if let Err(e) = fonts() {
        return (Err(e.clone()), Err(e), size);
    }
    let mut buf = vec![255u8; size.0 as usize * size.1 as usize * 3];
    let png = (|| {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        draw(&root)?;
        root.present().map_err(|e| e.to_string())
    })();
    let mut svg = String::new();
    let svg_ok = (|| {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw_svg(&root)?;
        root.present().map_err(|e| e.to_string())
    })();
    (png.map(|()| buf), svg_ok.map(|()| svg), size)
}

/// One point of a curve: total seconds and the value, each over the variant's runs, and
/// the variant's name.
struct Point {
    x: Interval,
    y: Interval,
    name: String,
}

/// Variants grouped into curves by the name before `@`, in first-appearance order, each
/// curve's points by mean time.
fn curves(r: &CompareReport, value: impl Fn(&VariantSummary) -> Interval) -> Vec<(String, Vec<Point>)> {
    let mut order: Vec<String> = Vec::new();
    let mut by: BTreeMap<String, Vec<Point>> = BTreeMap::new();
    for v in &r.variants {
        if !order.contains(&v.group) {
            order.push(v.group.clone());
        }
        let mut x = v.total_seconds;
        x.mean = x.mean.max(1e-6);
        by.entry(v.group.clone()).or_default().push(Point { x, y: value(v), name: v.name.clone() });
    }
    order
        .into_iter()
        .map(|g| {
            let mut c = by.remove(&g).unwrap_or_default();
            c.sort_by(|a, b| a.x.mean.total_cmp(&b.x.mean));
            (g, c)
        })
        .collect()
}

fn upper(values: impl Iterator<Item = f64>) -> f64 {
    let m = values.filter(|v| v.is_finite()).fold(0.0f64, f64::max);
    if m > 0.0 {
        m * 1.3
    } else {
        1.0
    }
}

/// A log axis' tick label: two significant digits, no trailing zeros (`0.05`, `1.5`, `20`).
fn tick(x: f64) -> String {
    if !(x.is_finite() && x > 0.0) {
        return format!("{x}");
    }
    let decimals = (1.0 - x.log10().floor()).max(0.0) as usize;
    let text = format!("{x:.decimals$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

/// An interval's ends, the mean where there is none.
fn ends(i: &Interval) -> (f64, f64) {
    (i.lo.unwrap_or(i.mean), i.hi.unwrap_or(i.mean))
}

/// Half the length of an error bar's caps, pixels.
const CAP: i32 = 4;

fn error_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    r: &CompareReport,
    title: &str,
    y_desc: &str,
    value: &dyn Fn(&VariantSummary) -> Interval,
    floor: f64,
) -> Result<(), String> {
    let cs = curves(r, value);
    let points = || cs.iter().flat_map(|(_, c)| c.iter());
    let xs: Vec<f64> = points().flat_map(|p| [p.x.mean, ends(&p.x).1]).filter(|x| x.is_finite()).collect();
    let lows: Vec<f64> = points().map(|p| ends(&p.x).0).filter(|x| x.is_finite() && *x > 0.0).collect();
    let x0 = xs.iter().chain(&lows).cloned().fold(f64::INFINITY, f64::min);
    let x1 = xs.iter().cloned().fold(0.0, f64::max);
    let (x0, x1) = if xs.is_empty() { (0.1, 10.0) } else { (x0 * 0.6, x1 * 1.8) };
    let y1 = upper(points().map(|p| ends(&p.y).1).chain(std::iter::once(floor)));
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d((x0..x1).log_scale(), 0.0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("total time of the method (s, log)")
        .x_label_formatter(&|x| tick(*x))
        .y_desc(y_desc)
        .label_style((FONT, 12))
        .draw()
        .map_err(|e| e.to_string())?;
    if floor.is_finite() && floor > 0.0 {
        let gray = RGBColor(160, 160, 160);
        chart
            .draw_series(LineSeries::new([(x0, floor), (x1, floor)], gray.stroke_width(1)))
            .map_err(|e| e.to_string())?
            .label("reference's own noise")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], gray));
    }
    for (k, (group, c)) in cs.iter().enumerate() {
        let col = color(k);
        chart
            .draw_series(LineSeries::new(c.iter().map(|p| (p.x.mean, p.y.mean)), col.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(group.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
        // The 95% intervals over seeds: vertical on the error, horizontal on the time (each
        // clipped to the axes), with end caps.
        let mut bars = Vec::new();
        let mut caps = Vec::new();
        for p in c {
            let ((ylo, yhi), (xlo, xhi)) = (ends(&p.y), ends(&p.x));
            if p.y.has_interval() && ylo.is_finite() && yhi.is_finite() {
                let (ylo, yhi) = (ylo.clamp(0.0, y1), yhi.clamp(0.0, y1));
                bars.push(PathElement::new(vec![(p.x.mean, ylo), (p.x.mean, yhi)], col.stroke_width(1)));
                caps.extend([ylo, yhi].map(|y| ((p.x.mean, y), [(-CAP, 0), (CAP, 0)])));
            }
            if p.x.has_interval() && xlo.is_finite() && xhi.is_finite() {
                let (xlo, xhi) = (xlo.clamp(x0, x1), xhi.clamp(x0, x1));
                bars.push(PathElement::new(vec![(xlo, p.y.mean), (xhi, p.y.mean)], col.stroke_width(1)));
                caps.extend([xlo, xhi].map(|x| ((x, p.y.mean), [(0, -CAP), (0, CAP)])));
            }
        }
        chart.draw_series(bars).map_err(|e| e.to_string())?;
        chart
            .draw_series(caps.into_iter().map(|(at, cap)| EmptyElement::at(at) + PathElement::new(cap.to_vec(), col.stroke_width(1))))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(c.iter().map(|p| {
                EmptyElement::at((p.x.mean, p.y.mean))
                    + Circle::new((0, 0), 4, col.filled())
                    + Text::new(p.name.clone(), (6, -14), (FONT, 12))
            }))
            .map_err(|e| e.to_string())?;
    }
    draw_legend(&mut chart)
}

/// The legend box every chart uses, upper right.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(chart: &mut ChartContext<'a, DB, CT>) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())
}

fn draw_error_vs_time<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, r: &CompareReport) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let panels = root.split_evenly((1, 2));
    error_panel(&panels[0], r, "temporal inconsistency vs time", "mean E(t), display intensity", &|v| v.e[1], r.reference.noise_e[1])?;
    error_panel(&panels[1], r, "error vs time", "mean RMSE, display intensity", &|v| v.rmse[1], r.reference.noise_rmse[1])
}

/// `error_vs_time`: mean E(t) and mean RMSE (display intensity) against total run time,
/// one curve per group of variants (`name@budget`), one point per variant (the mean over
/// its runs), with 95% intervals over seeds as vertical bars on the error and horizontal
/// bars on the time.
pub fn error_vs_time(r: &CompareReport) -> Figure {
    render((1200, 520), |a| draw_error_vs_time(a, r), |a| draw_error_vs_time(a, r))
}

fn e_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, r: &CompareReport, k: usize) -> Result<(), String> {
    let label = ["linear", "display"][k];
    // Per variant: (frame, E(t) over its runs) of every pair.
    let series: Vec<(String, Vec<(i32, Interval)>)> = r
        .variants
        .iter()
        .map(|v| (v.name.clone(), v.per_frame.iter().filter_map(|f| f.e.map(|e| (f.frame as i32, e[k]))).collect()))
        .collect();
    let floor: Vec<(i32, f64)> = r.reference.per_frame.iter().filter_map(|f| f.noise_e.map(|e| (f.frame as i32, e[k]))).collect();
    let x1 = r.frames.saturating_sub(2).max(1) as i32;
    let y1 = upper(series.iter().flat_map(|(_, s)| s.iter().map(|p| ends(&p.1).1)).chain(floor.iter().map(|p| p.1)));
    let mut chart = ChartBuilder::on(area)
        .caption(format!("temporal inconsistency E(t), {label} intensity"), (FONT, 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(0..x1, 0.0..y1)
        .map_err(|e| e.to_string())?;
    chart.configure_mesh().x_desc("frame t (pair t, t+1)").y_desc("E(t)").label_style((FONT, 12)).draw().map_err(|e| e.to_string())?;
    if !floor.is_empty() {
        let gray = RGBColor(160, 160, 160);
        chart
            .draw_series(LineSeries::new(floor, gray.stroke_width(1)))
            .map_err(|e| e.to_string())?
            .label("reference's own noise")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], gray));
    }
    // The 95% interval over seeds of each frame pair, as a band under each variant's line.
    for (k, (_, s)) in series.iter().enumerate() {
        if s.len() < 2 || !s.iter().all(|p| p.1.has_interval()) {
            continue;
        }
        let band: Vec<(i32, f64)> = s
            .iter()
            .map(|p| (p.0, ends(&p.1).0.clamp(0.0, y1)))
            .chain(s.iter().rev().map(|p| (p.0, ends(&p.1).1.clamp(0.0, y1))))
            .collect();
        chart.draw_series(std::iter::once(Polygon::new(band, color(k).mix(0.18).filled()))).map_err(|e| e.to_string())?;
    }
    for (k, (name, s)) in series.into_iter().enumerate() {
        let col = color(k);
        chart
            .draw_series(LineSeries::new(s.into_iter().map(|p| (p.0, p.1.mean)), col.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
    }
    draw_legend(&mut chart)
}

fn draw_inconsistency<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, r: &CompareReport) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let panels = root.split_evenly((2, 1));
    e_panel(&panels[0], r, 1)?;
    e_panel(&panels[1], r, 0)
}

/// `inconsistency`: E(t) per frame for each variant (as the paper's Figure 3), display
/// intensity above, linear below, with the reference's own noise floor (when it is known)
/// and, over several seeds, each variant's 95% interval per frame pair as a band.
pub fn inconsistency(r: &CompareReport) -> Figure {
    render((1100, 800), |a| draw_inconsistency(a, r), |a| draw_inconsistency(a, r))
}

/// Height of a tile's label bar, pixels.
const LABEL_H: usize = 22;
/// Gap between tiles, pixels.
const GAP: usize = 4;

/// Tiles of `w × h` RGB8 pixels, each under its label, at most four per row, on white:
/// returns the strip's RGB8 pixels and size.
pub fn strip(tiles: &[(String, Vec<u8>)], w: usize, h: usize) -> Result<(Vec<u8>, u32, u32), String> {
    fonts()?;
    let cols = tiles.len().clamp(1, 4);
    let rows = tiles.len().div_ceil(cols).max(1);
    let (sw, sh) = (cols * w + (cols - 1) * GAP, rows * (h + LABEL_H) + (rows - 1) * GAP);
    let mut buf = vec![255u8; sw * sh * 3];
    for (k, (_, rgb)) in tiles.iter().enumerate() {
        let (x0, y0) = ((k % cols) * (w + GAP), (k / cols) * (h + LABEL_H + GAP));
        for y in 0..LABEL_H {
            let row = ((y0 + y) * sw + x0) * 3;
            buf[row..row + w * 3].fill(30);
        }
        for y in 0..h {
            let dst = ((y0 + LABEL_H + y) * sw + x0) * 3;
            buf[dst..dst + w * 3].copy_from_slice(&rgb[y * w * 3..(y + 1) * w * 3]);
        }
    }
    {
        let root = BitMapBackend::with_buffer(&mut buf, (sw as u32, sh as u32)).into_drawing_area();
        for (k, (label, _)) in tiles.iter().enumerate() {
            let (x0, y0) = ((k % cols) * (w + GAP), (k / cols) * (h + LABEL_H + GAP));
            let style = (FONT, 14).into_font().color(&WHITE);
            let label: String = label.chars().take((w.saturating_sub(8) / 8).max(1)).collect();
            root.draw(&Text::new(label, (x0 as i32 + 4, y0 as i32 + 3), style)).map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok((buf, sw as u32, sh as u32))
}
