//! Readers for the official benchmark meshes of FVCA5 (2D) and FVCA6 (3D).
//!
//! Sources: the FVCA5 benchmark on anisotropic diffusion (R. Herbin and
//! F. Hubert, "Benchmark on discretization schemes for anisotropic diffusion
//! problems on general grids", Finite Volumes for Complex Applications V,
//! 2008) and the FVCA6 3D benchmark (R. Eymard, G. Henry, R. Herbin,
//! F. Hubert, R. Klöfkorn and G. Manzini, "3D Benchmark on discretization
//! schemes for anisotropic diffusion problems on general grids", FVCA VI,
//! 2011). The mesh files are (C) their authors and the organisers; they are
//! mirrored, bzip2-compressed, in the public repository
//! `wareHHOuse/fvca-meshes`. The benchmark definitions and the mesh families
//! are in `shared/docs/fvca-benchmarks.md`.
//!
//! [`read`] picks the format from the file name: `*.typ1`, `*.typ2` (FVCA5)
//! or `*.msh` (FVCA6), each optionally followed by `.bz2`, in which case the
//! file is decompressed in memory. [`parse_typ1`], [`parse_typ2`] and
//! [`parse_fvca6`] read text.
//!
//! # Formats
//!
//! All ids in the files are 1-based, and errors name vertices, cells, faces
//! and edges by those ids, with the 1-based line of the (decompressed) text.
//! Section headers are matched ignoring case and spacing.
//!
//! **FVCA5 `.typ1`** (one record a line): `vertices`, its count on the next
//! line, then `x y` per vertex; `triangles` with a count and `v1 v2 v3` per
//! triangle; `quadrangles` with a count and `v1 v2 v3 v4`; `edges of the
//! boundary` with a count and `v1 v2`; `all edges` with a count and
//! `v1 v2 K L`, K and L the cells on either side (L = 0 on the boundary).
//! Cells are numbered triangles first, then quadrangles (the numbering of
//! K and L). The boundary list and the edge list are checked against the
//! cells: every edge of exactly one cell must be a listed boundary edge, and
//! every listed edge must be an edge of the cells K and L.
//!
//! The nonconforming families (mesh3, mesh5, mesh7) list their quadrangles in
//! `.typ1` by their four corners only, without the hanging nodes on their
//! sides, so their cells do not share edges. Such a file is refused: the
//! error names the cell and the hanging node and says to read the `.typ2`
//! file. A hanging node is found where an edge of only one cell has, in its
//! interior, the end of another edge of only one cell (the other side's
//! finer edges).
//!
//! **FVCA5 `.typ2`** (one record a line): `Vertices`, its count on the next
//! line, then `x y`; `cells` (in mesh5: `Control volumes`) with a count, then
//! `n v1 .. vn` per cell: polygons that include their hanging nodes, so a
//! quadrangle with a hanging node is a pentagon with a straight angle. Cells
//! with 3 vertices become `Triangle`, with 4 `Quad`, others `Polygon` (which
//! MVEM and TPFA handle; RT0 needs triangles).
//!
//! **Orientation (2D).** The files are said to be clockwise, but all are
//! counter-clockwise except the `.typ1` files of mesh3, which are mostly
//! clockwise (mesh3_1.typ1: 4 quadrangles counter-clockwise, 36 clockwise;
//! the mesh3 `.typ2` files are counter-clockwise). The orientation is
//! therefore computed, never trusted: a polygon with a negative signed
//! (shoelace) area is reversed. A polygon whose area is below 1e-12 of its
//! diameter squared is refused as degenerate, and so are two cells that run
//! along their common edge in the same direction once both are
//! counter-clockwise (they overlap: a folded mesh).
//!
//! **FVCA6 `.msh`** ("Version 1"). A free-text preamble up to a line
//! `Version` and the line `1`; `Mesh name` and the name on the next line;
//! `Information on the mesh` and four label lines `Number of ...`, each with
//! its count on the next line: vertices, control volumes, faces and edges
//! (the files label the fourth `Number of faces` too). Then the sections,
//! each header with its count on the same line, in this order: `Vertices`
//! (x y z); `Volumes->faces` and `Volumes->Verticess` (per cell `n id1 ..
//! idn`); `Faces->Edgess` and `Faces->Vertices` (per face, the vertices in
//! cyclic order); `Faces->Control volumes` (K L, L = -1 on the boundary);
//! `Edges` (v1 v2); `Material number M` with `cell material` per cell (M is
//! the number of materials: 1, with material 1 everywhere, in all the
//! official files). Records start on a new line and may continue over the
//! following lines (Fortran list output wraps long lists). The counts must
//! match those of the information block; every face must belong to exactly
//! the cells K and L that `Faces->Control volumes` gives; a cell's vertex
//! list must be the union of its faces' vertices.
//!
//! **Orientation (3D).** The face vertex order is not tied to K and L (the
//! prisms and the Kershaw files orient every face out of K, the tetrahedra
//! and the uniform hexahedra mix both orientations), so the
//! faces of each cell are oriented topologically (two faces that share an
//! edge traverse it in opposite directions; a cell whose faces are not a
//! closed, orientable surface is refused) and then all together so that the
//! cell's signed volume (the same face-fan decomposition as [`Mesh`], which
//! also serves non-planar faces; the official Kershaw faces are planar to
//! 3e-15) is positive: every face's right-hand normal
//! then points out of the cell. A face must then be reversed for exactly
//! one of its two cells; otherwise the cells overlap and are refused. Cell
//! kinds: a cell with 4 vertices and 4
//! triangles is a `Tet`, positively ordered; a cell with 8 vertices and 6
//! quadrilaterals whose node order can be recovered from its faces (a bottom
//! face, each bottom vertex's third neighbour above it, and all six faces of
//! that `Hex` found among the cell's faces) is a `Hex` (the uniform and
//! Kershaw hexahedra, and the 20 quadrilateral-base prisms of dbls_10); any
//! other cell (triangular and polygonal prisms) is a `Polyhedron` with its
//! oriented faces. The material numbers become the cell regions.
//!
//! A cell whose volume is below 1e-12 of its diameter cubed is refused as
//! degenerate; non-finite coordinates, malformed numbers, ids out of range,
//! truncated sections and counts that do not match are refused with the
//! line. Remaining checks (duplicate vertices, non-manifold faces) are those
//! of [`Mesh::with_numbers`], whose message is passed on without a line.

use super::{CellKind, CellSpec, InputNumbers, Mesh, HEX_FACES};
use crate::error::{Error, Result};
use crate::tensor::Vec3;
use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::Path;

/// Decompressed files larger than this are refused (a bzip2 bomb would
/// otherwise fill the memory); the largest official mesh is about 50 MB.
const MAX_TEXT_BYTES: u64 = 4 << 30;

/// Reads an FVCA5 (`.typ1`, `.typ2`) or FVCA6 (`.msh`) mesh file, optionally
/// bzip2-compressed (`.bz2` appended to the name).
pub fn read(path: impl AsRef<Path>) -> Result<Mesh> {
    let p = path.as_ref();
    let file = p.display().to_string();
    let format = format_of(p).ok_or_else(|| Error::Parse {
        file: file.clone(),
        line: None,
        message: "not an FVCA mesh file name: expected *.typ1, *.typ2 or *.msh, \
                  optionally followed by .bz2"
            .into(),
    })?;
    let text = read_text(p)?;
    match format {
        Format::Typ1 => parse_typ1(&text, &file),
        Format::Typ2 => parse_typ2(&text, &file),
        Format::Fvca6 => parse_fvca6(&text, &file),
    }
}

