//! Convergence on mesh sequences against exact solutions: fitted log-log rates
//! are asserted at what the methods are known to achieve (docs/verification.md).

mod common;
use common::rates;
use seepage::discretization::Method;

fn check(case: &str, mesh: &str, ns: &[usize], method: Method, p: f64, f: f64, v: f64) {
    let (rp, rf, rv, _) = rates(case, mesh, ns, method);
    assert!(
        rp >= p,
        "{case} {mesh} {method:?}: pressure rate {rp:.3} < {p}"
    );
    assert!(rf >= f, "{case} {mesh} {method:?}: flux rate {rf:.3} < {f}");
    assert!(
        rv >= v,
        "{case} {mesh} {method:?}: velocity rate {rv:.3} < {v}"
    );
}

const N2: [usize; 3] = [8, 16, 32];
const N3: [usize; 3] = [4, 8, 12];

#[test]
fn rt0_triangles_fvca5() {
    // Uniform meshes: pressure at centroids and face fluxes superconverge (~2).
    check("fvca5-1", "tri", &N2, Method::Rt0, 1.9, 1.9, 0.9);
    check("fvca5-1", "tri-perturbed", &N2, Method::Rt0, 1.8, 0.9, 0.9);
    check(
        "fvca5-1",
        "tri-unstructured",
        &N2,
        Method::Rt0,
        1.8,
        0.9,
        0.9,
    );
}

#[test]
fn mvem_quads_fvca5() {
    check("fvca5-1", "quad", &N2, Method::Mvem, 1.9, 1.9, 1.9);
    check(
        "fvca5-1",
        "quad-perturbed",
        &[32, 64, 128],
        Method::Mvem,
        1.8,
        0.9,
        0.9,
    );
    check(
        "fvca5-1",
        "quad-distorted",
        &N2,
        Method::Mvem,
        1.8,
        1.5,
        0.9,
    );
    check("fvca5-1", "tri", &N2, Method::Mvem, 1.9, 1.9, 0.9);
}

#[test]
fn rt0_and_mvem_tetrahedra_fvca6() {
    check("fvca6-1", "tet", &N3, Method::Rt0, 1.8, 0.9, 0.9);
    check("fvca6-1", "tet-perturbed", &N3, Method::Rt0, 1.8, 0.9, 0.9);
    check("fvca6-1", "tet", &N3, Method::Mvem, 1.8, 0.9, 0.9);
}

#[test]
fn mvem_hexahedra_fvca6() {
    check("fvca6-1", "hex", &N3, Method::Mvem, 1.8, 1.5, 1.5);
    check("fvca6-1", "hex-distorted", &N3, Method::Mvem, 1.5, 0.9, 0.9);
    // Kershaw-type: strongly skewed cells with curved faces; first order in flux.
    check(
        "fvca6-1",
        "hex-kershaw",
        &[8, 12, 16],
        Method::Mvem,
        1.0,
        0.9,
        0.9,
    );
}

#[test]
fn strong_anisotropy_and_discontinuous_layers() {
    check(
        "aniso-rot",
        "tri",
        &[16, 32, 64],
        Method::Rt0,
        1.8,
        0.9,
        0.9,
    );
    // One level finer than the others since MVEM's per-face stabilisation
    // (theory [D2], 2026-12-22): its errors are ~40 % smaller than the scalar
    // one's (pressure 0.341 / 0.103 / 0.0297 against 0.588 / 0.167 / 0.0466 at
    // n = 32 / 64 / 128) but n = 32 is pre-asymptotic (fitted rate 1.76 on
    // 32..128; 1.80 and 1.91 between 64, 128 and 256).
    check(
        "aniso-rot",
        "quad-distorted",
        &[64, 128, 256],
        Method::Mvem,
        1.8,
        0.9,
        0.9,
    );
    // 3D with ratio 1e3: pre-asymptotic for fluxes at sizes a direct solver
    // handles in a test (flux rate 1.2 between 16^3 and 24^3 hexes, see
    // docs/verification.md); pressure is already at rate ~2.
    let (rp, _, _, e) = rates("aniso-rot-3d", "tet", &[4, 8, 12], Method::Rt0);
    assert!(rp >= 1.8, "aniso-rot-3d pressure rate {rp}");
    assert!(
        e[2].flux < 0.8 * e[1].flux && e[1].flux < 0.8 * e[0].flux,
        "{e:?}"
    );
    check("layered", "quad", &N2, Method::Mvem, 1.9, 1.9, 1.9);
    check("layered", "tri", &N2, Method::Rt0, 1.9, 1.9, 0.9);
    // The smooth distortion keeps the interface x = 1/2 a mesh line (a random
    // perturbation would not, and cells straddling the jump cost half an order).
    check(
        "layered",
        "quad-distorted",
        &N2,
        Method::Mvem,
        1.8,
        0.9,
        0.9,
    );
}

