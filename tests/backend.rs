//! The `ParticleBackend` contract on the deterministic mock back end that
//! coupling tests use (tests/common/mock_backend.rs), and the mock's motion
//! against the closed form of explicit Euler.

mod common;

use common::mock_backend::MockBackend;
use seepage::particles::contract::check_backend;
use seepage::particles::ParticleBackend;

fn three_particles() -> MockBackend {
    MockBackend::new(
        &[
            (10, [0.0, 0.0, 1.0], [0.1, 0.0, 0.0], 0.01, 2.0),
            (11, [0.5, 0.0, 1.0], [0.0, 0.2, 0.0], 0.02, 3.0),
            (12, [1.0, 0.0, 1.0], [0.0, 0.0, 0.3], 0.03, 4.0),
        ],
        1e-3,
        [0.0, 0.0, -9.81],
    )
    .unwrap()
}

#[test]
fn the_mock_backend_passes_the_backend_contract() {
    check_backend(&three_particles, 0.01).unwrap();
}

#[test]
fn the_mock_moves_by_explicit_euler_under_fluid_force_and_gravity() {
    let mut b = three_particles();
    let f = [[2.0, 0.0, 0.0], [0.0, -3.0, 0.0], [0.0, 0.0, 8.0]];
    b.set_fluid_forces(&f, None).unwrap();
    let rep = b.advance(0.1).unwrap();
    let n = 100.0;
    assert_eq!(rep.steps, 100);
    assert!((b.time() - 0.1).abs() < 1e-15);
    // x_n = x_0 + n dt v_0 + n (n - 1) / 2 dt^2 a, v_n = v_0 + n dt a.
    let x0 = [[0.0, 0.0, 1.0], [0.5, 0.0, 1.0], [1.0, 0.0, 1.0]];
    let v0 = [[0.1, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.3]];
    let m = [2.0, 3.0, 4.0];
    let dt = 1e-3;
    for i in 0..3 {
        for k in 0..3 {
            let a = f[i][k] / m[i] + if k == 2 { -9.81 } else { 0.0 };
            let x = x0[i][k] + n * dt * v0[i][k] + n * (n - 1.0) / 2.0 * dt * dt * a;
            let v = v0[i][k] + n * dt * a;
            assert!((b.positions()[i][k] - x).abs() < 1e-12, "x[{i}][{k}]");
            assert!((b.velocities()[i][k] - v).abs() < 1e-12, "v[{i}][{k}]");
        }
    }
    assert!(b.contacts().pairs.is_empty() && b.contacts().walls.is_empty());
}