/// The text of a file, decompressed when its name ends in `.bz2`.
pub fn read_text(path: impl AsRef<Path>) -> Result<String> {
    let p = path.as_ref();
    let file = p.display().to_string();
    let bytes = std::fs::read(p).map_err(|e| Error::io(p, e))?;
    let compressed = p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bz2"));
    let bytes = if compressed {
        let mut out = Vec::new();
        bzip2::read::MultiBzDecoder::new(&bytes[..])
            .take(MAX_TEXT_BYTES + 1)
            .read_to_end(&mut out)
            .map_err(|e| Error::Parse {
                file: file.clone(),
                line: None,
                message: format!("not a readable bzip2 file: {e}"),
            })?;
        if out.len() as u64 > MAX_TEXT_BYTES {
            return Err(Error::Parse {
                file,
                line: None,
                message: format!("decompresses to more than {MAX_TEXT_BYTES} bytes"),
            });
        }
        out
    } else {
        bytes
    };
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let line = 1 + e.as_bytes()[..at].iter().filter(|&&b| b == b'\n').count();
        Error::Parse {
            file,
            line: Some(line),
            message: "not UTF-8 text".into(),
        }
    })
}

#[derive(Debug, Clone, Copy)]
enum Format {
    Typ1,
    Typ2,
    Fvca6,
}

fn format_of(p: &Path) -> Option<Format> {
    let name = p.file_name()?.to_string_lossy().to_ascii_lowercase();
    let name = name.strip_suffix(".bz2").unwrap_or(&name);
    if name.ends_with(".typ1") {
        Some(Format::Typ1)
    } else if name.ends_with(".typ2") {
        Some(Format::Typ2)
    } else if name.ends_with(".msh") {
        Some(Format::Fvca6)
    } else {
        None
    }
}

// ---------------------------------------------------------------------------
// Text scanning with line numbers.

/// Tokens of a text with their 1-based line numbers, section by section.
struct Lexer<'a> {
    file: &'a str,
    lines: std::str::Lines<'a>,
    /// 1-based number of the current line (0 before the first).
    line: usize,
    /// Unread part of the current line.
    rest: &'a str,
    /// The current section and its count, for messages.
    sec: &'static str,
    count: usize,
    /// Records may continue on the following lines (FVCA6).
    wrap: bool,
}

/// What a record is, for messages: "vertex 3", "cell 12".
#[derive(Clone, Copy)]
struct Item {
    kind: &'static str,
    id: usize,
}

impl std::fmt::Display for Item {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {}", self.kind, self.id)
    }
}

/// A word that starts a section header rather than a malformed number:
/// it starts with a letter and is not a number ("NaN", "inf" are numbers,
/// refused later as not finite).
fn is_word(tok: &str) -> bool {
    tok.starts_with(|c: char| c.is_ascii_alphabetic()) && tok.parse::<f64>().is_err()
}

impl<'a> Lexer<'a> {
    fn new(text: &'a str, file: &'a str, wrap: bool) -> Self {
        Lexer {
            file,
            lines: text.lines(),
            line: 0,
            rest: "",
            sec: "",
            count: 0,
            wrap,
        }
    }

    fn err(&self, line: usize, message: impl Into<String>) -> Error {
        Error::Parse {
            file: self.file.to_string(),
            line: Some(line.max(1)),
            message: message.into(),
        }
    }

    /// The next token of the current line.
    fn token_in_line(&mut self) -> Option<&'a str> {
        let s = self.rest.trim_start();
        let end = s.find(char::is_whitespace).unwrap_or(s.len());
        let (t, r) = s.split_at(end);
        self.rest = r;
        (!t.is_empty()).then_some(t)
    }

    fn peek_in_line(&self) -> Option<&'a str> {
        self.rest.split_whitespace().next()
    }

    /// Moves to the next line that is not blank; false at the end.
    fn next_line(&mut self) -> bool {
        for l in self.lines.by_ref() {
            self.line += 1;
            if !l.trim().is_empty() {
                self.rest = l;
                return true;
            }
        }
        self.rest = "";
        false
    }

    /// The current line must have no more tokens.
    fn line_done(&self, after: impl std::fmt::Display) -> Result<()> {
        match self.peek_in_line() {
            None => Ok(()),
            Some(t) => Err(self.err(self.line, format!("unexpected '{t}' after {after}"))),
        }
    }

    /// The header of the next section: the next non-blank line, which must
    /// start with the words of one of `names` (case ignored); the tokens
    /// after them stay unread. The first name is the section's name.
    fn header(&mut self, names: &[&'static str]) -> Result<()> {
        let prev = (self.sec, self.count);
        if let Some(t) = self.peek_in_line() {
            return Err(self.err(
                self.line,
                format!("unexpected '{t}' at the end of section '{}'", prev.0),
            ));
        }
        if !self.next_line() {
            return Err(self.err(
                self.line,
                format!("the file ends before section '{}'", names[0]),
            ));
        }
        let line = self.rest;
        for name in names {
            self.rest = line;
            if name.split(' ').all(|w| {
                self.token_in_line()
                    .is_some_and(|t| t.eq_ignore_ascii_case(w))
            }) {
                self.sec = names[0];
                self.count = 0;
                return Ok(());
            }
        }
        self.rest = line;
        let text = line.trim();
        if !prev.0.is_empty() && self.peek_in_line().is_some_and(|t| !is_word(t)) {
            return Err(self.err(
                self.line,
                format!(
                    "section '{}' has more entries than its count {}: expected section '{}', found '{text}'",
                    prev.0, prev.1, names[0]
                ),
            ));
        }
        Err(self.err(
            self.line,
            format!("expected section '{}', found '{text}'", names[0]),
        ))
    }

    /// The count of the current section: on the header line or the next.
    fn section_count(&mut self) -> Result<usize> {
        let tok = match self.token_in_line() {
            Some(t) => Some(t),
            None if self.next_line() => self.token_in_line(),
            None => None,
        };
        let Some(tok) = tok else {
            return Err(self.err(
                self.line,
                format!("the file ends before the count of section '{}'", self.sec),
            ));
        };
        let n = tok.parse::<usize>().map_err(|_| {
            self.err(
                self.line,
                format!(
                    "expected the count of section '{}', found '{tok}'",
                    self.sec
                ),
            )
        })?;
        self.line_done(format_args!("the count of section '{}'", self.sec))?;
        self.count = n;
        Ok(n)
    }

    /// Starts record `k` (0-based) of the current section on a new line;
    /// returns its line.
    fn record(&mut self, k: usize) -> Result<usize> {
        if !self.next_line() {
            return Err(self.err(
                self.line,
                format!(
                    "the file ends in section '{}' after {k} of its {} entries",
                    self.sec, self.count
                ),
            ));
        }
        if let Some(t) = self.peek_in_line() {
            if is_word(t) {
                return Err(self.err(
                    self.line,
                    format!(
                        "section '{}' ends after {k} of its {} entries: found '{}'",
                        self.sec,
                        self.count,
                        self.rest.trim()
                    ),
                ));
            }
        }
        Ok(self.line)
    }

    /// The next field of the current record.
    fn field(&mut self, item: Item, what: &str) -> Result<&'a str> {
        loop {
            if let Some(t) = self.token_in_line() {
                return Ok(t);
            }
            if !self.wrap {
                return Err(self.err(
                    self.line,
                    format!("{item}: the line ends before its {what}"),
                ));
            }
            if !self.next_line() {
                return Err(self.err(
                    self.line,
                    format!("the file ends in {item} before its {what}"),
                ));
            }
        }
    }

    fn int(&mut self, item: Item, what: &str) -> Result<i64> {
        let t = self.field(item, what)?;
        t.parse::<i64>().map_err(|_| {
            self.err(
                self.line,
                format!("{item}: expected {what} (an integer), found '{t}'"),
            )
        })
    }

    /// A 1-based id in 1..=n, returned 0-based.
    fn id(&mut self, item: Item, what: &str, n: usize) -> Result<usize> {
        let v = self.int(item, what)?;
        if v < 1 || v as u64 > n as u64 {
            return Err(self.err(
                self.line,
                format!("{item}: {what} {v} is out of range (1 to {n})"),
            ));
        }
        Ok(v as usize - 1)
    }

    /// A count-prefixed list of ids in 1..=n (0-based on return).
    fn id_list(&mut self, item: Item, what: &str, n: usize, min: usize) -> Result<Vec<usize>> {
        let plural = match what {
            "vertex" => "vertices".to_string(),
            _ => format!("{what}s"),
        };
        let m = self.int(item, &format!("number of {plural}"))?;
        const MAX: i64 = 1 << 20;
        if m < min as i64 || m > MAX {
            return Err(self.err(
                self.line,
                format!("{item} has {m} {plural} ({min} to {MAX} allowed)"),
            ));
        }
        (0..m).map(|_| self.id(item, what, n)).collect()
    }

    fn real(&mut self, item: Item, what: &str) -> Result<f64> {
        let t = self.field(item, what)?;
        let x = t.parse::<f64>().map_err(|_| {
            self.err(
                self.line,
                format!("{item}: expected {what} (a number), found '{t}'"),
            )
        })?;
        if !x.is_finite() {
            return Err(self.err(self.line, format!("{item}: {what} '{t}' is not finite")));
        }
        Ok(x)
    }

    /// Nothing but blank lines may follow.
    fn finish(&mut self) -> Result<()> {
        self.line_done(format_args!("the last entry of section '{}'", self.sec))?;
        if self.next_line() {
            return Err(self.err(
                self.line,
                format!(
                    "unexpected '{}' after the last section '{}'",
                    self.rest.trim(),
                    self.sec
                ),
            ));
        }
        Ok(())
    }
}

