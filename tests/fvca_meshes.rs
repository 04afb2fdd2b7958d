//! The FVCA5 / FVCA6 benchmark mesh readers (`seepage::mesh::fvca`) on the
//! official files under meshes/fvca/ (unchanged copies of the small levels)
//! and, when present, on the full set (`$SEEPAGE_FVCA_DIR`, default
//! /work/shared/data/fvca/).

use seepage::mesh::{fvca, CellKind, Mesh, NO_CELL};
use seepage::tensor::Vec3;
use seepage::Error;
use std::path::{Path, PathBuf};

fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("meshes/fvca")
        .join(rel)
}

/// The full mirrored set (not in the repository; absent on CI).
const FULL_SET: &str = "/work/shared/data/fvca";

/// Cell counts of the FVCA5 / FVCA6 mesh families (shared/docs/fvca-benchmarks.md
/// §2.5, §3.3), by file stem.
fn expected_cells(stem: &str) -> Option<usize> {
    let level = |prefix: &str| -> Option<u32> { stem.strip_prefix(prefix)?.parse().ok() };
    if let Some(i) = level("mesh1_") {
        return Some(56 * 4usize.pow(i - 1));
    }
    if let Some(i) = level("mesh2_") {
        return Some((1usize << (i + 1)).pow(2));
    }
    if let Some(i) = level("mesh3_") {
        return Some(40 * 4usize.pow(i - 1));
    }
    if let Some(k) = level("mesh4_1_") {
        return Some((17 * k as usize).pow(2));
    }
    if let Some(k) = level("mesh4_2_") {
        return Some((33 * k as usize).pow(2));
    }
    if let Some(n) = stem
        .strip_prefix("hexa_")
        .and_then(|s| s.split('x').next())
        .and_then(|s| s.parse::<usize>().ok())
    {
        return Some(n.pow(3));
    }
    if let Some(n) = level("dkershaw") {
        return Some((n as usize).pow(3));
    }
    Some(match stem {
        "mesh4_1" => 289,
        "mesh4_2" => 1089,
        "mesh5" => 105,
        "mesh5_reg" => 400,
        "mesh5_ref" => 102400,
        "mesh6" => 210,
        "mesh7" => 230,
        "mesh8" | "mesh9" => 121,
        "tet.00" => 44,
        "tet.0" => 215,
        "tet.1" => 2003,
        "tet.2" => 3898,
        "tet.3" => 7711,
        "tet.4" => 15266,
        "tet.5" => 30480,
        "tet.6" => 61052,
        "bls_10" => 2000,
        "bls_20" => 16000,
        "bls_30" => 54000,
        "dbls_10" => 1210,
        "dbls_20" => 8820,
        "dbls_30" => 28830,
        _ => return None,
    })
}

/// The nonconforming FVCA5 families, whose .typ1 files are refused.
fn nonconforming(stem: &str) -> bool {
    stem.starts_with("mesh3_") || stem == "mesh5" || stem == "mesh7"
}

fn stem_of(p: &Path) -> String {
    let name = p.file_name().unwrap().to_string_lossy().to_string();
    let name = name.strip_suffix(".bz2").unwrap_or(&name);
    for ext in [".typ1", ".typ2", ".msh"] {
        if let Some(s) = name.strip_suffix(ext) {
            return s.to_string();
        }
    }
    panic!("not a mesh file: {}", p.display())
}

fn files_under(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            files_under(&p, out);
        } else if p.to_string_lossy().ends_with(".bz2") {
            out.push(p);
        }
    }
}

/// The corners of a 2D mesh's domain, counter-clockwise.
fn corners_2d(m: &Mesh) -> Vec<Vec3> {
    // Extreme nodes in the diagonal directions: the corners of the unit
    // square, or of mesh8's parallelogram.
    let ext = |key: &dyn Fn(&Vec3) -> f64| {
        *m.nodes()
            .iter()
            .max_by(|a, b| key(a).partial_cmp(&key(b)).unwrap())
            .unwrap()
    };
    vec![
        ext(&|p: &Vec3| -p.x - p.y),
        ext(&|p: &Vec3| p.x - p.y),
        ext(&|p: &Vec3| p.x + p.y),
        ext(&|p: &Vec3| -p.x + p.y),
    ]
}

