//! Gmsh MSH 4.1 reader (ASCII or binary) via `mshio`.
//!
//! Cells are the elements of the highest dimension present (triangles, quads,
//! tetrahedra, hexahedra). Physical groups become names: those of cells give
//! cell regions, those of elements one dimension lower tag boundary faces. A
//! boundary element that is not a face of any cell is rejected (dangling face).
//!
//! Orientation: Gmsh orders an element's nodes by its entity's orientation,
//! so a valid element may come mirrored (negative volume). Every kind is
//! treated alike: a triangle, quadrilateral, tetrahedron or hexahedron whose
//! signed measure (for a hexahedron, the sum over five tetrahedra of its
//! nodes) is negative gets the mirrored node order (tri, tet: nodes 1 and 2
//! swapped; quad: 0 3 2 1; hex: 0 3 2 1 4 7 6 5), which describes the same
//! element positively. An element that is still not positive after that
//! (twisted, flat) is refused. Errors name nodes and elements by the file's
//! tags.

use super::{simplex_signed_volume, CellKind, CellSpec, InputNumbers, Mesh};
use crate::error::{Error, Result};
use crate::tensor::Vec3;
use mshio::mshfile::ElementType;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

fn parse_err(path: &str, message: impl Into<String>) -> Error {
    Error::Parse {
        file: path.to_string(),
        line: None,
        message: message.into(),
    }
}

/// `$PhysicalNames` of an MSH file: (dim, tag) -> name, with the line of each entry.
fn physical_names(bytes: &[u8], path: &str) -> Result<HashMap<(i32, i32), String>> {
    let text = String::from_utf8_lossy(bytes);
    let mut names = HashMap::new();
    let mut lines = text.lines().enumerate();
    while let Some((_, l)) = lines.next() {
        if l.trim() != "$PhysicalNames" {
            continue;
        }
        let count: usize = match lines.next() {
            Some((i, c)) => c.trim().parse().map_err(|_| Error::Parse {
                file: path.into(),
                line: Some(i + 1),
                message: "expected the number of physical names".into(),
            })?,
            None => break,
        };
        for _ in 0..count {
            let (i, l) = lines
                .next()
                .ok_or_else(|| parse_err(path, "truncated $PhysicalNames"))?;
            let mut it = l.splitn(3, char::is_whitespace);
            let bad = || Error::Parse {
                file: path.into(),
                line: Some(i + 1),
                message: format!("bad physical name entry '{l}'"),
            };
            let dim: i32 = it.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
            let tag: i32 = it.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
            let name = it
                .next()
                .ok_or_else(bad)?
                .trim()
                .trim_matches('"')
                .to_string();
            names.insert((dim, tag), name);
        }
        break;
    }
    Ok(names)
}

/// Reads a Gmsh MSH 4.1 file.
pub fn read(path: impl AsRef<Path>) -> Result<Mesh> {
    let p = path.as_ref();
    let bytes = std::fs::read(p).map_err(|e| Error::io(p, e))?;
    read_bytes(&bytes, &p.display().to_string())
}

/// The data size of the `$MeshFormat` line, checked before `mshio` reads
/// the file (it panics on a size it has no number parser for).
fn check_format(bytes: &[u8], path: &str) -> Result<()> {
    let head = String::from_utf8_lossy(&bytes[..bytes.len().min(4096)]);
    let mut lines = head.lines().enumerate();
    while let Some((_, l)) = lines.next() {
        if l.trim() != "$MeshFormat" {
            continue;
        }
        let Some((i, l)) = lines.next() else {
            return Ok(());
        };
        if let Some(size) = l.split_whitespace().nth(2) {
            if !matches!(size.parse::<u64>(), Ok(4 | 8)) {
                return Err(Error::Parse {
                    file: path.into(),
                    line: Some(i + 1),
                    message: format!(
                        "$MeshFormat: data size '{size}' is not 4 or 8 (the bytes of a size_t)"
                    ),
                });
            }
        }
        return Ok(());
    }
    Ok(())
}

