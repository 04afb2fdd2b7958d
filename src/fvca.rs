//! The tests of the FVCA5 2D benchmark (Herbin & Hubert, "Benchmark on
//! discretization schemes for anisotropic diffusion problems on general
//! grids", FVCA5, 2008) and of the FVCA6 3D benchmark (Eymard, Henry, Herbin,
//! Hubert, Klöfkorn & Manzini, "3D benchmark on discretization schemes for
//! anisotropic diffusion problems on general grids", FVCA6, 2011) as plain
//! data: permeability K(x), exact solution u and its gradient, source f,
//! boundary conditions, the mesh families the benchmark assigns, and the exact
//! reference quantities (docs/theory.md \[C6]-\[C20]; definitions pinned in
//! the project notes `fvca-benchmarks.md`, sections 2-3).
//!
//! The module knows nothing of meshes or problems: a caller that builds a
//! discrete problem evaluates [`FvcaTest::permeability`] at each cell
//! barycentre, integrates [`FvcaTest::source`] over the cells (or applies
//! [`Source::CellTotal`]) and imposes [`FvcaTest::boundary`].
//!
//! Conventions \[C6]: the PDE is −∇·(K∇u) = f; Neumann data are
//! g = K∇u·n with n the outward normal (so an RT0 flux q = −K∇u has
//! q·n = −g); the reference boundary fluxes are the outward fluxes
//! ∫_Γ (−K∇u)·n. In 2D, K is stored as a 3x3 matrix with zero third row and
//! column and points and gradients have z = 0 (as in `tensor`).
//!
//! Piecewise permeabilities (FVCA5 tests 4, 6, 7 and FVCA6 test 5) are
//! evaluated at a point. The caller evaluates them at the cell barycentre;
//! that is the benchmark's K only where the cells do not straddle an
//! interface. Checked once from the mesh files by a script outside the crate
//! (every vertex of every cell, pulled 1e-7 of the way to the barycentre,
//! lies in the barycentre's subdomain):
//! aligned are mesh5, mesh5_reg, mesh5_ref (test 4), mesh6 and mesh7, typ1
//! and typ2 (tests 6 and 7), and, for FVCA6 test 5, hexa_2..32 and
//! bls_10/20/30. Not aligned with the FVCA6 test 5 planes y = 1/2, z = 1/2:
//! the tetrahedra (36 of the 44 cells of tet.00 straddle them, 6026 of the
//! 61,052 of tet.6), dkershaw08/16/32 and dbls_10/20/30. A point exactly on an
//! interface takes the side named in each test's documentation.

use crate::tensor::Vec3;
use nalgebra::Matrix3;
use std::f64::consts::PI;

/// One test of the FVCA5 (2D) or FVCA6 (3D) benchmark. FVCA6 test 4 (flow
/// around a well) is absent: its well meshes exist only as MED files whose
/// domain and well geometry are unverified (notes, section 3.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FvcaTest {
    /// FVCA5 test 1.1, mild anisotropy, polynomial solution \[C7].
    Fvca5Test1_1,
    /// FVCA5 test 1.2, mild anisotropy, trigonometric-polynomial solution \[C7].
    Fvca5Test1_2,
    /// FVCA5 test 2, numerical locking, K = diag(1, δ), pure Neumann \[C8];
    /// the benchmark's δ are 1e5 and 1e6.
    Fvca5Test2 { delta: f64 },
    /// FVCA5 test 3, oblique flow, no exact solution \[C9].
    Fvca5Test3,
    /// FVCA5 test 4, vertical fault, no exact solution \[C10].
    Fvca5Test4,
    /// FVCA5 test 5, heterogeneous rotating anisotropy \[C11].
    Fvca5Test5,
    /// FVCA5 test 6, oblique drain \[C12].
    Fvca5Test6,
    /// FVCA5 test 7, oblique barrier \[C13].
    Fvca5Test7,
    /// FVCA5 test 8, perturbed parallelograms, cell source \[C14].
    Fvca5Test8,
    /// FVCA5 test 9, anisotropy and wells, two fixed cells \[C15].
    Fvca5Test9,
    /// FVCA6 test 1, mild anisotropy \[C16].
    Fvca6Test1,
    /// FVCA6 test 2, heterogeneous anisotropy \[C17].
    Fvca6Test2,
    /// FVCA6 test 3, strong anisotropy \[C18].
    Fvca6Test3,
    /// FVCA6 test 5, discontinuous anisotropic permeability \[C19].
    Fvca6Test5,
}

/// How the source is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Source {
    /// A density: f(x) = [`FvcaTest::source`]; a cell's source is ∫_cell f.
    Density,
    /// f = `total` / |cell| on one cell, named by its 1-based number in the
    /// mesh file, and 0 elsewhere (FVCA5 test 8: cell 61 of mesh8, total 1).
    CellTotal { cell: usize, total: f64 },
}

/// The boundary condition, on the whole of ∂Ω.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Boundary {
    /// u = [`FvcaTest::dirichlet`]`(x)`.
    Dirichlet,
    /// K∇u·n = [`FvcaTest::neumann`]`(x, n)` (outward n) with the
    /// constraint ∫_Ω u = 0 (FVCA5 test 2; the data are compatible).
    PureNeumann,
    /// No flow (K∇u·n = 0) and u fixed in the listed cells: (1-based cell
    /// number in the mesh file, value). The fixed cells' mass balances are
    /// replaced by u_K = value, so they act as a source and a sink
    /// (FVCA5 test 9: u = 0 in cell 59, u = 1 in cell 63 of mesh9).
    NoFlowWithFixedCells { cells: &'static [(usize, f64)] },
}

