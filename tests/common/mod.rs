//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod mock_backend;
pub mod particles;

use seepage::app::bench::run_on_mesh;
use seepage::cases::Case;
use seepage::discretization::Method;
use seepage::mesh::generate;
use seepage::postprocess::Errors;
use seepage::solve::SolverParams;

/// Least-squares slope of log(e) against log(h).
pub fn rate(h: &[f64], e: &[f64]) -> f64 {
    let n = h.len() as f64;
    let lx: Vec<f64> = h.iter().map(|x| x.ln()).collect();
    let ly: Vec<f64> = e.iter().map(|x| x.ln()).collect();
    let mx = lx.iter().sum::<f64>() / n;
    let my = ly.iter().sum::<f64>() / n;
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

/// Rates (pressure, flux, velocity) of `case` on a mesh family, with the table printed.
pub fn rates(case: &str, mesh: &str, ns: &[usize], method: Method) -> (f64, f64, f64, Vec<Errors>) {
    let case = Case::from_name(case).unwrap();
    let mut hs = Vec::new();
    let mut errs = Vec::new();
    for &n in ns {
        let m = generate::named(mesh, case.dim(), n).unwrap();
        let (e, info, _) = run_on_mesh(case, &m, method, &SolverParams::default()).unwrap();
        assert!(
            info.mass_balance_max < 1e-12,
            "mass balance {}",
            info.mass_balance_max
        );
        println!(
            "{} {mesh} {} n={n} cells={} err_p={:.3e} err_flux={:.3e} err_vel={:.3e}",
            case.name(),
            method.name(),
            m.n_cells(),
            e.pressure,
            e.flux,
            e.velocity
        );
        // h = (|Omega| / N)^(1/d), as in the FVCA benchmarks (the largest cell
        // diameter of a randomly perturbed mesh is itself random).
        let vol: f64 = (0..m.n_cells()).map(|c| m.cell_volume(c)).sum();
        hs.push((vol / m.n_cells() as f64).powf(1.0 / m.dim() as f64));
        errs.push(e);
    }
    let rp = rate(&hs, &errs.iter().map(|e| e.pressure).collect::<Vec<_>>());
    let rf = rate(&hs, &errs.iter().map(|e| e.flux).collect::<Vec<_>>());
    let rv = rate(&hs, &errs.iter().map(|e| e.velocity).collect::<Vec<_>>());
    println!("rates: pressure {rp:.2}, flux {rf:.2}, velocity {rv:.2}");
    (rp, rf, rv, errs)
}

use seepage::mesh::{CellKind, CellSpec, Mesh};
use seepage::tensor::Vec3;

/// Hexagonal cells: a quad grid with midpoints on every vertical edge, interior
/// nodes randomly perturbed (general polygons with up to 6 nodes).
pub fn polygon_mesh(n: usize) -> Mesh {
    let h = 1.0 / n as f64;
    let mut nodes = Vec::new();
    let corner = |i: usize, j: usize| i + (n + 1) * j;
    let mut noise = 12345u64;
    let mut rnd = || {
        noise ^= noise << 13;
        noise ^= noise >> 7;
        noise ^= noise << 17;
        (noise % 10_000) as f64 / 10_000.0 - 0.5
    };
    for j in 0..=n {
        for i in 0..=n {
            let mut p = Vec3::new(i as f64 * h, j as f64 * h, 0.0);
            if i > 0 && i < n && j > 0 && j < n {
                p.x += 0.3 * h * rnd();
                p.y += 0.3 * h * rnd();
            }
            nodes.push(p);
        }
    }
    let base = nodes.len();
    let mid = |i: usize, j: usize| base + i + (n + 1) * j;
    for j in 0..n {
        for i in 0..=n {
            let a = nodes[corner(i, j)];
            let b = nodes[corner(i, j + 1)];
            nodes.push((a + b) * 0.5);
        }
    }
    let mut cells = Vec::new();
    for j in 0..n {
        for i in 0..n {
            cells.push(CellSpec::new(
                CellKind::Polygon,
                vec![
                    corner(i, j),
                    corner(i + 1, j),
                    mid(i + 1, j),
                    corner(i + 1, j + 1),
                    corner(i, j + 1),
                    mid(i, j),
                ],
            ));
        }
    }
    let mut m = Mesh::new(2, nodes, cells).unwrap();
    generate::tag_box_faces(&mut m, &[0.0; 2], &[1.0; 2]).unwrap();
    m
}

/// Polyhedra: hexahedra whose bottom and top faces are split into two
/// triangles (8 faces each), under an affine map that keeps faces planar.
pub fn polyhedron_mesh(n: usize) -> Mesh {
    let hexes = generate::named("hex", 3, n).unwrap();
    let mut cells = Vec::new();
    for c in 0..hexes.n_cells() {
        let v = hexes.cell_nodes(c).to_vec();
        let faces = vec![
            vec![v[0], v[3], v[2]],
            vec![v[0], v[2], v[1]],
            vec![v[4], v[5], v[6]],
            vec![v[4], v[6], v[7]],
            vec![v[0], v[1], v[5], v[4]],
            vec![v[1], v[2], v[6], v[5]],
            vec![v[2], v[3], v[7], v[6]],
            vec![v[3], v[0], v[4], v[7]],
        ];
        cells.push(CellSpec::polyhedron(v, faces));
    }
    let nodes: Vec<Vec3> = hexes
        .nodes()
        .iter()
        .map(|p| Vec3::new(p.x + 0.3 * p.y, p.y + 0.2 * p.z, p.z + 0.1 * p.x))
        .collect();
    Mesh::new(3, nodes, cells).unwrap()
}

/// Water (mu = 1e-3 Pa s, rho = 1000 kg/m^3) with gravity along -y (2D) or -z (3D).
pub fn water(dim: usize) -> seepage::problem::Fluid {
    let gravity = if dim == 2 {
        [0.0, -9.81, 0.0]
    } else {
        [0.0, 0.0, -9.81]
    };
    seepage::problem::Fluid {
        viscosity: 1e-3,
        density: 1000.0,
        gravity,
    }
}
