//! Fuzzing the three readers of outside input: the TOML scene reader (Darcy
//! scenes of `seepage run` and coupled scenes of `seepage couple`), the Gmsh
//! MSH reader and the particle-file readers (`pnm::files::parse_packing`,
//! `particles::specimen::read_csv`).
//!
//! Each reader gets valid seed documents mutated a few times (lines deleted,
//! duplicated, swapped or replaced, the text truncated, numbers replaced by
//! extreme values, characters flipped, random bytes or unicode inserted) and
//! some fully random text. The property: the reader returns `Ok` or `Err`,
//! never panics, and what it returns `Ok` holds finite values where it
//! promises them. The fixed corpus under `tests/fuzz_corpus/` (inputs that
//! once broke a reader, and edge cases) is replayed on every run.
//!
//! The number of random cases per reader is `SEEPAGE_FUZZ_CASES` (default
//! 200, a few seconds in release). The long run, outside CI:
//!
//! ```sh
//! SEEPAGE_FUZZ_CASES=1000000 cargo test --release --test fuzz_readers -- --test-threads 1
//! ```
//!
//! `SEEPAGE_FUZZ_TRACE=FILE` writes every input to FILE before it is read,
//! so an abort (which no `catch_unwind` sees) leaves the input behind (a
//! file write per case: many times slower, for finding that input only).

use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence};
use seepage::app::couple::CoupledScene;
use seepage::app::scene::LoadedScene;
use seepage::mesh::{gmsh, Mesh};
use seepage::particles::specimen;
use seepage::pnm::files::parse_packing;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

// ---------------------------------------------------------------- harness

fn cases() -> u32 {
    std::env::var("SEEPAGE_FUZZ_CASES")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(200)
}

fn config() -> Config {
    Config {
        cases: cases(),
        // The corpus below is the record of what was found; proptest's own
        // regression files would only hold seeds of the mutation strategy.
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        max_shrink_iters: 2000,
        ..Config::default()
    }
}

fn manifest() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs `read` on `input`, with the input in the message if it panics.
fn no_panic(what: &str, input: &[u8], read: impl FnOnce() -> Result<(), String>) {
    if let Ok(path) = std::env::var("SEEPAGE_FUZZ_TRACE") {
        std::fs::write(path, input).expect("trace file");
    }
    match catch_unwind(AssertUnwindSafe(read)) {
        Ok(Ok(())) => {}
        Ok(Err(broken)) => panic!(
            "{what}: accepted an input it should have refused: {broken}\ninput ({} bytes): {:?}",
            input.len(),
            String::from_utf8_lossy(input)
        ),
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            panic!(
                "{what} panicked: {msg}\ninput ({} bytes): {:?}",
                input.len(),
                String::from_utf8_lossy(input)
            )
        }
    }
}

/// An error must say something.
fn check_err(e: &seepage::Error) -> Result<(), String> {
    if e.to_string().trim().is_empty() {
        return Err("an error without a message".into());
    }
    Ok(())
}

// -------------------------------------------------------------- mutations

/// Values that break readers: non-finite, signed zero, the ends of the
/// integer and float ranges, negative counts, hex, empty.
const EXTREMES: &[&str] = &[
    "NaN",
    "nan",
    "inf",
    "-inf",
    "Infinity",
    "-0",
    "-0.0",
    "0",
    "1",
    "2",
    "3",
    "4",
    "5",
    "8",
    "-1",
    "-2",
    "1e308",
    "-1e308",
    "1e309",
    "1e-320",
    "5e-324",
    "2147483647",
    "2147483648",
    "-2147483648",
    "4294967295",
    "4294967296",
    "9223372036854775807",
    "9223372036854775808",
    "-9223372036854775808",
    "18446744073709551615",
    "18446744073709551616",
    "1000000000",
    "1000000000000",
    "99999999999999999999999999",
    "1.5",
    "0.5",
    "0x10",
    "1_000",
    "",
    "\"\"",
    "[]",
    "true",
];