/// Geometry checks shared by every mesh: positive cells, closed cells
/// (sum_f |f| n_f = 0), every face of one or two cells, boundary faces on
/// the domain boundary covering it exactly, total measure.
fn check_geometry(m: &Mesh, name: &str) {
    let dim = m.dim();
    let total: f64 = (0..m.n_cells()).map(|c| m.cell_volume(c)).sum();
    for c in 0..m.n_cells() {
        assert!(m.cell_volume(c) > 0.0, "{name}: cell {c} volume");
        let mut s = Vec3::zeros();
        for &(f, sign) in m.cell_faces(c) {
            s += m.face_normal(f) * (sign * m.face_area(f));
        }
        let h = m.cell_diameter(c);
        assert!(
            s.norm() <= 1e-12 * h.powi(dim as i32 - 1),
            "{name}: cell {c} not closed: {s:?}"
        );
    }
    let mut boundary_measure = 0.0;
    for f in 0..m.n_faces() {
        let [k, l] = m.face_cells(f);
        assert!(k != NO_CELL && k != l, "{name}: face {f} cells {k} {l}");
        if l == NO_CELL {
            boundary_measure += m.face_area(f);
            // Outward: away from its cell.
            let out = m.face_centroid(f) - m.cell_centroid(k);
            assert!(out.dot(&m.face_normal(f)) > 0.0, "{name}: face {f} inward");
        }
    }
    if dim == 3 {
        // Rounding of ~1e5 cell measures, stored to 6-15 digits: 1e-10 (one
        // cell of the finest level is 3e-5).
        assert!((total - 1.0).abs() < 1e-10, "{name}: volume {total}");
        assert!(
            (boundary_measure - 6.0).abs() < 1e-10,
            "{name}: boundary area {boundary_measure}"
        );
        for f in m.boundary_faces() {
            let on_side = (0..3).any(|a| {
                m.face_nodes(f)
                    .iter()
                    .all(|&v| m.nodes()[v][a].abs() < 1e-12)
                    || m.face_nodes(f)
                        .iter()
                        .all(|&v| (m.nodes()[v][a] - 1.0).abs() < 1e-12)
            });
            assert!(on_side, "{name}: boundary face {f} inside the cube");
        }
        return;
    }
    let c = corners_2d(m);
    let shoelace: f64 = (0..4)
        .map(|i| {
            let (p, q) = (c[i], c[(i + 1) % 4]);
            p.x * q.y - q.x * p.y
        })
        .sum::<f64>()
        * 0.5;
    let perimeter: f64 = (0..4).map(|i| (c[(i + 1) % 4] - c[i]).norm()).sum();
    let unit = (shoelace - 1.0).abs() < 1e-15;
    // mesh8's sides are straight to its 4 stored decimals only.
    let (tol_side, tol_measure) = if unit { (1e-12, 1e-10) } else { (1e-4, 1e-5) };
    assert!(
        (total - shoelace).abs() < tol_measure * shoelace,
        "{name}: area {total} vs {shoelace}"
    );
    assert!(
        (boundary_measure - perimeter).abs() < tol_measure * perimeter,
        "{name}: boundary length {boundary_measure} vs {perimeter}"
    );
    let off_line = |p: Vec3, a: Vec3, b: Vec3| {
        let d = b - a;
        (d.x * (p.y - a.y) - d.y * (p.x - a.x)).abs() / d.norm()
    };
    for f in m.boundary_faces() {
        let on_side = (0..4).any(|i| {
            m.face_nodes(f)
                .iter()
                .all(|&v| off_line(m.nodes()[v], c[i], c[(i + 1) % 4]) < tol_side)
        });
        assert!(on_side, "{name}: boundary face {f} inside the domain");
    }
}

