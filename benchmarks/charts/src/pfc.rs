//! The chart of PFC's Darcy box run in both modes (`seepage couple
//! scenes/pfc_box.toml --mode conventional|pnm`): the Table-1 quantities
//! over time from each run's `pfc_box_series.csv`.

use super::suffusion::{line, panels, write, Plot};
use super::{Res, Table};
use std::path::Path;

/// Reads the two runs' series, draws docs/pfc-box.{svg,png} and copies the
/// CSVs into docs/data/pfc.
pub fn charts(conventional: &Path, pnm: &Path, docs: &Path) -> Res<()> {
    let data = docs.join("data/pfc");
    std::fs::create_dir_all(&data)?;
    let mut runs = Vec::new();
    for (name, dir) in [("conventional", conventional), ("pnm", pnm)] {
        let file = dir.join("pfc_box_series.csv");
        std::fs::copy(&file, data.join(format!("pfc_box_{name}_series.csv"))).map_err(|e| format!("{}: {e}", file.display()))?;
        runs.push((name, Table::read(&file)?));
    }
    let quantity = |column: &str, scale: f64| -> Res<Vec<super::suffusion::Line>> {
        runs.iter()
            .map(|(name, t)| {
                let (x, y) = (t.nums("t")?, t.nums(column)?);
                let label = if *name == "pnm" { "pore-network tensors" } else { "Kozeny-Carman (conventional)" };
                Ok(line(label, x.into_iter().zip(y).map(|(x, y)| (x, y * scale)).collect()))
            })
            .collect()
    };
    let plots = vec![
        Plot {
            title: "balls out through the hole".into(),
            x: "time [s]",
            y: "eroded balls",
            log_y: false,
            lines: quantity("eroded_count", 1.0)?,
        },
        Plot {
            title: "largest ball displacement".into(),
            x: "time [s]",
            y: "max displacement [mm]",
            log_y: false,
            lines: quantity("max_displacement", 1e3)?,
        },
        Plot {
            title: "largest Darcy flux".into(),
            x: "time [s]",
            y: "max |q| [mm/s]",
            log_y: false,
            lines: quantity("max_velocity", 1e3)?,
        },
        Plot { title: "largest pressure".into(), x: "time [s]", y: "max p [Pa]", log_y: false, lines: quantity("max_pressure", 1.0)? },
    ];
    write(docs, "pfc-box", &plots, 1, panels(1, 4))
}
