//! Unstructured mesh for 2D and 3D with explicit faces (edges in 2D).
//!
//! Conventions (docs/conventions.md): every face has one fixed orientation,
//! given by its unit normal `face_normal(f)`, which points out of
//! `face_cells(f)[0]`. A cell sees face f with sign +1 if the face normal is
//! its outward normal and -1 otherwise (`cell_faces`). A face flux q_f is the
//! integral of q . n_f over the face, n_f the face normal.
//!
//! Geometry of non-planar faces (distorted hexahedra) is that of the fan of
//! triangles around the face's node average; cell volumes and centroids use the
//! same fan, so that sum_f |f| n_f (x_f - x_K)^T = |K| I holds exactly for planar
//! faces, and the discrete geometry is closed (sum_f |f| n_f = 0) always.

pub mod fvca;
pub mod generate;
pub mod gmsh;

use crate::error::{Error, Result};
use crate::parallel::split_rows;
use crate::tensor::Vec3;
use rayon::prelude::*;
use std::collections::{BTreeMap, HashMap};

/// Marker for "no cell" on the outer side of a boundary face.
pub const NO_CELL: usize = usize::MAX;

/// Kinds of cells. Node orders follow VTK/Gmsh (counter-clockwise polygons;
/// positively oriented tetrahedra; hexahedra with nodes 0-3 at the bottom
/// counter-clockwise seen from above, 4-7 above them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum CellKind {
    Triangle,
    Quad,
    Polygon,
    Tet,
    Hex,
    Polyhedron,
}

impl CellKind {
    pub fn dim(self) -> usize {
        match self {
            CellKind::Triangle | CellKind::Quad | CellKind::Polygon => 2,
            _ => 3,
        }
    }
    pub fn is_simplex(self) -> bool {
        matches!(self, CellKind::Triangle | CellKind::Tet)
    }
}

/// One cell as given to `Mesh::new`.
#[derive(Debug, Clone)]
pub struct CellSpec {
    pub kind: CellKind,
    pub nodes: Vec<usize>,
    /// Only for `Polyhedron`: faces as global node lists, each ordered so that
    /// its right-hand normal points out of the cell.
    pub faces: Vec<Vec<usize>>,
}

impl CellSpec {
    pub fn new(kind: CellKind, nodes: Vec<usize>) -> Self {
        CellSpec {
            kind,
            nodes,
            faces: Vec::new(),
        }
    }
    pub fn polyhedron(nodes: Vec<usize>, faces: Vec<Vec<usize>>) -> Self {
        CellSpec {
            kind: CellKind::Polyhedron,
            nodes,
            faces,
        }
    }
}

const TET_FACES: [[usize; 3]; 4] = [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]];
const HEX_FACES: [[usize; 4]; 6] = [
    [0, 3, 2, 1],
    [4, 5, 6, 7],
    [0, 1, 5, 4],
    [1, 2, 6, 5],
    [2, 3, 7, 6],
    [3, 0, 4, 7],
];

/// Compressed row storage of variable-length lists.
#[derive(Debug, Clone, Default)]
struct Csr<T> {
    ptr: Vec<usize>,
    data: Vec<T>,
}

impl<T> Csr<T> {
    fn row(&self, i: usize) -> &[T] {
        &self.data[self.ptr[i]..self.ptr[i + 1]]
    }
}

impl<T: Copy + Default + Send + Sync> Csr<T> {
    /// The lists `row(0), .., row(n - 1)`, copied in parallel.
    fn from_rows<'a>(n: usize, row: impl Fn(usize) -> &'a [T] + Sync) -> Self
    where
        T: 'a,
    {
        let mut ptr = Vec::with_capacity(n + 1);
        ptr.push(0);
        for r in 0..n {
            ptr.push(ptr[r] + row(r).len());
        }
        let mut data = vec![T::default(); ptr[n]];
        split_rows(&mut data, &ptr)
            .into_par_iter()
            .enumerate()
            .with_min_len(4096)
            .for_each(|(r, out)| out.copy_from_slice(row(r)));
        Csr { ptr, data }
    }
}

/// The mesh with all derived geometry.
#[derive(Debug, Clone)]
pub struct Mesh {
    dim: usize,
    nodes: Vec<Vec3>,
    cell_kind: Vec<CellKind>,
    cell_nodes: Csr<usize>,
    cell_faces: Csr<(usize, f64)>,
    face_nodes: Csr<usize>,
    face_cells: Vec<[usize; 2]>,
    face_area: Vec<f64>,
    face_normal: Vec<Vec3>,
    face_centroid: Vec<Vec3>,
    face_center: Vec<Vec3>,
    cell_volume: Vec<f64>,
    cell_centroid: Vec<Vec3>,
    cell_region: Vec<u32>,
    region_names: BTreeMap<u32, String>,
    face_tag: Vec<Option<u16>>,
    tag_names: Vec<String>,
}

