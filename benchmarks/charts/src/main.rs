//! Draws the work-precision and scaling charts from the CSV files written by
//! benchmarks/workprecision.py, or with `suffusion DIR` the charts of the
//! coupled suffusion runs in DIR (see suffusion.rs), or with `pfc` the PFC
//! box's two modes (pfc.rs). Text in PNGs needs a
//! TrueType font: DejaVu Sans from Debian's fonts-dejavu-core (SEEPAGE_FONT
//! overrides the path). The charts go to docs/ (SEEPAGE_DOCS overrides it).
//!
//!     cargo run --release --manifest-path benchmarks/charts/Cargo.toml
//!     cargo run --release --manifest-path benchmarks/charts/Cargo.toml -- suffusion DIR
//!     cargo run --release --manifest-path benchmarks/charts/Cargo.toml -- pfc CONV_DIR PNM_DIR

use plotters::prelude::*;
use std::collections::BTreeMap;
use std::error::Error;
use std::path::{Path, PathBuf};

mod pfc;
mod suffusion;

type Res<T> = Result<T, Box<dyn Error>>;

struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn read(path: &Path) -> Res<Table> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut lines = text.lines();
        let header = lines.next().ok_or("empty CSV")?.split(',').map(String::from).collect();
        let rows = lines.filter(|l| !l.trim().is_empty()).map(|l| l.split(',').map(String::from).collect()).collect();
        Ok(Table { header, rows })
    }
    fn col(&self, name: &str) -> Res<usize> {
        self.header.iter().position(|h| h == name).ok_or_else(|| format!("no column {name}").into())
    }
}

/// Series keyed by label: (x, y) points sorted by x.
type Series = BTreeMap<String, Vec<(f64, f64)>>;

fn series(t: &Table, label: &[&str], x: &str, y: &str) -> Res<Series> {
    let li: Vec<usize> = label.iter().map(|l| t.col(l)).collect::<Res<_>>()?;
    let (xi, yi) = (t.col(x)?, t.col(y)?);
    let mut s = Series::new();
    for r in &t.rows {
        let key = li.iter().map(|&i| r[i].as_str()).collect::<Vec<_>>().join(" / ");
        let (xv, yv): (f64, f64) = (r[xi].parse()?, r[yi].parse()?);
        if xv > 0.0 && yv > 0.0 {
            s.entry(key).or_default().push((xv, yv));
        }
    }
    for v in s.values_mut() {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(s)
}

fn bounds(s: &[&Series]) -> ((f64, f64), (f64, f64)) {
    let mut b = ((f64::MAX, f64::MIN), (f64::MAX, f64::MIN));
    for ser in s {
        for pts in ser.values() {
            for &(x, y) in pts {
                b.0 .0 = b.0 .0.min(x);
                b.0 .1 = b.0 .1.max(x);
                b.1 .0 = b.1 .0.min(y);
                b.1 .1 = b.1 .1.max(y);
            }
        }
    }
    ((b.0 .0 / 1.5, b.0 .1 * 1.5), (b.1 .0 / 1.5, b.1 .1 * 1.5))
}

/// One log-log panel, its legend below the axes (off the data): the series'
/// names in two columns (one if they are long).
fn panel<DB: DrawingBackend>(area: &DrawingArea<DB, plotters::coord::Shift>, s: &Series, title: &str, xlabel: &str, ylabel: &str) -> Res<()>
where
    DB::ErrorType: 'static,
{
    let (w, h) = area.dim_in_pixel();
    // Two columns unless a name is too long for half a panel.
    let cols = if s.keys().any(|k| k.len() > 40) { 1 } else { 2 };
    let rows = s.len().div_ceil(cols) as u32;
    let legend_h = 18 * rows + 16;
    let (plot, legend) = area.split_vertically(h.saturating_sub(legend_h));
    let ((x0, x1), (y0, y1)) = bounds(&[s]);
    let mut chart = ChartBuilder::on(&plot)
        .caption(title, ("DejaVu Sans", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .x_label_formatter(&|v| format!("{v:.0e}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(("DejaVu Sans", 14))
        .draw()?;
    for (i, (name, pts)) in s.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        chart.draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))?;
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
        let (col, row) = ((i % cols) as i32, (i / cols) as i32);
        let (x, y) = (80 + col * (w as i32 - 80) / 2, 8 + row * 18);
        legend.draw(&PathElement::new(vec![(x, y + 7), (x + 22, y + 7)], color.stroke_width(3)))?;
        legend.draw(&Text::new(name.clone(), (x + 28, y), ("DejaVu Sans", 13)))?;
    }
    Ok(())
}

type PanelSpec<'a> = (&'a Series, &'a str, &'a str, &'a str);

fn draw_pair<DB: DrawingBackend>(root: DrawingArea<DB, plotters::coord::Shift>, a: PanelSpec, b: PanelSpec) -> Res<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let halves = root.split_evenly((1, 2));
    panel(&halves[0], a.0, a.1, a.2, a.3)?;
    panel(&halves[1], b.0, b.1, b.2, b.3)?;
    root.present()?;
    Ok(())
}

fn both(name: &str, docs: &Path, a: PanelSpec, b: PanelSpec) -> Res<()> {
    let svg = docs.join(format!("{name}.svg"));
    draw_pair(SVGBackend::new(&svg, (1400, 700)).into_drawing_area(), a, b)?;
    let png = docs.join(format!("{name}.png"));
    draw_pair(BitMapBackend::new(&png, (1400, 700)).into_drawing_area(), a, b)?;
    println!("wrote {} and {}", svg.display(), png.display());
    Ok(())
}

fn main() -> Res<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let docs = std::env::var_os("SEEPAGE_DOCS").map(PathBuf::from).unwrap_or_else(|| root.join("docs"));
    register_font()?;
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        [] => benchmarks(&root, &docs),
        ["suffusion", dir] => suffusion::charts(Path::new(dir), &docs),
        ["pfc", conventional, pnm] => pfc::charts(Path::new(conventional), Path::new(pnm), &docs),
        _ => Err("usage: seepage-charts [suffusion DIR | pfc CONVENTIONAL_DIR PNM_DIR]".into()),
    }
}

