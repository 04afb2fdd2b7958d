//! VTU output through vtkio (zlib-compressed XML, read by ParaView and meshio;
//! see docs/dependencies.md for the version facts). Files are written to a
//! temporary name and renamed, so a killed run never leaves a truncated file.

use crate::error::{Error, Result};
use crate::mesh::{CellKind, Mesh};
use crate::tensor::{Permeability, Vec3};
use crate::textio::write_atomic;
use std::path::Path;
use vtkio::model::{
    Attribute, Attributes, ByteOrder, CellType, Cells, DataSet, IOBuffer, UnstructuredGridPiece,
    Version, VertexNumbers, Vtk,
};
use vtkio::xml::Compressor;

/// A named cell field with `components` values per cell (1 scalar, 3 vector, 9 tensor).
#[derive(Debug, Clone)]
pub struct CellField {
    pub name: String,
    pub components: u32,
    pub values: Vec<f64>,
}

impl CellField {
    pub fn scalar(name: &str, values: Vec<f64>) -> Self {
        CellField {
            name: name.into(),
            components: 1,
            values,
        }
    }
    pub fn vector(name: &str, v: &[Vec3]) -> Self {
        CellField {
            name: name.into(),
            components: 3,
            values: v.iter().flat_map(|u| [u.x, u.y, u.z]).collect(),
        }
    }
    /// Row-major 3x3 tensors (zero third row and column in 2D).
    pub fn tensor(name: &str, k: &[Permeability]) -> Self {
        CellField {
            name: name.into(),
            components: 9,
            values: k
                .iter()
                .flat_map(|t| {
                    let m = t.matrix();
                    (0..9).map(move |i| m[(i / 3, i % 3)])
                })
                .collect(),
        }
    }
}

/// Writes `mesh` with cell data to `path` (.vtu); adds `cell_id` and `region`.
pub fn write_vtu(path: impl AsRef<Path>, mesh: &Mesh, fields: &[CellField]) -> Result<()> {
    let path = path.as_ref();
    let nc = mesh.n_cells();
    let mut connectivity = Vec::new();
    let mut offsets = Vec::with_capacity(nc);
    let mut types = Vec::with_capacity(nc);
    for c in 0..nc {
        let t = match mesh.cell_kind(c) {
            CellKind::Triangle => CellType::Triangle,
            CellKind::Quad => CellType::Quad,
            CellKind::Polygon => CellType::Polygon,
            CellKind::Tet => CellType::Tetra,
            CellKind::Hex => CellType::Hexahedron,
            CellKind::Polyhedron => {
                return Err(Error::NotImplemented(format!(
                    "VTU output of polyhedral cells (cell {c}); write a mesh without polyhedra"
                )))
            }
        };
        connectivity.extend(mesh.cell_nodes(c).iter().map(|&n| n as u64));
        offsets.push(connectivity.len() as u64);
        types.push(t);
    }
    let mut cell_attrs = vec![
        Attribute::scalars("cell_id", 1).with_data(IOBuffer::I64((0..nc as i64).collect())),
        Attribute::scalars("region", 1).with_data(IOBuffer::I64(
            mesh.cell_regions().iter().map(|&r| r as i64).collect(),
        )),
    ];
    for f in fields {
        if f.values.len() != nc * f.components as usize {
            return Err(Error::problem(format!(
                "cell field '{}' has {} values for {} cells x {} components",
                f.name,
                f.values.len(),
                nc,
                f.components
            )));
        }
        if let Some(i) = f.values.iter().position(|v| !v.is_finite()) {
            return Err(Error::problem(format!(
                "cell field '{}' is not finite in cell {}",
                f.name,
                i / f.components as usize
            )));
        }
        let a = match f.components {
            3 => Attribute::vectors(&f.name),
            9 => Attribute::tensors(&f.name),
            n => Attribute::scalars(&f.name, n),
        };
        cell_attrs.push(a.with_data(IOBuffer::F64(f.values.clone())));
    }
    // Region names as field data, in meshio's convention for Gmsh physical
    // names: one array per name holding (region number, dimension).
    let names: Vec<(String, [i64; 2])> = mesh
        .region_names()
        .map(|(r, n)| (n.to_string(), [r as i64, mesh.dim() as i64]))
        .collect();
    write_piece(
        path,
        mesh.nodes().iter().flat_map(|p| [p.x, p.y, p.z]).collect(),
        (connectivity, offsets, types),
        Vec::new(),
        cell_attrs,
        &names,
    )
}