/// A `Mesh::with_numbers` error as a parse error of the file.
fn mesh_err(file: &str, e: Error) -> Error {
    match e {
        Error::Mesh(m) => Error::Parse {
            file: file.to_string(),
            line: None,
            message: format!("invalid mesh: {m}"),
        },
        other => other,
    }
}

fn one_based(n: usize) -> Option<Vec<u64>> {
    Some((1..=n as u64).collect())
}

// ---------------------------------------------------------------------------
// FVCA5.

/// A polygon as read: its line and 0-based vertices.
struct Poly {
    line: usize,
    nodes: Vec<usize>,
}

/// `vertices` / `Vertices` and the coordinates that follow, with each
/// vertex's line.
fn vertices_2d(lx: &mut Lexer) -> Result<(Vec<Vec3>, Vec<usize>)> {
    lx.header(&["vertices"])?;
    let n = lx.section_count()?;
    let mut nodes = Vec::with_capacity(n.min(1 << 20));
    let mut lines = Vec::with_capacity(n.min(1 << 20));
    for k in 0..n {
        let item = Item {
            kind: "vertex",
            id: k + 1,
        };
        lines.push(lx.record(k)?);
        let x = lx.real(item, "x coordinate")?;
        let y = lx.real(item, "y coordinate")?;
        lx.line_done(item)?;
        nodes.push(Vec3::new(x, y, 0.0));
    }
    Ok((nodes, lines))
}

fn cell_item(c: usize) -> Item {
    Item {
        kind: "cell",
        id: c + 1,
    }
}

/// Reads the text of an FVCA5 `.typ1` file (see the module docs); `file`
/// names it in errors.
pub fn parse_typ1(text: &str, file: &str) -> Result<Mesh> {
    let mut lx = Lexer::new(text, file, false);
    let (nodes, node_lines) = vertices_2d(&mut lx)?;
    let nv = nodes.len();
    let mut polys = Vec::new();
    for (name, arity) in [("triangles", 3), ("quadrangles", 4)] {
        lx.header(&[name])?;
        let n = lx.section_count()?;
        for k in 0..n {
            let item = cell_item(polys.len());
            let line = lx.record(k)?;
            let ids = (0..arity)
                .map(|_| lx.id(item, "vertex", nv))
                .collect::<Result<Vec<_>>>()?;
            lx.line_done(item)?;
            polys.push(Poly { line, nodes: ids });
        }
    }
    let nc = polys.len();
    lx.header(&["edges of the boundary"])?;
    let nb = lx.section_count()?;
    let mut boundary = Vec::with_capacity(nb.min(1 << 20));
    for k in 0..nb {
        let item = Item {
            kind: "boundary edge",
            id: k + 1,
        };
        let line = lx.record(k)?;
        let a = lx.id(item, "vertex", nv)?;
        let b = lx.id(item, "vertex", nv)?;
        lx.line_done(item)?;
        boundary.push((line, a, b));
    }
    lx.header(&["all edges"])?;
    let ne = lx.section_count()?;
    let mut all = Vec::with_capacity(ne.min(1 << 20));
    for k in 0..ne {
        let item = Item {
            kind: "edge",
            id: k + 1,
        };
        let line = lx.record(k)?;
        let a = lx.id(item, "vertex", nv)?;
        let b = lx.id(item, "vertex", nv)?;
        let kc = lx.id(item, "cell K", nc)?;
        let l = lx.int(item, "cell L")?;
        if l < 0 || l as u64 > nc as u64 {
            return Err(lx.err(
                line,
                format!("{item}: cell L {l} is out of range (0 on the boundary, else 1 to {nc})"),
            ));
        }
        lx.line_done(item)?;
        all.push((line, a, b, kc, (l as usize).checked_sub(1)));
    }
    lx.finish()?;

    let polys = orient_polygons(&lx, &nodes, polys)?;
    let edges = edge_cells(&lx, &polys)?;
    check_hanging_nodes(&lx, &nodes, &polys, &edges, true)?;
    // The boundary list: exactly the edges of one cell.
    let mut listed = HashMap::with_capacity(boundary.len());
    for (k, &(line, a, b)) in boundary.iter().enumerate() {
        let key = (a.min(b), a.max(b));
        match edges.get(&key) {
            Some(e) if e.second.is_none() => {}
            Some(e) => {
                return Err(lx.err(
                    line,
                    format!(
                        "boundary edge {} ({}-{}) is shared by cells {} and {}",
                        k + 1,
                        a + 1,
                        b + 1,
                        e.first + 1,
                        e.second.map_or(0, |c| c + 1)
                    ),
                ))
            }
            None => {
                return Err(lx.err(
                    line,
                    format!(
                        "boundary edge {} ({}-{}) is not an edge of any cell",
                        k + 1,
                        a + 1,
                        b + 1
                    ),
                ))
            }
        }
        if listed.insert(key, k).is_some() {
            return Err(lx.err(
                line,
                format!(
                    "boundary edge {} ({}-{}) is listed twice",
                    k + 1,
                    a + 1,
                    b + 1
                ),
            ));
        }
    }
    if let Some((&(a, b), e)) = edges
        .iter()
        .filter(|(k, e)| e.second.is_none() && !listed.contains_key(k))
        .min_by_key(|(_, e)| e.first)
    {
        let c = e.first;
        return Err(lx.err(
            polys[c].line,
            format!(
                "cell {}: its edge {}-{} belongs to no other cell but is not in the \
                 section 'edges of the boundary' (a nonconforming mesh? read its .typ2 file)",
                c + 1,
                a + 1,
                b + 1
            ),
        ));
    }
    // The edge list: every edge once, with its cells.
    if ne != edges.len() {
        return Err(lx.err(
            all.last().map_or(lx.line, |e| e.0),
            format!(
                "section 'all edges' lists {ne} edges, but the cells have {}",
                edges.len()
            ),
        ));
    }
    let mut seen = HashMap::with_capacity(all.len());
    for (k, &(line, a, b, kc, lc)) in all.iter().enumerate() {
        let key = (a.min(b), a.max(b));
        let item = Item {
            kind: "edge",
            id: k + 1,
        };
        let Some(e) = edges.get(&key) else {
            return Err(lx.err(
                line,
                format!("{item} ({}-{}) is not an edge of any cell", a + 1, b + 1),
            ));
        };
        let same = |p: Option<usize>, q: Option<usize>| p == q;
        if !((e.first == kc && same(e.second, lc)) || (Some(kc) == e.second && lc == Some(e.first)))
        {
            let side = |c: Option<usize>| c.map_or(0, |c| c + 1);
            return Err(lx.err(
                line,
                format!(
                    "{item} ({}-{}): K L = {} {}, but the edge belongs to cells {} and {}",
                    a + 1,
                    b + 1,
                    kc + 1,
                    side(lc),
                    e.first + 1,
                    side(e.second)
                ),
            ));
        }
        if let Some(first) = seen.insert(key, k) {
            return Err(lx.err(
                line,
                format!("{item} ({}-{}) repeats edge {}", a + 1, b + 1, first + 1),
            ));
        }
    }
    build_2d(&lx, nodes, &node_lines, polys)
}