fn register_font() -> Res<()> {
    let font_path = std::env::var("SEEPAGE_FONT").unwrap_or_else(|_| "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf".into());
    let font = std::fs::read(&font_path).map_err(|e| format!("font {font_path}: {e} (apt-get install fonts-dejavu-core)"))?;
    let font: &'static [u8] = Box::leak(font.into_boxed_slice());
    plotters::style::register_font("DejaVu Sans", FontStyle::Normal, font).map_err(|_| "bad font file")?;
    Ok(())
}

/// The work-precision and scaling charts.
fn benchmarks(root: &Path, docs: &Path) -> Res<()> {
    let data = docs.join("data");
    std::fs::create_dir_all(&data)?;
    // Keep the data behind the charts next to them.
    for f in ["workprecision.csv", "scaling.csv"] {
        std::fs::copy(root.join("benchmarks/out").join(f), data.join(f))?;
    }
    let wp = Table::read(&root.join("benchmarks/out/workprecision.csv"))?;
    let sp = series(&wp, &["method", "solver", "mesh"], "t_end_to_end_s", "err_p")?;
    let sf = series(&wp, &["method", "solver", "mesh"], "t_end_to_end_s", "err_flux")?;
    both(
        "work-precision",
        docs,
        (&sp, "FVCA6 test 1: pressure error vs time", "wall time, mesh to velocities [s]", "relative L2 pressure error"),
        (&sf, "FVCA6 test 1: flux error vs time", "wall time, mesh to velocities [s]", "relative L2 flux error"),
    )?;
    let sc = Table::read(&root.join("benchmarks/out/scaling.csv"))?;
    let st = series(&sc, &["method", "solver", "mesh"], "cells", "t_end_to_end_s")?;
    let sm = series(&sc, &["method", "solver", "mesh"], "cells", "peak_rss_mb")?;
    both(
        "scaling",
        docs,
        (&st, "FVCA6 test 1: time vs size", "cells", "wall time, mesh to velocities [s]"),
        (&sm, "FVCA6 test 1: peak memory vs size", "cells", "peak resident memory [MB]"),
    )?;
    fvca5_with_peers(root, docs)
}

/// FVCA5 test 1 on structured triangles: our runs (benchmarks/out/fvca5_tri.csv)
/// beside the stored PorePy and PyGeoN measurements (benchmarks/peers/).
fn fvca5_with_peers(root: &Path, docs: &Path) -> Res<()> {
    let ours = Table::read(&root.join("benchmarks/out/fvca5_tri.csv"))?;
    std::fs::copy(root.join("benchmarks/out/fvca5_tri.csv"), docs.join("data/fvca5_tri.csv"))?;
    let peers = Table::read(&root.join("benchmarks/peers/fvca5_test1.csv"))?;
    let mut sp = series(&ours, &["method", "solver"], "t_end_to_end_s", "err_p")?;
    let mut sf = series(&ours, &["method", "solver"], "t_end_to_end_s", "err_flux")?;
    let date = std::fs::metadata(root.join("benchmarks/out/fvca5_tri.csv"))?.modified()?;
    let days = date.duration_since(std::time::UNIX_EPOCH)?.as_secs() / 86_400;
    let run_date = civil_date(days);
    let rename = |s: Series| -> Series { s.into_iter().map(|(k, v)| (format!("seepage {k} (run {run_date})"), v)).collect() };
    sp = rename(sp);
    sf = rename(sf);
    let label = |s: Series| -> Series {
        s.into_iter().map(|(k, v)| (format!("{k} (stored peer measurement, filed before 2026-12-22)"), v)).collect()
    };
    sp.extend(label(series(&peers, &["peer", "method"], "t_s", "err_p")?));
    sf.extend(label(series(&peers, &["peer", "method"], "t_s", "err_flux")?));
    both(
        "work-precision-fvca5",
        docs,
        (&sp, "FVCA5 test 1, structured triangles: pressure", "wall time [s]", "relative L2 pressure error"),
        (&sf, "FVCA5 test 1, structured triangles: flux", "wall time [s]", "relative L2 flux error"),
    )
}

/// Days since 1970-01-01 as YYYY-MM-DD (proleptic Gregorian; Howard Hinnant's
/// days-to-civil algorithm).
fn civil_date(days: u64) -> String {
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}