/// Writes the faces of `mesh` to `path` (.vtu) as cells (polygons in 3D,
/// segments in 2D) with the face data a mixed method solves for: `flux`
/// [m^3/s] through each face along its unit `normal` (the mesh's
/// orientation: out of the first of its cells), `flux_density` = flux /
/// area [m/s], `area` (length in 2D), `face_id`, and `tag`: the index of the
/// face's boundary tag, -1 where it has none, the names as field data
/// (name -> (index, dimension)).
pub fn write_face_vtu(path: impl AsRef<Path>, mesh: &Mesh, flux: &[f64]) -> Result<()> {
    let path = path.as_ref();
    let nf = mesh.n_faces();
    if flux.len() != nf {
        return Err(Error::problem(format!(
            "{} face fluxes for {} faces",
            flux.len(),
            nf
        )));
    }
    if let Some(f) = flux.iter().position(|v| !v.is_finite()) {
        return Err(Error::problem(format!(
            "the flux through face {f} is not finite"
        )));
    }
    let mut connectivity = Vec::new();
    let mut offsets = Vec::with_capacity(nf);
    let mut types = Vec::with_capacity(nf);
    let mut tags = Vec::with_capacity(nf);
    let mut normals = Vec::with_capacity(nf);
    for f in 0..nf {
        connectivity.extend(mesh.face_nodes(f).iter().map(|&n| n as u64));
        offsets.push(connectivity.len() as u64);
        types.push(if mesh.dim() == 3 {
            CellType::Polygon
        } else {
            CellType::Line
        });
        tags.push(
            mesh.face_tag(f)
                .and_then(|t| mesh.tag_names().iter().position(|n| n == t))
                .map_or(-1, |i| i as i64),
        );
        normals.push(mesh.face_normal(f));
    }
    let area: Vec<f64> = (0..nf).map(|f| mesh.face_area(f)).collect();
    let density: Vec<f64> = flux.iter().zip(&area).map(|(q, a)| q / a).collect();
    let cell_attrs = vec![
        Attribute::scalars("face_id", 1).with_data(IOBuffer::I64((0..nf as i64).collect())),
        Attribute::scalars("tag", 1).with_data(IOBuffer::I64(tags)),
        Attribute::scalars("flux", 1).with_data(IOBuffer::F64(flux.to_vec())),
        Attribute::scalars("flux_density", 1).with_data(IOBuffer::F64(density)),
        Attribute::scalars("area", 1).with_data(IOBuffer::F64(area)),
        Attribute::vectors("normal").with_data(IOBuffer::F64(
            normals.iter().flat_map(|n| [n.x, n.y, n.z]).collect(),
        )),
    ];
    let names: Vec<(String, [i64; 2])> = mesh
        .tag_names()
        .iter()
        .enumerate()
        .map(|(i, n)| (n.clone(), [i as i64, mesh.dim() as i64 - 1]))
        .collect();
    write_piece(
        path,
        mesh.nodes().iter().flat_map(|p| [p.x, p.y, p.z]).collect(),
        (connectivity, offsets, types),
        Vec::new(),
        cell_attrs,
        &names,
    )
}

/// Writes a ParaView collection (.pvd): (time, part, file) per data set,
/// the files relative to the collection's directory.
pub fn write_pvd(path: impl AsRef<Path>, sets: &[(f64, usize, &str)]) -> Result<()> {
    let mut xml = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n  <Collection>\n",
    );
    for (t, part, file) in sets {
        xml += &format!("    <DataSet timestep=\"{t:e}\" part=\"{part}\" file=\"{file}\"/>\n");
    }
    xml += "  </Collection>\n</VTKFile>\n";
    write_atomic(path.as_ref(), xml.as_bytes())
}