/// Reads the text of an FVCA5 `.typ2` file (see the module docs); `file`
/// names it in errors.
pub fn parse_typ2(text: &str, file: &str) -> Result<Mesh> {
    let mut lx = Lexer::new(text, file, false);
    let (nodes, node_lines) = vertices_2d(&mut lx)?;
    let nv = nodes.len();
    lx.header(&["cells", "control volumes"])?;
    let n = lx.section_count()?;
    let mut polys = Vec::with_capacity(n.min(1 << 20));
    for k in 0..n {
        let item = cell_item(k);
        let line = lx.record(k)?;
        let ids = lx.id_list(item, "vertex", nv, 3)?;
        lx.line_done(item)?;
        polys.push(Poly { line, nodes: ids });
    }
    lx.finish()?;
    let polys = orient_polygons(&lx, &nodes, polys)?;
    let edges = edge_cells(&lx, &polys)?;
    check_hanging_nodes(&lx, &nodes, &polys, &edges, false)?;
    build_2d(&lx, nodes, &node_lines, polys)
}

/// Shoelace orientation: clockwise polygons reversed, repeated vertices and
/// degenerate polygons refused.
fn orient_polygons(lx: &Lexer, nodes: &[Vec3], mut polys: Vec<Poly>) -> Result<Vec<Poly>> {
    for (c, p) in polys.iter_mut().enumerate() {
        let m = p.nodes.len();
        let x = |i: usize| nodes[p.nodes[i]];
        let mut sorted = p.nodes.clone();
        sorted.sort_unstable();
        if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
            return Err(lx.err(
                p.line,
                format!("cell {} lists vertex {} twice", c + 1, w[0] + 1),
            ));
        }
        let area = 0.5
            * (0..m)
                .map(|i| {
                    let (a, b) = (x(i), x((i + 1) % m));
                    a.x * b.y - b.x * a.y
                })
                .sum::<f64>();
        let mut diam: f64 = 0.0;
        for i in 0..m {
            for j in i + 1..m {
                diam = diam.max((x(i) - x(j)).norm());
            }
        }
        if !(area.abs() > 1e-12 * diam * diam) {
            return Err(lx.err(
                p.line,
                format!(
                    "cell {} (vertices {}) is degenerate: area {area:e}",
                    c + 1,
                    id_list(&p.nodes)
                ),
            ));
        }
        if area < 0.0 {
            p.nodes.reverse();
        }
    }
    Ok(polys)
}