/// Geometry of one face from its m ordered nodes `pt(0..m)`: (area, unit
/// normal, centroid, fan centre). No allocation: it runs once per face.
fn face_geometry(dim: usize, m: usize, pt: impl Fn(usize) -> Vec3) -> (f64, Vec3, Vec3, Vec3) {
    if dim == 2 {
        let (p0, p1) = (pt(0), pt(1));
        let d = p1 - p0;
        let len = d.norm();
        let n = if len > 0.0 {
            Vec3::new(d.y, -d.x, 0.0) / len
        } else {
            Vec3::zeros()
        };
        let mid = (p0 + p1) * 0.5;
        return (len, n, mid, mid);
    }
    let c: Vec3 = (0..m).map(&pt).sum::<Vec3>() / m as f64;
    // Fan triangles (p_i, p_i+1, c) of a polygon; a triangle is its own.
    let fan = |i: usize| {
        let (p, q) = (pt(i), pt((i + 1) % m));
        ((p - c).cross(&(q - c)) * 0.5, (p + q + c) / 3.0)
    };
    let area_vec: Vec3 = if m == 3 {
        (pt(1) - pt(0)).cross(&(pt(2) - pt(0))) * 0.5
    } else {
        (0..m).map(|i| fan(i).0).sum()
    };
    let area = area_vec.norm();
    let n = if area > 0.0 {
        area_vec / area
    } else {
        Vec3::zeros()
    };
    let (wsum, cen) = if m == 3 {
        (area_vec.dot(&n), c * area_vec.dot(&n))
    } else {
        (0..m).fold((0.0, Vec3::zeros()), |(ws, ce), i| {
            let (a, x) = fan(i);
            let w = a.dot(&n);
            (ws + w, ce + x * w)
        })
    };
    let centroid = if wsum.abs() > 0.0 { cen / wsum } else { c };
    (area, n, centroid, c)
}

/// How `Mesh::with_numbers` names nodes and cells in its errors: by their
/// numbers in the input (a file's node and element tags) instead of their
/// 0-based indices.
#[derive(Debug, Clone, Default)]
pub struct InputNumbers {
    /// Per node, its number in the input ("node 9"); `None`: the index.
    pub nodes: Option<Vec<u64>>,
    /// Per cell, its element number in the input ("element 17"); `None`:
    /// "cell" and the index.
    pub cells: Option<Vec<u64>>,
}

impl InputNumbers {
    /// "node N" for node index `i`.
    pub fn node(&self, i: usize) -> String {
        match &self.nodes {
            Some(t) if i < t.len() => format!("node {}", t[i]),
            _ => format!("node {i}"),
        }
    }
    /// The numbers of a list of nodes, "[9, 10, 12]".
    pub fn node_list(&self, ids: &[usize]) -> String {
        let numbers: Vec<String> = ids
            .iter()
            .map(|&i| match &self.nodes {
                Some(t) if i < t.len() => t[i].to_string(),
                _ => i.to_string(),
            })
            .collect();
        format!("[{}]", numbers.join(", "))
    }
    /// "element N" (or "cell c") for cell index `c`.
    pub fn cell(&self, c: usize) -> String {
        match &self.cells {
            Some(t) if c < t.len() => format!("element {}", t[c]),
            _ => format!("cell {c}"),
        }
    }
}

impl Mesh {
    /// Builds a mesh from nodes and cells, derives faces and geometry, and
    /// validates it. Errors name the offending node, cell or face.
    pub fn new(dim: usize, nodes: Vec<Vec3>, cells: Vec<CellSpec>) -> Result<Mesh> {
        Self::with_numbers(dim, nodes, cells, &InputNumbers::default())
    }

