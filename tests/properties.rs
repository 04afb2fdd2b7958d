//! Property tests: local matrices, tensor validation, isotropic limit, rotation
//! equivariance and scaling.

use nalgebra::{DMatrix, Matrix3, Rotation3, Vector3};
use proptest::prelude::*;
use seepage::discretization::{local_mass, LocalWarnings, Method};
use seepage::mesh::{generate, CellKind, CellSpec, Mesh};
use seepage::postprocess::cell_velocities;
use seepage::problem::{Fluid, Problem};
use seepage::solve::{solve, SolverParams};
use seepage::tensor::{Permeability, TensorError, Vec3};

fn rotation(angles: [f64; 3]) -> Matrix3<f64> {
    *Rotation3::from_euler_angles(angles[0], angles[1], angles[2]).matrix()
}

/// Random SPD tensor: eigenvalues 10^[-3, 3] in a random frame.
fn spd(dim: usize) -> impl Strategy<Value = Permeability> {
    (
        prop::array::uniform3(-3.0f64..3.0),
        prop::array::uniform3(0.0f64..6.3),
    )
        .prop_map(move |(e, a)| {
            if dim == 2 {
                Permeability::principal_2d(10f64.powf(e[0]), 10f64.powf(e[1]), a[0]).unwrap()
            } else {
                Permeability::principal_3d(e.map(|x| 10f64.powf(x)), rotation(a)).unwrap()
            }
        })
}

/// Random SPD tensor with eigenvalue ratio at most 1e3.
fn spd_moderate() -> impl Strategy<Value = Permeability> {
    (
        prop::array::uniform3(-1.5f64..1.5),
        prop::array::uniform3(0.0f64..6.3),
    )
        .prop_map(|(e, a)| {
            Permeability::principal_3d(e.map(|x| 10f64.powf(x)), rotation(a)).unwrap()
        })
}

/// One random valid cell of the given kind as a single-cell mesh.
fn random_cell(kind: CellKind) -> impl Strategy<Value = Mesh> {
    prop::collection::vec(-1.0f64..1.0, 24).prop_filter_map("degenerate cell", move |r| {
        let (ref_nodes, amp): (Vec<[f64; 3]>, f64) = match kind {
            CellKind::Triangle => (vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.]], 0.3),
            CellKind::Quad => (
                vec![[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]],
                0.2,
            ),
            CellKind::Tet => (
                vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]],
                0.3,
            ),
            _ => (
                vec![
                    [0., 0., 0.],
                    [1., 0., 0.],
                    [1., 1., 0.],
                    [0., 1., 0.],
                    [0., 0., 1.],
                    [1., 0., 1.],
                    [1., 1., 1.],
                    [0., 1., 1.],
                ],
                0.15,
            ),
        };
        let dim = kind.dim();
        let nodes: Vec<Vec3> = ref_nodes
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let mut v = Vec3::new(p[0], p[1], p[2]);
                for k in 0..dim {
                    v[k] += amp * r[3 * i + k];
                }
                v
            })
            .collect();
        let n = nodes.len();
        Mesh::new(dim, nodes, vec![CellSpec::new(kind, (0..n).collect())]).ok()
    })
}

fn is_spd(m: &DMatrix<f64>) -> bool {
    let asym = (m - m.transpose()).abs().max();
    asym <= 1e-12 * m.abs().max() && m.clone().cholesky().is_some()
}