/// Strings to insert: bytes that are not UTF-8, control characters,
/// unicode, the syntax of each format.
const INSERTS: &[&str] = &[
    "\u{0}",
    "\u{7f}",
    "\r",
    "\n",
    "\t",
    " ",
    "\"",
    "'",
    "#",
    "[",
    "]",
    "[[",
    "]]",
    "=",
    ",",
    "{",
    "}",
    "$",
    "$EndNodes\n",
    "$Elements\n",
    "$Nodes\n",
    "$PhysicalNames\n",
    "\u{feff}",
    "\u{202e}",
    "é",
    "水",
    "🦀",
    "\u{10ffff}",
    "-",
    "e",
    ".",
    "\\",
    "\\u0000",
    "x = 1\n",
    "[mesh]\n",
];

#[derive(Clone, Debug)]
enum Mutation {
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    ReplaceLine(usize, Vec<u8>),
    Truncate(usize),
    ReplaceNumber(usize, String),
    FlipByte(usize, u8),
    DeleteBytes(usize, usize),
    Insert(usize, Vec<u8>),
}

fn number_text() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => proptest::sample::select(EXTREMES).prop_map(str::to_string),
        1 => any::<i64>().prop_map(|v| v.to_string()),
        1 => any::<u64>().prop_map(|v| v.to_string()),
        1 => any::<f64>().prop_map(|v| format!("{v:e}")),
        1 => (-20i64..20).prop_map(|v| v.to_string()),
    ]
}

fn insert_bytes() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        3 => proptest::sample::select(INSERTS).prop_map(|s| s.as_bytes().to_vec()),
        1 => proptest::collection::vec(any::<u8>(), 1..8),
        1 => "\\PC{1,8}".prop_map(|s| s.into_bytes()),
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let at = any::<usize>();
    prop_oneof![
        2 => at.prop_map(Mutation::DeleteLine),
        2 => at.prop_map(Mutation::DuplicateLine),
        2 => (at, any::<usize>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        1 => (at, insert_bytes()).prop_map(|(a, s)| Mutation::ReplaceLine(a, s)),
        1 => at.prop_map(Mutation::Truncate),
        8 => (at, number_text()).prop_map(|(a, s)| Mutation::ReplaceNumber(a, s)),
        2 => (at, any::<u8>()).prop_map(|(a, b)| Mutation::FlipByte(a, b)),
        1 => (at, 1usize..16).prop_map(|(a, n)| Mutation::DeleteBytes(a, n)),
        3 => (at, insert_bytes()).prop_map(|(a, s)| Mutation::Insert(a, s)),
    ]
}

/// Byte ranges of the lines of `text` (without their newline).
fn lines(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, &b) in text.iter().enumerate() {
        if b == b'\n' {
            out.push((start, i));
            start = i + 1;
        }
    }
    if start < text.len() {
        out.push((start, text.len()));
    }
    out
}

