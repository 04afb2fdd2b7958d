//! Memory estimates made before a run allocates, so that a size beyond the
//! machine is refused with a message (the estimate and the memory
//! available) instead of aborting on a failed allocation.
//!
//! The estimates are lower bounds from the project's own peak-RSS
//! measurements (docs/solvers.md, docs/pnm.md), per cell, per point or per
//! particle: a run refused here would certainly not fit; one accepted may
//! still need more (Cholesky fill and sparse LU grow faster than linearly).
//! The memory available is `MemAvailable` of /proc/meminfo; where it cannot
//! be read, nothing is refused.

use crate::error::{Error, Result};
use crate::solve::LinearSolver;

/// Cell shapes of a Darcy mesh, which set its faces per cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// 2D quadrilaterals (and polygons).
    Quad,
    /// 2D triangles.
    Triangle,
    /// 3D hexahedra (and polyhedra).
    Hex,
    /// 3D tetrahedra.
    Tet,
}

/// Peak bytes per cell of a Darcy run (mesh to velocities) on the AMG-CG
/// path, 3D hexahedra: 983 MB at 64^3, 3602 MB at 100^3 (docs/solvers.md,
/// scaling table).
pub const DARCY_BYTES_PER_HEX: f64 = 3.5e3;
/// The same for tetrahedra: 384 MB at 196,608, 1910 MB at 1,053,696.
pub const DARCY_BYTES_PER_TET: f64 = 1.8e3;
/// 2D quadrilaterals (Cholesky, the 2D path): 688 MB at 512^2.
pub const DARCY_BYTES_PER_QUAD: f64 = 2.6e3;
/// 2D triangles (Cholesky): 241 MB at 131,072.
pub const DARCY_BYTES_PER_TRIANGLE: f64 = 1.8e3;
/// 3D Cholesky against AMG-CG at the sizes measured (32^3 hexahedra 7.6 kB
/// a cell, 24^3 tetrahedra 4.5 kB): at least twice as much, growing.
pub const CHOLESKY_3D_FACTOR: f64 = 2.0;
/// Sparse LU of the saddle-point system in 3D, per cell: 1446 MB at 24,576
/// tetrahedra (docs/solvers.md, work-precision table), growing faster.
pub const LU_3D_BYTES_PER_CELL: f64 = 5.8e4;
/// `bench delaunay` per point: 156 MB at 3e5 random points (2.0M
/// tetrahedra), measured with GNU time for this estimate.
pub const DELAUNAY_BYTES_PER_POINT: f64 = 4.5e2;
/// `seepage pnm` per particle: 2.3 GB at 10^6 spheres without the network
/// flow, 6.4 GB with it (docs/pnm.md).
pub const PNM_BYTES_PER_PARTICLE: f64 = 2.0e3;
/// The same with `--network-flow`.
pub const PNM_FLOW_BYTES_PER_PARTICLE: f64 = 6.0e3;
/// `seepage pnm` per cell of the grid: 304 MB at 100^3 cells and 64
/// particles, before the outputs (measured with GNU time for this estimate).
pub const PNM_BYTES_PER_CELL: f64 = 3.0e2;

/// What a run would need: bytes and the sizes they come from (for the message).
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// Lower bound of the peak memory \[bytes].
    pub bytes: f64,
    /// The sizes, in words ("6.0e9 hexahedra, amg-cg").
    pub what: String,
}

/// The cells of `generate::named(kind, dim, n)` and their shape, without
/// building anything; `None` for an unknown kind (the generator says why).
pub fn named_mesh_cells(kind: &str, dim: usize, n: usize) -> Option<(f64, Shape)> {
    let boxes = (n as f64).powi(dim as i32);
    let base = kind.split('-').next().unwrap_or(kind);
    match (base, dim) {
        ("quad", 2) => Some((boxes, Shape::Quad)),
        ("tri", 2) => Some((2.0 * boxes, Shape::Triangle)),
        ("hex", 3) => Some((boxes, Shape::Hex)),
        ("tet", 3) => Some((6.0 * boxes, Shape::Tet)),
        _ => None,
    }
}