    /// `new`, with errors naming nodes and cells by `numbers` (the tags of
    /// the file they came from).
    pub fn with_numbers(
        dim: usize,
        nodes: Vec<Vec3>,
        cells: Vec<CellSpec>,
        numbers: &InputNumbers,
    ) -> Result<Mesh> {
        if dim != 2 && dim != 3 {
            return Err(Error::mesh(format!("dimension {dim} is not 2 or 3")));
        }
        if cells.is_empty() {
            return Err(Error::mesh("mesh has no cells"));
        }
        for (i, p) in nodes.iter().enumerate() {
            if p.iter().any(|x| !x.is_finite()) {
                return Err(Error::mesh(format!(
                    "{} has non-finite coordinates ({}, {}, {})",
                    numbers.node(i),
                    p.x,
                    p.y,
                    p.z
                )));
            }
            if dim == 2 && p.z != 0.0 {
                return Err(Error::mesh(format!(
                    "{} has z = {} in a 2D mesh (inconsistent dimension)",
                    numbers.node(i),
                    p.z
                )));
            }
        }
        check_duplicate_nodes(&nodes, numbers)?;

        // Per-cell checks in parallel; the error of the lowest cell is reported.
        if let Some(Err(e)) = cells
            .par_iter()
            .enumerate()
            .map(|(c, spec)| check_cell(dim, c, spec, nodes.len(), numbers))
            .find_first(|r| r.is_err())
        {
            return Err(e);
        }
        let mut used = vec![false; nodes.len()];
        for spec in &cells {
            for &n in &spec.nodes {
                used[n] = true;
            }
        }
        if let Some(n) = used.iter().position(|u| !u) {
            return Err(Error::mesh(format!(
                "{} is not used by any cell",
                numbers.node(n)
            )));
        }

        // Local faces ("slots") of all cells in order, with their nodes as the
        // cell orients them and sorted (the key that matches the two sides):
        // counted per cell, then filled per cell in parallel.
        let counts: Vec<(usize, usize)> = cells
            .par_iter()
            .with_min_len(1024)
            .map(|spec| {
                let (mut slots, mut entries) = (0, 0);
                for_each_local_face(spec, |lf| {
                    slots += 1;
                    entries += lf.len();
                });
                (slots, entries)
            })
            .collect();
        let mut cell_slots = Vec::with_capacity(cells.len() + 1);
        let mut cell_entries = Vec::with_capacity(cells.len() + 1);
        cell_slots.push(0);
        cell_entries.push(0);
        for &(k, m) in &counts {
            cell_slots.push(cell_slots.last().unwrap() + k);
            cell_entries.push(cell_entries.last().unwrap() + m);
        }
        drop(counts);
        let n_slots = *cell_slots.last().unwrap();
        let n_entries = *cell_entries.last().unwrap();
        let mut slot_nodes = vec![0usize; n_entries];
        // Matching keys as 32-bit node ids (half the bytes to sort and compare).
        if nodes.len() > u32::MAX as usize {
            return Err(Error::mesh(format!(
                "{} nodes exceed the {}-node limit of the face matching",
                nodes.len(),
                u32::MAX
            )));
        }
        let mut sorted = vec![0u32; n_entries];
        let mut slot_end = vec![0usize; n_slots];
        let mut slot_cell = vec![0usize; n_slots];
        split_rows(&mut slot_nodes, &cell_entries)
            .into_par_iter()
            .zip(split_rows(&mut sorted, &cell_entries))
            .zip(split_rows(&mut slot_end, &cell_slots))
            .zip(split_rows(&mut slot_cell, &cell_slots))
            .enumerate()
            .with_min_len(1024)
            .for_each(|(c, (((oriented, sorted), end), owner))| {
                let (mut at, mut k) = (0, 0);
                for_each_local_face(&cells[c], |lf| {
                    let range = at..at + lf.len();
                    oriented[range.clone()].copy_from_slice(lf);
                    for (key, &n) in sorted[range.clone()].iter_mut().zip(lf) {
                        *key = n as u32;
                    }
                    sorted[range].sort_unstable();
                    at += lf.len();
                    end[k] = cell_entries[c] + at;
                    owner[k] = c;
                    k += 1;
                });
            });
        let mut slot_ptr = Vec::with_capacity(n_slots + 1);
        slot_ptr.push(0);
        slot_ptr.extend(slot_end);
        let key = |k: usize| &sorted[slot_ptr[k]..slot_ptr[k + 1]];
        let oriented = |k: usize| &slot_nodes[slot_ptr[k]..slot_ptr[k + 1]];
        // Slots ordered by (key, slot): a counting sort on the key's smallest
        // node, then each bucket (the few faces around one node) sorted alone,
        // which gives the order of a full sort in linear time.
        let mut bucket = vec![0usize; nodes.len() + 1];
        for k in 0..n_slots {
            bucket[key(k)[0] as usize + 1] += 1;
        }
        for n in 0..nodes.len() {
            bucket[n + 1] += bucket[n];
        }
        let mut order = vec![0usize; n_slots];
        let mut next = bucket.clone();
        for k in 0..n_slots {
            let b = &mut next[key(k)[0] as usize];
            order[*b] = k;
            *b += 1;
        }
        // Equal keys are the sides of one face (found bucket by bucket, in
        // parallel; the lower slot comes first); `mate` is aligned with
        // `order`: the other side's slot.
        const NONE: usize = usize::MAX;
        let mut mate = vec![NONE; n_slots];
        let bad = split_rows(&mut order, &bucket)
            .into_par_iter()
            .zip(split_rows(&mut mate, &bucket))
            .with_min_len(1024)
            .map(|(b, m)| {
                b.sort_unstable_by(|&x, &y| key(x).cmp(key(y)).then(x.cmp(&y)));
                let mut i = 0;
                while i < b.len() {
                    let mut j = i + 1;
                    while j < b.len() && key(b[j]) == key(b[i]) {
                        j += 1;
                    }
                    let lf = oriented(b[i]);
                    match j - i {
                        1 => {}
                        2 if slot_cell[b[i]] == slot_cell[b[i + 1]] => {
                            return Err(Error::mesh(format!(
                                "{} has the face with nodes {} twice",
                                numbers.cell(slot_cell[b[i]]),
                                numbers.node_list(lf)
                            )));
                        }
                        2 => {
                            m[i] = b[i + 1];
                            m[i + 1] = b[i];
                        }
                        _ => {
                            return Err(Error::mesh(format!(
                                "the face with nodes {} is shared by {}, {} and {}: non-manifold",
                                numbers.node_list(lf),
                                numbers.cell(slot_cell[b[i]]),
                                numbers.cell(slot_cell[b[i + 1]]),
                                numbers.cell(slot_cell[b[i + 2]])
                            )));
                        }
                    }
                    i = j;
                }
                Ok(())
            })
            .find_first(|r| r.is_err());
        if let Some(Err(e)) = bad {
            return Err(e);
        }
        let mut partner = vec![NONE; n_slots];
        for (&k, &m) in order.iter().zip(&mate) {
            partner[k] = m;
        }
        drop((order, mate));
        // Faces are numbered in order of first appearance (cell by cell); the
        // first side sees the face with sign +1. A face's number is the count
        // of first sides before it (a prefix sum), so the tables fill in parallel.
        let is_first = |k: usize| partner[k] == NONE || partner[k] > k;
        let mut first_slot = Vec::with_capacity(n_slots / 2 + 1);
        let mut number = vec![NONE; n_slots];
        for (k, number) in number.iter_mut().enumerate() {
            if is_first(k) {
                *number = first_slot.len();
                first_slot.push(k);
            }
        }
        let face_of_slot: Vec<(usize, f64)> = (0..n_slots)
            .into_par_iter()
            .with_min_len(4096)
            .map(|k| {
                if is_first(k) {
                    (number[k], 1.0)
                } else {
                    (number[partner[k]], -1.0)
                }
            })
            .collect();
        drop(number);
        let face_cells: Vec<[usize; 2]> = first_slot
            .par_iter()
            .with_min_len(4096)
            .map(|&k| {
                let p = partner[k];
                [slot_cell[k], if p == NONE { NO_CELL } else { slot_cell[p] }]
            })
            .collect();
        let face_nodes = Csr::from_rows(first_slot.len(), |f| oriented(first_slot[f]));
        let cell_nodes = Csr::from_rows(cells.len(), |c| &cells[c].nodes[..]);
        let cell_faces = Csr {
            ptr: cell_slots,
            data: face_of_slot,
        };
        let cell_kind: Vec<CellKind> = cells.iter().map(|spec| spec.kind).collect();

        let nf = face_cells.len();
        // Written in place, one pass (an intermediate table of tuples had
        // cost another 104 bytes per face, written and read once).
        let mut face_area = vec![0.0; nf];
        let mut face_normal = vec![Vec3::zeros(); nf];
        let mut face_centroid = vec![Vec3::zeros(); nf];
        let mut face_center = vec![Vec3::zeros(); nf];
        face_area
            .par_iter_mut()
            .zip(face_normal.par_iter_mut())
            .zip(face_centroid.par_iter_mut())
            .zip(face_center.par_iter_mut())
            .enumerate()
            .with_min_len(4096)
            .for_each(|(f, (((area, normal), centroid), center))| {
                let fnodes = face_nodes.row(f);
                (*area, *normal, *centroid, *center) =
                    face_geometry(dim, fnodes.len(), |i| nodes[fnodes[i]]);
            });
        let flat = (0..nf)
            .into_par_iter()
            .with_min_len(4096)
            .find_first(|&f| !(face_area[f] > 0.0 && face_area[f].is_finite()));
        if let Some(f) = flat {
            return Err(Error::mesh(format!(
                "face {f} (nodes {}, of {}) has zero measure",
                numbers.node_list(face_nodes.row(f)),
                numbers.cell(face_cells[f][0])
            )));
        }

        let mut mesh = Mesh {
            dim,
            nodes,
            cell_kind,
            cell_nodes,
            cell_faces,
            face_nodes,
            face_cells,
            face_area,
            face_normal,
            face_centroid,
            face_center,
            cell_volume: Vec::new(),
            cell_centroid: Vec::new(),
            cell_region: vec![0; cells.len()],
            region_names: BTreeMap::new(),
            face_tag: vec![None; nf],
            tag_names: Vec::new(),
        };
        mesh.compute_cell_geometry(numbers)?;
        Ok(mesh)
    }