/// Byte ranges of the numbers of `text`: a digit with the signs, digits,
/// dots and exponents around it.
fn numbers(text: &[u8]) -> Vec<(usize, usize)> {
    let part = |b: u8| b.is_ascii_digit() || matches!(b, b'.' | b'e' | b'E' | b'+' | b'-');
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        if text[i].is_ascii_digit()
            || (matches!(text[i], b'-' | b'+' | b'.')
                && i + 1 < text.len()
                && text[i + 1].is_ascii_digit())
        {
            let s = i;
            while i < text.len() && part(text[i]) {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

fn apply(mut t: Vec<u8>, m: &Mutation) -> Vec<u8> {
    let ls = lines(&t);
    let line = |k: usize| ls[k % ls.len()];
    match m {
        Mutation::DeleteLine(k) if !ls.is_empty() => {
            let (a, b) = line(*k);
            t.drain(a..(b + 1).min(t.len()));
        }
        Mutation::DuplicateLine(k) if !ls.is_empty() => {
            let (a, b) = line(*k);
            let mut copy = t[a..b].to_vec();
            copy.push(b'\n');
            t.splice(a..a, copy);
        }
        Mutation::SwapLines(i, j) if !ls.is_empty() => {
            let (a, b) = (line(*i), line(*j));
            let (first, second) = if a.0 <= b.0 { (a, b) } else { (b, a) };
            if first != second {
                let mut out = t[..first.0].to_vec();
                out.extend_from_slice(&t[second.0..second.1]);
                out.extend_from_slice(&t[first.1..second.0]);
                out.extend_from_slice(&t[first.0..first.1]);
                out.extend_from_slice(&t[second.1..]);
                t = out;
            }
        }
        Mutation::ReplaceLine(k, s) if !ls.is_empty() => {
            let (a, b) = line(*k);
            t.splice(a..b, s.iter().copied());
        }
        Mutation::Truncate(k) => t.truncate(k % (t.len() + 1)),
        Mutation::ReplaceNumber(k, s) => {
            let ns = numbers(&t);
            if !ns.is_empty() {
                let (a, b) = ns[k % ns.len()];
                t.splice(a..b, s.bytes());
            }
        }
        Mutation::FlipByte(k, b) if !t.is_empty() => {
            let n = t.len();
            t[k % n] = *b;
        }
        Mutation::DeleteBytes(k, n) if !t.is_empty() => {
            let a = k % t.len();
            t.drain(a..(a + n).min(t.len()));
        }
        Mutation::Insert(k, s) => {
            let a = k % (t.len() + 1);
            t.splice(a..a, s.iter().copied());
        }
        _ => {}
    }
    t
}

/// A seed of `seeds` mutated 0 to 5 times (often), or random text.
fn input(seeds: Vec<Vec<u8>>) -> impl Strategy<Value = Vec<u8>> {
    let n = seeds.len();
    let mutated = (0..n, proptest::collection::vec(mutation(), 0..6))
        .prop_map(move |(s, ms)| ms.iter().fold(seeds[s].clone(), apply));
    prop_oneof![
        12 => mutated,
        1 => "\\PC{0,200}".prop_map(String::into_bytes),
        1 => proptest::collection::vec(any::<u8>(), 0..300),
    ]
}

/// The files of `tests/fuzz_corpus/<reader>/`, sorted.
fn corpus(reader: &str) -> Vec<(String, Vec<u8>)> {
    let dir = manifest().join("tests/fuzz_corpus").join(reader);
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| {
            let p = e.unwrap().path();
            (p.display().to_string(), std::fs::read(&p).unwrap())
        })
        .collect();
    out.sort();
    assert!(!out.is_empty(), "empty corpus {}", dir.display());
    out
}

// ------------------------------------------------------------------ scenes

/// Small scenes (meshes of a few cells, so that the mesh, the tensors and
/// the boundary conditions are built and checked too), and the samples.
fn scene_seeds() -> Vec<Vec<u8>> {
    let inline = [
        r#"[mesh]
generator = "box"
cells = [3, 2, 2]
lower = [0.0, -1.0, 0.5]
upper = [1.0, 1.0, 2.0]
cell_kind = "hex"
distortion = "random"

[fluid]
viscosity = 1.0e-3
density = 1000.0
gravity = [0.0, 0.0, -9.81]

[permeability.default]
principal = [1.0e-11, 2.0e-12, 5.0e-13]
angles_deg = [30.0, 0.0, 15.0]

[[boundary]]
tag = "xmin"
pressure = 2.0e4

[[boundary]]
tag = "xmax"
head = 1.5

[[boundary]]
tag = "zmax"
flux = -1.0e-6
within = [[0.0, -1.0, 0.5], [0.5, 1.0, 2.0]]

[[source]]
rate = 1.0e-3

[medium]
porosity = 0.3

[solver]
method = "rt0"
solver = "sparse-lu"
max_relative_residual = 1.0e-8
"#,
        r#"[mesh]
generator = "box"
cells = [3, 3]
upper = [2.0, 1.0]
cell_kind = "tri"
distortion = "kershaw"

[permeability.default]
principal = [1.0, 0.01]
angle_deg = 45.0

[[boundary]]
tag = "ymin"
pressure = 0.0

[[boundary]]
tag = "ymax"
flux = 1.0

[solver]
method = "tpfa"
"#,
        r#"[mesh]
generator = "box"
cells = [2, 2, 2]
cell_kind = "tet"
distortion = "smooth"

[fluid]
viscosity = 2.0e-3

[permeability.default]
full = [2.0, 0.5, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 1.0]

[[boundary]]
tag = "zmin"
pressure = 1.0

[[boundary]]
tag = "zmax"
pressure = 0.0

[output]
name = "fuzz"
"#,
        r#"[mesh]
generator = "polygon"
polygon = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]]
max_area = 0.5

[permeability.default]
diagonal = [1.0, 0.1]

[[boundary]]
tag = "edge2"
pressure = 0.0

[[source]]
rate = 1.0
"#,
        r#"[mesh]
generator = "cylinder"
radius = 0.5
height = 1.0
rings = 1
layers = 2
axis = [0.5, 0.5]

[permeability.default]
isotropic = 1.0e-12

[[boundary]]
tag = "bottom"
pressure = 10.0

[[boundary]]
tag = "top"
pressure = 0.0
"#,
        r#"[mesh]
generator = "gmsh"
file = "../meshes/square_tri.msh"

[[permeability.regions]]
region = "soil"
principal = [1.0e-12, 1.0e-13]
angle_deg = 30.0

[[boundary]]
tag = "xmin"
pressure = 1.0e5

[[boundary]]
tag = "xmax"
pressure = 0.0

[[source]]
region = "soil"
rate = 2.0
"#,
    ];
    let mut out: Vec<Vec<u8>> = inline.iter().map(|s| s.as_bytes().to_vec()).collect();
    for f in ["default.toml", "layers_gmsh.toml", "lshape_tri.toml"] {
        out.push(std::fs::read(manifest().join("scenes").join(f)).unwrap());
    }
    out
}