/// The cells of a structured box of `counts` cells per axis filled with
/// boxes or simplices, and their shape.
pub fn box_cells(counts: &[usize], simplices: bool) -> (f64, Shape) {
    let boxes: f64 = counts.iter().map(|&n| n as f64).product();
    match (counts.len(), simplices) {
        (2, false) => (boxes, Shape::Quad),
        (2, true) => (2.0 * boxes, Shape::Triangle),
        (_, false) => (boxes, Shape::Hex),
        (_, true) => (6.0 * boxes, Shape::Tet),
    }
}

/// A Darcy solve of `cells` cells of `shape` with `solver`.
pub fn darcy(cells: f64, shape: Shape, solver: LinearSolver) -> Estimate {
    let (per_cell, name) = match shape {
        Shape::Quad => (DARCY_BYTES_PER_QUAD, "quadrilaterals"),
        Shape::Triangle => (DARCY_BYTES_PER_TRIANGLE, "triangles"),
        Shape::Hex => (DARCY_BYTES_PER_HEX, "hexahedra"),
        Shape::Tet => (DARCY_BYTES_PER_TET, "tetrahedra"),
    };
    let three_d = matches!(shape, Shape::Hex | Shape::Tet);
    let per_cell = match solver {
        LinearSolver::SparseLu if three_d => LU_3D_BYTES_PER_CELL.max(per_cell),
        LinearSolver::HybridCholesky if three_d => CHOLESKY_3D_FACTOR * per_cell,
        _ => per_cell,
    };
    Estimate {
        bytes: cells * per_cell,
        what: format!(
            "{cells:.3e} {name} with the {solver} solver ({} per cell)",
            human(per_cell)
        ),
    }
}

/// A Darcy solve on `mesh` (its first cell's shape) with `solver`.
pub fn darcy_on(mesh: &crate::mesh::Mesh, solver: LinearSolver) -> Estimate {
    let simplex = mesh.cell_kind(0).is_simplex();
    let shape = match (mesh.dim(), simplex) {
        (2, false) => Shape::Quad,
        (2, true) => Shape::Triangle,
        (_, false) => Shape::Hex,
        (_, true) => Shape::Tet,
    };
    darcy(mesh.n_cells() as f64, shape, solver)
}

/// `bench delaunay` on `points` points.
pub fn delaunay(points: f64) -> Estimate {
    Estimate {
        bytes: points * DELAUNAY_BYTES_PER_POINT,
        what: format!(
            "a Delaunay tetrahedralization of {points:.3e} points ({} per point)",
            human(DELAUNAY_BYTES_PER_POINT)
        ),
    }
}

/// `seepage pnm` on `cells` grid cells and `particles` particles.
pub fn pnm(cells: f64, particles: f64, network_flow: bool) -> Estimate {
    let per_particle = if network_flow {
        PNM_FLOW_BYTES_PER_PARTICLE
    } else {
        PNM_BYTES_PER_PARTICLE
    };
    Estimate {
        bytes: cells * PNM_BYTES_PER_CELL + particles * per_particle,
        what: format!(
            "a pore network of {particles:.3e} particles{} on {cells:.3e} cells ({} per particle, {} per cell)",
            if network_flow { " with the network flow" } else { "" },
            human(per_particle),
            human(PNM_BYTES_PER_CELL)
        ),
    }
}

/// `MemAvailable` of /proc/meminfo \[bytes]; `None` where it cannot be read.
pub fn mem_available() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    parse_mem_available(&text)
}

/// `MemAvailable` \[bytes] from the text of /proc/meminfo.
pub fn parse_mem_available(meminfo: &str) -> Option<f64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut it = line.split_whitespace().skip(1);
    let value: f64 = it.next()?.parse().ok()?;
    match it.next() {
        Some("kB") => Some(value * 1024.0),
        None => Some(value),
        Some(_) => None,
    }
}