/// Reads MSH 4.1 content; `name` is used in error messages.
pub fn read_bytes(bytes: &[u8], name: &str) -> Result<Mesh> {
    check_format(bytes, name)?;
    let msh = mshio::parse_msh_bytes(bytes)
        .map_err(|e| parse_err(name, format!("not a readable MSH 4.1 file: {e}")))?;
    let names = physical_names(bytes, name)?;
    let data = msh.data;
    let nodes_sec = data
        .nodes
        .ok_or_else(|| parse_err(name, "no $Nodes section"))?;
    let elems = data
        .elements
        .ok_or_else(|| parse_err(name, "no $Elements section"))?;

    // Entity (dim, tag) -> first physical tag.
    let mut entity_phys: HashMap<(i32, i32), i32> = HashMap::new();
    if let Some(ent) = &data.entities {
        for c in &ent.curves {
            if let Some(&t) = c.physical_tags.first() {
                entity_phys.insert((1, c.tag), t);
            }
        }
        for s in &ent.surfaces {
            if let Some(&t) = s.physical_tags.first() {
                entity_phys.insert((2, s.tag), t);
            }
        }
        for v in &ent.volumes {
            if let Some(&t) = v.physical_tags.first() {
                entity_phys.insert((3, v.tag), t);
            }
        }
    }

    // Node tags -> dense indices. The header's node count is the file's
    // word, not memory to reserve: the blocks hold the nodes.
    let n_nodes: usize = nodes_sec.node_blocks.iter().map(|b| b.nodes.len()).sum();
    let mut tag_to_index: HashMap<u64, usize> = HashMap::new();
    let mut nodes: Vec<Vec3> = Vec::with_capacity(n_nodes);
    let mut node_tags: Vec<u64> = Vec::with_capacity(n_nodes);
    let mut next_dense_tag = nodes_sec.min_node_tag;
    for block in &nodes_sec.node_blocks {
        let tags: Vec<u64> = match &block.node_tags {
            Some(map) => {
                let mut v = vec![0u64; block.nodes.len()];
                for (&t, &i) in map {
                    v[i] = t;
                }
                v
            }
            None => {
                let v = (0..block.nodes.len() as u64)
                    .map(|i| next_dense_tag + i)
                    .collect();
                next_dense_tag += block.nodes.len() as u64;
                v
            }
        };
        for (node, tag) in block.nodes.iter().zip(tags) {
            tag_to_index.insert(tag, nodes.len());
            nodes.push(Vec3::new(node.x, node.y, node.z));
            node_tags.push(tag);
        }
    }

    let dim = elems
        .element_blocks
        .iter()
        .map(|b| match b.element_type {
            ElementType::Tet4 | ElementType::Hex8 => 3,
            ElementType::Tri3 | ElementType::Qua4 => 2,
            _ => 0,
        })
        .max()
        .unwrap_or(0);
    if dim < 2 {
        return Err(parse_err(
            name,
            "no triangles, quadrilaterals, tetrahedra or hexahedra",
        ));
    }
    if dim == 2 {
        if let Some(i) = nodes.iter().position(|p| p.z != 0.0) {
            return Err(parse_err(
                name,
                format!(
                    "2D mesh with node {} at z = {} (only planar z = 0 meshes are 2D)",
                    node_tags[i], nodes[i].z
                ),
            ));
        }
    }
    let lookup = |tag: u64, elem: u64| -> Result<usize> {
        tag_to_index.get(&tag).copied().ok_or_else(|| {
            parse_err(
                name,
                format!("element {elem} references undefined node {tag}"),
            )
        })
    };

    let mut cells = Vec::new();
    let mut cell_tags: Vec<u64> = Vec::new();
    let mut regions = Vec::new();
    let mut region_names = BTreeMap::new();
    let mut boundary: BTreeMap<String, Vec<(usize, Vec<usize>)>> = BTreeMap::new();
    let mut used_nodes = vec![false; nodes.len()];
    for b in &elems.element_blocks {
        let edim = b.entity_dim;
        let kind = match b.element_type {
            ElementType::Tri3 => Some(CellKind::Triangle),
            ElementType::Qua4 => Some(CellKind::Quad),
            ElementType::Tet4 => Some(CellKind::Tet),
            ElementType::Hex8 => Some(CellKind::Hex),
            ElementType::Lin2 | ElementType::Pnt => None,
            other => {
                return Err(Error::NotImplemented(format!(
                    "{name}: Gmsh element type {other:?} (entity {edim}/{}); only first-order elements are read",
                    b.entity_tag
                )))
            }
        };
        let phys = entity_phys.get(&(edim, b.entity_tag)).copied();
        if edim as usize == dim {
            let kind = kind.ok_or_else(|| parse_err(name, "cell block without a cell type"))?;
            let region = phys.unwrap_or(0).max(0) as u32;
            if let Some(t) = phys {
                let nm = names
                    .get(&(edim, t))
                    .cloned()
                    .unwrap_or_else(|| t.to_string());
                region_names.insert(region, nm);
            }
            for e in &b.elements {
                let mut ids = Vec::with_capacity(e.nodes.len());
                for &t in &e.nodes {
                    let i = lookup(t, e.element_tag)?;
                    used_nodes[i] = true;
                    ids.push(i);
                }
                if ids.len() == expected_nodes(kind) && signed_measure(kind, &ids, &nodes) < 0.0 {
                    ids = mirrored(kind, &ids);
                }
                cells.push(CellSpec::new(kind, ids));
                cell_tags.push(e.element_tag);
                regions.push(region);
            }
        } else if edim as usize + 1 == dim {
            if let Some(t) = phys {
                let nm = names
                    .get(&(edim, t))
                    .cloned()
                    .unwrap_or_else(|| t.to_string());
                let list = boundary.entry(nm).or_default();
                for e in &b.elements {
                    let ids = e
                        .nodes
                        .iter()
                        .map(|&t| lookup(t, e.element_tag))
                        .collect::<Result<Vec<_>>>()?;
                    list.push((e.element_tag as usize, ids));
                }
            }
        }
    }
    // Gmsh keeps geometry points as nodes; drop nodes that no cell uses.
    let mut remap = vec![usize::MAX; nodes.len()];
    let mut kept = Vec::new();
    let mut kept_tags = Vec::new();
    for (i, p) in nodes.iter().enumerate() {
        if used_nodes[i] {
            remap[i] = kept.len();
            kept.push(*p);
            kept_tags.push(node_tags[i]);
        }
    }
    for c in cells.iter_mut() {
        for n in c.nodes.iter_mut() {
            *n = remap[*n];
        }
    }
    let numbers = InputNumbers {
        nodes: Some(kept_tags),
        cells: Some(cell_tags),
    };
    let mut mesh = Mesh::with_numbers(dim, kept, cells, &numbers)
        .map_err(|e| parse_err(name, e.to_string()))?;
    mesh.set_cell_regions(regions, region_names)?;
    for (nm, faces) in boundary {
        let mut mapped = Vec::with_capacity(faces.len());
        for (elem, ids) in faces {
            let m: Vec<usize> = ids.iter().map(|&i| remap[i]).collect();
            if m.contains(&usize::MAX) {
                return Err(parse_err(name, format!("boundary element {elem} of group '{nm}' uses a node of no cell (dangling face)")));
            }
            mapped.push((elem, m));
        }
        mesh.tag_faces_by_nodes_numbered(&nm, &mapped, &numbers)
            .map_err(|e| parse_err(name, e.to_string()))?;
    }
    Ok(mesh)
}