/// Reads `p` and checks it: the cell count of its family, the geometry, and
/// for nonconforming .typ1 files the refusal. Returns the mesh if read.
fn check_file(p: &Path) -> Option<Mesh> {
    let stem = stem_of(p);
    let name = p.display().to_string();
    let typ1 = name.contains(".typ1");
    if typ1 && nonconforming(&stem) {
        let e = fvca::read(p).expect_err(&name).to_string();
        assert!(
            e.contains("hanging node") && e.contains(".typ2") && e.contains(": cell "),
            "{name}: {e}"
        );
        return None;
    }
    let m = fvca::read(p).unwrap_or_else(|e| panic!("{e}"));
    let n = expected_cells(&stem).unwrap_or_else(|| panic!("no cell count for {stem}"));
    assert_eq!(m.n_cells(), n, "{name}");
    check_geometry(&m, &name);
    Some(m)
}

fn kinds(m: &Mesh) -> std::collections::BTreeMap<String, usize> {
    let mut out = std::collections::BTreeMap::new();
    for c in 0..m.n_cells() {
        *out.entry(format!("{:?}", m.cell_kind(c))).or_insert(0) += 1;
    }
    out
}

#[test]
fn every_repository_file_reads_with_its_cell_count_and_closed_geometry() {
    let mut files = Vec::new();
    files_under(&repo(""), &mut files);
    assert_eq!(files.len(), 35, "{files:?}");
    let mut refused = 0;
    for p in &files {
        if check_file(p).is_none() {
            refused += 1;
        }
    }
    // mesh3_1..3, mesh5 and mesh7 as .typ1.
    assert_eq!(refused, 5);
}

#[test]
fn cell_kinds_per_family() {
    let k = |rel: &str| kinds(&fvca::read(repo(rel)).unwrap());
    let m = fvca::read(repo("FVCA5/mesh3/mesh3_1.typ2.bz2")).unwrap();
    let pentagons = (0..m.n_cells())
        .filter(|&c| m.cell_nodes(c).len() == 5)
        .count();
    assert_eq!((m.n_cells(), pentagons), (40, 8));
    assert_eq!(kinds(&m)["Quad"], 32);
    assert_eq!(kinds(&m)["Polygon"], 8);
    assert_eq!(k("FVCA5/mesh1/mesh1_1.typ1.bz2")["Triangle"], 56);
    assert_eq!(k("FVCA5/mesh2/mesh2_1.typ1.bz2")["Quad"], 16);
    // mesh7.typ2: 20 cells with hanging nodes.
    assert_eq!(k("FVCA5/mesh7/mesh7.typ2.bz2")["Polygon"], 20);
    assert_eq!(k("FVCA6/tet.0.msh.bz2")["Tet"], 215);
    assert_eq!(k("FVCA6/hexa_4x4x4.msh.bz2")["Hex"], 64);
    assert_eq!(k("FVCA6/dkershaw08.msh.bz2")["Hex"], 512);
    assert_eq!(k("FVCA6/bls_10.msh.bz2")["Polyhedron"], 2000);
    // dbls_10: 1190 polygonal prisms (hexagonal and pentagonal bases) and
    // 20 with a quadrilateral base, which are hexahedra.
    let d = k("FVCA6/dbls_10.msh.bz2");
    assert_eq!((d["Polyhedron"], d["Hex"]), (1190, 20));
    // Materials become regions (all 1 in the official files).
    let m = fvca::read(repo("FVCA6/tet.00.msh.bz2")).unwrap();
    assert!(m.cell_regions().iter().all(|&r| r == 1));
}

