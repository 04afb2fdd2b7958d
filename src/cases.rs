//! Catalogue of benchmark problems with exact solutions \[C1]-\[C5] on the unit
//! square or cube, Dirichlet data from the exact pressure on the whole boundary,
//! source f = -div(K grad p) (K piecewise constant, so f = -tr(K H(p)) cellwise).

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::problem::{Fluid, Problem};
use crate::quadrature::Degree;
use crate::tensor::{Permeability, Vec3};
use nalgebra::Matrix3;
use rayon::prelude::*;
use std::f64::consts::PI;

/// Names of the built-in cases.
pub const CASE_NAMES: [&str; 5] = ["fvca5-1", "fvca6-1", "aniso-rot", "aniso-rot-3d", "layered"];

/// A benchmark case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Case {
    /// \[C1] FVCA5 test 1: K = [[1.5,0.5],[0.5,1.5]], p = 16 x(1-x) y(1-y).
    Fvca5Test1,
    /// \[C2] FVCA6 test 1: K = [[1,.5,0],[.5,1,.5],[0,.5,1]],
    /// p = 1 + sin(pi x) sin(pi(y+1/2)) sin(pi(z+1/3)).
    Fvca6Test1,
    /// \[C3] K with eigenvalues 1 and 1/ratio (default ratio 1e3), principal
    /// axis at 30 degrees; p = sin(pi x) sin(pi y).
    AnisoRot { ratio: f64 },
    /// \[C4] K with eigenvalues 1, 1/ratio, 1/ratio (default 1e3) along a
    /// rotated frame; p = sin(pi x) sin(pi y) sin(pi z).
    AnisoRot3d { ratio: f64 },
    /// \[C5] Two layers split at x = 1/2, K_1 = [[1,.5],[.5,1]], K_2 = [[jump,.5],[.5,10]]
    /// (default jump 1e3); p = sin(pi y) (1 + (x - 1/2)/K_xx,i): continuous
    /// pressure and normal flux.
    Layered { jump: f64 },
}

fn rotation_3d() -> Matrix3<f64> {
    // Rotation by 30 degrees about z, then 45 degrees about x.
    let (s1, c1) = (PI / 6.0).sin_cos();
    let (s2, c2) = (PI / 4.0).sin_cos();
    let rz = Matrix3::new(c1, -s1, 0.0, s1, c1, 0.0, 0.0, 0.0, 1.0);
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, c2, -s2, 0.0, s2, c2);
    rx * rz
}

