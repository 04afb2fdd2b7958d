//! 3D Delaunay: validity on random points, exactness on the degenerate simple
//! cubic lattice (8 cospherical points per cube), and clear errors on bad input.

use seepage::delaunay::{tetrahedralize, NONE};

fn lcg_points(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut r = seepage::rng::Rng::new(seed);
    (0..n)
        .map(|_| [r.uniform(), r.uniform(), r.uniform()])
        .collect()
}

fn lattice(n: usize, h: f64) -> Vec<[f64; 3]> {
    let mut p = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                p.push([i as f64 * h, j as f64 * h, k as f64 * h]);
            }
        }
    }
    p
}

#[test]
fn random_points_give_a_valid_delaunay_tetrahedralization() {
    for (n, seed) in [(4, 1), (5, 2), (50, 3), (3000, 4)] {
        let pts = lcg_points(n, seed);
        let t = tetrahedralize(&pts).unwrap();
        let vol = t.verify(&pts).unwrap();
        assert_eq!(t.flat, 0);
        assert!(vol > 0.0 && vol < 1.0);
        // Every point is a vertex.
        let mut used = vec![false; n];
        for w in &t.tets {
            for &v in w {
                used[v as usize] = true;
            }
        }
        assert!(used.iter().all(|&u| u), "n = {n}: a point was dropped");
    }
}

#[test]
fn result_does_not_depend_on_input_order() {
    let pts = lcg_points(500, 9);
    let a = tetrahedralize(&pts).unwrap();
    let perm: Vec<usize> = (0..pts.len()).rev().collect();
    let q: Vec<[f64; 3]> = perm.iter().map(|&i| pts[i]).collect();
    let b = tetrahedralize(&q).unwrap();
    let canon = |tets: &[[u32; 4]], map: &dyn Fn(u32) -> u32| {
        let mut v: Vec<[u32; 4]> = tets
            .iter()
            .map(|w| {
                let mut s = w.map(map);
                s.sort();
                s
            })
            .collect();
        v.sort();
        v
    };
    let n = pts.len() as u32;
    assert_eq!(
        canon(&a.tets, &|i| i),
        canon(&b.tets, &|i| n - 1 - i),
        "same tetrahedra"
    );
}

#[test]
fn cubic_lattice_has_no_flat_tetrahedra_and_fills_the_box() {
    for (n, h) in [(2, 1.0), (3, 0.005), (12, 0.005)] {
        let pts = lattice(n, h);
        let t = tetrahedralize(&pts).unwrap();
        let vol = t.verify(&pts).unwrap();
        assert_eq!(t.flat, 0, "n = {n}");
        let cubes = (n - 1).pow(3);
        let box_vol = ((n - 1) as f64 * h).powi(3);
        assert!(
            ((vol - box_vol) / box_vol).abs() < 1e-12,
            "volume {vol} vs {box_vol}"
        );
        // Each tetrahedron lies inside one lattice cube (the Delaunay
        // subdivision of a lattice is its cubes), so its edges are at most a
        // cube diagonal long.
        let diag2 = 3.0 * h * h * (1.0 + 1e-12);
        for w in &t.tets {
            for a in 0..4 {
                for b in a + 1..4 {
                    let (p, q) = (pts[w[a] as usize], pts[w[b] as usize]);
                    let d2: f64 = (0..3).map(|k| (p[k] - q[k]).powi(2)).sum();
                    assert!(d2 <= diag2);
                }
            }
        }
        assert!(t.tets.len() >= 5 * cubes && t.tets.len() <= 6 * cubes);
        let hull_faces = t.neighbors.iter().flatten().filter(|&&x| x == NONE).count();
        assert_eq!(
            hull_faces,
            6 * 2 * (n - 1) * (n - 1),
            "two triangles per hull square"
        );
    }
}

#[test]
fn degenerate_input_gives_clear_errors() {
    let e = tetrahedralize(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]).unwrap_err();
    assert!(e.to_string().contains("at least 4 points"), "{e}");
    let mut pts = lcg_points(20, 5);
    pts[13] = pts[4];
    let e = tetrahedralize(&pts).unwrap_err();
    assert!(e.to_string().contains("points 4 and 13 coincide"), "{e}");
    let flat: Vec<[f64; 3]> = lcg_points(30, 6)
        .iter()
        .map(|p| [p[0], p[1], 0.5])
        .collect();
    let e = tetrahedralize(&flat).unwrap_err();
    assert!(e.to_string().contains("coplanar"), "{e}");
    let line: Vec<[f64; 3]> = (0..10).map(|i| [i as f64; 3]).collect();
    let e = tetrahedralize(&line).unwrap_err();
    assert!(e.to_string().contains("collinear"), "{e}");
    let mut nan = lcg_points(10, 7);
    nan[3][1] = f64::NAN;
    let e = tetrahedralize(&nan).unwrap_err();
    assert!(e.to_string().contains("point 3"), "{e}");
    // Coplanar sets inside a 3D cloud and a cospherical cloud are fine.
    let mut mixed = lattice(4, 1.0);
    mixed.extend(
        lcg_points(40, 8)
            .iter()
            .map(|p| [p[0] * 3.0, p[1] * 3.0, 1.5]),
    );
    let t = tetrahedralize(&mixed).unwrap();
    t.verify(&mixed).unwrap();
    assert_eq!(t.flat, 0);
}
