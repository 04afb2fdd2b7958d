//! The mapping of our contact law to LAMMPS's pair granular
//! (src/particles/lammps/mapping.rs), part of every build.

use seepage::particles::lammps::mapping::{
    tsuji_alpha, tsuji_coefficient, GranularModel, NormalDamping,
};
use seepage::particles::{ContactParams, Damping, Stiffness};

fn ratio(beta_n: f64, beta_s: f64) -> ContactParams {
    ContactParams {
        stiffness: Stiffness::Direct { kn: 1e5, ks: 4e4 },
        damping: Damping::Ratio {
            normal: beta_n,
            shear: beta_s,
        },
        friction: 0.5,
        rolling: 0.1,
    }
}

#[test]
fn the_tsuji_coefficient_gives_the_dashpot_of_the_damping_ratio() {
    // alpha(e) = 2 beta: the dashpot alpha sqrt(m k) is 2 beta sqrt(m k).
    for k in 1..=63 {
        let beta = k as f64 * 0.01;
        let e = tsuji_coefficient(beta).unwrap();
        assert!((0.0..=1.0).contains(&e));
        assert!(
            (tsuji_alpha(e) - 2.0 * beta).abs() < 1e-12,
            "beta {beta}: alpha({e}) = {}",
            tsuji_alpha(e)
        );
    }
    // The fit's ends, and monotonic between them (else bisection is wrong).
    assert!((tsuji_alpha(0.0) - 1.2728).abs() < 1e-15);
    assert!((tsuji_alpha(1.0) - 3e-4).abs() < 1e-12);
    let a: Vec<f64> = (0..=1000).map(|i| tsuji_alpha(i as f64 / 1000.0)).collect();
    assert!(a.windows(2).all(|w| w[1] < w[0]));
    // Beyond what the fit can express: refused, naming the ratio.
    let err = tsuji_coefficient(0.7).unwrap_err();
    assert!(err.contains("0.7"), "{err}");
}

#[test]
fn the_model_keywords_carry_every_coefficient() {
    let g = GranularModel::from_params(&ratio(0.3, 0.2)).unwrap();
    assert_eq!(g.kn, 1e5);
    assert_eq!(g.kt, 4e4);
    // c_s / c_n = beta_s sqrt(k_s) / (beta_n sqrt(k_n)).
    assert!((g.x_gammat - 0.2 * 4e4f64.sqrt() / (0.3 * 1e5f64.sqrt())).abs() < 1e-15);
    assert_eq!(g.rolling, Some((4e4, 0.1)));
    let kw = g.keywords();
    assert!(kw.starts_with("hooke 1e5 "), "{kw}");
    assert!(
        kw.contains(" damping tsuji tangential linear_history 4e4 "),
        "{kw}"
    );
    assert!(kw.ends_with(" 5e-1 rolling sds 4e4 0.0 1e-1"), "{kw}");
    // A wall's ratio becomes the dashpot 2 beta sqrt(m k_n) of that mass.
    let w = GranularModel::for_wall(&ratio(0.3, 0.2), 2e-3).unwrap();
    assert_eq!(
        w.damping,
        NormalDamping::Velocity(2.0 * 0.3 * (2e-3f64 * 1e5).sqrt())
    );
    assert_eq!(w.x_gammat, g.x_gammat);
    // Beyond tsuji's range a pair's ratio has no LAMMPS coefficient, a
    // wall's still has its dashpot.
    assert!(GranularModel::from_params(&ratio(0.8, 0.0)).is_err());
    let w = GranularModel::for_wall(&ratio(0.8, 0.0), 2e-3).unwrap();
    assert_eq!(
        w.damping,
        NormalDamping::Velocity(2.0 * 0.8 * (2e-3f64 * 1e5).sqrt())
    );
    // Rates map to mass_velocity exactly; no damping to a zero dashpot.
    let rate = ContactParams {
        damping: Damping::Rate {
            normal: 40.0,
            shear: 10.0,
        },
        ..ratio(0.0, 0.0)
    };
    let g = GranularModel::from_params(&rate).unwrap();
    assert_eq!(g.damping, NormalDamping::MassVelocity(40.0));
    assert_eq!(g.x_gammat, 0.25);
    assert_eq!(
        GranularModel::from_params(&ratio(0.0, 0.0))
            .unwrap()
            .damping,
        NormalDamping::None
    );
}

#[test]
fn what_lammps_cannot_express_is_refused() {
    let deform = ContactParams {
        stiffness: Stiffness::Deformability {
            emod: 1e8,
            kratio: 1.0,
        },
        ..ratio(0.3, 0.3)
    };
    assert!(GranularModel::from_params(&deform)
        .unwrap_err()
        .contains("direct stiffness"));
    assert!(GranularModel::from_params(&ratio(0.0, 0.2))
        .unwrap_err()
        .contains("shear dashpot without a normal one"));
}