fn methods_for(kind: CellKind) -> Vec<Method> {
    if kind.is_simplex() {
        vec![Method::Rt0, Method::Mvem, Method::Tpfa]
    } else {
        vec![Method::Mvem, Method::Tpfa]
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn local_mass_is_spd_2d(kind in prop_oneof![Just(CellKind::Triangle), Just(CellKind::Quad)]
            .prop_flat_map(|k| (Just(k), random_cell(k))), k in spd(2)) {
        let (kind, mesh) = kind;
        for m in methods_for(kind) {
            let a = local_mass(&mesh, 0, &k, 1.0, m, &mut LocalWarnings::default()).unwrap();
            prop_assert!(is_spd(&a), "{m:?} on {kind:?}: {a}");
        }
    }

    #[test]
    fn local_mass_is_spd_3d(kind in prop_oneof![Just(CellKind::Tet), Just(CellKind::Hex)]
            .prop_flat_map(|k| (Just(k), random_cell(k))), k in spd(3)) {
        let (kind, mesh) = kind;
        for m in methods_for(kind) {
            let a = local_mass(&mesh, 0, &k, 1.0, m, &mut LocalWarnings::default()).unwrap();
            prop_assert!(is_spd(&a), "{m:?} on {kind:?}: {a}");
        }
    }

    #[test]
    fn invalid_tensors_are_rejected(e in prop::array::uniform3(0.1f64..10.0), neg in 0usize..3,
                                    angles in prop::array::uniform3(0.0f64..6.3), skew in 1e-6f64..1.0) {
        let r = rotation(angles);
        let mut ev = e;
        ev[neg] = -ev[neg];
        let m = r * Matrix3::from_diagonal(&Vector3::from(ev)) * r.transpose();
        match Permeability::new(3, (m + m.transpose()) * 0.5) {
            Err(TensorError::NotPositiveDefinite { eigenvalues }) => {
                prop_assert!((eigenvalues[0] + e[neg]).abs() < 1e-9 * e[neg].max(1.0));
            }
            other => prop_assert!(false, "indefinite tensor accepted: {other:?}"),
        }
        let mut a = Matrix3::from_diagonal(&Vector3::from(e));
        a[(0, 1)] += skew;
        let rejected = matches!(Permeability::new(3, a), Err(TensorError::NotSymmetric { .. }));
        prop_assert!(rejected);
        let mut b = Matrix3::from_diagonal(&Vector3::from(e));
        b[(2, 2)] = f64::INFINITY;
        prop_assert!(Permeability::new(3, b).is_err());
    }

    #[test]
    fn isotropic_limit_and_scaling(k in 1e-6f64..1e3, a in 1e-3f64..1e3, angles in prop::array::uniform3(0.0f64..6.3),
                                   kind in prop_oneof![Just("tet-perturbed"), Just("hex-distorted")]) {
        let mesh = generate::named(kind, 3, 3).unwrap();
        let method = if kind.starts_with("tet") { Method::Rt0 } else { Method::Mvem };
        let run = |t: Permeability| {
            let mut pb = Problem::new(&mesh, vec![t; mesh.n_cells()], Fluid::default()).unwrap();
            pb.set_pressure_everywhere(|x| x.x * x.x - 2.0 * x.y + x.z).unwrap();
            solve(&pb, method, &SolverParams::default()).unwrap()
        };
        let iso = run(Permeability::isotropic(3, k).unwrap());
        // The same tensor given in principal form with an arbitrary frame.
        let rot = run(Permeability::principal_3d([k; 3], rotation(angles)).unwrap());
        let qmax = iso.flux.iter().fold(0.0f64, |m, q| m.max(q.abs()));
        for f in 0..mesh.n_faces() {
            prop_assert!((iso.flux[f] - rot.flux[f]).abs() <= 1e-10 * qmax);
        }
        // Scaling K by a scales the fluxes by a under fixed pressure data; p is unchanged.
        let scaled = run(Permeability::isotropic(3, k * a).unwrap());
        for f in 0..mesh.n_faces() {
            prop_assert!((scaled.flux[f] - a * iso.flux[f]).abs() <= 1e-9 * a * qmax);
        }
        for c in 0..mesh.n_cells() {
            prop_assert!((scaled.pressure[c] - iso.pressure[c]).abs() <= 1e-9);
        }
    }

    #[test]
    fn rotating_mesh_and_tensor_rotates_velocity(angles in prop::array::uniform3(0.0f64..6.3), k in spd_moderate(),
                                                 kind in prop_oneof![Just("tet-perturbed"), Just("hex")]) {
        let mesh = generate::named(kind, 3, 3).unwrap();
        let method = if kind.starts_with("tet") { Method::Rt0 } else { Method::Mvem };
        let r = rotation(angles);
        let p = |x: &Vec3| x.x * x.y - 0.5 * x.z * x.z + 0.3 * x.x;
        let f = |x: &Vec3| 2.0 * x.x + 1.0;
        let solve_on = |m: &Mesh, t: Permeability, back: &Matrix3<f64>| {
            let mut pb = Problem::new(m, vec![t; m.n_cells()], Fluid::default()).unwrap();
            pb.set_pressure_everywhere(|x| p(&(back * x))).unwrap();
            pb.set_source(|x| f(&(back * x))).unwrap();
            let s = solve(&pb, method, &SolverParams::default()).unwrap();
            let v = cell_velocities(m, &s.flux);
            (s, v)
        };
        let (s0, v0) = solve_on(&mesh, k, &Matrix3::identity());
        let rmesh = mesh.map_nodes(|x| r * x).unwrap();
        let (s1, v1) = solve_on(&rmesh, k.rotated(&r).unwrap(), &r.transpose());
        let vmax = v0.iter().fold(0.0f64, |m, v| m.max(v.norm()));
        // Moderate anisotropy (kappa(K) <= 1e3) so that a tight tolerance tests
        // the symmetry, not round-off: measured, the rotated solve differs by
        // ~4e-14 at kappa 1e2, 3e-12 at 1e3 and 7e-10 at 1e5.
        let tol = 1e-10;
        let qmax = s0.flux.iter().fold(0.0f64, |m, q| m.max(q.abs()));
        for c in 0..mesh.n_cells() {
            prop_assert!((v1[c] - r * v0[c]).norm() <= tol * vmax, "cell {c}: diff {:e} vmax {vmax:e}", (v1[c] - r * v0[c]).norm());
            prop_assert!((s1.pressure[c] - s0.pressure[c]).abs() <= tol);
        }
        for fc in 0..mesh.n_faces() {
            prop_assert!((s1.flux[fc] - s0.flux[fc]).abs() <= tol * qmax);
        }
    }
}

/// User code returning `seepage::Result` passes tensor errors on with `?`.
fn tensor_from_user_input(k: f64) -> seepage::Result<Permeability> {
    let p = Permeability::isotropic(3, k)?;
    Ok(p.scaled(2.0)?)
}

#[test]
fn tensor_errors_convert_into_the_crate_error_with_question_mark() {
    assert!(tensor_from_user_input(1.0).is_ok());
    let e = tensor_from_user_input(-1.0).unwrap_err();
    assert!(matches!(e, seepage::Error::Tensor(_)), "{e:?}");
    assert!(
        e.to_string()
            .starts_with("invalid permeability tensor: not positive definite"),
        "{e}"
    );
    // The tensor error is the source, and a std error on its own.
    let source = std::error::Error::source(&e).expect("no source");
    assert!(
        matches!(
            source.downcast_ref::<TensorError>(),
            Some(TensorError::NotPositiveDefinite { .. })
        ),
        "{source:?}"
    );
    let boxed: Box<dyn std::error::Error> = Box::new(TensorError::NotFinite);
    assert_eq!(boxed.to_string(), "entries are not all finite");
}

/// MVEM's stabilisation (2/3 of the consistency term's diagonal, per face,
/// theory [D2]) makes its mass matrix the RT0 one on a box with a diagonal
/// K: for the pair of faces normal to axis k, in outward fluxes,
/// (a_k L_k / A_k) [[1/3, -1/6], [-1/6, 1/3]] (L_k the edge length, A_k the
/// face area, a_k = 1/K_kk), and no coupling between pairs. The
/// scalar stabilisation it replaced gave the weak direction's pair the
/// strong direction's scale (a factor ~300 off for K = diag(1, 1, 1e-3)).
#[test]
fn mvem_on_a_box_with_a_diagonal_tensor_is_the_rt0_box_matrix() {
    let (lx, ly, lz) = (0.3, 0.5, 0.7);
    let nodes = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(lx, 0.0, 0.0),
        Vec3::new(lx, ly, 0.0),
        Vec3::new(0.0, ly, 0.0),
        Vec3::new(0.0, 0.0, lz),
        Vec3::new(lx, 0.0, lz),
        Vec3::new(lx, ly, lz),
        Vec3::new(0.0, ly, lz),
    ];
    let mesh = Mesh::new(
        3,
        nodes,
        vec![CellSpec::new(CellKind::Hex, (0..8).collect())],
    )
    .unwrap();
    let kd = [2.0, 0.5, 1e3];
    let k = Permeability::diagonal(&kd).unwrap();
    let m = local_mass(
        &mesh,
        0,
        &k,
        1.0,
        Method::Mvem,
        &mut LocalWarnings::default(),
    )
    .unwrap();
    let faces = mesh.cell_faces(0);
    let lengths = [lx, ly, lz];
    let vol = lx * ly * lz;
    let axis_of = |i: usize| {
        let n = mesh.face_normal(faces[i].0);
        (0..3)
            .max_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
            .unwrap()
    };
    for i in 0..6 {
        for j in 0..6 {
            let (ai, aj) = (axis_of(i), axis_of(j));
            // m is in the face-normal basis: outward = the cell's sign times it.
            let (si, sj) = (faces[i].1, faces[j].1);
            let expected = if ai != aj {
                0.0
            } else {
                let l = lengths[ai];
                let area = vol / l;
                let scale = l / (kd[ai] * area);
                let outward = if i == j { 1.0 / 3.0 } else { -1.0 / 6.0 };
                outward * scale * si * sj
            };
            let got = m[(i, j)];
            assert!(
                (got - expected).abs() <= 1e-12 * m[(i, i)].abs().max(1e-300),
                "entry ({i}, {j}): {got} vs {expected}"
            );
        }
    }
}