/// `<FieldData>` with one two-component Int64 array per (name, values),
/// names escaped for an XML attribute.
fn field_data_xml(field: &[(String, [i64; 2])]) -> String {
    if field.is_empty() {
        return String::new();
    }
    let escape = |s: &str| {
        s.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
            .replace('"', "&quot;")
    };
    let mut xml = String::from("<FieldData>");
    for (name, [a, b]) in field {
        xml += &format!(
            r#"<DataArray type="Int64" Name="{}" NumberOfComponents="2" NumberOfTuples="1" format="ascii">{a} {b}</DataArray>"#,
            escape(name)
        );
    }
    xml + "</FieldData>"
}

/// Encodes one unstructured grid (points as x, y, z triples; cells by
/// connectivity, offsets and types; point and cell attributes) as
/// zlib-compressed XML and writes it atomically.
fn write_piece(
    path: &Path,
    points: Vec<f64>,
    (connectivity, offsets, types): (Vec<u64>, Vec<u64>, Vec<CellType>),
    point: Vec<Attribute>,
    cell: Vec<Attribute>,
    field: &[(String, [i64; 2])],
) -> Result<()> {
    let piece = UnstructuredGridPiece {
        points: IOBuffer::F64(points),
        cells: Cells {
            cell_verts: VertexNumbers::XML {
                connectivity,
                offsets,
            },
            types,
        },
        data: Attributes { point, cell },
    };
    let vtk = Vtk {
        version: Version::new_xml(1, 0),
        title: String::from("seepage"),
        byte_order: ByteOrder::LittleEndian,
        file_path: None,
        data: DataSet::inline(piece),
    };
    let xml = vtk
        .try_into_xml_format(Compressor::ZLib, 6)
        .map_err(|e| Error::Solver(format!("VTU encoding failed: {e}")))?;
    let mut bytes = Vec::new();
    xml.write(&mut bytes)
        .map_err(|e| Error::io(path, std::io::Error::other(e.to_string())))?;
    // vtkio declares connectivity and offsets as UInt64, which meshio turns into
    // floating-point connectivity. Declaring them Int64 is bit-identical for
    // indices below 2^63 and reads back as integers everywhere.
    let text =
        String::from_utf8(bytes).map_err(|e| Error::problem(format!("VTU encoding: {e}")))?;
    let text = text
        .replacen(
            r#"type="UInt64" Name="connectivity""#,
            r#"type="Int64" Name="connectivity""#,
            1,
        )
        .replacen(
            r#"type="UInt64" Name="offsets""#,
            r#"type="Int64" Name="offsets""#,
            1,
        )
        .replacen(
            "<UnstructuredGrid>",
            &format!("<UnstructuredGrid>{}", field_data_xml(field)),
            1,
        );
    write_atomic(path, text.as_bytes())
}