    fn compute_cell_geometry(&mut self, numbers: &InputNumbers) -> Result<()> {
        let nc = self.n_cells();
        let dim = self.dim as i32;
        // One pass: volumes and centroids written in place, the lowest cell
        // too small for its diameter reported.
        let mut volume = vec![0.0; nc];
        let mut centroid = vec![Vec3::zeros(); nc];
        let bad = volume
            .par_iter_mut()
            .zip(centroid.par_iter_mut())
            .enumerate()
            .with_min_len(1024)
            .filter_map(|(c, (v, x))| {
                (*v, *x) = self.cell_volume_centroid(c);
                let flat = !(*v > 1e-12 * self.cell_diameter(c).powi(dim));
                flat.then_some(c)
            })
            .min();
        if let Some(c) = bad {
            let v = volume[c];
            let what = if v < 0.0 {
                "negative volume (inverted cell or wrong node order)"
            } else {
                "zero volume (degenerate cell)"
            };
            return Err(Error::mesh(format!(
                "{} ({:?}, nodes {}) has {what}: {v:e}",
                numbers.cell(c),
                self.cell_kind[c],
                numbers.node_list(self.cell_nodes.row(c))
            )));
        }
        self.cell_volume = volume;
        self.cell_centroid = centroid;
        Ok(())
    }

    /// Simplices whose union is the cell (2D: triangles; 3D: tetrahedra), built
    /// from the same face fans as the face geometry. Each is given by its
    /// vertices; orientation follows the cell's (positive for a valid cell).
    pub fn cell_simplices(&self, c: usize) -> Vec<[Vec3; 4]> {
        let mut out = Vec::new();
        self.for_each_cell_simplex(c, |s| out.push(*s));
        out
    }

    /// `cell_simplices` without allocating: calls `f` on each simplex in order.
    pub fn for_each_cell_simplex(&self, c: usize, mut f: impl FnMut(&[Vec3; 4])) {
        let nodes = self.cell_nodes.row(c);
        let x = |i: usize| self.nodes[nodes[i]];
        match (self.dim, self.cell_kind[c]) {
            (2, CellKind::Triangle) => return f(&[x(0), x(1), x(2), Vec3::zeros()]),
            (3, CellKind::Tet) => return f(&[x(0), x(1), x(2), x(3)]),
            _ => {}
        }
        let x0: Vec3 = nodes.iter().map(|&n| self.nodes[n]).sum::<Vec3>() / nodes.len() as f64;
        if self.dim == 2 {
            for i in 0..nodes.len() {
                f(&[x0, x(i), x((i + 1) % nodes.len()), Vec3::zeros()]);
            }
            return;
        }
        for &(fid, s) in self.cell_faces.row(c) {
            let fnodes = self.face_nodes.row(fid);
            let m = fnodes.len();
            // Reversed node order on faces whose normal points into the cell.
            let p = |i: usize| {
                let k = if s < 0.0 { m - 1 - i } else { i };
                self.nodes[fnodes[k]]
            };
            if m == 3 {
                f(&[x0, p(0), p(1), p(2)]);
            } else {
                let fc = self.face_center[fid];
                for i in 0..m {
                    f(&[x0, fc, p(i), p((i + 1) % m)]);
                }
            }
        }
    }