/// The same mesh from .typ1 and .typ2 (mesh5_reg, conforming): same cells.
#[test]
fn typ1_and_typ2_of_a_conforming_mesh_agree() {
    let a = fvca::read(repo("FVCA5/mesh5/mesh5_reg.typ1.bz2")).unwrap();
    let b = fvca::read(repo("FVCA5/mesh5/mesh5_reg.typ2.bz2")).unwrap();
    assert_eq!((a.n_cells(), a.n_faces()), (b.n_cells(), b.n_faces()));
    for c in 0..a.n_cells() {
        assert!((a.cell_volume(c) - b.cell_volume(c)).abs() < 1e-15);
        assert!((a.cell_centroid(c) - b.cell_centroid(c)).norm() < 1e-15);
    }
}

/// Hex node order recovered from the faces: node 4 + i is above node i
/// (the edge i -> i + 4 is an edge of the cell), and the Kershaw cells are
/// hexahedra with non-planar faces.
#[test]
fn hexahedra_have_a_consistent_node_order() {
    for rel in ["FVCA6/hexa_2x2x2.msh.bz2", "FVCA6/dkershaw08.msh.bz2"] {
        let m = fvca::read(repo(rel)).unwrap();
        for c in 0..m.n_cells() {
            assert_eq!(m.cell_kind(c), CellKind::Hex);
            let n = m.cell_nodes(c);
            let x = |i: usize| m.nodes()[n[i]];
            // Bottom counter-clockwise seen from above the top: the bottom's
            // normal (right-hand, 0 1 2) points towards the top.
            let nb = (x(1) - x(0)).cross(&(x(2) - x(0)));
            let up = (x(4) + x(5) + x(6) + x(7) - x(0) - x(1) - x(2) - x(3)) / 4.0;
            assert!(nb.dot(&up) > 0.0, "{rel}: cell {c}");
        }
    }
    // hexa_2x2x2 cell 1 has the vertices 1 2 5 4 10 11 14 13 of the file.
    let m = fvca::read(repo("FVCA6/hexa_2x2x2.msh.bz2")).unwrap();
    let mut n = m.cell_nodes(0).to_vec();
    n.sort_unstable();
    assert_eq!(n, [0, 1, 3, 4, 9, 10, 12, 13]);
    let vol: f64 = (0..8).map(|c| m.cell_volume(c)).sum();
    assert!((vol - 1.0).abs() < 1e-15);
    assert!((m.cell_volume(0) - 0.125).abs() < 1e-15);
}

/// Reverses the vertex list of every cell of a .typ2 text.
fn reversed_typ2(text: &str) -> String {
    let mut out = String::new();
    let mut in_cells = false;
    let mut skip_count = false;
    for line in text.lines() {
        let t = line.trim();
        if t.eq_ignore_ascii_case("cells") || t.eq_ignore_ascii_case("control volumes") {
            in_cells = true;
            skip_count = true;
            out.push_str(line);
        } else if in_cells && !skip_count && !t.is_empty() {
            let mut f: Vec<&str> = t.split_whitespace().collect();
            f[1..].reverse();
            out.push_str(&f.join(" "));
        } else {
            skip_count = false;
            out.push_str(line);
        }
        out.push('\n');
    }
    out
}