/// Exact quantities of a test with an exact solution \[C20].
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Outward fluxes ∫_Γ (−K∇u)·n through x = 0, x = 1, y = 0, y = 1 and,
    /// in 3D, z = 0, z = 1 (2·dim entries).
    pub boundary_fluxes: Vec<f64>,
    /// ∫_Ω f.
    pub source_integral: f64,
    /// ∫_Ω K∇u·∇u.
    pub energy: f64,
    /// ‖u‖_L2(Ω), the denominator of the benchmark's relative error.
    pub l2_norm: f64,
    /// ‖∇u‖_L2(Ω).
    pub grad_l2_norm: f64,
    /// min u over the closed domain.
    pub u_min: f64,
    /// max u over the closed domain.
    pub u_max: f64,
    /// Whether `u_min` and `u_max` are exact; false where they are the
    /// extremes of a grid sample (FVCA6 test 2, 161³ points).
    pub range_exact: bool,
}

const FIXED_CELLS_TEST9: [(usize, f64); 2] = [(59, 0.0), (63, 1.0)];

/// δ of FVCA5 tests 6 and 7: the slope of the drain or barrier \[C12].
const SLOPE: f64 = 0.2;

/// Symmetric 2D tensor in 3x3 storage (zero third row and column).
fn sym2(xx: f64, xy: f64, yy: f64) -> Matrix3<f64> {
    Matrix3::new(xx, xy, 0.0, xy, yy, 0.0, 0.0, 0.0, 0.0)
}

/// R_θ diag(a, b) R_θᵀ in 2D: principal value `a` along (cos θ, sin θ).
fn rotated_2d(cos: f64, sin: f64, a: f64, b: f64) -> Matrix3<f64> {
    sym2(
        a * cos * cos + b * sin * sin,
        (a - b) * cos * sin,
        a * sin * sin + b * cos * cos,
    )
}

fn v3(x: f64, y: f64, z: f64) -> Vec3 {
    Vec3::new(x, y, z)
}

/// φ₁ of FVCA5 tests 6 and 7 \[C12]: the lower side of the drain is φ₁ = 0,
/// the upper side φ₂ = φ₁ − 0.05 = 0.
fn phi1(x: &Vec3) -> f64 {
    x.y - SLOPE * (x.x - 0.5) - 0.475
}

/// Subdomain of tests 6 and 7: 1 below the drain (φ₁ < 0), 2 in it, 3 above
/// (φ₂ ≥ 0). The drain includes its lower side φ₁ = 0.
fn drain_subdomain(x: &Vec3) -> usize {
    let p1 = phi1(x);
    if p1 < 0.0 {
        1
    } else if p1 - 0.05 < 0.0 {
        2
    } else {
        3
    }
}

/// v0 for s ≤ s0, v1 for s ≥ s1, linear between (the FVCA5 test 3
/// boundary pieces \[C9]).
fn ramp(s: f64, s0: f64, s1: f64, v0: f64, v1: f64) -> f64 {
    if s <= s0 {
        v0
    } else if s >= s1 {
        v1
    } else {
        v0 + (v1 - v0) * (s - s0) / (s1 - s0)
    }
}

/// FVCA6 test 5's subdomain and α \[C19]: split by y = 1/2 and z = 1/2, the
/// lower sides (y ≤ 1/2, z ≤ 1/2) including the planes.
fn fvca6_test5_subdomain(x: &Vec3) -> usize {
    match (x.y <= 0.5, x.z <= 0.5) {
        (true, true) => 1,
        (false, true) => 2,
        (false, false) => 3,
        (true, false) => 4,
    }
}

/// (K diagonal, α) on FVCA6 test 5's subdomain `i` (1-based) \[C19].
fn fvca6_test5_data(i: usize) -> ([f64; 3], f64) {
    match i {
        1 => ([1.0, 10.0, 0.01], 0.1),
        2 => ([1.0, 0.1, 100.0], 10.0),
        3 => ([1.0, 0.01, 10.0], 100.0),
        _ => ([1.0, 100.0, 0.1], 0.01),
    }
}

/// Value, gradient and Hessian of a scalar function at a point: products
/// and sines of these follow the product and chain rules exactly, which gives
/// the FVCA6 test 2 source without a hand-expanded Hessian \[C17].
#[derive(Debug, Clone, Copy)]
struct Jet {
    v: f64,
    g: Vec3,
    h: Matrix3<f64>,
}

impl Jet {
    fn coordinate(x: &Vec3, i: usize) -> Jet {
        let mut g = Vec3::zeros();
        g[i] = 1.0;
        Jet {
            v: x[i],
            g,
            h: Matrix3::zeros(),
        }
    }
    fn mul(self, o: Jet) -> Jet {
        Jet {
            v: self.v * o.v,
            g: self.g * o.v + o.g * self.v,
            h: self.h * o.v + o.h * self.v + self.g * o.g.transpose() + o.g * self.g.transpose(),
        }
    }
    fn add(self, o: Jet) -> Jet {
        Jet {
            v: self.v + o.v,
            g: self.g + o.g,
            h: self.h + o.h,
        }
    }
    fn scale(self, s: f64) -> Jet {
        Jet {
            v: self.v * s,
            g: self.g * s,
            h: self.h * s,
        }
    }
    fn sin(self) -> Jet {
        let (s, c) = self.v.sin_cos();
        Jet {
            v: s,
            g: self.g * c,
            h: self.h * c - self.g * self.g.transpose() * s,
        }
    }
}

/// FVCA6 test 2's u = x³y²z + x sin(2πxz) sin(2πxy) sin(2πz) as a jet \[C17].
fn fvca6_test2_jet(p: &Vec3) -> Jet {
    let (x, y, z) = (
        Jet::coordinate(p, 0),
        Jet::coordinate(p, 1),
        Jet::coordinate(p, 2),
    );
    let poly = x.mul(x).mul(x).mul(y).mul(y).mul(z);
    let a = x.mul(z).scale(2.0 * PI).sin();
    let b = x.mul(y).scale(2.0 * PI).sin();
    let c = z.scale(2.0 * PI).sin();
    poly.add(x.mul(a).mul(b).mul(c))
}