    fn cell_volume_centroid(&self, c: usize) -> (f64, Vec3) {
        let mut vol = 0.0;
        let mut mom = Vec3::zeros();
        self.for_each_cell_simplex(c, |s| {
            let v = simplex_signed_volume(self.dim, s);
            vol += v;
            let cen = if self.dim == 2 {
                (s[0] + s[1] + s[2]) / 3.0
            } else {
                (s[0] + s[1] + s[2] + s[3]) / 4.0
            };
            mom += cen * v;
        });
        let cen = if vol != 0.0 { mom / vol } else { Vec3::zeros() };
        (vol, cen)
    }

    /// Largest distance between two nodes of the cell.
    pub fn cell_diameter(&self, c: usize) -> f64 {
        let nodes = self.cell_nodes.row(c);
        let mut h: f64 = 0.0;
        for (i, &a) in nodes.iter().enumerate() {
            for &b in &nodes[i + 1..] {
                h = h.max((self.nodes[a] - self.nodes[b]).norm());
            }
        }
        h
    }

    pub fn dim(&self) -> usize {
        self.dim
    }
    pub fn n_nodes(&self) -> usize {
        self.nodes.len()
    }
    pub fn n_cells(&self) -> usize {
        self.cell_kind.len()
    }
    pub fn n_faces(&self) -> usize {
        self.face_cells.len()
    }
    pub fn nodes(&self) -> &[Vec3] {
        &self.nodes
    }
    pub fn cell_kind(&self, c: usize) -> CellKind {
        self.cell_kind[c]
    }
    pub fn cell_nodes(&self, c: usize) -> &[usize] {
        self.cell_nodes.row(c)
    }
    /// (face id, sign) pairs of a cell; sign = +1 where the face normal points out of the cell.
    pub fn cell_faces(&self, c: usize) -> &[(usize, f64)] {
        self.cell_faces.row(c)
    }
    pub fn face_nodes(&self, f: usize) -> &[usize] {
        self.face_nodes.row(f)
    }
    /// [inner cell, outer cell]; the outer is `NO_CELL` on the boundary.
    pub fn face_cells(&self, f: usize) -> [usize; 2] {
        self.face_cells[f]
    }
    pub fn is_boundary_face(&self, f: usize) -> bool {
        self.face_cells[f][1] == NO_CELL
    }
    pub fn boundary_faces(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.n_faces()).filter(|&f| self.is_boundary_face(f))
    }
    pub fn face_area(&self, f: usize) -> f64 {
        self.face_area[f]
    }
    pub fn face_normal(&self, f: usize) -> Vec3 {
        self.face_normal[f]
    }
    pub fn face_centroid(&self, f: usize) -> Vec3 {
        self.face_centroid[f]
    }
    /// Face fan triangles (3D) or the segment (2D) as vertex triples, oriented with the face normal.
    pub fn face_simplices(&self, f: usize) -> Vec<[Vec3; 3]> {
        let mut out = Vec::new();
        self.for_each_face_simplex(f, |t| out.push(*t));
        out
    }
    /// `face_simplices` without allocating.
    pub fn for_each_face_simplex(&self, f: usize, mut g: impl FnMut(&[Vec3; 3])) {
        let nodes = self.face_nodes(f);
        let p = |i: usize| self.nodes[nodes[i]];
        if self.dim == 2 {
            return g(&[p(0), p(1), Vec3::zeros()]);
        }
        if nodes.len() == 3 {
            return g(&[p(0), p(1), p(2)]);
        }
        let c = self.face_center[f];
        for i in 0..nodes.len() {
            g(&[c, p(i), p((i + 1) % nodes.len())]);
        }
    }
    pub fn cell_volume(&self, c: usize) -> f64 {
        self.cell_volume[c]
    }
    pub fn cell_centroid(&self, c: usize) -> Vec3 {
        self.cell_centroid[c]
    }
    pub fn cell_region(&self, c: usize) -> u32 {
        self.cell_region[c]
    }
    pub fn cell_regions(&self) -> &[u32] {
        &self.cell_region
    }
    /// (region number, name) of every named region, by number.
    pub fn region_names(&self) -> impl Iterator<Item = (u32, &str)> + '_ {
        self.region_names.iter().map(|(&r, n)| (r, n.as_str()))
    }
    pub fn region_name(&self, r: u32) -> Option<&str> {
        self.region_names.get(&r).map(|s| s.as_str())
    }
    /// Region id by name (Gmsh physical name) or by its number written as text.
    pub fn region_by_name(&self, name: &str) -> Option<u32> {
        self.region_names
            .iter()
            .find(|(_, n)| n.as_str() == name)
            .map(|(r, _)| *r)
            .or_else(|| name.parse().ok())
    }
    pub fn set_cell_regions(
        &mut self,
        regions: Vec<u32>,
        names: BTreeMap<u32, String>,
    ) -> Result<()> {
        if regions.len() != self.n_cells() {
            return Err(Error::mesh(format!(
                "{} region ids for {} cells",
                regions.len(),
                self.n_cells()
            )));
        }
        self.cell_region = regions;
        self.region_names = names;
        Ok(())
    }
    /// Smallest and largest corner of the node bounding box.
    pub fn bounding_box(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for p in &self.nodes {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        (lo, hi)
    }

    fn tag_id(&mut self, name: &str) -> Result<u16> {
        if let Some(i) = self.tag_names.iter().position(|n| n == name) {
            return Ok(i as u16);
        }
        if self.tag_names.len() >= u16::MAX as usize {
            return Err(Error::mesh("too many boundary tags"));
        }
        self.tag_names.push(name.to_string());
        Ok((self.tag_names.len() - 1) as u16)
    }
    /// Tags every boundary face whose centroid satisfies `pred`; returns how many.
    pub fn tag_boundary_where(
        &mut self,
        name: &str,
        pred: impl Fn(&Vec3) -> bool + Sync,
    ) -> Result<usize> {
        let id = self.tag_id(name)?;
        let (cells, centroid) = (&self.face_cells, &self.face_centroid);
        let count = self
            .face_tag
            .par_iter_mut()
            .enumerate()
            .with_min_len(4096)
            .filter(|(f, _)| cells[*f][1] == NO_CELL && pred(&centroid[*f]))
            .map(|(_, tag)| *tag = Some(id))
            .count();
        Ok(count)
    }
    /// Tags the faces given by node lists (e.g. Gmsh boundary elements). A node
    /// list that matches no face is an error naming it (a dangling face).
    pub fn tag_faces_by_nodes(&mut self, name: &str, faces: &[(usize, Vec<usize>)]) -> Result<()> {
        self.tag_faces_by_nodes_numbered(name, faces, &InputNumbers::default())
    }

    /// `tag_faces_by_nodes`, with errors naming the nodes by `numbers`.
    pub fn tag_faces_by_nodes_numbered(
        &mut self,
        name: &str,
        faces: &[(usize, Vec<usize>)],
        numbers: &InputNumbers,
    ) -> Result<()> {
        let mut index: HashMap<Vec<usize>, usize> = HashMap::new();
        for f in 0..self.n_faces() {
            let mut k = self.face_nodes(f).to_vec();
            k.sort_unstable();
            index.insert(k, f);
        }
        let id = self.tag_id(name)?;
        for (elem, nodes) in faces {
            let mut k = nodes.clone();
            k.sort_unstable();
            match index.get(&k) {
                Some(&f) => self.face_tag[f] = Some(id),
                None => {
                    return Err(Error::mesh(format!(
                        "boundary element {elem} of group '{name}' (nodes {}) is not a face of any cell (dangling face)",
                        numbers.node_list(nodes)
                    )))
                }
            }
        }
        Ok(())
    }
    /// The tag name of a face, if any.
    pub fn face_tag(&self, f: usize) -> Option<&str> {
        self.face_tag[f].map(|t| self.tag_names[t as usize].as_str())
    }
    pub fn tag_names(&self) -> &[String] {
        &self.tag_names
    }
    /// Faces carrying the tag `name`.
    pub fn faces_with_tag(&self, name: &str) -> Vec<usize> {
        match self.tag_names.iter().position(|n| n == name) {
            Some(id) => (0..self.n_faces())
                .filter(|&f| self.face_tag[f] == Some(id as u16))
                .collect(),
            None => Vec::new(),
        }
    }

    /// Applies a map to all nodes and recomputes the geometry (used by the
    /// generators and the rotation property tests). Fails if a cell inverts.
    pub fn map_nodes(&self, map: impl Fn(&Vec3) -> Vec3) -> Result<Mesh> {
        let mut m = self.clone();
        for p in m.nodes.iter_mut() {
            *p = map(p);
        }
        for f in 0..m.n_faces() {
            let fnodes = m.face_nodes.row(f);
            let (a, n, x, c) = face_geometry(m.dim, fnodes.len(), |i| m.nodes[fnodes[i]]);
            if a <= 0.0 {
                return Err(Error::mesh(format!(
                    "face {f} collapses under the node map"
                )));
            }
            m.face_area[f] = a;
            m.face_normal[f] = n;
            m.face_centroid[f] = x;
            m.face_center[f] = c;
        }
        m.compute_cell_geometry(&InputNumbers::default())?;
        Ok(m)
    }

    /// Cell diameter over the d-th root of the volume (1-10 for good cells;
    /// slivers reach 1e3 and more).
    pub fn cell_aspect_ratio(&self, c: usize) -> f64 {
        self.cell_diameter(c) / self.cell_volume[c].powf(1.0 / self.dim as f64)
    }

    /// The cell with the largest aspect ratio, and that ratio.
    pub fn max_aspect_ratio(&self) -> (usize, f64) {
        let mut worst = (0, 0.0);
        for c in 0..self.n_cells() {
            let r = self.cell_aspect_ratio(c);
            if r > worst.1 {
                worst = (c, r);
            }
        }
        worst
    }
}