#[test]
fn orientation_is_computed_not_trusted() {
    for rel in ["FVCA5/mesh3/mesh3_1.typ2.bz2", "FVCA5/mesh7/mesh7.typ2.bz2"] {
        let text = fvca::read_text(repo(rel)).unwrap();
        let rev = reversed_typ2(&text);
        assert_ne!(rev, text);
        let a = fvca::parse_typ2(&text, rel).unwrap();
        let b = fvca::parse_typ2(&rev, "reversed").unwrap();
        assert_eq!((a.n_cells(), a.n_faces()), (b.n_cells(), b.n_faces()));
        for c in 0..a.n_cells() {
            assert!((a.cell_volume(c) - b.cell_volume(c)).abs() < 1e-15);
            assert!((a.cell_centroid(c) - b.cell_centroid(c)).norm() < 1e-15);
        }
        check_geometry(&b, "reversed");
    }
    // Clockwise copies of .typ1 files: triangles and quadrangles reversed.
    for rel in [
        "FVCA5/mesh1/mesh1_1.typ1.bz2",
        "FVCA5/mesh4/mesh4_1.typ1.bz2",
    ] {
        let text = fvca::read_text(repo(rel)).unwrap();
        let mut section = String::new();
        let rev: Vec<String> = text
            .lines()
            .map(|l| {
                let f: Vec<&str> = l.split_whitespace().collect();
                if f.first()
                    .is_some_and(|w| w.starts_with(|c: char| c.is_alphabetic()))
                {
                    section = l.trim().to_string();
                }
                match (section.as_str(), f.len()) {
                    ("triangles", 3) | ("quadrangles", 4) => {
                        f.iter().rev().copied().collect::<Vec<_>>().join(" ")
                    }
                    _ => l.to_string(),
                }
            })
            .collect();
        let rev = rev.join("\n");
        assert_ne!(rev, text.trim_end());
        let a = fvca::parse_typ1(&text, rel).unwrap();
        let b = fvca::parse_typ1(&rev, "reversed").unwrap();
        assert_eq!((a.n_cells(), a.n_faces()), (b.n_cells(), b.n_faces()));
        for c in 0..a.n_cells() {
            assert!((a.cell_volume(c) - b.cell_volume(c)).abs() < 1e-15);
        }
        check_geometry(&b, "reversed");
    }
}

/// The parse error's line and message.
fn parse_err(r: seepage::Result<Mesh>) -> (Option<usize>, String) {
    match r {
        Err(Error::Parse { line, message, .. }) => (line, message),
        Err(e) => panic!("not a parse error: {e}"),
        Ok(_) => panic!("accepted"),
    }
}

/// `text` with its 1-based line `n` replaced.
fn with_line(text: &str, n: usize, new: &str) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| if i + 1 == n { new } else { l })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn typ1_errors_name_line_and_item() {
    let text = fvca::read_text(repo("FVCA5/mesh1/mesh1_1.typ1.bz2")).unwrap();
    let t1 = |t: &str| parse_err(fvca::parse_typ1(t, "m.typ1"));
    // Line 5 is vertex 3.
    let (l, m) = t1(&with_line(&text, 5, "  0.5x 0.5"));
    assert_eq!(l, Some(5));
    assert!(m.contains("vertex 3") && m.contains("'0.5x'"), "{m}");
    let (l, m) = t1(&with_line(&text, 5, "  NaN 0.5"));
    assert_eq!(l, Some(5));
    assert!(m.contains("vertex 3") && m.contains("not finite"), "{m}");
    let (l, m) = t1(&with_line(&text, 5, "  0.5"));
    assert_eq!(l, Some(5));
    assert!(m.contains("vertex 3") && m.contains("y coordinate"), "{m}");
    // Line 42 is triangle (cell) 1: 1 2 9.
    let (l, m) = t1(&with_line(&text, 42, "  1 2 99"));
    assert_eq!(l, Some(42));
    assert!(
        m.contains("cell 1") && m.contains("vertex 99 is out of range (1 to 37)"),
        "{m}"
    );
    let (l, m) = t1(&with_line(&text, 42, "  1 2 9 4"));
    assert_eq!(l, Some(42));
    assert!(m.contains("unexpected '4' after cell 1"), "{m}");
    // Vertices 1, 2, 3 are (0, .5), (.25, .5), (.5, .5): a flat triangle.
    let (l, m) = t1(&with_line(&text, 42, "  1 2 3"));
    assert_eq!(l, Some(42));
    assert!(m.contains("cell 1") && m.contains("degenerate"), "{m}");
    // Counts that do not match (line 2 is the vertex count, 39 the last
    // vertex, 41 the triangle count, 98 'quadrangles').
    let (l, m) = t1(&with_line(&text, 2, "  36"));
    assert_eq!(l, Some(39));
    assert!(
        m.contains("section 'vertices' has more entries than its count 36"),
        "{m}"
    );
    let (l, m) = t1(&with_line(&text, 41, "  57"));
    assert_eq!(l, Some(98));
    assert!(
        m.contains("section 'triangles' ends after 56 of its 57 entries"),
        "{m}"
    );
    // The boundary list must hold the cells' one-sided edges.
    // Line 102 is boundary edge 1 (1 8); 1-9 is an interior edge.
    let (l, m) = t1(&with_line(&text, 102, "       1       9"));
    assert_eq!(l, Some(102));
    assert!(
        m.contains("boundary edge 1 (1-9) is shared by cells"),
        "{m}"
    );
    // All edges: wrong K.
    let (l, m) = t1(&with_line(&text, 120, "       1       2       2      37"));
    assert_eq!(l, Some(120));
    assert!(m.contains("edge 1 (1-2): K L = 2 37"), "{m}");
    // A missing section, trailing content, an empty text.
    let cut: String = text.lines().take(117).collect::<Vec<_>>().join("\n");
    let (_, m) = t1(&cut);
    assert!(
        m.contains("the file ends before section 'all edges'"),
        "{m}"
    );
    let (l, m) = t1(&format!("{}\n 1 2 3\n", text.trim_end()));
    assert_eq!(l, Some(text.trim_end().lines().count() + 1));
    assert!(
        m.contains("unexpected '1 2 3' after the last section"),
        "{m}"
    );
    let (l, m) = t1("");
    assert_eq!(l, Some(1));
    assert!(m.contains("before section 'vertices'"), "{m}");
}