/// Coupled scenes: the PFC box (its mesh is built only when mutated small).
fn couple_seeds() -> Vec<Vec<u8>> {
    vec![std::fs::read(manifest().join("scenes/pfc_box.toml")).unwrap()]
}

/// Cells the `[mesh]` table of `text` would make, estimated low, or None
/// where that cannot be read (then the mesh is not built).
fn estimated_cells(text: &str) -> Option<f64> {
    let v: toml::Value = toml::from_str(text).ok()?;
    let m = v.get("mesh")?;
    let num = |k: &str| {
        m.get(k)
            .and_then(|x| x.as_float().or(x.as_integer().map(|i| i as f64)))
    };
    match m.get("generator")?.as_str()? {
        "box" => {
            let c = m.get("cells")?.as_array()?;
            Some(
                c.iter()
                    .map(|x| x.as_integer().unwrap_or(1) as f64)
                    .product::<f64>()
                    .abs()
                    * 6.0,
            )
        }
        "polygon" => {
            let p = m.get("polygon")?.as_array()?;
            let pts: Vec<[f64; 2]> = p
                .iter()
                .map(|q| {
                    let q = q.as_array();
                    let c = |k: usize| {
                        q.and_then(|q| q.get(k))
                            .and_then(|x| x.as_float().or(x.as_integer().map(|i| i as f64)))
                            .unwrap_or(0.0)
                    };
                    [c(0), c(1)]
                })
                .collect();
            let area: f64 = (0..pts.len())
                .map(|i| {
                    let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
                    a[0] * b[1] - b[0] * a[1]
                })
                .sum::<f64>()
                .abs()
                * 0.5;
            // A NaN area or max_area is the reader's to refuse: built.
            let est = area / num("max_area")?.abs();
            Some(if est.is_nan() {
                0.0
            } else {
                est + pts.len() as f64
            })
        }
        "cylinder" => Some(18.0 * num("rings")?.powi(2) * num("layers")?.abs()),
        "gmsh" => Some(0.0),
        _ => Some(0.0),
    }
}