/// Signed volume of a simplex (2D: area of s[0..3]; 3D: volume of s[0..4]).
pub fn simplex_signed_volume(dim: usize, s: &[Vec3; 4]) -> f64 {
    if dim == 2 {
        let a = s[1] - s[0];
        let b = s[2] - s[0];
        0.5 * (a.x * b.y - a.y * b.x)
    } else {
        (s[1] - s[0]).cross(&(s[2] - s[0])).dot(&(s[3] - s[0])) / 6.0
    }
}

/// Calls `f` with the global nodes of each face of the cell, in local order,
/// oriented outward (right-hand rule; edges in 2D).
fn for_each_local_face(spec: &CellSpec, mut f: impl FnMut(&[usize])) {
    let n = &spec.nodes;
    match spec.kind {
        CellKind::Triangle | CellKind::Quad | CellKind::Polygon => {
            for i in 0..n.len() {
                f(&[n[i], n[(i + 1) % n.len()]]);
            }
        }
        CellKind::Tet => {
            for lf in &TET_FACES {
                f(&[n[lf[0]], n[lf[1]], n[lf[2]]]);
            }
        }
        CellKind::Hex => {
            for lf in &HEX_FACES {
                f(&[n[lf[0]], n[lf[1]], n[lf[2]], n[lf[3]]]);
            }
        }
        CellKind::Polyhedron => {
            for lf in &spec.faces {
                f(lf);
            }
        }
    }
}