#[test]
fn tpfa_plateaus_with_full_tensors() {
    // Full tensor on a distorted mesh: TPFA is inconsistent, its error plateaus
    // (a property of the method), while MVEM on the same meshes converges.
    let (_, _, _, e) = rates("fvca5-1", "quad-distorted", &N2, Method::Tpfa);
    assert!(
        e[2].pressure > 0.5 * e[0].pressure,
        "TPFA unexpectedly converged: {e:?}"
    );
    assert!(
        e[2].pressure > 0.1,
        "TPFA pressure error {:.3e}",
        e[2].pressure
    );
    let (_, _, _, em) = rates("fvca5-1", "quad-distorted", &N2, Method::Mvem);
    assert!(em[2].pressure < 0.01 * e[2].pressure);
    // FVCA5's K is a full tensor, so even uniform Cartesian meshes are not
    // K-orthogonal: TPFA plateaus there as well.
    let (_, _, _, el) = rates("fvca5-1", "quad", &N2, Method::Tpfa);
    assert!(el[2].pressure > 0.5 * el[0].pressure);
}

#[test]
fn tpfa_converges_on_k_orthogonal_meshes() {
    use seepage::mesh::generate;
    use seepage::postprocess::errors;
    use seepage::problem::{Fluid, Problem};
    use seepage::solve::{solve, SolverParams};
    use seepage::tensor::{Permeability, Vec3};
    use std::f64::consts::PI;
    // Diagonal K on a Cartesian grid: K-orthogonal, TPFA is consistent.
    let p = |x: &Vec3| (PI * x.x).sin() * (PI * x.y).sin();
    let u = |x: &Vec3| {
        let g = Vec3::new(
            PI * (PI * x.x).cos() * (PI * x.y).sin(),
            PI * (PI * x.x).sin() * (PI * x.y).cos(),
            0.0,
        );
        -Vec3::new(g.x, 10.0 * g.y, 0.0)
    };
    let mut ep = Vec::new();
    let mut hs = Vec::new();
    for n in N2 {
        let m = generate::named("quad", 2, n).unwrap();
        let k = vec![Permeability::diagonal(&[1.0, 10.0]).unwrap(); m.n_cells()];
        let mut pb = Problem::new(&m, k, Fluid::default()).unwrap();
        pb.set_pressure_everywhere(p).unwrap();
        pb.set_source(|x| 11.0 * PI * PI * p(x)).unwrap();
        let s = solve(&pb, Method::Tpfa, &SolverParams::default()).unwrap();
        let e = errors(&m, &s.flux, &s.pressure, p, u);
        println!("tpfa diag-K quad n={n}: {e:?}");
        ep.push(e);
        hs.push(1.0 / n as f64);
    }
    let rp = common::rate(&hs, &ep.iter().map(|e| e.pressure).collect::<Vec<_>>());
    let rf = common::rate(&hs, &ep.iter().map(|e| e.flux).collect::<Vec<_>>());
    assert!(rp >= 1.9 && rf >= 1.9, "TPFA rates p {rp}, flux {rf}");
}