/// Refuses `estimate` if it exceeds the memory available now.
pub fn check(estimate: &Estimate) -> Result<()> {
    check_against(estimate, mem_available())
}

/// Refuses `estimate` if it exceeds `available` bytes (`None`: unknown, accepted).
pub fn check_against(estimate: &Estimate, available: Option<f64>) -> Result<()> {
    match available {
        Some(avail) if !(estimate.bytes <= avail) => Err(Error::TooLarge(format!(
            "{} needs at least {} (estimated from this project's measurements), but {} are available (MemAvailable); refused before allocating: use a smaller size or a larger machine",
            estimate.what,
            human(estimate.bytes),
            human(avail)
        ))),
        _ => Ok(()),
    }
}

/// Bytes for people: kB, MB, GB or TB (powers of 1000), 3 digits.
pub fn human(bytes: f64) -> String {
    let units = [(1e12, "TB"), (1e9, "GB"), (1e6, "MB"), (1e3, "kB")];
    for (scale, unit) in units {
        if bytes >= scale {
            return format!("{:.3} {unit}", bytes / scale);
        }
    }
    format!("{bytes:.0} B")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sizes of issue 20 are refused on a 128 GB machine with both
    /// numbers in the message; the measured runs themselves are accepted
    /// on a 2 GB one where they fit.
    #[test]
    fn absurd_sizes_are_refused_and_measured_ones_accepted() {
        let machine = Some(128e9);
        let (cells, shape) = named_mesh_cells("hex", 3, 2000).unwrap();
        assert_eq!((cells, shape), (8e9, Shape::Hex));
        let e = check_against(&darcy(cells, shape, LinearSolver::Auto), machine)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("8.000e9 hexahedra with the auto solver")
                && e.contains("needs at least 28.000 TB")
                && e.contains("128.000 GB are available"),
            "{e}"
        );
        let (cells, shape) = box_cells(&[3000, 3000, 3000], false);
        assert!(check_against(&darcy(cells, shape, LinearSolver::Auto), machine).is_err());
        assert!(check_against(&delaunay(1e11), machine).is_err());
        assert!(check_against(&pnm(1600f64.powi(3), 0.0, false), machine).is_err());
        // The measurements the constants come from fit where they ran.
        let (cells, shape) = named_mesh_cells("tet", 3, 32).unwrap();
        assert_eq!(cells, 196_608.0);
        assert!(darcy(cells, shape, LinearSolver::Auto).bytes <= 384e6);
        assert!(darcy(1e6, Shape::Hex, LinearSolver::HybridAmgCg).bytes <= 3602e6);
        assert!(darcy(24_576.0, Shape::Tet, LinearSolver::SparseLu).bytes <= 1446e6);
        assert!(delaunay(3e5).bytes <= 156e6);
        assert!(pnm(15_625.0, 1e6, true).bytes <= 6.4e9);
        assert!(
            check_against(&darcy(262_144.0, Shape::Hex, LinearSolver::Auto), Some(2e9)).is_ok()
        );
        // Unknown memory: nothing is refused.
        assert!(check_against(&delaunay(1e11), None).is_ok());
        assert_eq!(
            named_mesh_cells("tri-unstructured", 2, 10),
            Some((200.0, Shape::Triangle))
        );
        assert_eq!(named_mesh_cells("hex", 2, 10), None);
    }

    #[test]
    fn mem_available_is_read_in_kib() {
        let text =
            "MemTotal:       131072000 kB\nMemFree:         1000 kB\nMemAvailable:   64000000 kB\n";
        assert_eq!(parse_mem_available(text), Some(64000000.0 * 1024.0));
        assert_eq!(parse_mem_available("MemTotal: 1 kB\n"), None);
        assert_eq!(human(28e12), "28.000 TB");
        assert_eq!(human(512.0), "512 B");
    }
}
