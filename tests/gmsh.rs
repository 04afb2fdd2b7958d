//! Reading the sample Gmsh meshes under meshes/ (made with Debian's gmsh 4.8.4).

use seepage::app::bench::darcy_case;
use seepage::discretization::Method;
use seepage::mesh::{gmsh, Mesh};
use std::path::PathBuf;

fn path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("meshes")
        .join(name)
}

fn check_box_tags(m: &Mesh) {
    let names = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"];
    let mut tagged = 0;
    for (i, name) in names.iter().take(2 * m.dim()).enumerate() {
        let faces = m.faces_with_tag(name);
        assert!(!faces.is_empty(), "no faces tagged {name}");
        let (axis, value) = (i / 2, (i % 2) as f64);
        for f in &faces {
            assert!(
                (m.face_centroid(*f)[axis] - value).abs() < 1e-12,
                "{name}: face {f} off its plane"
            );
        }
        tagged += faces.len();
    }
    assert_eq!(
        tagged,
        m.boundary_faces().count(),
        "every boundary face carries a side tag"
    );
}

#[test]
fn reads_all_sample_meshes_with_tags_and_regions() {
    let tri = gmsh::read(path("square_tri.msh")).unwrap();
    assert_eq!(tri.dim(), 2);
    assert!(tri.n_cells() > 150);
    check_box_tags(&tri);
    assert_eq!(tri.region_name(tri.cell_region(0)), Some("soil"));

    let layers = gmsh::read(path("square_quad_layers.msh")).unwrap();
    assert_eq!(layers.n_cells(), 400);
    check_box_tags(&layers);
    let left = layers.region_by_name("left").unwrap();
    let right = layers.region_by_name("right").unwrap();
    for c in 0..layers.n_cells() {
        let r = layers.cell_region(c);
        let x = layers.cell_centroid(c).x;
        assert!(
            (r == left && x < 0.5) || (r == right && x > 0.5),
            "cell {c} at x = {x} in region {r}"
        );
    }

    let tet = gmsh::read(path("cube_tet.msh")).unwrap();
    assert_eq!(tet.dim(), 3);
    check_box_tags(&tet);
    let hex = gmsh::read(path("cube_hex.msh")).unwrap();
    assert_eq!(hex.n_cells(), 216);
    check_box_tags(&hex);
    let vol: f64 = (0..hex.n_cells()).map(|c| hex.cell_volume(c)).sum();
    assert!((vol - 1.0).abs() < 1e-12);
}

#[test]
fn catalogue_cases_run_on_gmsh_meshes() {
    for (file, case, method, tol) in [
        ("square_tri.msh", "fvca5-1", Method::Rt0, 2e-2),
        ("square_quad_layers.msh", "layered", Method::Mvem, 2e-2),
        ("cube_tet.msh", "fvca6-1", Method::Rt0, 5e-2),
        ("cube_hex.msh", "fvca6-1", Method::Mvem, 5e-2),
    ] {
        let p = path(file);
        let r = darcy_case(
            case,
            "gmsh",
            0,
            method,
            Some(p.to_str().unwrap()),
            None,
            &Default::default(),
        )
        .unwrap();
        println!(
            "{file}: err_p {:.3e} err_flux {:.3e} mass balance {:.1e}",
            r.err_p, r.err_flux, r.mass_balance_max
        );
        assert!(r.err_p < tol, "{file}: pressure error {}", r.err_p);
        assert!(r.mass_balance_max < 1e-12);
    }
}