/// A pure Neumann problem [E3]: p = cos(pi x) cos(pi y) on the unit square
/// has zero normal flux on every side and zero mean, with f = 2 pi^2 p. With
/// the exact cell integrals of f (they sum to zero to round-off) every solver
/// returns the zero-mean solution, second order at the centroids on uniform
/// quadrilaterals as with pressure conditions, and the same one whatever the
/// solver.
#[test]
fn pure_neumann_problem_converges_to_the_zero_mean_solution() {
    use seepage::mesh::generate;
    use seepage::postprocess::errors;
    use seepage::problem::{Fluid, PressureLevel, Problem};
    use seepage::solve::{solve, LinearSolver, SolverParams};
    use seepage::tensor::{Permeability, Vec3};
    use std::f64::consts::PI;
    let p = |x: &Vec3| (PI * x.x).cos() * (PI * x.y).cos();
    let u = |x: &Vec3| {
        Vec3::new(
            PI * (PI * x.x).sin() * (PI * x.y).cos(),
            PI * (PI * x.x).cos() * (PI * x.y).sin(),
            0.0,
        )
    };
    let mut hs = Vec::new();
    let (mut ep, mut ef) = (Vec::new(), Vec::new());
    for n in [16, 32] {
        let mesh = generate::named("quad", 2, n).unwrap();
        let k = vec![Permeability::isotropic(2, 1.0).unwrap(); mesh.n_cells()];
        let mut pb = Problem::new(&mesh, k, Fluid::default()).unwrap();
        // Exact integrals of f = 2 pi^2 cos(pi x) cos(pi y) over the rectangles.
        for c in 0..mesh.n_cells() {
            let xs: Vec<Vec3> = mesh
                .cell_nodes(c)
                .iter()
                .map(|&i| mesh.nodes()[i])
                .collect();
            let lo = xs.iter().fold(Vec3::repeat(f64::INFINITY), |a, b| a.inf(b));
            let hi = xs
                .iter()
                .fold(Vec3::repeat(f64::NEG_INFINITY), |a, b| a.sup(b));
            let total = 2.0
                * ((PI * hi.x).sin() - (PI * lo.x).sin())
                * ((PI * hi.y).sin() - (PI * lo.y).sin());
            pb.set_cell_source(c, total).unwrap();
        }
        assert_eq!(pb.pressure_level().unwrap(), PressureLevel::ZeroMean);
        let mut reference: Option<Vec<f64>> = None;
        for solver in [
            LinearSolver::HybridCholesky,
            LinearSolver::HybridAmgCg,
            LinearSolver::SparseLu,
        ] {
            let params = SolverParams {
                solver,
                ..Default::default()
            };
            let s = solve(&pb, Method::Mvem, &params).unwrap();
            assert!(s.info.mass_balance_max < 1e-12, "{solver:?}: {:?}", s.info);
            assert!(s.info.relative_residual < 1e-11, "{solver:?}: {:?}", s.info);
            let mean: f64 = (0..mesh.n_cells())
                .map(|c| mesh.cell_volume(c) * s.pressure[c])
                .sum();
            assert!(mean.abs() < 1e-13, "{solver:?}: mean pressure {mean:e}");
            for f in mesh.boundary_faces() {
                assert!(
                    s.flux[f].abs() < 1e-13,
                    "{solver:?}: boundary flux {}",
                    s.flux[f]
                );
            }
            match &reference {
                None => {
                    let e = errors(&mesh, &s.flux, &s.pressure, p, u);
                    println!(
                        "pure Neumann n={n}: err_p {:.3e} err_flux {:.3e}",
                        e.pressure, e.flux
                    );
                    hs.push(1.0 / n as f64);
                    ep.push(e.pressure);
                    ef.push(e.flux);
                    reference = Some(s.pressure.clone());
                }
                Some(r) => {
                    let d = r
                        .iter()
                        .zip(&s.pressure)
                        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                    assert!(d < 1e-9, "{solver:?}: pressures differ by {d:e}");
                }
            }
        }
    }
    let (rp, rf) = (common::rate(&hs, &ep), common::rate(&hs, &ef));
    println!("pure Neumann rates: pressure {rp:.3}, flux {rf:.3}");
    assert!(rp >= 1.9, "pressure rate {rp:.3}");
    assert!(rf >= 1.9, "flux rate {rf:.3}");
    assert!(ep[1] < 5e-3, "{ep:?}");
}

/// Incompatible pure Neumann data are refused with both sums and the
/// imbalance, at construction and at a session's update (which then leaves
/// the session as it was).
#[test]
fn incompatible_pure_neumann_problem_is_refused_with_the_imbalance() {
    use seepage::mesh::generate;
    use seepage::problem::{Fluid, Problem};
    use seepage::solve::{solve, Session, SessionOptions, SolverParams};
    use seepage::tensor::Permeability;
    let mesh = generate::named("quad", 2, 4).unwrap();
    let k = vec![Permeability::isotropic(2, 1.0).unwrap(); mesh.n_cells()];
    let mut pb = Problem::new(&mesh, k, Fluid::default()).unwrap();
    pb.set_flux("xmax", 1.0).unwrap(); // 1 m^3/s out, nothing in
    for solver in [
        seepage::solve::LinearSolver::HybridCholesky,
        seepage::solve::LinearSolver::SparseLu,
    ] {
        let params = SolverParams {
            solver,
            ..Default::default()
        };
        let e = solve(&pb, Method::Mvem, &params).unwrap_err().to_string();
        assert!(
            e.contains("pure Neumann")
                && e.contains("sources sum to 0.0000e0 m^3/s")
                && e.contains("outflow to 1.0000e0 m^3/s")
                && e.contains("imbalance of -1.0000e0 m^3/s"),
            "{e}"
        );
    }
    // Balanced by an inflow: solved; unbalancing it in an update is refused.
    pb.set_flux("xmin", -1.0).unwrap();
    let mut session = Session::new(pb.clone(), Method::Mvem, SessionOptions::default()).unwrap();
    let first = session.solve().unwrap();
    let q_out: f64 = mesh
        .faces_with_tag("xmax")
        .iter()
        .map(|&f| first.flux[f])
        .sum();
    assert!((q_out - 1.0).abs() < 1e-12, "outflow {q_out}");
    let e = session
        .update(|p| p.set_flux("xmin", -2.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("imbalance of 1.0000e0 m^3/s"), "{e}");
    assert_eq!(session.problem().face_conditions(), pb.face_conditions());
    assert_eq!(session.solve().unwrap().pressure, first.pressure);
}
