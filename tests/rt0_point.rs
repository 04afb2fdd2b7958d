//! The RT0 field at a point of a simplex (`postprocess::rt0_velocity_at`,
//! theory.md [P1]): exact for every field of the RT0 space a + b x on a
//! randomly perturbed tetrahedral mesh, equal to the cell mean at the
//! centroid, with a normal component that is continuous across faces for a
//! field outside the space; other cells are refused by name.

use seepage::mesh::generate::{structured, Distortion, Filling};
use seepage::mesh::Mesh;
use seepage::postprocess::{cell_velocities, rt0_velocity_at};
use seepage::rng::Rng;
use seepage::tensor::Vec3;

fn tets() -> Mesh {
    structured(
        &[4, 3, 5],
        &[0.0; 3],
        &[1.0, 0.7, 1.3],
        Filling::Simplices,
        Distortion::Random {
            alpha: 0.3,
            seed: 7,
        },
    )
    .unwrap()
}

/// Face fluxes of a field that is affine on each face: |f| u(x_f) . n_f.
fn fluxes(mesh: &Mesh, u: impl Fn(&Vec3) -> Vec3) -> Vec<f64> {
    (0..mesh.n_faces())
        .map(|f| mesh.face_area(f) * u(&mesh.face_centroid(f)).dot(&mesh.face_normal(f)))
        .collect()
}

/// A random point of cell c (random barycentric weights of its vertices).
fn point_in(mesh: &Mesh, c: usize, rng: &mut Rng) -> Vec3 {
    let w: Vec<f64> = mesh
        .cell_nodes(c)
        .iter()
        .map(|_| rng.uniform() + 1e-3)
        .collect();
    let sum: f64 = w.iter().sum();
    mesh.cell_nodes(c)
        .iter()
        .zip(&w)
        .map(|(&n, &wi)| mesh.nodes()[n] * (wi / sum))
        .sum()
}

#[test]
fn the_rt0_field_reproduces_its_space_exactly_at_every_point() {
    let mesh = tets();
    let a = Vec3::new(0.3, -1.2, 0.7);
    let b = -2.5;
    let exact = |x: &Vec3| a + x * b;
    let q = fluxes(&mesh, exact);
    let mut rng = Rng::new(11);
    let mut worst = 0.0f64;
    for c in 0..mesh.n_cells() {
        for _ in 0..4 {
            let x = point_in(&mesh, c, &mut rng);
            let u = rt0_velocity_at(&mesh, &q, c, &x).unwrap();
            worst = worst.max((u - exact(&x)).norm() / exact(&x).norm());
        }
    }
    assert!(worst < 1e-12, "{worst:e}");
    // At the centroid it is the cell mean [P1], here of a field outside the
    // space too.
    let q = fluxes(&mesh, |x| Vec3::new(x.y * x.z, x.x * x.x, 1.0 + x.y));
    let mean = cell_velocities(&mesh, &q);
    for (c, m) in mean.iter().enumerate() {
        let u = rt0_velocity_at(&mesh, &q, c, &mesh.cell_centroid(c)).unwrap();
        assert!((u - m).norm() <= 1e-12 * m.norm().max(1.0), "cell {c}");
    }
}

#[test]
fn the_rt0_normal_component_is_continuous_across_faces() {
    let mesh = tets();
    // Not in the RT0 space: the field differs from side to side, its normal
    // component on a shared face must not (it is q_f / |f| from both).
    let q = fluxes(&mesh, |x| {
        Vec3::new(x.y * x.y, (3.0 * x.x).sin(), x.x * x.z)
    });
    let mut rng = Rng::new(5);
    let mut shared = 0;
    for f in 0..mesh.n_faces() {
        let [c0, c1] = mesh.face_cells(f);
        if c1 == seepage::mesh::NO_CELL {
            continue;
        }
        let nodes = mesh.face_nodes(f);
        let w: Vec<f64> = nodes.iter().map(|_| rng.uniform() + 1e-3).collect();
        let sum: f64 = w.iter().sum();
        let x: Vec3 = nodes
            .iter()
            .zip(&w)
            .map(|(&n, &wi)| mesh.nodes()[n] * (wi / sum))
            .sum();
        let n = mesh.face_normal(f);
        let (u0, u1) = (
            rt0_velocity_at(&mesh, &q, c0, &x).unwrap(),
            rt0_velocity_at(&mesh, &q, c1, &x).unwrap(),
        );
        let un = q[f] / mesh.face_area(f);
        let scale = u0.norm().max(u1.norm());
        assert!((u0.dot(&n) - un).abs() <= 1e-12 * scale, "face {f}");
        assert!((u1.dot(&n) - un).abs() <= 1e-12 * scale, "face {f}");
        shared += 1;
    }
    assert!(shared > 500, "{shared}");
}

#[test]
fn a_cell_that_is_not_a_simplex_is_refused_by_name() {
    let mesh = structured(
        &[2, 2, 2],
        &[0.0; 3],
        &[1.0; 3],
        Filling::Boxes,
        Distortion::None,
    )
    .unwrap();
    let q = vec![0.0; mesh.n_faces()];
    let e = rt0_velocity_at(&mesh, &q, 3, &Vec3::new(0.5, 0.5, 0.5))
        .unwrap_err()
        .to_string();
    assert!(e.contains("cell 3") && e.contains("Hex"), "{e}");
}
