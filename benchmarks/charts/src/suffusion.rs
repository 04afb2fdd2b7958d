//! Charts of the coupled suffusion runs (`seepage couple`, scenes with fines
//! content FC = 20, 30, 40 %): `suffusion_fcNN_series.csv`, `_layers.csv` and,
//! where present, `_drag.csv` in one directory. Each chart has one panel per FC
//! present; panels in a row share their axes so that the FCs compare.

use super::{Res, Table};
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;

const FCS: [u32; 3] = [20, 30, 40];
/// Diameter classes of the drag chart [mm], each +-0.1 mm.
const DRAG_CLASSES: [f64; 3] = [1.0, 1.5, 2.0];

/// The outputs of one run.
struct Run {
    fc: u32,
    series: Table,
    layers: Table,
    drag: Option<Table>,
}

/// One line of a panel, with optional error bars (x, low, middle, high).
pub(crate) struct Line {
    name: String,
    pts: Vec<(f64, f64)>,
    bars: Vec<(f64, f64, f64, f64)>,
}

/// One panel.
pub(crate) struct Plot {
    pub(crate) title: String,
    pub(crate) x: &'static str,
    pub(crate) y: &'static str,
    pub(crate) log_y: bool,
    pub(crate) lines: Vec<Line>,
}

impl Table {
    /// A column as numbers (JSON `null`, a NaN, reads as NaN).
    pub(crate) fn nums(&self, name: &str) -> Res<Vec<f64>> {
        let i = self.col(name)?;
        self.rows.iter().map(|r| num(r.get(i).ok_or_else(|| format!("a row without {name}"))?)).collect()
    }
}

fn num(s: &str) -> Res<f64> {
    Ok(if s == "null" { f64::NAN } else { s.parse().map_err(|e| format!("{s:?}: {e}"))? })
}

/// (x, y) of two columns, grouped by the integer value of a third.
fn grouped(t: &Table, key: &str, x: &str, y: &str) -> Res<BTreeMap<i64, Vec<(f64, f64)>>> {
    let (k, x, y) = (t.nums(key)?, t.nums(x)?, t.nums(y)?);
    let mut g: BTreeMap<i64, Vec<(f64, f64)>> = BTreeMap::new();
    for i in 0..k.len() {
        g.entry(k[i] as i64).or_default().push((x[i], y[i]));
    }
    Ok(g)
}

pub(crate) fn line(name: impl Into<String>, pts: Vec<(f64, f64)>) -> Line {
    Line { name: name.into(), pts, bars: Vec::new() }
}

/// Reads the runs present in `dir`, draws the five charts into `docs` and
/// copies the CSVs used into `docs/data/suffusion`.
pub fn charts(dir: &Path, docs: &Path) -> Res<()> {
    let data = docs.join("data/suffusion");
    std::fs::create_dir_all(&data)?;
    let mut runs = Vec::new();
    for fc in FCS {
        let file = |kind: &str| dir.join(format!("suffusion_fc{fc}_{kind}.csv"));
        let missing: Vec<String> =
            ["series", "layers"].iter().map(|k| file(k)).filter(|f| !f.exists()).map(|f| f.display().to_string()).collect();
        if !missing.is_empty() {
            println!("FC{fc}: skipped, no {}", missing.join(", "));
            continue;
        }
        let drag = file("drag");
        let drag = if drag.exists() { Some(Table::read(&drag)?) } else { None };
        runs.push(Run { fc, series: Table::read(&file("series"))?, layers: Table::read(&file("layers"))?, drag });
        for kind in ["series", "layers", "drag"] {
            if file(kind).exists() {
                std::fs::copy(file(kind), data.join(format!("suffusion_fc{fc}_{kind}.csv")))?;
            }
        }
    }
    if runs.is_empty() {
        return Err(format!("no suffusion_fc{{20,30,40}}_series.csv with its _layers.csv in {}", dir.display()).into());
    }
    eroded(&runs, docs)?;
    layers(&runs, docs)?;
    coordination(&runs, docs)?;
    drag(&runs, docs)?;
    cells(&runs, docs)
}