#[test]
fn typ1_of_a_nonconforming_mesh_is_refused_naming_the_cell() {
    let p = repo("FVCA5/mesh3/mesh3_1.typ1.bz2");
    let text = fvca::read_text(&p).unwrap();
    let (l, m) = parse_err(fvca::parse_typ1(&text, "mesh3_1.typ1"));
    // The lowest such cell: quadrangle 5 (3 34 24 8, line 68) has vertex 35
    // inside its edge 3-8.
    assert_eq!(l, Some(68), "{m}");
    assert_eq!(
        text.lines().nth(67).unwrap().trim(),
        "3      34      24       8"
    );
    assert!(
        m.contains("cell 5: vertex 35 lies inside its edge 3-8")
            && m.contains("hanging node")
            && m.contains(".typ2"),
        "{m}"
    );
    let e = fvca::read(&p).unwrap_err().to_string();
    assert!(e.starts_with(&format!("{}:68: ", p.display())), "{e}");
}

#[test]
fn typ2_errors_name_line_and_item() {
    let text = fvca::read_text(repo("FVCA5/mesh3/mesh3_1.typ2.bz2")).unwrap();
    let t2 = |t: &str| parse_err(fvca::parse_typ2(t, "m.typ2"));
    // Line 62 is cell 1: 4 1 31 20 30.
    let (l, m) = t2(&with_line(&text, 62, " 2 1 31"));
    assert_eq!(l, Some(62));
    assert!(
        m.contains("cell 1 has 2 vertices (3 to 1048576 allowed)"),
        "{m}"
    );
    let (l, m) = t2(&with_line(&text, 62, " 4 1 31 20"));
    assert_eq!(l, Some(62));
    assert!(m.contains("cell 1: the line ends before its vertex"), "{m}");
    let (l, m) = t2(&with_line(&text, 62, " 4 1 31 20 58"));
    assert_eq!(l, Some(62));
    assert!(
        m.contains("cell 1: vertex 58 is out of range (1 to 57)"),
        "{m}"
    );
    let (l, m) = t2(&with_line(&text, 62, " 4 1 31 20 20"));
    assert_eq!(l, Some(62));
    assert!(m.contains("cell 1 lists vertex 20 twice"), "{m}");
    // Cell 5 (line 66) without its hanging node 35: 3 8 24 34.
    let (l, m) = t2(&with_line(&text, 66, " 4 3 8 24 34"));
    assert_eq!(l, Some(66));
    assert!(
        m.contains("cell 5: vertex 35 lies inside its edge 3-8"),
        "{m}"
    );
    let (l, m) = t2(&with_line(&text, 3, " 0.0 inf"));
    assert_eq!(l, Some(3));
    assert!(
        m.contains("vertex 1: y coordinate 'inf' is not finite"),
        "{m}"
    );
    let (l, m) = t2(&with_line(&text, 60, " polygons"));
    assert_eq!(l, Some(60));
    assert!(
        m.contains("expected section 'cells', found 'polygons'"),
        "{m}"
    );
}