#[test]
fn bad_files_are_reported_with_their_name() {
    let dir = std::env::temp_dir().join(format!("seepage-gmsh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("broken.msh");
    std::fs::write(
        &bad,
        "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n1 2 1 2\n",
    )
    .unwrap();
    let e = gmsh::read(&bad).unwrap_err().to_string();
    assert!(e.contains("broken.msh"), "{e}");
    let e = gmsh::read(dir.join("missing.msh")).unwrap_err().to_string();
    assert!(e.contains("missing.msh"), "{e}");
    // A boundary element that is not a face of any cell: a dangling face.
    let mut m = gmsh::read(path("square_tri.msh")).unwrap();
    let e = m
        .tag_faces_by_nodes("inlet", &[(77, vec![0, 5])])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("boundary element 77") && e.contains("dangling"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// An MSH 4.1 file of one element of Gmsh type `etype` on `nodes` (tags
/// from 11 on, the element tagged 5), nodes listed in `order` (0-based into
/// `nodes`).
fn one_element_msh(
    nodes: &[[f64; 3]],
    etype: u32,
    order: &[usize],
    nan_at: Option<usize>,
) -> String {
    let n = nodes.len();
    let mut s = format!(
        "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n1 {n} 11 {}\n3 1 0 {n}\n",
        10 + n
    );
    for i in 0..n {
        s.push_str(&format!("{}\n", 11 + i));
    }
    for (i, p) in nodes.iter().enumerate() {
        if nan_at == Some(i) {
            s.push_str(&format!("nan {} {}\n", p[1], p[2]));
        } else {
            s.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
        }
    }
    s.push_str(&format!("$EndNodes\n$Elements\n1 1 5 5\n3 1 {etype} 1\n5"));
    for &k in order {
        s.push_str(&format!(" {}", 11 + k));
    }
    s.push_str("\n$EndElements\n");
    s
}

const CUBE: [[f64; 3]; 8] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [1.0, 0.0, 1.0],
    [1.0, 1.0, 1.0],
    [0.0, 1.0, 1.0],
];

/// Mirrored tetrahedra and hexahedra are treated alike: both are read in
/// the mirrored node order (the same element, positive), while a flat
/// element is refused; errors name the file's node and element tags, not
/// 0-based indices.
#[test]
fn mirrored_elements_are_reoriented_alike_and_errors_use_file_tags() {
    let read = |text: String| gmsh::read_bytes(text.as_bytes(), "one.msh");
    let hex = read(one_element_msh(&CUBE, 5, &[0, 1, 2, 3, 4, 5, 6, 7], None)).unwrap();
    assert!((hex.cell_volume(0) - 1.0).abs() < 1e-14);
    let mirrored = read(one_element_msh(&CUBE, 5, &[0, 3, 2, 1, 4, 7, 6, 5], None)).unwrap();
    assert!((mirrored.cell_volume(0) - 1.0).abs() < 1e-14);
    assert_eq!(mirrored.n_faces(), 6);
    let tet_nodes = &CUBE[..3]
        .iter()
        .chain([&CUBE[4]])
        .copied()
        .collect::<Vec<_>>();
    for order in [[0, 1, 3, 2], [0, 1, 2, 3]] {
        // One of the two orders is mirrored; both give the same tetrahedron.
        let tet = read(one_element_msh(tet_nodes, 4, &order, None)).unwrap();
        assert!((tet.cell_volume(0) - 1.0 / 6.0).abs() < 1e-14);
    }
    // Flat (four nodes in one plane): no order makes it positive; refused,
    // named by its tag and its nodes' tags.
    let e = read(one_element_msh(&CUBE[..4], 4, &[0, 1, 2, 3], None))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("one.msh")
            && e.contains("element 5 (Tet, nodes [11, 12, 13, 14]) has zero volume")
            && !e.contains("cell 0"),
        "{e}"
    );
    // A NaN coordinate at node tag 17 (index 6) is reported as node 17.
    let e = read(one_element_msh(
        &CUBE,
        5,
        &[0, 1, 2, 3, 4, 5, 6, 7],
        Some(6),
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("node 17 has non-finite coordinates"), "{e}");
    // An element listing a node twice is named by its tag with node tags.
    let e = read(one_element_msh(&CUBE, 5, &[0, 1, 2, 3, 4, 5, 6, 6], None))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("element 5 lists a node twice: [11, 12, 13, 14, 15, 16, 17, 17]"),
        "{e}"
    );
}