/// Nodes of a first-order element of `kind`.
fn expected_nodes(kind: CellKind) -> usize {
    match kind {
        CellKind::Triangle => 3,
        CellKind::Quad | CellKind::Tet => 4,
        CellKind::Hex => 8,
        CellKind::Polygon | CellKind::Polyhedron => 0,
    }
}

/// Signed area or volume of an element in Gmsh's node order: positive for a
/// positively oriented element, negative for a mirrored one. A hexahedron's
/// is the sum over the five tetrahedra (0 1 3 4), (1 2 3 6), (1 3 4 6),
/// (1 4 5 6), (3 4 6 7) of its nodes.
fn signed_measure(kind: CellKind, ids: &[usize], nodes: &[Vec3]) -> f64 {
    let tet = |a: usize, b: usize, c: usize, d: usize| {
        simplex_signed_volume(
            3,
            &[nodes[ids[a]], nodes[ids[b]], nodes[ids[c]], nodes[ids[d]]],
        )
    };
    match kind {
        CellKind::Triangle => simplex_signed_volume(
            2,
            &[nodes[ids[0]], nodes[ids[1]], nodes[ids[2]], Vec3::zeros()],
        ),
        CellKind::Quad => {
            // Shoelace.
            (0..4)
                .map(|k| {
                    let (p, q) = (nodes[ids[k]], nodes[ids[(k + 1) % 4]]);
                    p.x * q.y - q.x * p.y
                })
                .sum::<f64>()
                * 0.5
        }
        CellKind::Tet => tet(0, 1, 2, 3),
        CellKind::Hex => {
            tet(0, 1, 3, 4) + tet(1, 2, 3, 6) + tet(1, 3, 4, 6) + tet(1, 4, 5, 6) + tet(3, 4, 6, 7)
        }
        CellKind::Polygon | CellKind::Polyhedron => 1.0,
    }
}

/// The node order of the mirror image: the same element, orientation reversed.
fn mirrored(kind: CellKind, ids: &[usize]) -> Vec<usize> {
    let order: &[usize] = match kind {
        CellKind::Triangle => &[0, 2, 1],
        CellKind::Tet => &[0, 2, 1, 3],
        CellKind::Quad => &[0, 3, 2, 1],
        CellKind::Hex => &[0, 3, 2, 1, 4, 7, 6, 5],
        CellKind::Polygon | CellKind::Polyhedron => return ids.to_vec(),
    };
    order.iter().map(|&k| ids[k]).collect()
}