/// Cumulative eroded fines vs time, one line per FC (the paper's Fig. 12).
fn eroded(runs: &[Run], docs: &Path) -> Res<()> {
    let mut lines = Vec::new();
    for r in runs {
        let (t, e) = (r.series.nums("t")?, r.series.nums("eroded_fines_percent")?);
        lines.push(line(format!("FC = {} %", r.fc), t.into_iter().zip(e).collect()));
    }
    let title = "Suffusion: cumulative eroded fines".to_string();
    let plot = Plot { title, x: "time [s]", y: "eroded fines [% of initial fines mass]", log_y: false, lines };
    write(docs, "suffusion-eroded", &[plot], 1, (900, 600))
}

/// Fines still from each initial layer, as % of their initial number (Fig. 13).
fn layers(runs: &[Run], docs: &Path) -> Res<()> {
    let mut plots = Vec::new();
    for r in runs {
        let mut lines = Vec::new();
        for (layer, pts) in grouped(&r.layers, "layer", "t", "fines_from_layer")? {
            match pts.first() {
                Some(&(_, n0)) if n0 > 0.0 => {
                    lines.push(line(format!("layer {layer}"), pts.iter().map(|&(t, n)| (t, 100.0 * n / n0)).collect()))
                }
                _ => println!("FC{}: layer {layer} starts without fines, left out of suffusion-layers", r.fc),
            }
        }
        let title = format!("FC = {} %: fines remaining per initial layer", r.fc);
        plots.push(Plot { title, x: "time [s]", y: "fines from the layer not eroded [% of initial]", log_y: false, lines });
    }
    write(docs, "suffusion-layers", &plots, plots.len(), panels(plots.len(), 1))
}

/// Mean contacts per particle in each layer (Fig. 16).
fn coordination(runs: &[Run], docs: &Path) -> Res<()> {
    let mut plots = Vec::new();
    for r in runs {
        let lines = grouped(&r.layers, "layer", "t", "coordination")?.into_iter().map(|(l, pts)| line(format!("layer {l}"), pts)).collect();
        let title = format!("FC = {} %: coordination number per layer", r.fc);
        plots.push(Plot { title, x: "time [s]", y: "coordination number [contacts per particle]", log_y: false, lines });
    }
    write(docs, "suffusion-coordination", &plots, plots.len(), panels(plots.len(), 1))
}

/// Drag on the fines of three diameter classes: median and 10-90 % range at
/// each snapshot time (Fig. 15). Runs without a drag CSV get no panel.
fn drag(runs: &[Run], docs: &Path) -> Res<()> {
    let mut plots = Vec::new();
    for r in runs {
        let Some(d) = &r.drag else {
            println!("FC{}: no drag CSV, no panel in suffusion-drag", r.fc);
            continue;
        };
        let (t, dia, f) = (d.nums("t")?, d.nums("diameter")?, d.nums("drag")?);
        let span = t.iter().fold(0.0f64, |m, &x| m.max(x)) - t.iter().fold(f64::MAX, |m, &x| m.min(x));
        let mut lines = Vec::new();
        for (k, &c) in DRAG_CLASSES.iter().enumerate() {
            // Snapshot time (as bits, for grouping) -> drags of the class.
            let mut at: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
            for i in 0..t.len() {
                if (dia[i] * 1e3 - c).abs() <= 0.1 + 1e-9 && f[i].is_finite() {
                    at.entry(t[i].to_bits()).or_default().push(f[i]);
                }
            }
            // Classes side by side rather than on top of each other.
            let dx = 0.012 * span.max(1e-12) * (k as f64 - 1.0);
            let mut l = line(format!("d = {c:.1} ± 0.1 mm"), Vec::new());
            for (tb, mut v) in at {
                v.sort_by(f64::total_cmp);
                let x = f64::from_bits(tb) + dx;
                let (lo, mid, hi) = (quantile(&v, 0.1), quantile(&v, 0.5), quantile(&v, 0.9));
                l.pts.push((x, mid));
                l.bars.push((x, lo, mid, hi));
            }
            if !l.pts.is_empty() {
                lines.push(l);
            }
        }
        let title = format!("FC = {} %: drag on fines (median, 10-90 %)", r.fc);
        plots.push(Plot { title, x: "snapshot time [s]", y: "drag force [N]", log_y: true, lines });
    }
    if plots.is_empty() {
        println!("no drag CSV: suffusion-drag not drawn");
        return Ok(());
    }
    write(docs, "suffusion-drag", &plots, plots.len(), panels(plots.len(), 1))
}