impl FvcaTest {
    /// Every test, in benchmark order (test 2 with δ = 1e5 and 1e6).
    pub const ALL: [FvcaTest; 15] = [
        FvcaTest::Fvca5Test1_1,
        FvcaTest::Fvca5Test1_2,
        FvcaTest::Fvca5Test2 { delta: 1e5 },
        FvcaTest::Fvca5Test2 { delta: 1e6 },
        FvcaTest::Fvca5Test3,
        FvcaTest::Fvca5Test4,
        FvcaTest::Fvca5Test5,
        FvcaTest::Fvca5Test6,
        FvcaTest::Fvca5Test7,
        FvcaTest::Fvca5Test8,
        FvcaTest::Fvca5Test9,
        FvcaTest::Fvca6Test1,
        FvcaTest::Fvca6Test2,
        FvcaTest::Fvca6Test3,
        FvcaTest::Fvca6Test5,
    ];

    /// Every test, in benchmark order; `from_name(t.name())` gives `t` back.
    pub fn all() -> &'static [FvcaTest] {
        &Self::ALL
    }

    /// The test of a name: "fvca5-1.1", "fvca5-1.2", "fvca5-2-1e5",
    /// "fvca5-2-1e6", "fvca5-3" … "fvca5-9", "fvca6-1", "fvca6-2",
    /// "fvca6-3", "fvca6-5". None for any other name.
    pub fn from_name(name: &str) -> Option<FvcaTest> {
        Self::ALL.iter().copied().find(|t| t.name() == name)
    }

    /// The name `from_name` reads. Test 2 with a δ other than 1e5 or 1e6 (not
    /// a benchmark test, but a valid problem) is "fvca5-2", which does not
    /// parse back.
    pub fn name(self) -> &'static str {
        match self {
            FvcaTest::Fvca5Test1_1 => "fvca5-1.1",
            FvcaTest::Fvca5Test1_2 => "fvca5-1.2",
            FvcaTest::Fvca5Test2 { delta: 1e5 } => "fvca5-2-1e5",
            FvcaTest::Fvca5Test2 { delta: 1e6 } => "fvca5-2-1e6",
            FvcaTest::Fvca5Test2 { .. } => "fvca5-2",
            FvcaTest::Fvca5Test3 => "fvca5-3",
            FvcaTest::Fvca5Test4 => "fvca5-4",
            FvcaTest::Fvca5Test5 => "fvca5-5",
            FvcaTest::Fvca5Test6 => "fvca5-6",
            FvcaTest::Fvca5Test7 => "fvca5-7",
            FvcaTest::Fvca5Test8 => "fvca5-8",
            FvcaTest::Fvca5Test9 => "fvca5-9",
            FvcaTest::Fvca6Test1 => "fvca6-1",
            FvcaTest::Fvca6Test2 => "fvca6-2",
            FvcaTest::Fvca6Test3 => "fvca6-3",
            FvcaTest::Fvca6Test5 => "fvca6-5",
        }
    }

    /// 2 for FVCA5, 3 for FVCA6.
    pub fn dim(self) -> usize {
        match self {
            FvcaTest::Fvca6Test1
            | FvcaTest::Fvca6Test2
            | FvcaTest::Fvca6Test3
            | FvcaTest::Fvca6Test5 => 3,
            _ => 2,
        }
    }

    /// The subdomain of a point, numbered as in the benchmark (Ω₁, Ω₂, …):
    /// test 4: 1 or 2; tests 6 and 7: 1 below the drain, 2 in it, 3 above;
    /// FVCA6 test 5: 1..4. 1 for the tests with one domain. K and the exact
    /// solution are smooth inside each subdomain.
    pub fn subdomain(self, x: &Vec3) -> usize {
        match self {
            FvcaTest::Fvca5Test4 => {
                // Ω₁ˡ = (0, .5] × ∪_k [.05 + .2k, .15 + .2k) and
                // Ω₁ʳ = (.5, 1) × ∪_k [.2k, .1 + .2k), k = 0..4, as the
                // parity of a floor (the form of the DUNE implementation).
                let layer = if x.x <= 0.5 {
                    (10.0 * (x.y + 0.15)).floor()
                } else {
                    (10.0 * x.y).floor()
                };
                if layer.rem_euclid(2.0) == 0.0 {
                    1
                } else {
                    2
                }
            }
            FvcaTest::Fvca5Test6 | FvcaTest::Fvca5Test7 => drain_subdomain(x),
            FvcaTest::Fvca6Test5 => fvca6_test5_subdomain(x),
            _ => 1,
        }
    }

    /// The permeability K(x) (3x3 storage; zero third row and column in 2D).
    /// Symmetric positive definite everywhere in the closed domain. For the
    /// piecewise tests, evaluate at the cell barycentre (module docs).
    ///
    /// - 1.1, 1.2: [[1.5, .5], [.5, 1.5]] \[C7].
    /// - 2: diag(1, δ) \[C8].
    /// - 3: R_θ diag(1, 1e-3) R_θᵀ, θ = 40° \[C9].
    /// - 4: diag(100, 10) on Ω₁, diag(1e-2, 1e-3) on Ω₂ \[C10].
    /// - 5: (1/r²) [[1e-3 x² + y², (1e-3 − 1) xy], [(1e-3 − 1) xy, x² + 1e-3 y²]],
    ///   i.e. 1e-3 I + (1 − 1e-3) t tᵀ with t = (−y, x)/r \[C11]. It has no
    ///   limit at the origin; there, by convention, the angular mean
    ///   (1 + 1e-3)/2 I (a cell barycentre is never the origin).
    /// - 6: R_θ diag(α, β) R_θᵀ, tan θ = 0.2, (α, β) = (100, 10) in the drain,
    ///   (1, 0.1) outside \[C12].
    /// - 7: I outside the barrier, 1e-2 I in it \[C13].
    /// - 8: I \[C14].
    /// - 9: M(−θ) diag(1, 1e-3) M(θ), θ = 67.5° \[C15].
    /// - FVCA6 1: [[1, .5, 0], [.5, 1, .5], [0, .5, 1]] \[C16].
    /// - FVCA6 2: (1 + |x|²) I − x xᵀ \[C17].
    /// - FVCA6 3: diag(1, 1, 1e3) \[C18].
    /// - FVCA6 5: diagonal, per subdomain \[C19].
    pub fn permeability(self, x: &Vec3) -> Matrix3<f64> {
        match self {
            FvcaTest::Fvca5Test1_1 | FvcaTest::Fvca5Test1_2 => sym2(1.5, 0.5, 1.5),
            FvcaTest::Fvca5Test2 { delta } => sym2(1.0, 0.0, delta),
            FvcaTest::Fvca5Test3 => {
                let (s, c) = 40f64.to_radians().sin_cos();
                rotated_2d(c, s, 1.0, 1e-3)
            }
            FvcaTest::Fvca5Test4 => {
                if self.subdomain(x) == 1 {
                    sym2(1e2, 0.0, 10.0)
                } else {
                    sym2(1e-2, 0.0, 1e-3)
                }
            }
            FvcaTest::Fvca5Test5 => {
                let d = 1e-3;
                let r = x.x.hypot(x.y);
                if r == 0.0 {
                    return sym2(0.5 * (1.0 + d), 0.0, 0.5 * (1.0 + d));
                }
                let (tx, ty) = (-x.y / r, x.x / r);
                sym2(
                    d + (1.0 - d) * tx * tx,
                    (1.0 - d) * tx * ty,
                    d + (1.0 - d) * ty * ty,
                )
            }
            FvcaTest::Fvca5Test6 => {
                let norm = (1.0 + SLOPE * SLOPE).sqrt();
                let (c, s) = (1.0 / norm, SLOPE / norm);
                if drain_subdomain(x) == 2 {
                    rotated_2d(c, s, 1e2, 10.0)
                } else {
                    rotated_2d(c, s, 1.0, 0.1)
                }
            }
            FvcaTest::Fvca5Test7 => {
                let a = if drain_subdomain(x) == 2 { 1e-2 } else { 1.0 };
                sym2(a, 0.0, a)
            }
            FvcaTest::Fvca5Test8 => sym2(1.0, 0.0, 1.0),
            FvcaTest::Fvca5Test9 => {
                // M(−θ) diag(1, δ) M(θ) with M(θ) = [[c, s], [−s, c]]:
                // principal value 1 along (c, s).
                let (s, c) = 67.5f64.to_radians().sin_cos();
                rotated_2d(c, s, 1.0, 1e-3)
            }
            FvcaTest::Fvca6Test1 => Matrix3::new(1.0, 0.5, 0.0, 0.5, 1.0, 0.5, 0.0, 0.5, 1.0),
            FvcaTest::Fvca6Test2 => {
                Matrix3::identity() * (1.0 + x.norm_squared()) - x * x.transpose()
            }
            FvcaTest::Fvca6Test3 => Matrix3::from_diagonal(&v3(1.0, 1.0, 1e3)),
            FvcaTest::Fvca6Test5 => {
                let (k, _) = fvca6_test5_data(fvca6_test5_subdomain(x));
                Matrix3::from_diagonal(&Vec3::from(k))
            }
        }
    }

    /// The exact solution, where the benchmark has one (None for FVCA5 tests
    /// 3, 4, 8 and 9).
    ///
    /// - 1.1: 16 x(1−x) y(1−y); 1.2: sin((1−x)(1−y)) + (1−x)³(1−y)² \[C7].
    /// - 2: sin(2πx) exp(−2πy/√δ) \[C8].
    /// - 5: sin(πx) sin(πy) \[C11].
    /// - 6: −x − 0.2 y \[C12].
    /// - 7: −φ₁ on Ω₁, −φ₁/1e-2 on Ω₂, −φ₂ − 0.05/1e-2 on Ω₃ \[C13].
    /// - FVCA6 1: 1 + sin(πx) sin(π(y+½)) sin(π(z+⅓)) \[C16].
    /// - FVCA6 2: x³y²z + x sin(2πxz) sin(2πxy) sin(2πz) \[C17].
    /// - FVCA6 3: sin(2πx) sin(2πy) sin(2πz) \[C18].
    /// - FVCA6 5: α_i sin(2πx) sin(2πy) sin(2πz) on Ω_i \[C19].
    pub fn exact(self, x: &Vec3) -> Option<f64> {
        let s = |v: f64| (PI * v).sin();
        let s2 = |v: f64| (2.0 * PI * v).sin();
        Some(match self {
            FvcaTest::Fvca5Test1_1 => 16.0 * x.x * (1.0 - x.x) * x.y * (1.0 - x.y),
            FvcaTest::Fvca5Test1_2 => {
                let (a, b) = (1.0 - x.x, 1.0 - x.y);
                (a * b).sin() + a.powi(3) * b * b
            }
            FvcaTest::Fvca5Test2 { delta } => s2(x.x) * (-2.0 * PI * x.y / delta.sqrt()).exp(),
            FvcaTest::Fvca5Test5 => s(x.x) * s(x.y),
            FvcaTest::Fvca5Test6 => -x.x - SLOPE * x.y,
            FvcaTest::Fvca5Test7 => {
                let p1 = phi1(x);
                match drain_subdomain(x) {
                    1 => -p1,
                    2 => -p1 / 1e-2,
                    _ => -(p1 - 0.05) - 0.05 / 1e-2,
                }
            }
            FvcaTest::Fvca6Test1 => 1.0 + s(x.x) * s(x.y + 0.5) * s(x.z + 1.0 / 3.0),
            FvcaTest::Fvca6Test2 => {
                let (xx, y, z) = (x.x, x.y, x.z);
                xx.powi(3) * y * y * z + xx * s2(xx * z) * s2(xx * y) * s2(z)
            }
            FvcaTest::Fvca6Test3 => s2(x.x) * s2(x.y) * s2(x.z),
            FvcaTest::Fvca6Test5 => {
                let (_, alpha) = fvca6_test5_data(fvca6_test5_subdomain(x));
                alpha * s2(x.x) * s2(x.y) * s2(x.z)
            }
            FvcaTest::Fvca5Test3
            | FvcaTest::Fvca5Test4
            | FvcaTest::Fvca5Test8
            | FvcaTest::Fvca5Test9 => return None,
        })
    }

    /// ∇u of [`Self::exact`] (closed forms; FVCA6 test 2 as in the notes,
    /// section 3.1 \[C17]). On an interface of tests 7 and FVCA6 5 it is the
    /// one-sided gradient of the side [`Self::subdomain`] names.
    pub fn exact_gradient(self, x: &Vec3) -> Option<Vec3> {
        let sc = |v: f64| (PI * v).sin_cos();
        let sc2 = |v: f64| (2.0 * PI * v).sin_cos();
        Some(match self {
            FvcaTest::Fvca5Test1_1 => v3(
                16.0 * (1.0 - 2.0 * x.x) * x.y * (1.0 - x.y),
                16.0 * x.x * (1.0 - x.x) * (1.0 - 2.0 * x.y),
                0.0,
            ),
            FvcaTest::Fvca5Test1_2 => {
                let (a, b) = (1.0 - x.x, 1.0 - x.y);
                let c = (a * b).cos();
                v3(
                    -b * c - 3.0 * a * a * b * b,
                    -a * c - 2.0 * a.powi(3) * b,
                    0.0,
                )
            }
            FvcaTest::Fvca5Test2 { delta } => {
                let k = 2.0 * PI / delta.sqrt();
                let (s, c) = sc2(x.x);
                let e = (-k * x.y).exp();
                v3(2.0 * PI * c * e, -k * s * e, 0.0)
            }
            FvcaTest::Fvca5Test5 => {
                let ((sx, cx), (sy, cy)) = (sc(x.x), sc(x.y));
                v3(PI * cx * sy, PI * sx * cy, 0.0)
            }
            FvcaTest::Fvca5Test6 => v3(-1.0, -SLOPE, 0.0),
            FvcaTest::Fvca5Test7 => {
                // −∇φ₁ = −∇φ₂ = (δ, −1), divided by 1e-2 in the barrier.
                let g = v3(SLOPE, -1.0, 0.0);
                if drain_subdomain(x) == 2 {
                    g / 1e-2
                } else {
                    g
                }
            }
            FvcaTest::Fvca6Test1 => {
                let ((sx, cx), (a, ca), (b, cb)) = (sc(x.x), sc(x.y + 0.5), sc(x.z + 1.0 / 3.0));
                v3(PI * cx * a * b, PI * sx * ca * b, PI * sx * a * cb)
            }
            FvcaTest::Fvca6Test2 => {
                let (xx, y, z) = (x.x, x.y, x.z);
                let w = 2.0 * PI;
                let (a, ac) = sc2(xx * z);
                let (b, bc) = sc2(xx * y);
                let (c, cc) = sc2(z);
                v3(
                    3.0 * xx * xx * y * y * z
                        + a * b * c
                        + w * xx * z * ac * b * c
                        + w * xx * y * a * bc * c,
                    2.0 * xx.powi(3) * y * z + w * xx * xx * a * bc * c,
                    xx.powi(3) * y * y + w * xx * xx * ac * b * c + w * xx * a * b * cc,
                )
            }
            FvcaTest::Fvca6Test3 | FvcaTest::Fvca6Test5 => {
                let alpha = if self == FvcaTest::Fvca6Test5 {
                    fvca6_test5_data(fvca6_test5_subdomain(x)).1
                } else {
                    1.0
                };
                let ((sx, cx), (sy, cy), (sz, cz)) = (sc2(x.x), sc2(x.y), sc2(x.z));
                v3(cx * sy * sz, sx * cy * sz, sx * sy * cz) * (2.0 * PI * alpha)
            }
            FvcaTest::Fvca5Test3
            | FvcaTest::Fvca5Test4
            | FvcaTest::Fvca5Test8
            | FvcaTest::Fvca5Test9 => return None,
        })
    }

    /// The source density f = −∇·(K∇u) (closed forms). Zero in tests 2, 3,
    /// 4, 6, 7 and 9. Test 8's source is a cell total ([`Self::source_kind`]):
    /// the density here is 0 everywhere.
    ///
    /// - 1.1: 48 y(1−y) + 48 x(1−x) − 16 (1−2x)(1−2y) \[C7].
    /// - 1.2: −(1.5 u_xx + u_xy + 1.5 u_yy) with, for a = 1−x, b = 1−y,
    ///   u_xx = −b² sin(ab) + 6ab², u_xy = −ab sin(ab) + cos(ab) + 6a²b,
    ///   u_yy = −a² sin(ab) + 2a³ \[C7].
    /// - 5: −δΔu − (1−δ) ∂²_θu / r², with ∂²_θu = y²u_xx − 2xy u_xy + x²u_yy
    ///   − x u_x − y u_y and δ = 1e-3 \[C11] (equal to the notes' DUNE form).
    ///   Bounded but without a limit at the origin; there, by convention, its
    ///   angular mean 0.
    /// - FVCA6 1: π² [3 sin πx sin π(y+½) sin π(z+⅓) − cos πx cos π(y+½)
    ///   sin π(z+⅓) − sin πx cos π(y+½) cos π(z+⅓)] \[C16].
    /// - FVCA6 2: −tr(K H(u)) + 2 x·∇u, since ∇·K = −2x \[C17].
    /// - FVCA6 3: 1002 · 4π² u \[C18]; FVCA6 5: 4π² α_i (k_x + k_y + k_z)
    ///   sin(2πx) sin(2πy) sin(2πz) on Ω_i, i.e. 4π² tr(K_i) u \[C19].
    pub fn source(self, x: &Vec3) -> f64 {
        match self {
            FvcaTest::Fvca5Test1_1 => {
                48.0 * x.y * (1.0 - x.y) + 48.0 * x.x * (1.0 - x.x)
                    - 16.0 * (1.0 - 2.0 * x.x) * (1.0 - 2.0 * x.y)
            }
            FvcaTest::Fvca5Test1_2 => {
                let (a, b) = (1.0 - x.x, 1.0 - x.y);
                let (s, c) = (a * b).sin_cos();
                let uxx = -b * b * s + 6.0 * a * b * b;
                let uxy = -a * b * s + c + 6.0 * a * a * b;
                let uyy = -a * a * s + 2.0 * a.powi(3);
                -(1.5 * uxx + uxy + 1.5 * uyy)
            }
            FvcaTest::Fvca5Test5 => {
                let d = 1e-3;
                let r = x.x.hypot(x.y);
                if r == 0.0 {
                    return 0.0;
                }
                let ((sx, cx), (sy, cy)) = ((PI * x.x).sin_cos(), (PI * x.y).sin_cos());
                let (ux, uy) = (PI * cx * sy, PI * sx * cy);
                let (uxx, uxy) = (-PI * PI * sx * sy, PI * PI * cx * cy);
                let uyy = uxx;
                let angular =
                    x.y * x.y * uxx - 2.0 * x.x * x.y * uxy + x.x * x.x * uyy - x.x * ux - x.y * uy;
                -d * (uxx + uyy) - (1.0 - d) * angular / r / r
            }
            FvcaTest::Fvca6Test1 => {
                let sc = |v: f64| (PI * v).sin_cos();
                let ((sx, cx), (a, ca), (b, cb)) = (sc(x.x), sc(x.y + 0.5), sc(x.z + 1.0 / 3.0));
                PI * PI * (3.0 * sx * a * b - cx * ca * b - sx * ca * cb)
            }
            FvcaTest::Fvca6Test2 => {
                let j = fvca6_test2_jet(x);
                -(self.permeability(x) * j.h).trace() + 2.0 * x.dot(&j.g)
            }
            FvcaTest::Fvca6Test3 | FvcaTest::Fvca6Test5 => {
                let u = self.exact(x).unwrap_or(0.0);
                4.0 * PI * PI * self.permeability(x).trace() * u
            }
            FvcaTest::Fvca5Test2 { .. }
            | FvcaTest::Fvca5Test3
            | FvcaTest::Fvca5Test4
            | FvcaTest::Fvca5Test6
            | FvcaTest::Fvca5Test7
            | FvcaTest::Fvca5Test8
            | FvcaTest::Fvca5Test9 => 0.0,
        }
    }

    /// How the source is given: a density everywhere but in test 8, where
    /// ∫ f = 1 over cell (6,6) = #61 of mesh8 (1-based, cell i + 11(j−1))
    /// and f = 0 elsewhere \[C14].
    pub fn source_kind(self) -> Source {
        match self {
            FvcaTest::Fvca5Test8 => Source::CellTotal {
                cell: 61,
                total: 1.0,
            },
            _ => Source::Density,
        }
    }

    /// The boundary condition: Dirichlet everywhere but test 2 (pure
    /// Neumann, ∫u = 0 \[C8]) and test 9 (no flow, cells 59 = (4,6) and
    /// 63 = (8,6) of mesh9 fixed at 0 and 1 \[C15]).
    pub fn boundary(self) -> Boundary {
        match self {
            FvcaTest::Fvca5Test2 { .. } => Boundary::PureNeumann,
            FvcaTest::Fvca5Test9 => Boundary::NoFlowWithFixedCells {
                cells: &FIXED_CELLS_TEST9,
            },
            _ => Boundary::Dirichlet,
        }
    }

    /// Dirichlet data ū(x) for x on ∂Ω (None where the boundary is not
    /// Dirichlet): the exact solution where there is one; test 3's
    /// piecewise-linear data \[C9]; 1 − x in test 4 \[C10]; 0 in test 8
    /// \[C14]. Test 3's data is defined on the sides of the unit square; for
    /// another x it is the value at the nearest side.
    pub fn dirichlet(self, x: &Vec3) -> Option<f64> {
        match self.boundary() {
            Boundary::Dirichlet => {}
            _ => return None,
        }
        match self {
            FvcaTest::Fvca5Test3 => Some(test3_boundary_value(x)),
            FvcaTest::Fvca5Test4 => Some(1.0 - x.x),
            FvcaTest::Fvca5Test8 => Some(0.0),
            _ => self.exact(x),
        }
    }

    /// Neumann data g = K∇u·n at a boundary point with outward unit normal n
    /// (the benchmark's sign \[C6]; an outward flux q·n = −g). Test 2: from
    /// the exact solution; test 9: 0. None for the Dirichlet tests.
    pub fn neumann(self, x: &Vec3, n: &Vec3) -> Option<f64> {
        match self.boundary() {
            Boundary::PureNeumann => {
                let g = self.exact_gradient(x)?;
                Some((self.permeability(x) * g).dot(n))
            }
            Boundary::NoFlowWithFixedCells { .. } => Some(0.0),
            Boundary::Dirichlet => None,
        }
    }

    /// The mesh families the benchmark assigns, by the names of the files'
    /// folder (FVCA5) or name prefix (FVCA6) in `data/fvca`. The families in
    /// [`NONCONFORMING_FAMILIES`] are to be read from their `.typ2` files.
    ///
    /// - 1.1: mesh1, mesh4_1, mesh4_2 (the call's "mesh4"); 1.2: mesh1, mesh3.
    /// - 2: mesh1. 3: mesh2 (plus an unnamed fine reference mesh). 4: mesh5,
    ///   mesh5_reg (reference: [`Self::reference_mesh`]). 5: mesh2.
    ///   6: mesh6, mesh7. 7: mesh6. 8: mesh8. 9: mesh9.
    /// - FVCA6: which family each test uses is recalled, not verified
    ///   (notes, section 3.4, \[MEMORY\]). Test 1: tet, hexa, dkershaw, bls,
    ///   dbls (the recalled Voronoi and checkerboard families are not
    ///   available; hexa, the uniform cubes, is our addition). Test 2: bls,
    ///   dbls (the prisms). Test 3: hexa, in place of the random hexahedra
    ///   (RandMesh, MED files only, not available). Test 5: hexa and bls, in
    ///   place of the recalled locally refined or checkerboard meshes (not
    ///   available); both align with its interfaces, the tetrahedra do not
    ///   (module docs).
    pub fn families(self) -> &'static [&'static str] {
        match self {
            FvcaTest::Fvca5Test1_1 => &["mesh1", "mesh4_1", "mesh4_2"],
            FvcaTest::Fvca5Test1_2 => &["mesh1", "mesh3"],
            FvcaTest::Fvca5Test2 { .. } => &["mesh1"],
            FvcaTest::Fvca5Test3 | FvcaTest::Fvca5Test5 => &["mesh2"],
            FvcaTest::Fvca5Test4 => &["mesh5", "mesh5_reg"],
            FvcaTest::Fvca5Test6 => &["mesh6", "mesh7"],
            FvcaTest::Fvca5Test7 => &["mesh6"],
            FvcaTest::Fvca5Test8 => &["mesh8"],
            FvcaTest::Fvca5Test9 => &["mesh9"],
            FvcaTest::Fvca6Test1 => &["tet", "hexa", "dkershaw", "bls", "dbls"],
            FvcaTest::Fvca6Test2 => &["bls", "dbls"],
            FvcaTest::Fvca6Test3 => &["hexa"],
            FvcaTest::Fvca6Test5 => &["hexa", "bls"],
        }
    }

    /// The fine mesh the benchmark names for a reference solution: mesh5_ref
    /// (320×320) for test 4 \[C10]. Test 3's "fine reference grid" is not
    /// named by the call; None there and for the other tests.
    pub fn reference_mesh(self) -> Option<&'static str> {
        match self {
            FvcaTest::Fvca5Test4 => Some("mesh5_ref"),
            _ => None,
        }
    }

    /// The bounds a solution must respect, for the tests that check a
    /// maximum principle (no exact solution): [0, 1] for tests 3 and 9
    /// (Hopf's second lemma in 9) \[C9] \[C15], [0, ∞) for test 8 (u ≥ 0, Hopf's
    /// first lemma; the call states no upper bound) \[C14], and [0, 1] for
    /// test 4, which the call does not state but the continuous maximum
    /// principle gives (f = 0, boundary data 1 − x) \[C10].
    pub fn expected_bounds(self) -> Option<(f64, f64)> {
        match self {
            FvcaTest::Fvca5Test3 | FvcaTest::Fvca5Test4 | FvcaTest::Fvca5Test9 => Some((0.0, 1.0)),
            FvcaTest::Fvca5Test8 => Some((0.0, f64::INFINITY)),
            _ => None,
        }
    }

    /// The exact reference quantities \[C20], for the tests with an exact
    /// solution. Closed forms where we derived them (tests 1.1, 2, 6, 7 and
    /// FVCA6 1, 3, 5, and the fluxes and ∫f of 1.2); elsewhere numbers
    /// computed here to 13 or more digits by two independent quadratures,
    /// which agree with the notes' table (section 2.4, 3.2) to its digits,
    /// except test 5's x = 1 and y = 1 fluxes: the notes' 0.4169691170 is
    /// 0.41696911694698 rounded twice; correctly rounded it is 0.4169691169.
    pub fn reference(self) -> Option<Reference> {
        let r =
            |fluxes: &[f64], source_integral, energy, l2_norm, grad_l2_norm, range: (f64, f64)| {
                Some(Reference {
                    boundary_fluxes: fluxes.to_vec(),
                    source_integral,
                    energy,
                    l2_norm,
                    grad_l2_norm,
                    u_min: range.0,
                    u_max: range.1,
                    range_exact: true,
                })
            };
        let (s1, c1) = 1f64.sin_cos();
        match self {
            FvcaTest::Fvca5Test1_1 => r(
                &[4.0; 4],
                16.0,
                128.0 / 15.0,
                8.0 / 15.0,
                (256.0f64 / 45.0).sqrt(),
                (0.0, 1.0),
            ),
            FvcaTest::Fvca5Test1_2 => {
                // x = 0: ∫ (K∇u)_x dy = −1.5 cos 1 − 2 sin 1 − 1/2; y = 0:
                // −2 sin 1 − 1.5 cos 1 + 1/4; x = 1 and y = 1: 3/4.
                let x0 = -1.5 * c1 - 2.0 * s1 - 0.5;
                let y0 = -1.5 * c1 - 2.0 * s1 + 0.25;
                r(
                    &[x0, 0.75, y0, 0.75],
                    x0 + y0 + 1.5,
                    3.539_287_990_516_18,
                    0.468_518_500_706_858,
                    1.355_535_575_623_69,
                    (0.0, 1.0 + s1),
                )
            }
            FvcaTest::Fvca5Test2 { delta } => {
                // k = 2π/√δ; K∇u·∇u = 4π² e^{−2ky} because δk² = 4π².
                let k = 2.0 * PI / delta.sqrt();
                let flux = 2.0 * PI * -(-k).exp_m1() / k;
                let e2 = -(-2.0 * k).exp_m1() / (2.0 * k); // ∫₀¹ e^{−2ky} dy
                r(
                    &[flux, -flux, 0.0, 0.0],
                    0.0,
                    4.0 * PI * PI * e2,
                    (0.5 * e2).sqrt(),
                    (0.5 * (4.0 * PI * PI + k * k) * e2).sqrt(),
                    (-1.0, 1.0),
                )
            }
            FvcaTest::Fvca5Test5 => {
                let x1 = 0.416_969_116_946_979;
                r(
                    &[2.0, x1, 2.0, x1],
                    4.0 + 2.0 * x1,
                    2.630_583_654_897_89,
                    0.5,
                    PI / 2f64.sqrt(),
                    (0.0, 1.0),
                )
            }
            FvcaTest::Fvca5Test6 => r(
                // Flux density −α(y) through x = 0: the drain crosses it over
                // a length 0.05.
                &[-(0.95 + 0.05 * 100.0), 0.95 + 0.05 * 100.0, -SLOPE, SLOPE],
                0.0,
                1.04 * 5.95,
                (67.0f64 / 150.0).sqrt(),
                1.04f64.sqrt(),
                (-1.2, 0.0),
            ),
            FvcaTest::Fvca5Test7 => r(
                // Uniform flux −K∇u = (−δ, 1).
                &[SLOPE, -SLOPE, -1.0, 1.0],
                0.0,
                1547.0 / 250.0,
                (1_297_063.0f64 / 96_000.0).sqrt(),
                (130_247.0f64 / 250.0).sqrt(),
                (-5.575, 0.575),
            ),
            FvcaTest::Fvca6Test1 => {
                let y = -(3f64.sqrt()) / PI;
                r(
                    &[0.0, 0.0, y, y, y, y],
                    4.0 * y,
                    3.0 * PI * PI / 8.0,
                    (9.0f64 / 8.0).sqrt(),
                    PI * (3.0f64 / 8.0).sqrt(),
                    (0.0, 2.0),
                )
            }
            FvcaTest::Fvca6Test2 => Some(Reference {
                // z = 0: ∫∫ (x² + y² + 1) x³y² = 17/90; x = 0: u_x = 0.
                boundary_fluxes: vec![
                    0.0,
                    -0.748_943_678_864_87,
                    1.349_883_149_705_12,
                    -0.693_203_168_336_53,
                    17.0 / 90.0,
                    0.066_880_050_639_835,
                ],
                source_integral: 0.163_505_242_032_44,
                energy: 8.800_861_849_795_7,
                l2_norm: 0.217_189_085_040_08,
                grad_l2_norm: 2.282_889_300_069_9,
                u_min: -0.8629,
                u_max: 1.0486,
                range_exact: false,
            }),
            FvcaTest::Fvca6Test3 => r(
                &[0.0; 6],
                0.0,
                1002.0 * PI * PI / 2.0,
                (1.0f64 / 8.0).sqrt(),
                2.0 * PI * (3.0f64 / 8.0).sqrt(),
                (-1.0, 1.0),
            ),
            FvcaTest::Fvca6Test5 => {
                // Per subdomain (volume 1/4): ∫ over x of 2π cos(2πx) times
                // ±1/π twice on the faces; energy 4π²/32 Σ α² tr K;
                // ‖u‖² = Σ α²/32.
                let (mut x0, mut energy, mut u2) = (0.0, 0.0, 0.0);
                for i in 1..=4 {
                    let (k, a) = fvca6_test5_data(i);
                    let sign = if i == 1 || i == 3 { 1.0 } else { -1.0 };
                    x0 += sign * a * 2.0 / PI;
                    energy += a * a * (k[0] + k[1] + k[2]);
                    u2 += a * a;
                }
                energy *= 4.0 * PI * PI / 32.0;
                r(
                    &[x0, -x0, 0.0, 0.0, 0.0, 0.0],
                    0.0,
                    energy,
                    (u2 / 32.0).sqrt(),
                    (3.0 * 4.0 * PI * PI * u2 / 32.0).sqrt(),
                    (-100.0, 100.0),
                )
            }
            FvcaTest::Fvca5Test3
            | FvcaTest::Fvca5Test4
            | FvcaTest::Fvca5Test8
            | FvcaTest::Fvca5Test9 => None,
        }
    }
}

/// The FVCA5 mesh families with hanging nodes, to be read as polygons from
/// their `.typ2` files (notes, section 2.5).
pub const NONCONFORMING_FAMILIES: [&str; 3] = ["mesh3", "mesh5", "mesh7"];

/// FVCA5 test 3's boundary data \[C9]: on x = 0 and y = 0, 1 up to 0.2 and
/// 1/2 from 0.3 along the side; on x = 1 and y = 1, 1/2 up to 0.7 and 0 from
/// 0.8; linear in the gaps. Continuous at the corners (1 at (0,0), 1/2 at
/// (1,0) and (0,1), 0 at (1,1)). Evaluated on the side nearest to x.
fn test3_boundary_value(x: &Vec3) -> f64 {
    let d = [x.x, 1.0 - x.x, x.y, 1.0 - x.y];
    let side = (0..4).fold(0, |b, i| if d[i] < d[b] { i } else { b });
    match side {
        0 => ramp(x.y, 0.2, 0.3, 1.0, 0.5),
        1 => ramp(x.y, 0.7, 0.8, 0.5, 0.0),
        2 => ramp(x.x, 0.2, 0.3, 1.0, 0.5),
        _ => ramp(x.x, 0.7, 0.8, 0.5, 0.0),
    }
}