/// Checks one cell's kind, node count and node references.
fn check_cell(
    dim: usize,
    c: usize,
    spec: &CellSpec,
    n_nodes: usize,
    numbers: &InputNumbers,
) -> Result<()> {
    let cell = numbers.cell(c);
    if spec.kind.dim() != dim {
        return Err(Error::mesh(format!(
            "{cell} is a {:?} in a {dim}D mesh (inconsistent dimension)",
            spec.kind
        )));
    }
    let expected = match spec.kind {
        CellKind::Triangle => Some(3),
        CellKind::Quad | CellKind::Tet => Some(4),
        CellKind::Hex => Some(8),
        _ => None,
    };
    if let Some(n) = expected {
        if spec.nodes.len() != n {
            return Err(Error::mesh(format!(
                "{cell} ({:?}) has {} nodes, expected {n}",
                spec.kind,
                spec.nodes.len()
            )));
        }
    }
    if spec.nodes.len() < dim + 1 {
        return Err(Error::mesh(format!(
            "{cell} has only {} nodes",
            spec.nodes.len()
        )));
    }
    if let Some(&n) = spec.nodes.iter().find(|&&n| n >= n_nodes) {
        return Err(Error::mesh(format!(
            "{cell} references node {n}, but there are {n_nodes} nodes"
        )));
    }
    let mut sorted = spec.nodes.clone();
    sorted.sort_unstable();
    if sorted.windows(2).any(|w| w[0] == w[1]) {
        return Err(Error::mesh(format!(
            "{cell} lists a node twice: {}",
            numbers.node_list(&spec.nodes)
        )));
    }
    if spec.kind == CellKind::Polyhedron {
        if spec.faces.len() < 4 {
            return Err(Error::mesh(format!(
                "polyhedron {cell} has fewer than 4 faces"
            )));
        }
        for f in &spec.faces {
            if f.len() < 3 || f.iter().any(|n| !spec.nodes.contains(n)) {
                return Err(Error::mesh(format!(
                    "polyhedron {cell} has a face {} with < 3 nodes or nodes not in the cell",
                    numbers.node_list(f)
                )));
            }
        }
    }
    Ok(())
}