/// Mean cell porosity (top row) and mean smallest / largest permeability
/// eigenvalue (bottom row, log scale) vs time.
fn cells(runs: &[Run], docs: &Path) -> Res<()> {
    let mut top = Vec::new();
    let mut bottom = Vec::new();
    for r in runs {
        let t = r.series.nums("t")?;
        let col = |name: &str| -> Res<Vec<(f64, f64)>> { Ok(t.iter().copied().zip(r.series.nums(name)?).collect()) };
        let title = format!("FC = {} %: mean cell porosity", r.fc);
        top.push(Plot {
            title,
            x: "time [s]",
            y: "porosity [-]",
            log_y: false,
            lines: vec![line("mean over cells", col("porosity_mean")?)],
        });
        let lines = vec![line("smallest eigenvalue", col("k_min_mean")?), line("largest eigenvalue", col("k_max_mean")?)];
        let title = format!("FC = {} %: mean cell permeability", r.fc);
        bottom.push(Plot { title, x: "time [s]", y: "permeability eigenvalue, mean over cells [m²]", log_y: true, lines });
    }
    let n = top.len();
    top.extend(bottom);
    write(docs, "suffusion-cells", &top, n, panels(n, 2))
}

/// Picture size for `cols` x `rows` panels.
pub(crate) fn panels(cols: usize, rows: usize) -> (u32, u32) {
    (80 + 620 * cols as u32, 40 + 520 * rows as u32)
}

/// Linear-interpolated quantile of sorted values.
fn quantile(v: &[f64], q: f64) -> f64 {
    let p = q * (v.len() - 1) as f64;
    let (i, w) = (p.floor() as usize, p.fract());
    if i + 1 < v.len() {
        v[i] * (1.0 - w) + v[i + 1] * w
    } else {
        v[i]
    }
}

pub(crate) fn write(docs: &Path, name: &str, plots: &[Plot], cols: usize, size: (u32, u32)) -> Res<()> {
    let svg = docs.join(format!("{name}.svg"));
    render(SVGBackend::new(&svg, size).into_drawing_area(), plots, cols)?;
    let png = docs.join(format!("{name}.png"));
    render(BitMapBackend::new(&png, size).into_drawing_area(), plots, cols)?;
    println!("wrote {} and {}", svg.display(), png.display());
    Ok(())
}

/// Panels row by row, `cols` to a row; a row shares its x and y ranges.
fn render<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, plots: &[Plot], cols: usize) -> Res<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let areas = root.split_evenly((plots.len().div_ceil(cols), cols));
    for (row, ps) in plots.chunks(cols).enumerate() {
        let (mut x, mut y) = ((f64::MAX, f64::MIN), (f64::MAX, f64::MIN));
        for p in ps {
            for (px, py) in p.lines.iter().flat_map(|l| l.pts.iter().copied().chain(l.bars.iter().flat_map(|b| [(b.0, b.1), (b.0, b.3)]))) {
                if px.is_finite() && py.is_finite() && (py > 0.0 || !p.log_y) {
                    x = (x.0.min(px), x.1.max(px));
                    y = (y.0.min(py), y.1.max(py));
                }
            }
        }
        for (i, p) in ps.iter().enumerate() {
            let area = &areas[row * cols + i];
            if x.0 > x.1 {
                area.titled(&format!("{}: no data", p.title), ("DejaVu Sans", 20))?;
                continue;
            }
            let xa = Axis::new(RangedCoordf64::from(pad(x, false)), false);
            let y = pad(y, p.log_y);
            if p.log_y {
                panel(area, p, xa, Axis::new(LogCoord::from(y.log_scale()), true))?;
            } else {
                panel(area, p, xa, Axis::new(RangedCoordf64::from(y), false))?;
            }
        }
    }
    root.present()?;
    Ok(())
}

