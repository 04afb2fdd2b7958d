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
    check(
        "aniso-rot",
        "quad-distorted",
        &[32, 64, 128],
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