/// What a Darcy scene promises once read: a checked fluid, solver
/// tolerance, box, and on a small mesh finite tensors and conditions.
fn drive_scene(text: &str) -> Result<(), String> {
    let s = match LoadedScene::from_str(text, "fuzz.toml", manifest().join("scenes")) {
        Ok(s) => s,
        Err(e) => return check_err(&e),
    };
    if let Ok(p) = s.solver_params() {
        let t = p.max_relative_residual;
        if !(t > 0.0 && t < 1.0) {
            return Err(format!("max_relative_residual {t} accepted"));
        }
    }
    for dim in [2, 3] {
        if let Ok((f, _)) = s.fluid(dim) {
            let positive = f.viscosity > 0.0 && f.viscosity.is_finite();
            let density = f.density >= 0.0 && f.density.is_finite();
            if !(positive && density) || f.gravity.iter().any(|g| !g.is_finite()) {
                return Err(format!("fluid {f:?} accepted"));
            }
        }
    }
    if s.scene.mesh.generator.get_ref() == "box" {
        if let Ok((n, lo, hi)) = s.box_extents() {
            if n.contains(&0)
                || (0..n.len()).any(|k| !(lo[k].is_finite() && hi[k].is_finite() && hi[k] > lo[k]))
            {
                return Err(format!("box {n:?} {lo:?} {hi:?} accepted"));
            }
        }
    }
    let small = estimated_cells(text).is_some_and(|n| n <= 400.0);
    if !small || s.scene.permeability.pnm.is_some() {
        return Ok(());
    }
    let mesh = match s.build_mesh() {
        Ok(m) => m,
        Err(e) => return check_err(&e),
    };
    check_mesh(&mesh)?;
    match s.problem(&mesh) {
        Ok(pb) => {
            if pb
                .permeability()
                .iter()
                .any(|k| k.matrix().iter().any(|x| !x.is_finite()))
            {
                return Err("a non-finite tensor accepted".into());
            }
            if pb.cell_sources().iter().any(|x| !x.is_finite()) {
                return Err("a non-finite source accepted".into());
            }
            Ok(())
        }
        Err(e) => check_err(&e),
    }
}

fn drive_couple(text: &str) -> Result<(), String> {
    let s = match CoupledScene::from_str(text, "fuzz.toml", manifest().join("scenes")) {
        Ok(s) => s,
        Err(e) => return check_err(&e),
    };
    if estimated_cells(text).is_some_and(|n| n <= 400.0) {
        if let Err(e) = s.check() {
            return check_err(&e);
        }
    }
    Ok(())
}

// -------------------------------------------------------------------- Gmsh