impl Case {
    pub fn from_name(name: &str) -> Result<Case> {
        match name {
            "fvca5-1" => Ok(Case::Fvca5Test1),
            "fvca6-1" => Ok(Case::Fvca6Test1),
            "aniso-rot" => Ok(Case::AnisoRot { ratio: 1e3 }),
            "aniso-rot-3d" => Ok(Case::AnisoRot3d { ratio: 1e3 }),
            "layered" => Ok(Case::Layered { jump: 1e3 }),
            other => Err(Error::problem(format!(
                "unknown case '{other}' (known: {CASE_NAMES:?})"
            ))),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Case::Fvca5Test1 => "fvca5-1",
            Case::Fvca6Test1 => "fvca6-1",
            Case::AnisoRot { .. } => "aniso-rot",
            Case::AnisoRot3d { .. } => "aniso-rot-3d",
            Case::Layered { .. } => "layered",
        }
    }
    pub fn dim(self) -> usize {
        match self {
            Case::Fvca6Test1 | Case::AnisoRot3d { .. } => 3,
            _ => 2,
        }
    }
    /// Permeability at a point (the cell centroid is used for each cell).
    pub fn permeability(self, x: &Vec3) -> Permeability {
        Permeability::new(self.dim(), self.k_matrix(x)).expect("catalogue tensors are SPD")
    }
    /// The permeability matrix itself (3x3 storage, zero third row and column
    /// in 2D), for the exact velocity and source at quadrature points, where
    /// checking it again at every point would cost more than the evaluation.
    fn k_matrix(self, x: &Vec3) -> Matrix3<f64> {
        let sym2 = |xx, xy, yy| Matrix3::new(xx, xy, 0.0, xy, yy, 0.0, 0.0, 0.0, 0.0);
        let rotated = |r: Matrix3<f64>, d: [f64; 3]| {
            r * Matrix3::from_diagonal(&Vec3::from(d)) * r.transpose()
        };
        match self {
            Case::Fvca5Test1 => sym2(1.5, 0.5, 1.5),
            Case::Fvca6Test1 => Matrix3::new(1.0, 0.5, 0.0, 0.5, 1.0, 0.5, 0.0, 0.5, 1.0),
            Case::AnisoRot { ratio } => {
                let (s, c) = (PI / 6.0).sin_cos();
                let r = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 0.0);
                rotated(r, [1.0, 1.0 / ratio, 0.0])
            }
            Case::AnisoRot3d { ratio } => rotated(rotation_3d(), [1.0, 1.0 / ratio, 1.0 / ratio]),
            Case::Layered { jump } => {
                if x.x < 0.5 {
                    sym2(1.0, 0.5, 1.0)
                } else {
                    sym2(jump, 0.5, 10.0)
                }
            }
        }
    }
    fn layered_kxx(jump: f64, x: &Vec3) -> f64 {
        if x.x < 0.5 {
            1.0
        } else {
            jump
        }
    }
    /// The case with its contrast (anisotropy ratio or coefficient jump) set,
    /// 1 <= c <= 1e12 (beyond, 1/c is below what a double-precision SPD check
    /// can tell from zero); cases without a contrast are an error.
    pub fn with_contrast(self, c: f64) -> Result<Case> {
        if !(1.0..=1e12).contains(&c) {
            return Err(Error::problem(format!(
                "contrast must lie in [1, 1e12], got {c}"
            )));
        }
        match self {
            Case::AnisoRot { .. } => Ok(Case::AnisoRot { ratio: c }),
            Case::AnisoRot3d { .. } => Ok(Case::AnisoRot3d { ratio: c }),
            Case::Layered { .. } => Ok(Case::Layered { jump: c }),
            other => Err(Error::problem(format!(
                "case {} has no contrast to set",
                other.name()
            ))),
        }
    }
    /// Exact pressure.
    pub fn pressure(self, x: &Vec3) -> f64 {
        // Each case evaluates only the sines it needs (these run at every
        // quadrature point of the sources, boundary data and errors).
        let s = |v: f64| (PI * v).sin();
        match self {
            Case::Fvca5Test1 => 16.0 * x.x * (1.0 - x.x) * x.y * (1.0 - x.y),
            Case::Fvca6Test1 => 1.0 + s(x.x) * s(x.y + 0.5) * s(x.z + 1.0 / 3.0),
            Case::AnisoRot { .. } => s(x.x) * s(x.y),
            Case::AnisoRot3d { .. } => s(x.x) * s(x.y) * s(x.z),
            Case::Layered { jump } => s(x.y) * (1.0 + (x.x - 0.5) / Self::layered_kxx(jump, x)),
        }
    }
    /// Exact gradient of the pressure.
    pub fn gradient(self, x: &Vec3) -> Vec3 {
        let sc = |v: f64| (PI * v).sin_cos();
        match self {
            Case::Fvca5Test1 => Vec3::new(
                16.0 * (1.0 - 2.0 * x.x) * x.y * (1.0 - x.y),
                16.0 * x.x * (1.0 - x.x) * (1.0 - 2.0 * x.y),
                0.0,
            ),
            Case::Fvca6Test1 => {
                let ((sx, cx), (a, ca), (b, cb)) = (sc(x.x), sc(x.y + 0.5), sc(x.z + 1.0 / 3.0));
                Vec3::new(PI * cx * a * b, PI * sx * ca * b, PI * sx * a * cb)
            }
            Case::AnisoRot { .. } => {
                let ((sx, cx), (sy, cy)) = (sc(x.x), sc(x.y));
                Vec3::new(PI * cx * sy, PI * sx * cy, 0.0)
            }
            Case::AnisoRot3d { .. } => {
                let ((sx, cx), (sy, cy), (sz, cz)) = (sc(x.x), sc(x.y), sc(x.z));
                Vec3::new(PI * cx * sy * sz, PI * sx * cy * sz, PI * sx * sy * cz)
            }
            Case::Layered { jump } => {
                let (sy, cy) = sc(x.y);
                let k = Self::layered_kxx(jump, x);
                Vec3::new(sy / k, PI * cy * (1.0 + (x.x - 0.5) / k), 0.0)
            }
        }
    }
    /// Exact Hessian of the pressure.
    pub fn hessian(self, x: &Vec3) -> Matrix3<f64> {
        let sc = |v: f64| (PI * v).sin_cos();
        let p2 = PI * PI;
        let sym = |xx, yy, zz, xy, xz, yz| Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
        match self {
            Case::Fvca5Test1 => sym(
                -32.0 * x.y * (1.0 - x.y),
                -32.0 * x.x * (1.0 - x.x),
                0.0,
                16.0 * (1.0 - 2.0 * x.x) * (1.0 - 2.0 * x.y),
                0.0,
                0.0,
            ),
            Case::Fvca6Test1 => {
                let ((sx, cx), (a, ca), (b, cb)) = (sc(x.x), sc(x.y + 0.5), sc(x.z + 1.0 / 3.0));
                sym(
                    -p2 * sx * a * b,
                    -p2 * sx * a * b,
                    -p2 * sx * a * b,
                    p2 * cx * ca * b,
                    p2 * cx * a * cb,
                    p2 * sx * ca * cb,
                )
            }
            Case::AnisoRot { .. } => {
                let ((sx, cx), (sy, cy)) = (sc(x.x), sc(x.y));
                sym(-p2 * sx * sy, -p2 * sx * sy, 0.0, p2 * cx * cy, 0.0, 0.0)
            }
            Case::AnisoRot3d { .. } => {
                let ((sx, cx), (sy, cy), (sz, cz)) = (sc(x.x), sc(x.y), sc(x.z));
                let p = sx * sy * sz;
                sym(
                    -p2 * p,
                    -p2 * p,
                    -p2 * p,
                    p2 * cx * cy * sz,
                    p2 * cx * sy * cz,
                    p2 * sx * cy * cz,
                )
            }
            Case::Layered { jump } => {
                let (sy, cy) = sc(x.y);
                let k = Self::layered_kxx(jump, x);
                sym(
                    0.0,
                    -p2 * sy * (1.0 + (x.x - 0.5) / k),
                    0.0,
                    PI * cy / k,
                    0.0,
                    0.0,
                )
            }
        }
    }
    /// Exact Darcy velocity u = -K grad p (mu = 1).
    pub fn velocity(self, x: &Vec3) -> Vec3 {
        -(self.k_matrix(x) * self.gradient(x))
    }
    /// Source f = -div(K grad p) = -tr(K H).
    pub fn source(self, x: &Vec3) -> f64 {
        -(self.k_matrix(x) * self.hessian(x)).trace()
    }

    /// The discrete problem on `mesh`: K from the cell centroids, exact Dirichlet
    /// data on every boundary face, integrated source. Quadrature points of a cell
    /// use that cell's K (cells must not straddle a material interface).
    pub fn problem<'m>(self, mesh: &'m Mesh) -> Result<Problem<'m>> {
        if mesh.dim() != self.dim() {
            return Err(Error::problem(format!(
                "case {} is {}D but the mesh is {}D",
                self.name(),
                self.dim(),
                mesh.dim()
            )));
        }
        let perm: Vec<Permeability> = (0..mesh.n_cells())
            .into_par_iter()
            .with_min_len(4096)
            .map(|c| self.permeability(&mesh.cell_centroid(c)))
            .collect();
        let mut pb = Problem::new(mesh, perm, Fluid::default())?;
        pb.set_pressure_everywhere(|x| self.pressure(x))?;
        let perm = pb.permeability();
        let sources = (0..mesh.n_cells())
            .into_par_iter()
            .map(|c| {
                let kc = *perm[c].matrix();
                // Degree 2 per simplex: the source error is O(h^4) per cell,
                // far below the O(h^2) of the lowest-order methods, at 4/11 of
                // the cost of the degree-4 rule ([Q4]).
                crate::quadrature::integrate_cell_with(mesh, c, Degree::Two, |x| {
                    -(kc * self.hessian(x)).trace()
                })
            })
            .collect();
        pb.set_cell_sources(sources)?;
        Ok(pb)
    }
}