/// Rejects nodes closer than 1e-12 of the bounding-box diagonal to each other;
/// of several such pairs, the one with the lowest later node is reported.
fn check_duplicate_nodes(nodes: &[Vec3], numbers: &InputNumbers) -> Result<()> {
    if nodes.len() < 2 {
        return Ok(());
    }
    let (lo, hi) = nodes
        .par_iter()
        .fold(
            || (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.inf(p), hi.sup(p)),
        )
        .reduce(
            || (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)),
            |(l1, h1), (l2, h2)| (l1.inf(&l2), h1.sup(&h2)),
        );
    let tol = 1e-12 * (hi - lo).norm().max(f64::MIN_POSITIVE);
    // Bins of 64 tol, nodes sorted by bin (in parallel): a node within tol of
    // p lies in p's bin or, where p is within tol of a bin wall, across that
    // wall, which is true of few nodes; bins are still far smaller than any
    // mesh spacing, so a bin rarely holds two nodes.
    let size = 64.0 * tol;
    let bin_of = |p: &Vec3| {
        let q = (p - lo) / size;
        [q.x.floor() as i64, q.y.floor() as i64, q.z.floor() as i64]
    };
    let mut sorted: Vec<([i64; 3], usize)> = nodes
        .par_iter()
        .enumerate()
        .map(|(i, p)| (bin_of(p), i))
        .collect();
    sorted.par_sort_unstable();
    let in_bin = |b: [i64; 3]| {
        let start = sorted.partition_point(|e| e.0 < b);
        sorted[start..]
            .iter()
            .take_while(move |e| e.0 == b)
            .map(|e| e.1)
    };
    // In sorted order, a node's own bin is the run around it; only the few
    // nodes near a wall search for a neighbouring bin.
    let clash = (0..sorted.len())
        .into_par_iter()
        .with_min_len(4096)
        .filter_map(|s| {
            let (b, i) = sorted[s];
            let p = &nodes[i];
            let (mut lo_run, mut hi_run) = (s, s + 1);
            while lo_run > 0 && sorted[lo_run - 1].0 == b {
                lo_run -= 1;
            }
            while hi_run < sorted.len() && sorted[hi_run].0 == b {
                hi_run += 1;
            }
            // Per axis: the neighbouring bin on the side of a wall within tol.
            let mut steps = [[0i64; 2]; 3];
            for (a, step) in steps.iter_mut().enumerate() {
                let lower = lo[a] + b[a] as f64 * size;
                if p[a] - lower <= tol {
                    step[1] = -1;
                } else if lower + size - p[a] <= tol {
                    step[1] = 1;
                }
            }
            let near = |a: usize| &steps[a][..1 + (steps[a][1] != 0) as usize];
            let mut first: Option<usize> = None;
            let mut consider = |j: usize| {
                if j < i && (nodes[j] - p).norm() <= tol {
                    first = Some(first.map_or(j, |f| f.min(j)));
                }
            };
            for dx in near(0) {
                for dy in near(1) {
                    for dz in near(2) {
                        if (dx, dy, dz) == (&0, &0, &0) {
                            sorted[lo_run..hi_run].iter().for_each(|e| consider(e.1));
                        } else {
                            in_bin([b[0] + dx, b[1] + dy, b[2] + dz]).for_each(&mut consider);
                        }
                    }
                }
            }
            first.map(|j| (i, j))
        })
        .min();
    match clash {
        Some((i, j)) => {
            let p = nodes[i];
            Err(Error::mesh(format!(
                "{} and {} coincide at ({}, {}, {}) (duplicate nodes)",
                numbers.node(j),
                numbers.node(i),
                p.x,
                p.y,
                p.z
            )))
        }
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_square() -> (Vec<Vec3>, Vec<CellSpec>) {
        let nodes = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        (nodes, vec![CellSpec::new(CellKind::Quad, vec![0, 1, 2, 3])])
    }

    #[test]
    fn quad_geometry_and_orientation() {
        let (nodes, cells) = unit_square();
        let m = Mesh::new(2, nodes, cells).unwrap();
        assert_eq!(m.n_faces(), 4);
        assert!((m.cell_volume(0) - 1.0).abs() < 1e-15);
        assert!((m.cell_centroid(0) - Vec3::new(0.5, 0.5, 0.0)).norm() < 1e-15);
        // Outward normals sum (times area) to zero and point away from the centroid.
        let mut s = Vec3::zeros();
        for &(f, sign) in m.cell_faces(0) {
            let n = m.face_normal(f) * sign;
            assert!(n.dot(&(m.face_centroid(f) - m.cell_centroid(0))) > 0.0);
            s += n * m.face_area(f);
        }
        assert!(s.norm() < 1e-15);
    }

    /// The binned search finds exactly the pairs a brute-force search finds,
    /// including pairs on both sides of a bin wall, in every axis.
    #[test]
    fn duplicate_search_matches_brute_force_across_bin_walls() {
        let diag = 3f64.sqrt();
        let tol = 1e-12 * diag;
        let wall = 64.0 * tol * 1000.0; // a bin wall (bins of 64 tol from 0)
        for axis in 0..3 {
            for (offset, gap, swap) in [
                (0.3, 0.5, false),
                (0.3, 0.5, true),
                (-0.2, 0.9, false),
                (0.1, 0.9, true),
                (0.1, 1.5, false),
                (0.6, 0.99, true),
            ] {
                let mut nodes = vec![Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0)];
                let mut p = Vec3::new(0.25, 0.5, 0.75);
                p[axis] = wall + offset * tol;
                let mut q = p;
                q[axis] -= gap * tol;
                nodes.push(Vec3::new(0.9, 0.1, 0.4));
                if swap {
                    (p, q) = (q, p);
                }
                nodes.push(p);
                nodes.push(q);
                let brute = (0..nodes.len())
                    .flat_map(|i| (0..i).map(move |j| (i, j)))
                    .find(|&(i, j)| (nodes[i] - nodes[j]).norm() <= tol);
                let found = check_duplicate_nodes(&nodes, &InputNumbers::default())
                    .err()
                    .map(|e| e.to_string());
                match brute {
                    Some((i, j)) => {
                        let e = found.expect("pair within tol not found");
                        assert!(
                            e.contains(&format!("node {j} and node {i} coincide")),
                            "{e}"
                        );
                    }
                    None => assert!(found.is_none(), "{found:?}"),
                }
                assert_eq!(brute.is_some(), gap <= 1.0, "axis {axis} gap {gap}");
            }
        }
    }

    #[test]
    fn rejects_degenerate_input_naming_the_item() {
        let (mut nodes, cells) = unit_square();
        nodes.push(Vec3::new(5.0, 5.0, 0.0));
        let e = Mesh::new(2, nodes, cells).unwrap_err().to_string();
        assert!(e.contains("node 4 is not used"), "{e}");

        let (nodes, _) = unit_square();
        let cw = vec![CellSpec::new(CellKind::Quad, vec![0, 3, 2, 1])];
        let e = Mesh::new(2, nodes, cw).unwrap_err().to_string();
        assert!(e.contains("cell 0") && e.contains("negative volume"), "{e}");

        let (mut nodes, cells) = unit_square();
        nodes[2] = Vec3::new(1.0, 0.0, 0.0);
        let e = Mesh::new(2, nodes, cells).unwrap_err().to_string();
        assert!(e.contains("duplicate nodes"), "{e}");

        let (mut nodes, cells) = unit_square();
        nodes[1].z = 0.5;
        let e = Mesh::new(2, nodes, cells).unwrap_err().to_string();
        assert!(
            e.contains("node 1") && e.contains("inconsistent dimension"),
            "{e}"
        );

        // Three triangles on one edge: non-manifold.
        let nodes = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.5, 1.0, 0.0),
            Vec3::new(0.5, -1.0, 0.0),
            Vec3::new(0.5, 2.0, 0.0),
        ];
        let cells = vec![
            CellSpec::new(CellKind::Triangle, vec![0, 1, 2]),
            CellSpec::new(CellKind::Triangle, vec![1, 0, 3]),
            CellSpec::new(CellKind::Triangle, vec![0, 1, 4]),
        ];
        let e = Mesh::new(2, nodes, cells).unwrap_err().to_string();
        assert!(e.contains("non-manifold"), "{e}");
    }
}