/// Writes a pore network as VTU: one vertex cell per pore and one line cell
/// per pipe. Point data `radius` (pore radius) and `bounded` (how the pore
/// was bounded: 0 the paper's tangent ball, 1 centred on a face of its
/// simplex, 2 shrunk by a particle, 3 shrunk by a wall); cell data `kind` (0 pore,
/// 1 pipe A, 2 pipe B), `volume` (pore ball or pipe volume; areas in 2D),
/// `throat_radius`, and the vector `throat` (pipe throat or centroid; the
/// pore centre for pores).
pub fn write_network_vtu<const D: usize>(
    path: impl AsRef<Path>,
    net: &crate::pnm::Network<D>,
) -> Result<()> {
    use crate::pnm::PipeKind;
    let np = net.pores.len();
    let pad = |v: &nalgebra::SVector<f64, D>| {
        let mut p = [0.0; 3];
        p[..D].copy_from_slice(v.as_slice());
        p
    };
    let mut connectivity: Vec<u64> = (0..np as u64).collect();
    let mut offsets: Vec<u64> = (1..=np as u64).collect();
    let mut types = vec![CellType::Vertex; np];
    let mut kind = vec![0i64; np];
    let ball = |r: f64| {
        if D == 3 {
            4.0 / 3.0 * std::f64::consts::PI * r.powi(3)
        } else {
            std::f64::consts::PI * r * r
        }
    };
    let mut volume: Vec<f64> = net.pores.iter().map(|p| ball(p.radius)).collect();
    let mut throat_radius: Vec<f64> = net.pores.iter().map(|p| p.radius).collect();
    let mut throat: Vec<f64> = net.pores.iter().flat_map(|p| pad(&p.center)).collect();
    let mut conductance = vec![0.0; np];
    for p in &net.pipes {
        connectivity.extend([p.pores[0] as u64, p.pores[1] as u64]);
        offsets.push(connectivity.len() as u64);
        types.push(CellType::Line);
        kind.push(if p.kind == PipeKind::A { 1 } else { 2 });
        volume.push(p.geometry.volume);
        throat_radius.push(p.geometry.throat_radius);
        throat.extend(pad(&p.point));
        conductance.push(p.conductance);
    }
    write_piece(
        path.as_ref(),
        net.pores.iter().flat_map(|p| pad(&p.center)).collect(),
        (connectivity, offsets, types),
        vec![
            Attribute::scalars("radius", 1)
                .with_data(IOBuffer::F64(net.pores.iter().map(|p| p.radius).collect())),
            Attribute::scalars("bounded", 1).with_data(IOBuffer::I64(
                net.bounds.iter().map(|&b| b as i64).collect(),
            )),
        ],
        vec![
            Attribute::scalars("kind", 1).with_data(IOBuffer::I64(kind)),
            Attribute::scalars("volume", 1).with_data(IOBuffer::F64(volume)),
            Attribute::scalars("throat_radius", 1).with_data(IOBuffer::F64(throat_radius)),
            Attribute::vectors("throat").with_data(IOBuffer::F64(throat)),
            Attribute::scalars("conductance", 1).with_data(IOBuffer::F64(conductance)),
        ],
        &[],
    )
}

impl CellField {
    /// Row-major 3x3 matrices as a tensor field.
    pub fn matrices(name: &str, k: &[nalgebra::Matrix3<f64>]) -> Self {
        CellField {
            name: name.into(),
            components: 9,
            values: k
                .iter()
                .flat_map(|m| (0..9).map(move |i| m[(i / 3, i % 3)]))
                .collect(),
        }
    }
}

/// Writes particles as VTU vertex cells with point data: `radius` and any
/// named scalar (1 component) or vector (3 components) fields.
pub fn write_particles_vtu(
    path: impl AsRef<Path>,
    x: &[[f64; 3]],
    radius: &[f64],
    fields: &[CellField],
) -> Result<()> {
    let n = x.len();
    let mut point = vec![Attribute::scalars("radius", 1).with_data(IOBuffer::F64(radius.to_vec()))];
    for f in fields {
        if f.values.len() != n * f.components as usize || f.values.iter().any(|v| !v.is_finite()) {
            return Err(Error::problem(format!(
                "particle field '{}' has {} values for {n} particles x {} (or is not finite)",
                f.name,
                f.values.len(),
                f.components
            )));
        }
        let a = match f.components {
            3 => Attribute::vectors(&f.name),
            c => Attribute::scalars(&f.name, c),
        };
        point.push(a.with_data(IOBuffer::F64(f.values.clone())));
    }
    write_piece(
        path.as_ref(),
        x.iter().flatten().copied().collect(),
        (
            (0..n as u64).collect(),
            (1..=n as u64).collect(),
            vec![CellType::Vertex; n],
        ),
        point,
        Vec::new(),
        &[],
    )
}