/// A data range with 5 % room each side (in log10 on a log axis).
fn pad((a, b): (f64, f64), log: bool) -> Range<f64> {
    let (a, b) = if log { (a.log10(), b.log10()) } else { (a, b) };
    let h = if b > a { 0.05 * (b - a) } else { 0.05 * a.abs().max(1.0) };
    let (a, b) = (a - h, b + h);
    if log {
        10f64.powf(a)..10f64.powf(b)
    } else {
        a..b
    }
}

fn panel<DB, Y>(area: &DrawingArea<DB, Shift>, p: &Plot, x: Axis<RangedCoordf64>, y: Axis<Y>) -> Res<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
    Y: Ranged<ValueType = f64>,
{
    let legend = legend_corner(p, &x.range(), &y.range());
    let (xl, yl) = ((x.decimals, x.exponent), (y.decimals, y.exponent));
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("DejaVu Sans", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc(p.x)
        .y_desc(p.y)
        .x_label_formatter(&|v| label(*v, xl))
        .y_label_formatter(&|v| label(*v, yl))
        .label_style(("DejaVu Sans", 14))
        .light_line_style(BLACK.mix(0.06))
        .draw()?;
    for (i, l) in p.lines.iter().enumerate() {
        let color = color(i);
        let pts = l.pts.iter().copied().filter(|&(x, y)| x.is_finite() && y.is_finite() && (y > 0.0 || !p.log_y));
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?
            .label(l.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
        if l.pts.len() <= 30 {
            chart.draw_series(pts.map(|p| Circle::new(p, 3, color.filled())))?;
        }
        let bars = l.bars.iter().filter(|b| b.1 > 0.0 || !p.log_y);
        chart.draw_series(bars.map(|&(x, lo, mid, hi)| ErrorBar::new_vertical(x, lo, mid, hi, color.stroke_width(2), 8)))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("DejaVu Sans", 14))
        .position(legend)
        .draw()?;
    Ok(())
}

/// The corner of the panel that the lines cross least, for the legend.
fn legend_corner(p: &Plot, x: &Range<f64>, y: &Range<f64>) -> SeriesLabelPosition {
    let f = |v: f64| if p.log_y { v.max(f64::MIN_POSITIVE).log10() } else { v };
    let unit = |(px, py): (f64, f64)| ((px - x.start) / (x.end - x.start), (f(py) - f(y.start)) / (f(y.end) - f(y.start)));
    // Legend box: about 45 % of the width, a row per line.
    let (w, h) = (0.45, 0.08 + 0.06 * p.lines.len() as f64);
    let mut hits = [0usize; 4];
    for l in &p.lines {
        // The segments of the line and the error bars, sampled, so that sparse lines count where they pass.
        let bars = l.bars.iter().map(|b| [(b.0, b.1), (b.0, b.3)]);
        let segs = l.pts.windows(2).map(|s| [s[0], s[1]]).chain(bars).filter(|s| s.iter().all(|q| q.0.is_finite() && q.1.is_finite()));
        for [a, b] in segs.map(|s| s.map(unit)) {
            for k in 0..=10 {
                let (u, v) = (a.0 + (b.0 - a.0) * k as f64 / 10.0, a.1 + (b.1 - a.1) * k as f64 / 10.0);
                let (right, top, left, bottom) = (u > 1.0 - w, v > 1.0 - h, u < w, v < h);
                hits[0] += (right && top) as usize;
                hits[1] += (left && top) as usize;
                hits[2] += (right && bottom) as usize;
                hits[3] += (left && bottom) as usize;
            }
        }
    }
    let best = (0..4).min_by_key(|&i| hits[i]).unwrap_or(0);
    [SeriesLabelPosition::UpperRight, SeriesLabelPosition::UpperLeft, SeriesLabelPosition::LowerRight, SeriesLabelPosition::LowerLeft][best]
        .clone()
}

/// Distinct colours (matplotlib's tab10), none too pale on white.
fn color(i: usize) -> RGBAColor {
    const C: [(u8, u8, u8); 8] =
        [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75), (227, 119, 194), (23, 190, 207)];
    let (r, g, b) = C[i % C.len()];
    RGBColor(r, g, b).to_rgba()
}

/// A coordinate with ticks computed here rather than by plotters, whose
/// linear ticks can stop one short of the top of the range (rounding).
struct Axis<R> {
    coord: R,
    bold: Vec<f64>,
    light: Vec<f64>,
    /// Decimals of the labels (of the mantissa with `exponent`).
    decimals: usize,
    exponent: bool,
}

impl<R: Ranged<ValueType = f64>> Axis<R> {
    fn new(coord: R, log: bool) -> Self {
        let r = coord.range();
        let between =
            |step: f64| -> Vec<f64> { ((r.start / step).ceil() as i64..=(r.end / step).floor() as i64).map(|k| k as f64 * step).collect() };
        if log {
            // 1, 2, 5 per decade; only powers of ten over many decades; 1..9 within a narrow range.
            let decades: Vec<f64> = (r.start.log10().floor() as i32..=r.end.log10().ceil() as i32).map(|k| 10f64.powi(k)).collect();
            let at =
                |ms: &[f64]| -> Vec<f64> { decades.iter().flat_map(|d| ms.iter().map(move |m| m * d)).filter(|v| r.contains(v)).collect() };
            let light = at(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
            let mut bold = at(if decades.len() > 5 { &[1.0] } else { &[1.0, 2.0, 5.0] });
            if bold.len() < 3 {
                bold = light.clone();
            }
            let plain = bold.iter().all(|v| (1e-2..1e4).contains(v));
            let decimals = if plain { (-bold.first().map_or(0.0, |v| v.log10().floor())).max(0.0) as usize } else { 0 };
            return Axis { coord, bold, light, decimals, exponent: !plain };
        }
        let raw = (r.end - r.start) / 10.0;
        let mag = 10f64.powf(raw.log10().floor());
        let m = [1.0, 2.0, 5.0, 10.0].into_iter().find(|&m| m * mag >= raw).unwrap_or(10.0);
        let step = m * mag;
        let top = r.start.abs().max(r.end.abs());
        let exponent = top >= 1e6 || step < 1e-4;
        let decimals = (if exponent { top.log10().floor() - step.log10().floor() } else { -step.log10().floor() }).max(0.0) as usize;
        let (bold, light) = (between(step), between(step / if m == 2.0 { 4.0 } else { 5.0 }));
        Axis { coord, bold, light, decimals, exponent }
    }
}

impl<R: Ranged<ValueType = f64>> Ranged for Axis<R> {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;
    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        self.coord.map(v, limit)
    }
    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }
    fn range(&self) -> Range<f64> {
        self.coord.range()
    }
}

/// The labels come from `label`, through the mesh's label formatters.
impl<R> ValueFormatter<f64> for Axis<R> {}

fn label(v: f64, (decimals, exponent): (usize, bool)) -> String {
    if exponent {
        format!("{v:.decimals$e}")
    } else {
        format!("{v:.decimals$}")
    }
}