#[test]
fn fvca6_errors_name_line_and_item() {
    let text = fvca::read_text(repo("FVCA6/hexa_2x2x2.msh.bz2")).unwrap();
    let t6 = |t: &str| parse_err(fvca::parse_fvca6(t, "m.msh"));
    // Line 17: 'Vertices 27'; 18: vertex 1; 45: 'Volumes->faces 8'; 46-47:
    // cell 1 (wrapped over two lines); 153: 'Faces->Control volumes 36';
    // 154: face 1 (K L = 1 -1).
    let (l, m) = t6(&with_line(&text, 17, " Vertices 26"));
    assert_eq!(l, Some(17));
    assert!(
        m.contains("'vertices' has count 26, but the information block says 27"),
        "{m}"
    );
    let (l, m) = t6(&with_line(&text, 18, " 0.0 0.0 nan"));
    assert_eq!(l, Some(18));
    assert!(
        m.contains("vertex 1: z coordinate 'nan' is not finite"),
        "{m}"
    );
    let (l, m) = t6(&with_line(&text, 47, "          37"));
    assert_eq!(l, Some(47));
    assert!(
        m.contains("cell 1: face 37 is out of range (1 to 36)"),
        "{m}"
    );
    let (l, m) = t6(&with_line(&text, 154, "  2 -1"));
    assert_eq!(l, Some(154));
    assert!(
        m.contains("face 1: K L = 2 -1, but it is a face of cells 1 and none"),
        "{m}"
    );
    let (l, m) = t6(&with_line(&text, 154, "  1 0"));
    assert_eq!(l, Some(154));
    assert!(m.contains("face 1: cell L 0 is out of range"), "{m}");
    let (l, m) = t6(&with_line(&text, 5, " 2"));
    assert_eq!(l, Some(5));
    assert!(m.contains("unsupported format version '2'"), "{m}");
    // Truncated inside Faces->Vertices (line 116 is its header).
    let cut: String = text.lines().take(120).collect::<Vec<_>>().join("\n");
    let (l, m) = t6(&cut);
    assert_eq!(l, Some(120));
    assert!(
        m.contains("the file ends in section 'faces->vertices' after 4 of its 36 entries"),
        "{m}"
    );
    let gmsh = "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n";
    let (_, m) = t6(gmsh);
    assert!(m.contains("Gmsh"), "{m}");
}

#[test]
fn fvca6_degenerate_and_inconsistent_cells() {
    let text = fvca::read_text(repo("FVCA6/tet.00.msh.bz2")).unwrap();
    let t6 = |t: &str| parse_err(fvca::parse_fvca6(t, "tet.msh"));
    // Volumes->Verticess starts at line 89; cell 1 (line 90) is 15 19 7 24.
    let (l, m) = t6(&with_line(&text, 90, "  4 15 19 7 23"));
    assert_eq!(l, Some(90));
    assert!(
        m.contains("cell 1: its vertices 15 19 7 23 are not those of its faces"),
        "{m}"
    );
    // Move vertex 24 onto the plane of 15 19 7: cell 1 is flat.
    let lines: Vec<&str> = text.lines().collect();
    let p = |v: usize| -> Vec3 {
        let f: Vec<f64> = lines[17 + v - 1]
            .split_whitespace()
            .map(|s| s.parse().unwrap())
            .collect();
        Vec3::new(f[0], f[1], f[2])
    };
    let q = (p(15) + p(19) + p(7)) / 3.0;
    let flat = with_line(&text, 17 + 24, &format!(" {:e} {:e} {:e}", q.x, q.y, q.z));
    // Cells are checked in order, so cell 1 (line 45 of Volumes->faces) is
    // named before any neighbour that the move inverts.
    let (l, m) = t6(&flat);
    assert_eq!(l, Some(45));
    assert!(m.contains("cell 1: degenerate"), "{m}");
}