/// An MSH 4.1 ASCII file: nodes (tags from 1), cells of one element type on
/// one entity of physical group `region`, and boundary groups of facets.
fn msh(
    dim: usize,
    nodes: &[[f64; 3]],
    cell_type: u32,
    cells: &[&[usize]],
    facet_type: u32,
    groups: &[(&str, &[&[usize]])],
) -> Vec<u8> {
    let mut s = String::from("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$PhysicalNames\n");
    s += &format!("{}\n", groups.len() + 1);
    for (i, (name, _)) in groups.iter().enumerate() {
        s += &format!("{} {} \"{name}\"\n", dim - 1, i + 1);
    }
    s += &format!("{dim} {} \"region\"\n", groups.len() + 1);
    s += "$EndPhysicalNames\n$Entities\n";
    let bbox = "0 0 0 1 1 1";
    let (nf, nd) = (groups.len(), 1);
    if dim == 2 {
        s += &format!("0 {nf} {nd} 0\n");
    } else {
        s += &format!("0 0 {nf} {nd}\n");
    }
    for i in 0..nf {
        s += &format!("{} {bbox} 1 {} 0\n", i + 1, i + 1);
    }
    s += &format!("1 {bbox} 1 {} 0\n", nf + 1);
    s += "$EndEntities\n$Nodes\n";
    let n = nodes.len();
    s += &format!("1 {n} 1 {n}\n{dim} 1 0 {n}\n");
    for i in 0..n {
        s += &format!("{}\n", i + 1);
    }
    for p in nodes {
        s += &format!("{} {} {}\n", p[0], p[1], p[2]);
    }
    s += "$EndNodes\n$Elements\n";
    let total = cells.len() + groups.iter().map(|g| g.1.len()).sum::<usize>();
    s += &format!("{} {total} 1 {total}\n", groups.len() + 1);
    let mut tag = 1;
    let mut block = |s: &mut String, edim: usize, entity: usize, ty: u32, elems: &[&[usize]]| {
        *s += &format!("{edim} {entity} {ty} {}\n", elems.len());
        for e in elems {
            *s += &tag.to_string();
            for v in e.iter() {
                *s += &format!(" {}", v + 1);
            }
            *s += "\n";
            tag += 1;
        }
    };
    for (i, (_, facets)) in groups.iter().enumerate() {
        block(&mut s, dim - 1, i + 1, facet_type, facets);
    }
    block(&mut s, dim, 1, cell_type, cells);
    s += "$EndElements\n";
    s.into_bytes()
}

fn gmsh_seeds() -> Vec<Vec<u8>> {
    let sq = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let tris = msh(
        2,
        &sq,
        2,
        &[&[0, 1, 2], &[0, 2, 3]],
        1,
        &[("xmin", &[&[3, 0]]), ("xmax", &[&[1, 2]])],
    );
    let rect = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
        [2.0, 1.0, 0.0],
    ];
    // The second quad mirrored, as Gmsh writes some.
    let quads = msh(
        2,
        &rect,
        3,
        &[&[0, 1, 4, 3], &[1, 4, 5, 2]],
        1,
        &[("ymin", &[&[0, 1], &[1, 2]]), ("xmax", &[&[2, 5]])],
    );
    let cube = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
        [0.0, 1.0, 1.0],
    ];
    let hex = msh(
        3,
        &cube,
        5,
        &[&[0, 1, 2, 3, 4, 5, 6, 7]],
        3,
        &[("zmin", &[&[0, 3, 2, 1]]), ("zmax", &[&[4, 5, 6, 7]])],
    );
    let tets = msh(
        3,
        &cube[..5],
        4,
        &[&[0, 1, 3, 4], &[1, 2, 3, 4]],
        2,
        &[("zmin", &[&[0, 3, 1], &[1, 3, 2]]), ("side", &[&[0, 1, 4]])],
    );
    let mut out = vec![tris, quads, hex, tets];
    out.push(std::fs::read(manifest().join("meshes/square_tri.msh")).unwrap());
    out
}

/// What a mesh from a reader promises: cells, finite nodes, positive cells.
fn check_mesh(m: &Mesh) -> Result<(), String> {
    if m.n_cells() == 0 {
        return Err("a mesh without cells".into());
    }
    if let Some(p) = m.nodes().iter().find(|p| p.iter().any(|x| !x.is_finite())) {
        return Err(format!("a node at {p:?}"));
    }
    for c in 0..m.n_cells() {
        let v = m.cell_volume(c);
        if !(v > 0.0 && v.is_finite()) {
            return Err(format!("cell {c} of volume {v}"));
        }
    }
    Ok(())
}

fn drive_gmsh(bytes: &[u8]) -> Result<(), String> {
    match gmsh::read_bytes(bytes, "fuzz.msh") {
        Ok(m) => check_mesh(&m),
        Err(e) => check_err(&e),
    }
}

// --------------------------------------------------------------- particles