/// "1 5 9" from 0-based ids.
fn id_list(ids: &[usize]) -> String {
    ids.iter()
        .map(|i| (i + 1).to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The cells on either side of an edge; `second` is `None` for an edge of
/// one cell.
struct EdgeCells {
    first: usize,
    second: Option<usize>,
    /// The first cell runs along the edge from its lower vertex.
    up: bool,
}

/// Edges (sorted vertex pairs) to their cells. An edge of three cells is
/// refused, and so is an edge that its two (counter-clockwise) cells run
/// along in the same direction: they overlap (a folded mesh).
fn edge_cells(lx: &Lexer, polys: &[Poly]) -> Result<HashMap<(usize, usize), EdgeCells>> {
    let total: usize = polys.iter().map(|p| p.nodes.len()).sum();
    let mut edges: HashMap<(usize, usize), EdgeCells> = HashMap::with_capacity(total / 2 + 4);
    for (c, p) in polys.iter().enumerate() {
        let m = p.nodes.len();
        for i in 0..m {
            let (a, b) = (p.nodes[i], p.nodes[(i + 1) % m]);
            match edges.entry((a.min(b), a.max(b))) {
                std::collections::hash_map::Entry::Vacant(v) => {
                    v.insert(EdgeCells {
                        first: c,
                        second: None,
                        up: a < b,
                    });
                }
                std::collections::hash_map::Entry::Occupied(mut o) => {
                    let e = o.get_mut();
                    if let Some(d) = e.second {
                        return Err(lx.err(
                            p.line,
                            format!(
                                "cell {}: its edge {}-{} is also an edge of cells {} and {} (non-manifold)",
                                c + 1,
                                a + 1,
                                b + 1,
                                e.first + 1,
                                d + 1
                            ),
                        ));
                    }
                    if e.up == (a < b) {
                        return Err(lx.err(
                            p.line,
                            format!(
                                "cell {} overlaps cell {} at their edge {}-{} (a folded mesh)",
                                c + 1,
                                e.first + 1,
                                a + 1,
                                b + 1
                            ),
                        ));
                    }
                    e.second = Some(c);
                }
            }
        }
    }
    Ok(edges)
}

/// Whether `h` lies inside the segment `p`-`q`, away from its ends
/// (collinear to 1e-9 of the length).
fn strictly_inside(p: Vec3, q: Vec3, h: Vec3) -> bool {
    let d = q - p;
    let r = h - p;
    let len2 = d.x * d.x + d.y * d.y;
    let cross = d.x * r.y - d.y * r.x;
    let t = (r.x * d.x + r.y * d.y) / len2;
    len2 > 0.0 && cross.abs() <= 1e-9 * len2 && t > 1e-9 && t < 1.0 - 1e-9
}

/// Refuses a hanging node: the end of an edge of one cell inside another
/// edge of one cell. Of several, the one of the lowest cell is named.
fn check_hanging_nodes(
    lx: &Lexer,
    nodes: &[Vec3],
    polys: &[Poly],
    edges: &HashMap<(usize, usize), EdgeCells>,
    typ1: bool,
) -> Result<()> {
    let mut at: HashMap<usize, Vec<usize>> = HashMap::new();
    for (&(a, b), e) in edges {
        if e.second.is_none() {
            at.entry(a).or_default().push(b);
            at.entry(b).or_default().push(a);
        }
    }
    let mut worst: Option<(usize, usize, usize, usize)> = None;
    for (&(a, b), e) in edges {
        if e.second.is_some() {
            continue;
        }
        for end in [a, b] {
            for &h in at.get(&end).map_or(&[][..], |v| &v[..]) {
                if h != a && h != b && strictly_inside(nodes[a], nodes[b], nodes[h]) {
                    let cand = (e.first, a, b, h);
                    if worst.is_none_or(|w| cand < w) {
                        worst = Some(cand);
                    }
                }
            }
        }
    }
    let Some((c, a, b, h)) = worst else {
        return Ok(());
    };
    let advice = if typ1 {
        "a .typ1 file lists cells without their hanging nodes: read the .typ2 file of this \
         mesh, whose polygons include them"
    } else {
        "the cell must list it among its vertices"
    };
    Err(lx.err(
        polys[c].line,
        format!(
            "cell {}: vertex {} lies inside its edge {}-{}, a hanging node (nonconforming \
             mesh); {advice}",
            c + 1,
            h + 1,
            a + 1,
            b + 1
        ),
    ))
}

/// The 2D mesh from oriented polygons; every vertex must belong to a cell.
fn build_2d(lx: &Lexer, nodes: Vec<Vec3>, node_lines: &[usize], polys: Vec<Poly>) -> Result<Mesh> {
    let mut used = vec![false; nodes.len()];
    for p in &polys {
        for &v in &p.nodes {
            used[v] = true;
        }
    }
    if let Some(v) = used.iter().position(|u| !u) {
        return Err(lx.err(
            node_lines[v],
            format!("vertex {} belongs to no cell", v + 1),
        ));
    }
    let numbers = InputNumbers {
        nodes: one_based(nodes.len()),
        cells: one_based(polys.len()),
    };
    let cells = polys
        .into_iter()
        .map(|p| {
            let kind = match p.nodes.len() {
                3 => CellKind::Triangle,
                4 => CellKind::Quad,
                _ => CellKind::Polygon,
            };
            CellSpec::new(kind, p.nodes)
        })
        .collect();
    Mesh::with_numbers(2, nodes, cells, &numbers).map_err(|e| mesh_err(lx.file, e))
}

// ---------------------------------------------------------------------------
// FVCA6.

/// Reads the text of an FVCA6 `.msh` file ("Version 1", see the module
/// docs); `file` names it in errors.
pub fn parse_fvca6(text: &str, file: &str) -> Result<Mesh> {
    let mut lx = Lexer::new(text, file, true);
    loop {
        if !lx.next_line() {
            let hint = if text.trim_start().starts_with("$MeshFormat") {
                " (this is a Gmsh file: read it with mesh::gmsh)"
            } else {
                ""
            };
            return Err(lx.err(
                lx.line,
                format!("no line 'Version': not an FVCA6 mesh file{hint}"),
            ));
        }
        if lx.rest.trim().eq_ignore_ascii_case("version") {
            lx.rest = "";
            break;
        }
    }
    if !lx.next_line() {
        return Err(lx.err(lx.line, "the file ends before the version number"));
    }
    let version = lx.rest.trim();
    if version != "1" {
        return Err(lx.err(
            lx.line,
            format!("unsupported format version '{version}' (only 1 is known)"),
        ));
    }
    lx.rest = "";
    lx.header(&["mesh name"])?;
    lx.rest = "";
    // The name is the next line, whatever it holds.
    if lx.lines.next().is_none() {
        return Err(lx.err(lx.line, "the file ends before the mesh name"));
    }
    lx.line += 1;
    lx.header(&["information on the mesh"])?;
    lx.line_done("'Information on the mesh'")?;
    let mut counts = [0usize; 4];
    let labels = ["vertices", "control volumes", "faces", "edges"];
    for (count, label) in counts.iter_mut().zip(labels) {
        lx.header(&["number of"])?;
        lx.rest = "";
        lx.sec = label;
        *count = lx.section_count()?;
    }
    let [nv, nc, nf, ne] = counts;
    let section = |lx: &mut Lexer, names: &[&'static str], expected: usize| -> Result<()> {
        lx.header(names)?;
        let line = lx.line;
        let n = lx.section_count()?;
        if n != expected {
            return Err(lx.err(
                line,
                format!(
                    "section '{}' has count {n}, but the information block says {expected}",
                    names[0]
                ),
            ));
        }
        Ok(())
    };

    section(&mut lx, &["vertices"], nv)?;
    let mut nodes = Vec::with_capacity(nv.min(1 << 20));
    let mut node_lines = Vec::with_capacity(nv.min(1 << 20));
    for k in 0..nv {
        let item = Item {
            kind: "vertex",
            id: k + 1,
        };
        node_lines.push(lx.record(k)?);
        let x = lx.real(item, "x coordinate")?;
        let y = lx.real(item, "y coordinate")?;
        let z = lx.real(item, "z coordinate")?;
        lx.line_done(item)?;
        nodes.push(Vec3::new(x, y, z));
    }
    let lists = |lx: &mut Lexer, n: usize, kind: &'static str, what: &str, range: usize, min| {
        let mut out = Vec::with_capacity(n.min(1 << 20));
        for k in 0..n {
            let item = Item { kind, id: k + 1 };
            let line = lx.record(k)?;
            let ids = lx.id_list(item, what, range, min)?;
            lx.line_done(item)?;
            out.push((line, ids));
        }
        Ok::<_, Error>(out)
    };
    section(&mut lx, &["volumes->faces"], nc)?;
    let cell_faces = lists(&mut lx, nc, "cell", "face", nf, 4)?;
    section(&mut lx, &["volumes->verticess", "volumes->vertices"], nc)?;
    let cell_nodes = lists(&mut lx, nc, "cell", "vertex", nv, 4)?;
    section(&mut lx, &["faces->edgess", "faces->edges"], nf)?;
    let face_edges = lists(&mut lx, nf, "face", "edge", ne, 3)?;
    section(&mut lx, &["faces->vertices"], nf)?;
    let face_nodes = lists(&mut lx, nf, "face", "vertex", nv, 3)?;
    section(&mut lx, &["faces->control volumes"], nf)?;
    let mut face_kl = Vec::with_capacity(nf.min(1 << 20));
    for k in 0..nf {
        let item = Item {
            kind: "face",
            id: k + 1,
        };
        let line = lx.record(k)?;
        let kc = lx.id(item, "cell K", nc)?;
        let l = lx.int(item, "cell L")?;
        if l != -1 && (l < 1 || l as u64 > nc as u64) {
            return Err(lx.err(
                line,
                format!("{item}: cell L {l} is out of range (-1 on the boundary, else 1 to {nc})"),
            ));
        }
        lx.line_done(item)?;
        face_kl.push((line, kc, (l > 0).then(|| l as usize - 1)));
    }
    section(&mut lx, &["edges"], ne)?;
    for k in 0..ne {
        let item = Item {
            kind: "edge",
            id: k + 1,
        };
        lx.record(k)?;
        lx.id(item, "vertex", nv)?;
        lx.id(item, "vertex", nv)?;
        lx.line_done(item)?;
    }
    lx.header(&["material number"])?;
    lx.section_count()?; // the number of materials
    lx.count = nc;
    let mut material: Vec<Option<u32>> = vec![None; nc];
    for k in 0..nc {
        let item = Item {
            kind: "material entry",
            id: k + 1,
        };
        let line = lx.record(k)?;
        let c = lx.id(item, "cell", nc)?;
        let m = lx.int(item, "material")?;
        if !(0..=u32::MAX as i64).contains(&m) {
            return Err(lx.err(
                line,
                format!(
                    "{item}: material {m} of cell {} is not in 0 to {}",
                    c + 1,
                    u32::MAX
                ),
            ));
        }
        lx.line_done(item)?;
        if material[c].replace(m as u32).is_some() {
            return Err(lx.err(
                line,
                format!("{item}: cell {} has a material already", c + 1),
            ));
        }
    }
    lx.finish()?;

    // Faces: distinct vertices, as many edges as vertices.
    for (f, (line, vs)) in face_nodes.iter().enumerate() {
        let mut s = vs.clone();
        s.sort_unstable();
        if let Some(w) = s.windows(2).find(|w| w[0] == w[1]) {
            return Err(lx.err(
                *line,
                format!("face {} lists vertex {} twice", f + 1, w[0] + 1),
            ));
        }
        let (eline, es) = &face_edges[f];
        if es.len() != vs.len() {
            return Err(lx.err(
                *eline,
                format!(
                    "face {} has {} edges but {} vertices",
                    f + 1,
                    es.len(),
                    vs.len()
                ),
            ));
        }
    }
    // Cells of each face, from the cells' face lists, against K and L.
    let mut owners: Vec<[usize; 2]> = vec![[usize::MAX; 2]; nf];
    for (c, (line, fs)) in cell_faces.iter().enumerate() {
        for &f in fs {
            let o = &mut owners[f];
            if o[0] == c || o[1] == c {
                return Err(lx.err(*line, format!("cell {} lists face {} twice", c + 1, f + 1)));
            }
            if o[0] == usize::MAX {
                o[0] = c;
            } else if o[1] == usize::MAX {
                o[1] = c;
            } else {
                return Err(lx.err(
                    *line,
                    format!(
                        "cell {}: face {} is listed by cells {}, {} and {}",
                        c + 1,
                        f + 1,
                        o[0] + 1,
                        o[1] + 1,
                        c + 1
                    ),
                ));
            }
        }
    }
    for (f, &(line, kc, lc)) in face_kl.iter().enumerate() {
        let o = owners[f];
        let l = lc.unwrap_or(usize::MAX);
        if !((o[0] == kc && o[1] == l) || (o[0] == l && o[1] == kc)) {
            let name = |c: usize| {
                if c == usize::MAX {
                    "none".to_string()
                } else {
                    (c + 1).to_string()
                }
            };
            return Err(lx.err(
                line,
                format!(
                    "face {}: K L = {} {}, but it is a face of cells {} and {} (section 'Volumes->faces')",
                    f + 1,
                    kc + 1,
                    lc.map_or(-1, |c| c as i64 + 1),
                    name(o[0]),
                    name(o[1])
                ),
            ));
        }
    }
    // Each cell's vertices are those of its faces.
    let mut used = vec![false; nv];
    let mut cells = Vec::with_capacity(nc);
    let mut seen_reversed: Vec<Option<(usize, bool)>> = vec![None; nf];
    for c in 0..nc {
        let (fline, fs) = &cell_faces[c];
        let (vline, vs) = &cell_nodes[c];
        let mut s = vs.clone();
        s.sort_unstable();
        if let Some(w) = s.windows(2).find(|w| w[0] == w[1]) {
            return Err(lx.err(
                *vline,
                format!("cell {} lists vertex {} twice", c + 1, w[0] + 1),
            ));
        }
        let mut from_faces: Vec<usize> = fs
            .iter()
            .flat_map(|&f| face_nodes[f].1.iter().copied())
            .collect();
        from_faces.sort_unstable();
        from_faces.dedup();
        if from_faces != s {
            return Err(lx.err(
                *vline,
                format!(
                    "cell {}: its vertices {} are not those of its faces ({})",
                    c + 1,
                    id_list(vs),
                    id_list(&from_faces)
                ),
            ));
        }
        for &v in vs {
            used[v] = true;
        }
        let faces: Vec<Vec<usize>> = fs.iter().map(|&f| face_nodes[f].1.clone()).collect();
        let (spec, reversed) = cell_spec(&nodes, vs, faces)
            .map_err(|m| lx.err(*fline, format!("cell {}: {m}", c + 1)))?;
        // A face is outward for one of its cells and inward for the other:
        // reversed for exactly one of them.
        for (&f, &r) in fs.iter().zip(&reversed) {
            match seen_reversed[f] {
                None => seen_reversed[f] = Some((c, r)),
                Some((d, r0)) if r0 == r => {
                    return Err(lx.err(
                        *fline,
                        format!(
                            "cell {} overlaps cell {} at their face {} (a folded mesh)",
                            c + 1,
                            d + 1,
                            f + 1
                        ),
                    ))
                }
                Some(_) => {}
            }
        }
        cells.push(spec);
    }
    if let Some(v) = used.iter().position(|u| !u) {
        return Err(lx.err(
            node_lines[v],
            format!("vertex {} belongs to no cell", v + 1),
        ));
    }
    let numbers = InputNumbers {
        nodes: one_based(nv),
        cells: one_based(nc),
    };
    let mut mesh = Mesh::with_numbers(3, nodes, cells, &numbers).map_err(|e| mesh_err(file, e))?;
    let regions = material.into_iter().map(|m| m.unwrap_or(0)).collect();
    mesh.set_cell_regions(regions, BTreeMap::new())?;
    Ok(mesh)
}

/// Signed volume of tetrahedron (a, b, c, d).
fn tet_volume(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> f64 {
    (b - a).cross(&(c - a)).dot(&(d - a)) / 6.0
}

/// The cell from its vertices and its faces (vertex cycles, any
/// orientation): faces oriented outward, and the kind (Tet, Hex or
/// Polyhedron). Errors are messages about the cell.
fn cell_spec(
    nodes: &[Vec3],
    vertices: &[usize],
    mut faces: Vec<Vec<usize>>,
) -> std::result::Result<(CellSpec, Vec<bool>), String> {
    // Directed edges of the faces as given, grouped by undirected edge.
    let mut edges: Vec<((usize, usize), usize, bool)> = Vec::new();
    for (i, f) in faces.iter().enumerate() {
        let m = f.len();
        for k in 0..m {
            let (a, b) = (f[k], f[(k + 1) % m]);
            edges.push(((a.min(b), a.max(b)), i, a < b));
        }
    }
    edges.sort_unstable();
    // Neighbour faces across each edge, and whether both traverse it the
    // same way (then one of them must be reversed).
    let mut adjacent: Vec<Vec<(usize, bool)>> = vec![Vec::new(); faces.len()];
    let mut k = 0;
    while k < edges.len() {
        let mut j = k + 1;
        while j < edges.len() && edges[j].0 == edges[k].0 {
            j += 1;
        }
        let ((a, b), _, _) = edges[k];
        if j - k != 2 {
            return Err(format!(
                "its edge {}-{} belongs to {} of its faces, not 2 (the faces do not close)",
                a + 1,
                b + 1,
                j - k
            ));
        }
        let (e, g) = (edges[k], edges[k + 1]);
        if e.1 == g.1 {
            return Err(format!("a face has its edge {}-{} twice", a + 1, b + 1));
        }
        adjacent[e.1].push((g.1, e.2 == g.2));
        adjacent[g.1].push((e.1, e.2 == g.2));
        k = j;
    }
    let mut flip: Vec<Option<bool>> = vec![None; faces.len()];
    flip[0] = Some(false);
    let mut stack = vec![0];
    while let Some(i) = stack.pop() {
        let fi = flip[i].unwrap_or(false);
        for &(j, same) in &adjacent[i] {
            let want = fi ^ same;
            match flip[j] {
                None => {
                    flip[j] = Some(want);
                    stack.push(j);
                }
                Some(h) if h != want => {
                    return Err(
                        "its faces cannot be oriented consistently (not an orientable surface)"
                            .into(),
                    )
                }
                Some(_) => {}
            }
        }
    }
    if flip.iter().any(|f| f.is_none()) {
        return Err("its faces form more than one closed surface".into());
    }
    for (f, fl) in faces.iter_mut().zip(&flip) {
        if *fl == Some(true) {
            f.reverse();
        }
    }
    // Signed volume by the fans of Mesh: around the vertex average, each
    // face (not a triangle) fanned around its own vertex average.
    let x = |v: usize| nodes[v];
    let x0 = vertices.iter().map(|&v| x(v)).sum::<Vec3>() / vertices.len() as f64;
    let mut volume = 0.0;
    for f in &faces {
        let m = f.len();
        if m == 3 {
            volume += tet_volume(x0, x(f[0]), x(f[1]), x(f[2]));
        } else {
            let fc = f.iter().map(|&v| x(v)).sum::<Vec3>() / m as f64;
            for k in 0..m {
                volume += tet_volume(x0, fc, x(f[k]), x(f[(k + 1) % m]));
            }
        }
    }
    let mut diam: f64 = 0.0;
    for (i, &a) in vertices.iter().enumerate() {
        for &b in &vertices[i + 1..] {
            diam = diam.max((x(a) - x(b)).norm());
        }
    }
    if !(volume.abs() > 1e-12 * diam.powi(3)) {
        return Err(format!(
            "degenerate (vertices {}): volume {volume:e}",
            id_list(vertices)
        ));
    }
    if volume < 0.0 {
        for f in faces.iter_mut() {
            f.reverse();
        }
    }
    let reversed: Vec<bool> = flip
        .iter()
        .map(|f| (*f == Some(true)) != (volume < 0.0))
        .collect();
    if vertices.len() == 4 && faces.len() == 4 && faces.iter().all(|f| f.len() == 3) {
        // Face 0 (a, b, c) points outward, away from the fourth vertex d.
        let (a, b, c) = (faces[0][0], faces[0][1], faces[0][2]);
        let d = *vertices
            .iter()
            .find(|&&v| v != a && v != b && v != c)
            .ok_or("a tetrahedron without a fourth vertex")?;
        return Ok((CellSpec::new(CellKind::Tet, vec![a, c, b, d]), reversed));
    }
    if vertices.len() == 8 && faces.len() == 6 && faces.iter().all(|f| f.len() == 4) {
        if let Some(order) = hex_order(&faces) {
            return Ok((CellSpec::new(CellKind::Hex, order), reversed));
        }
    }
    Ok((CellSpec::polyhedron(vertices.to_vec(), faces), reversed))
}

/// The `Hex` node order of a cell with six outward quadrilaterals, if it is
/// a topological cube: nodes 0-3 the reversed face 0, each node 4-7 the
/// neighbour of node i - 4 off face 0, and the six faces of that order all
/// among the cell's faces (as cycles).
fn hex_order(faces: &[Vec<usize>]) -> Option<Vec<usize>> {
    let f0 = &faces[0];
    let mut order = vec![f0[0], f0[3], f0[2], f0[1]];
    for i in 0..4 {
        let v = order[i];
        // Neighbours of v over the faces' edges, off face 0.
        let mut up: Vec<usize> = Vec::new();
        for f in faces {
            if let Some(p) = f.iter().position(|&u| u == v) {
                for w in [f[(p + 1) % 4], f[(p + 3) % 4]] {
                    if !f0.contains(&w) && !up.contains(&w) {
                        up.push(w);
                    }
                }
            }
        }
        if up.len() != 1 || order.contains(&up[0]) {
            return None;
        }
        order.push(up[0]);
    }
    let same_cycle =
        |a: &[usize], b: &[usize]| (0..4).any(|s| (0..4).all(|k| a[(k + s) % 4] == b[k]));
    let all_found = HEX_FACES.iter().all(|lf| {
        let cyc: Vec<usize> = lf.iter().map(|&k| order[k]).collect();
        faces.iter().any(|f| same_cycle(f, &cyc))
    });
    all_found.then_some(order)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An FVCA6 text from vertices, faces (1-based vertex cycles) and cells
    /// (1-based face ids); edges, K L and cell vertices derived. With
    /// `wrap`, every id list is written one token a line.
    fn fvca6(verts: &[[f64; 3]], faces: &[Vec<usize>], cells: &[Vec<usize>], wrap: bool) -> String {
        let mut edges: Vec<(usize, usize)> = Vec::new();
        let mut face_edges = Vec::new();
        for f in faces {
            let mut ids = Vec::new();
            for k in 0..f.len() {
                let (a, b) = (f[k], f[(k + 1) % f.len()]);
                let e = (a.min(b), a.max(b));
                let i = edges.iter().position(|&x| x == e).unwrap_or_else(|| {
                    edges.push(e);
                    edges.len() - 1
                });
                ids.push(i + 1);
            }
            face_edges.push(ids);
        }
        let list = |ids: &[usize]| {
            let sep = if wrap { "\n" } else { " " };
            let body: Vec<String> = ids.iter().map(|i| i.to_string()).collect();
            format!("{}{sep}{}\n", ids.len(), body.join(sep))
        };
        let mut t = format!(
            " test\n Version\n 1\n Mesh name\ntest\n Information on the mesh\n Number of vertices\n {}\n \
             Number of control volume\n {}\n Number of faces\n {}\n Number of faces\n {}\n",
            verts.len(),
            cells.len(),
            faces.len(),
            edges.len()
        );
        t += &format!(" Vertices {}\n", verts.len());
        for v in verts {
            t += &format!("{} {} {}\n", v[0], v[1], v[2]);
        }
        t += &format!(" Volumes->faces {}\n", cells.len());
        for c in cells {
            t += &list(c);
        }
        t += &format!(" Volumes->Verticess {}\n", cells.len());
        for c in cells {
            let mut vs: Vec<usize> = c.iter().flat_map(|&f| faces[f - 1].clone()).collect();
            vs.sort_unstable();
            vs.dedup();
            t += &list(&vs);
        }
        t += &format!(" Faces->Edgess {}\n", faces.len());
        for e in &face_edges {
            t += &list(e);
        }
        t += &format!(" Faces->Vertices {}\n", faces.len());
        for f in faces {
            t += &list(f);
        }
        t += &format!(" Faces->Control volumes {}\n", faces.len());
        for f in 1..=faces.len() {
            let own: Vec<usize> = (0..cells.len())
                .filter(|&c| cells[c].contains(&f))
                .map(|c| c + 1)
                .collect();
            t += &format!("{} {}\n", own[0], own.get(1).map_or(-1, |&c| c as i64));
        }
        t += &format!(" Edges {}\n", edges.len());
        for (a, b) in &edges {
            t += &format!("{a} {b}\n");
        }
        t += " Material number 1\n";
        for c in 1..=cells.len() {
            t += &format!("{c} 7\n");
        }
        t
    }

    /// Vertices, faces and cells, as `fvca6` takes them.
    type Cells = (Vec<[f64; 3]>, Vec<Vec<usize>>, Vec<Vec<usize>>);

    /// Two unit cubes side by side, vertices numbered lexicographically
    /// (as in the Kershaw files, not in Hex order), faces in mixed
    /// orientations.
    fn two_cubes() -> Cells {
        let mut verts = Vec::new();
        for i in 0..3 {
            for j in 0..2 {
                for k in 0..2 {
                    verts.push([i as f64, j as f64, k as f64]);
                }
            }
        }
        let id = |i: usize, j: usize, k: usize| i * 4 + j * 2 + k + 1;
        let mut faces = Vec::new();
        for i in 0..3 {
            faces.push(vec![id(i, 0, 0), id(i, 0, 1), id(i, 1, 1), id(i, 1, 0)]);
        }
        for i in 0..2 {
            faces.push(vec![
                id(i, 0, 0),
                id(i + 1, 0, 0),
                id(i + 1, 0, 1),
                id(i, 0, 1),
            ]);
            faces.push(vec![
                id(i, 1, 0),
                id(i, 1, 1),
                id(i + 1, 1, 1),
                id(i + 1, 1, 0),
            ]);
            faces.push(vec![
                id(i, 0, 0),
                id(i, 1, 0),
                id(i + 1, 1, 0),
                id(i + 1, 0, 0),
            ]);
            faces.push(vec![
                id(i, 0, 1),
                id(i + 1, 0, 1),
                id(i + 1, 1, 1),
                id(i, 1, 1),
            ]);
        }
        // Cube 0: x = 0 (face 1), x = 1 (2), y, y, z, z (4-7); cube 1: 2, 3, 8-11.
        let cells = vec![vec![1, 2, 4, 5, 6, 7], vec![8, 2, 9, 3, 10, 11]];
        (verts, faces, cells)
    }

    #[test]
    fn words_and_numbers() {
        assert!(is_word("Vertices") && is_word("Volumes->faces"));
        assert!(!is_word("NaN") && !is_word("inf") && !is_word("0.5x") && !is_word("-1"));
    }

    #[test]
    fn hexahedra_recovered_from_lexicographic_vertices() {
        let (verts, faces, cells) = two_cubes();
        for wrap in [false, true] {
            let m = parse_fvca6(&fvca6(&verts, &faces, &cells, wrap), "cubes").unwrap();
            assert_eq!(m.n_cells(), 2);
            assert_eq!(m.n_faces(), 11);
            for c in 0..2 {
                assert_eq!(m.cell_kind(c), CellKind::Hex);
                assert!((m.cell_volume(c) - 1.0).abs() < 1e-15);
                assert_eq!(m.cell_region(c), 7);
            }
            assert!((m.cell_centroid(1) - Vec3::new(1.5, 0.5, 0.5)).norm() < 1e-15);
            assert_eq!(m.boundary_faces().count(), 10);
        }
    }

    #[test]
    fn polyhedron_when_the_hex_order_cannot_be_recovered() {
        // A cube whose top is split into two triangles: 7 faces.
        let verts = [
            [0., 0., 0.],
            [1., 0., 0.],
            [1., 1., 0.],
            [0., 1., 0.],
            [0., 0., 1.],
            [1., 0., 1.],
            [1., 1., 1.],
            [0., 1., 1.],
        ];
        let faces = vec![
            vec![1, 2, 3, 4],
            vec![5, 6, 7],
            vec![5, 7, 8],
            vec![1, 2, 6, 5],
            vec![2, 3, 7, 6],
            vec![3, 4, 8, 7],
            vec![4, 1, 5, 8],
        ];
        let cells = vec![vec![1, 2, 3, 4, 5, 6, 7]];
        let m = parse_fvca6(&fvca6(&verts, &faces, &cells, false), "p").unwrap();
        assert_eq!(m.cell_kind(0), CellKind::Polyhedron);
        assert!((m.cell_volume(0) - 1.0).abs() < 1e-15);
        let mut s = Vec3::zeros();
        for &(f, sign) in m.cell_faces(0) {
            s += m.face_normal(f) * (sign * m.face_area(f));
            assert!(sign > 0.0);
            let out = m.face_centroid(f) - m.cell_centroid(0);
            assert!(out.dot(&m.face_normal(f)) > 0.0);
        }
        assert!(s.norm() < 1e-15);
    }

    #[test]
    fn folded_and_open_cells_are_refused() {
        // Two tetrahedra on the same side of their shared face 1 2 3.
        let verts = [
            [0., 0., 0.],
            [1., 0., 0.],
            [0., 1., 0.],
            [0., 0., 1.],
            [0.2, 0.2, 0.5],
        ];
        let faces = vec![
            vec![1, 2, 3],
            vec![1, 2, 4],
            vec![2, 3, 4],
            vec![1, 3, 4],
            vec![1, 2, 5],
            vec![2, 3, 5],
            vec![1, 3, 5],
        ];
        let cells = vec![vec![1, 2, 3, 4], vec![1, 5, 6, 7]];
        let text = fvca6(&verts, &faces, &cells, false);
        let e = parse_fvca6(&text, "t").unwrap_err().to_string();
        assert!(e.contains("cell 2 overlaps cell 1 at their face 1"), "{e}");
        // One tetrahedron alone reads (positively ordered).
        let one = fvca6(&verts[..4], &faces[..4], &cells[..1], false);
        let m = parse_fvca6(&one, "t").unwrap();
        assert_eq!(m.cell_kind(0), CellKind::Tet);
        assert!((m.cell_volume(0) - 1.0 / 6.0).abs() < 1e-15);
        // Faces that do not close: face 4 (1 3 4) replaced by another 1 2 4.
        let mut open = faces[..4].to_vec();
        open[3] = vec![4, 2, 1];
        let e = parse_fvca6(&fvca6(&verts[..4], &open, &cells[..1], false), "t")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("cell 1: its edge 1-2 belongs to 3 of its faces"),
            "{e}"
        );

        // 2D: triangle 2 (1 2 4) on the same side of edge 1-2 as triangle 1.
        let text = "Vertices\n4\n0 0\n1 0\n0 1\n0.3 0.3\ncells\n2\n3 1 2 3\n3 1 2 4\n";
        let e = parse_typ2(text, "t").unwrap_err().to_string();
        assert!(
            e.contains("t:10: cell 2 overlaps cell 1 at their edge 1-2"),
            "{e}"
        );
    }

    #[test]
    fn headers_ignore_case_and_spacing() {
        let text = "  VERTICES \n 3\n0 0\n1 0\n0 1\n  Control   Volumes\n1\n3 3 2 1\n\n";
        let m = parse_typ2(text, "t").unwrap();
        assert_eq!(m.cell_kind(0), CellKind::Triangle);
        assert!((m.cell_volume(0) - 0.5).abs() < 1e-15);
    }
}
