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

/// One log-log panel.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    s: &Series,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    legend: SeriesLabelPosition,
) -> Res<()>
where
    DB::ErrorType: 'static,
{
    let ((x0, x1), (y0, y1)) = bounds(&[s]);
    let mut chart = ChartBuilder::on(area)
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
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("DejaVu Sans", 13))
        .position(legend)
        .draw()?;
    Ok(())
}

type PanelSpec<'a> = (&'a Series, &'a str, &'a str, &'a str);

fn draw_pair<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    a: PanelSpec,
    b: PanelSpec,
    legend: SeriesLabelPosition,
) -> Res<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let halves = root.split_evenly((1, 2));
    panel(&halves[0], a.0, a.1, a.2, a.3, legend.clone())?;
    panel(&halves[1], b.0, b.1, b.2, b.3, legend)?;
    root.present()?;
    Ok(())
}

fn both(name: &str, docs: &Path, a: PanelSpec, b: PanelSpec, legend: SeriesLabelPosition) -> Res<()> {
    let svg = docs.join(format!("{name}.svg"));
    draw_pair(SVGBackend::new(&svg, (1400, 600)).into_drawing_area(), a, b, legend.clone())?;
    let png = docs.join(format!("{name}.png"));
    draw_pair(BitMapBackend::new(&png, (1400, 600)).into_drawing_area(), a, b, legend)?;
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
        SeriesLabelPosition::LowerLeft,
    )?;
    let sc = Table::read(&root.join("benchmarks/out/scaling.csv"))?;
    let st = series(&sc, &["method", "solver", "mesh"], "cells", "t_end_to_end_s")?;
    let sm = series(&sc, &["method", "solver", "mesh"], "cells", "peak_rss_mb")?;
    both(
        "scaling",
        docs,
        (&st, "FVCA6 test 1: time vs size", "cells", "wall time, mesh to velocities [s]"),
        (&sm, "FVCA6 test 1: peak memory vs size", "cells", "peak resident memory [MB]"),
        SeriesLabelPosition::UpperLeft,
    )?;
    Ok(())
}