fn particle_seeds() -> Vec<Vec<u8>> {
    let inline = [
        "x y z r\n0.0 0.0 0.0 0.5\n1.0, 0.0, 0.0, 0.25\n# comment\n\n0 1 0 1e-3 # last\n",
        "x,y,z,r,material\n1e-3,2e-3,3e-3,5e-4,0\n4e-3,5e-3,6e-3,6e-4,1\n7e-3,8e-3,9e-3,7e-4,2\n",
        "0.1 0.2 0.05\n0.3 0.4 0.1\n-0.5 -0.5 0.2\n",
    ];
    let mut out: Vec<Vec<u8>> = inline.iter().map(|s| s.as_bytes().to_vec()).collect();
    let lattice =
        std::fs::read_to_string(manifest().join("scenes/particles/stretched_lattice.xyzr"))
            .unwrap();
    // Its first 30 lines: enough structure, fast to mutate.
    out.push(
        lattice
            .lines()
            .take(30)
            .collect::<Vec<_>>()
            .join("\n")
            .into_bytes(),
    );
    out
}

static FILES: AtomicU64 = AtomicU64::new(0);

/// A file of its own in the temporary directory, removed on drop.
struct TempFile(PathBuf);

impl TempFile {
    fn new(bytes: &[u8]) -> TempFile {
        let n = FILES.fetch_add(1, Ordering::Relaxed);
        let p = std::env::temp_dir().join(format!("seepage-fuzz-{}-{n}.csv", std::process::id()));
        std::fs::write(&p, bytes).unwrap();
        TempFile(p)
    }
    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn drive_particles(bytes: &[u8]) -> Result<(), String> {
    let text = String::from_utf8_lossy(bytes);
    fn packing<const D: usize>(text: &str) -> Result<(), String> {
        match parse_packing::<D>(text, "fuzz.xyzr") {
            Ok(p) => {
                if p.centers.is_empty() || p.centers.len() != p.radii.len() {
                    return Err("an empty or uneven packing".into());
                }
                if p.centers.iter().any(|c| c.iter().any(|x| !x.is_finite()))
                    || p.radii.iter().any(|r| !(*r > 0.0 && r.is_finite()))
                {
                    return Err("a non-finite centre or radius accepted".into());
                }
                Ok(())
            }
            Err(e) => check_err(&e),
        }
    }
    packing::<2>(&text)?;
    packing::<3>(&text)?;
    let f = TempFile::new(bytes);
    match specimen::read_csv(f.path(), 2650.0) {
        Ok(ps) => {
            for p in &ps {
                if p.position.iter().any(|x| !x.is_finite())
                    || !(p.radius > 0.0 && p.radius.is_finite())
                {
                    return Err(format!(
                        "particle {} at {:?} of radius {} accepted",
                        p.id, p.position, p.radius
                    ));
                }
            }
            Ok(())
        }
        Err(e) => check_err(&e),
    }
}

// ------------------------------------------------------------------- tests

#[test]
fn seeds_are_valid() {
    // The mutations start from documents the readers accept.
    for (i, s) in gmsh_seeds().iter().enumerate() {
        let m = gmsh::read_bytes(s, "seed.msh").unwrap_or_else(|e| panic!("gmsh seed {i}: {e}"));
        check_mesh(&m).unwrap();
    }
    for (i, s) in scene_seeds().iter().enumerate() {
        let text = std::str::from_utf8(s).unwrap();
        let sc = LoadedScene::from_str(text, "seed.toml", manifest().join("scenes"))
            .unwrap_or_else(|e| panic!("scene seed {i}: {e}"));
        if estimated_cells(text).is_some_and(|n| n <= 400.0) {
            let mesh = sc
                .build_mesh()
                .unwrap_or_else(|e| panic!("scene seed {i}: {e}"));
            sc.problem(&mesh)
                .unwrap_or_else(|e| panic!("scene seed {i}: {e}"));
        }
    }
    for s in couple_seeds() {
        CoupledScene::from_str(
            std::str::from_utf8(&s).unwrap(),
            "seed.toml",
            manifest().join("scenes"),
        )
        .unwrap();
    }
    let p = particle_seeds();
    parse_packing::<3>(std::str::from_utf8(&p[0]).unwrap(), "seed").unwrap();
    parse_packing::<2>(std::str::from_utf8(&p[2]).unwrap(), "seed").unwrap();
    parse_packing::<3>(std::str::from_utf8(&p[3]).unwrap(), "seed").unwrap();
    let f = TempFile::new(&p[1]);
    assert_eq!(specimen::read_csv(f.path(), 1.0).unwrap().len(), 3);
}

#[test]
fn corpus_scene() {
    for (name, bytes) in corpus("scene") {
        let text = String::from_utf8_lossy(&bytes);
        no_panic(&name, &bytes, || drive_scene(&text));
        no_panic(&name, &bytes, || drive_couple(&text));
    }
}

#[test]
fn corpus_gmsh() {
    for (name, bytes) in corpus("gmsh") {
        no_panic(&name, &bytes, || drive_gmsh(&bytes));
    }
}

#[test]
fn corpus_particles() {
    for (name, bytes) in corpus("particles") {
        no_panic(&name, &bytes, || drive_particles(&bytes));
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn fuzz_scene(bytes in input(scene_seeds())) {
        let text = String::from_utf8_lossy(&bytes);
        no_panic("scene reader", &bytes, || drive_scene(&text));
    }

    #[test]
    fn fuzz_couple_scene(bytes in input(couple_seeds())) {
        let text = String::from_utf8_lossy(&bytes);
        no_panic("coupled scene reader", &bytes, || drive_couple(&text));
    }

    #[test]
    fn fuzz_gmsh(bytes in input(gmsh_seeds())) {
        no_panic("gmsh reader", &bytes, || drive_gmsh(&bytes));
    }

    #[test]
    fn fuzz_particles(bytes in input(particle_seeds())) {
        no_panic("particle readers", &bytes, || drive_particles(&bytes));
    }
}

#[test]
fn a_polygon_whose_refinement_runs_away_is_refused_in_seconds() {
    // Found by the fuzzer: a 2 x 9e18 sliver that spade refined for minutes
    // under the old fixed budget of 50 million vertices. The budget now
    // follows the triangle count the area bound asks for (here under one).
    use seepage::mesh::generate::unstructured_polygon;
    let sliver = [
        [0.0, 0.0],
        [2.0, -9223372036854775808.0],
        [2.0, -7481871763451365176.0],
        [1.0, 1.0],
        [1.0, 2.0],
        [0.0, 2.0],
    ];
    let t = std::time::Instant::now();
    let e = unstructured_polygon(&sliver, 8654389285386968486.0).unwrap_err();
    assert!(e.to_string().contains("refinement did not complete"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 10.0, "{:?}", t.elapsed());
    // A polygon that asks for more triangles than the machine holds.
    let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
    let e = unstructured_polygon(&square, 1e-12).unwrap_err();
    assert!(matches!(e, seepage::Error::TooLarge(_)), "{e}");
    assert!(e.to_string().contains("about 1.000e12 triangles"), "{e}");
    // An ordinary one still meshes to its area bound.
    let m = unstructured_polygon(&square, 1e-3).unwrap();
    assert!(
        m.n_cells() >= 1000 && (0..m.n_cells()).all(|c| m.cell_volume(c) <= 1e-3 * (1.0 + 1e-9))
    );
}

#[test]
fn a_particle_material_that_is_no_u16_is_refused_by_line() {
    // Was cast silently: 70000 -> 65535, 1.5 -> 1, -1 -> 0.
    for bad in ["70000", "1.5", "-1"] {
        let f =
            TempFile::new(format!("x y z r material\n0 0 0 0.1 0\n1 0 0 0.1 {bad}\n").as_bytes());
        let e = specimen::read_csv(f.path(), 2650.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(":3") && e.contains(&format!("material {bad}")),
            "{bad}: {e}"
        );
    }
    let f = TempFile::new(b"0 0 0 0.1 65535\n1 0 0 0.1\n");
    let p = specimen::read_csv(f.path(), 2650.0).unwrap();
    assert_eq!((p[0].material, p[1].material), (65535, 0));
}