/// No prefix of a file panics, and every prefix that ends before the last
/// token is refused. (A cut inside the last token may leave a valid file:
/// mesh3_1.typ2's last vertex 54 cut to 5 gives a cell overlapping its
/// neighbours, which nothing in the format can tell from a real one.)
#[test]
fn no_panic_on_truncated_files() {
    type Parser = fn(&str, &str) -> seepage::Result<Mesh>;
    let cases: [(&str, Parser); 3] = [
        ("FVCA5/mesh1/mesh1_1.typ1.bz2", fvca::parse_typ1),
        ("FVCA5/mesh3/mesh3_1.typ2.bz2", fvca::parse_typ2),
        ("FVCA6/hexa_2x2x2.msh.bz2", fvca::parse_fvca6),
    ];
    for (rel, parse) in cases {
        let text = fvca::read_text(repo(rel)).unwrap();
        let full = text.trim_end().len();
        let last = text[..full].rfind(char::is_whitespace).unwrap() + 1;
        assert!(parse(&text, rel).is_ok());
        for cut in 0..full {
            let r = std::panic::catch_unwind(|| parse(&text[..cut], rel).is_err());
            assert!(r.is_ok(), "{rel} cut at {cut}: panic");
            if cut < last {
                assert_eq!(r.ok(), Some(true), "{rel} cut at {cut}: accepted");
            }
        }
    }
}

#[test]
fn read_dispatches_on_the_name() {
    let e = fvca::read("mesh.txt").unwrap_err().to_string();
    assert!(e.contains("expected *.typ1, *.typ2 or *.msh"), "{e}");
    let e = fvca::read(repo("FVCA5/mesh1/missing.typ1.bz2"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("I/O error"), "{e}");
    // Uncompressed files read too.
    let dir = std::env::temp_dir().join(format!("fvca-read-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = fvca::read_text(repo("FVCA5/mesh2/mesh2_1.typ1.bz2")).unwrap();
    let plain = dir.join("mesh2_1.TYP1");
    std::fs::write(&plain, &text).unwrap();
    assert_eq!(fvca::read(&plain).unwrap().n_cells(), 16);
    // A .bz2 name on a file that is not bzip2.
    let fake = dir.join("mesh2_1.typ1.bz2");
    std::fs::write(&fake, &text).unwrap();
    let e = fvca::read(&fake).unwrap_err().to_string();
    assert!(e.contains("bzip2"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every file of the full mirrored set (71 files, 1.3 million cells: mesh1_7,
/// tet.6, dkershaw32, bls_30, dbls_30, ...): cell counts and geometry as
/// above. The set is read from `$SEEPAGE_FVCA_DIR`, else from
/// /work/shared/data/fvca; where neither exists (CI) the test prints a note
/// and passes. About 12 s in release on the development machine, so it is
/// not ignored.
#[test]
fn full_mirrored_set() {
    let dir = std::env::var_os("SEEPAGE_FVCA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(FULL_SET));
    if !dir.is_dir() {
        println!(
            "note: {} is absent; full-set check skipped (set SEEPAGE_FVCA_DIR)",
            dir.display()
        );
        return;
    }
    let dir = dir.as_path();
    let mut files = Vec::new();
    files_under(dir, &mut files);
    assert_eq!(files.len(), 71, "{files:?}");
    for p in &files {
        let t = std::time::Instant::now();
        let m = check_file(p);
        println!(
            "{} {} cells {:.2} s",
            p.display(),
            m.map_or("refused".to_string(), |m| m.n_cells().to_string()),
            t.elapsed().as_secs_f64()
        );
    }
}
