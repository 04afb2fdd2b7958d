//! The pore ball of a Delaunay simplex \[N1]: the largest ball tangent to the
//! D+1 vertex balls (Cao et al. 2024, section 2.1(2), "largest standard
//! tangent sphere inside each tetrahedron"; the paper iterates a nonlinear
//! system, we solve it in closed form), bounded by the simplex \[N10].
//!
//! |c - x_k| = r_k + rho for k = 0..D. Subtracting equation 0 from equation k
//! leaves D linear equations, so c = x_0 + u - rho w; substituting into
//! equation 0 gives a quadratic in rho. Newton's method on the D+1 original
//! equations then polishes a root to round-off.
//!
//! The paper's ball is inside its tetrahedron only when the tetrahedron is
//! not flat. Near-flat tetrahedra (the outer layer of a packing, a wall, four
//! balls nearly sharing a tangent plane) have tangent balls of any size far
//! outside them, which then swallow the tensor of their cell. We therefore
//! keep the tangent ball when its centre lies in the simplex, and otherwise
//! take the largest empty ball centred in the simplex: the maximum over the
//! closed simplex of the clearance g(c) = min_k (|c - x_k| - r_k). A local
//! maximum of g on a face of dimension m (in its relative interior) is a point
//! of that face at equal clearance from m+1 of the vertex balls (as for the
//! largest empty circle, Toussaint 1983), so the maximum is found by solving
//! the same tangency system restricted to each face, for each subset of m+1
//! balls, and keeping the best point inside its face.

use nalgebra::SVector;

/// A pore: centre and radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ball<const D: usize> {
    pub center: SVector<f64, D>,
    pub radius: f64,
}

/// Solves the n x n system a y = b (n <= 4) by Gaussian elimination with
/// partial pivoting; None when singular.
fn solve_small(n: usize, mut a: [[f64; 4]; 4], mut b: [f64; 4]) -> Option<[f64; 4]> {
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col] == 0.0 || !a[piv][col].is_finite() {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for row in col + 1..n {
            let f = a[row][col] / a[col][col];
            for k in col..n {
                a[row][k] -= f * a[col][k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut y = [0.0; 4];
    for row in (0..n).rev() {
        let s: f64 = (row + 1..n).map(|k| a[row][k] * y[k]).sum();
        y[row] = (b[row] - s) / a[row][row];
    }
    Some(y)
}

/// Matrix with rows x_k - x_0, k = 1..=D.
fn edge_rows<const D: usize>(x: &[SVector<f64, D>]) -> [[f64; 4]; 4] {
    let mut a = [[0.0; 4]; 4];
    for k in 0..D {
        for i in 0..D {
            a[k][i] = x[k + 1][i] - x[0][i];
        }
    }
    a
}

/// Barycentric coordinates of `c` in the simplex `x` (first D+1 entries);
/// None if degenerate.
fn barycentric<const D: usize>(x: &[SVector<f64, D>], c: &SVector<f64, D>) -> Option<[f64; 4]> {
    // c - x_0 = sum_k l_k (x_k - x_0): solve the transposed system.
    let rows = edge_rows(x);
    let mut at = [[0.0; 4]; 4];
    for i in 0..D {
        for k in 0..D {
            at[i][k] = rows[k][i];
        }
    }
    let mut rhs = [0.0; 4];
    for i in 0..D {
        rhs[i] = c[i] - x[0][i];
    }
    let l = solve_small(D, at, rhs)?;
    let mut b = [0.0; 4];
    b[0] = 1.0 - l[..D].iter().sum::<f64>();
    b[1..=D].copy_from_slice(&l[..D]);
    Some(b)
}

/// Distance-like measure of how far `c` is outside the simplex (0 inside).
fn outside<const D: usize>(x: &[SVector<f64, D>], c: &SVector<f64, D>) -> f64 {
    barycentric(x, c)
        .map(|b| b[..=D].iter().map(|&v| (-v).max(0.0)).sum())
        .unwrap_or(f64::INFINITY)
}

/// Largest ball tangent to the balls (x_k, r_k), k = 0..=D \[N1].
/// `x` has D+1 points; radii may be zero (then this is the circumsphere).
/// Returns None when no tangent ball with positive radius exists (the vertex
/// balls overlap too much) or the simplex is degenerate.
pub fn pore_ball<const D: usize>(x: &[SVector<f64, D>], r: &[f64]) -> Option<Ball<D>> {
    debug_assert!(x.len() == D + 1 && r.len() == D + 1);
    // Rows y_k = x_k - x_0: y_k . c' = (|y_k|^2 - r_k^2 + r_0^2)/2 - rho (r_k - r_0).
    let a = edge_rows(x);
    let mut b = [0.0; 4];
    let mut e = [0.0; 4];
    for k in 0..D {
        b[k] = 0.5 * ((x[k + 1] - x[0]).norm_squared() - r[k + 1] * r[k + 1] + r[0] * r[0]);
        e[k] = r[k + 1] - r[0];
    }
    let u = solve_small(D, a, b)?;
    let w = solve_small(D, a, e)?;
    let u = SVector::<f64, D>::from_fn(|k, _| u[k]);
    let w = SVector::<f64, D>::from_fn(|k, _| w[k]);
    // |u - rho w|^2 = (r_0 + rho)^2  ->  qa rho^2 + qb rho + qc = 0.
    let qa = w.norm_squared() - 1.0;
    let qb = -2.0 * (u.dot(&w) + r[0]);
    let qc = u.norm_squared() - r[0] * r[0];
    let (roots, count) = quadratic_roots(qa, qb, qc);
    let mut best: Option<(f64, Ball<D>)> = None;
    for &rho in &roots[..count] {
        if !(rho > 0.0) || !rho.is_finite() {
            continue;
        }
        let c = x[0] + u - w * rho;
        let ball = polish(
            x,
            r,
            Ball {
                center: c,
                radius: rho,
            },
        );
        if !(ball.radius > 0.0) {
            continue;
        }
        let o = outside(x, &ball.center);
        if best.as_ref().is_none_or(|(bo, bb)| {
            o < *bo - 1e-12 || ((o - *bo).abs() <= 1e-12 && ball.radius > bb.radius)
        }) {
            best = Some((o, ball));
        }
    }
    best.map(|(_, b)| b)
}

/// Where a pore's centre was found \[N10].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoreSite {
    /// The paper's tangent ball, its centre inside the simplex.
    Tangent,
    /// The largest empty ball centred on a face of the simplex (the tangent
    /// ball's centre lies outside it, or there is none).
    Face,
}

/// The clearance g(c) = min_k (|c - x_k| - r_k) of a point from the balls.
pub fn clearance<const D: usize>(x: &[SVector<f64, D>], r: &[f64], c: &SVector<f64, D>) -> f64 {
    x.iter()
        .zip(r)
        .map(|(xk, rk)| (c - xk).norm() - rk)
        .fold(f64::INFINITY, f64::min)
}

/// Barycentric tolerance for "inside the simplex or its face".
const INSIDE_TOL: f64 = 1e-12;

/// Points of the face spanned by the vertices `face` (inside it) at equal
/// clearance from the balls `balls` (as many as the face has vertices): the
/// tangency system of `pore_ball` restricted to the face's affine hull,
/// c = p_0 + sum_i t_i (p_i - p_0).
fn face_points<const D: usize>(
    x: &[SVector<f64, D>],
    r: &[f64],
    face: &[usize],
    balls: &[usize],
    mut found: impl FnMut(SVector<f64, D>),
) {
    let m = face.len() - 1;
    let p0 = x[face[0]];
    let s0 = balls[0];
    let mut e = [SVector::<f64, D>::zeros(); 3];
    for i in 0..m {
        e[i] = x[face[i + 1]] - p0;
    }
    let q = p0 - x[s0];
    // Rows k: y_k . (q + E t) = (|y_k|^2 - r_k^2 + r_0^2)/2 - rho (r_k - r_0).
    let mut a = [[0.0; 4]; 4];
    let mut b = [0.0; 4];
    let mut dr = [0.0; 4];
    for k in 0..m {
        let sk = balls[k + 1];
        let y = x[sk] - x[s0];
        for i in 0..m {
            a[k][i] = y.dot(&e[i]);
        }
        b[k] = 0.5 * (y.norm_squared() - r[sk] * r[sk] + r[s0] * r[s0]) - q.dot(&y);
        dr[k] = r[sk] - r[s0];
    }
    let (Some(u), Some(w)) = (solve_small(m, a, b), solve_small(m, a, dr)) else {
        return;
    };
    let mut uu = q;
    let mut ww = SVector::<f64, D>::zeros();
    for i in 0..m {
        uu += e[i] * u[i];
        ww += e[i] * w[i];
    }
    // |U - rho W|^2 = (r_0 + rho)^2.
    let qa = ww.norm_squared() - 1.0;
    let qb = -2.0 * (uu.dot(&ww) + r[s0]);
    let qc = uu.norm_squared() - r[s0] * r[s0];
    let (roots, count) = quadratic_roots(qa, qb, qc);
    for &rho in &roots[..count] {
        if !(rho > 0.0) || !rho.is_finite() {
            continue;
        }
        let mut t_sum = 0.0;
        let mut inside = true;
        for i in 0..m {
            let t = u[i] - rho * w[i];
            t_sum += t;
            inside &= t >= -INSIDE_TOL;
        }
        if inside && 1.0 - t_sum >= -INSIDE_TOL {
            found(x[s0] + uu - ww * rho);
        }
    }
}

/// Radius of the smallest ball holding the points `face` of `x` (2 or 3):
/// half the edge, or the triangle's circumradius if it is acute, else half
/// its longest edge. No point of the face is farther from its nearest
/// vertex, which bounds the clearance on the face.
fn enclosing_radius<const D: usize>(x: &[SVector<f64, D>], face: &[usize]) -> f64 {
    if face.len() == 2 {
        return 0.5 * (x[face[1]] - x[face[0]]).norm();
    }
    let (a, b, c) = (x[face[0]], x[face[1]], x[face[2]]);
    let mut l = [
        (b - c).norm_squared(),
        (c - a).norm_squared(),
        (a - b).norm_squared(),
    ];
    l.sort_unstable_by(f64::total_cmp);
    if l[2] >= l[0] + l[1] {
        return 0.5 * l[2].sqrt();
    }
    // R = abc / (4 area), area^2 = (2 l0 l1 + 2 l1 l2 + 2 l2 l0 - l0^2 - l1^2 - l2^2) / 16.
    let area16 =
        2.0 * (l[0] * l[1] + l[1] * l[2] + l[2] * l[0]) - l[0] * l[0] - l[1] * l[1] - l[2] * l[2];
    (l[0] * l[1] * l[2] / area16.max(f64::MIN_POSITIVE)).sqrt()
}

/// Real roots of qa t^2 + qb t + qc = 0 in the stable form: as qa -> 0 the
/// second tends to -qc/qb and the first to infinity, so nearly linear cases
/// need no special branch; a vanishing qa leaves the linear root.
fn quadratic_roots(qa: f64, qb: f64, qc: f64) -> ([f64; 2], usize) {
    if qa == 0.0 {
        return if qb != 0.0 {
            ([-qc / qb, 0.0], 1)
        } else {
            ([0.0; 2], 0)
        };
    }
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return ([0.0; 2], 0);
    }
    let s = -0.5 * (qb + qb.signum() * disc.sqrt());
    if s != 0.0 {
        ([s / qa, qc / s], 2)
    } else {
        ([0.0; 2], 0)
    }
}

/// The pore of a simplex, bounded by it \[N1], \[N10]: the paper's tangent
/// ball when its centre lies inside the simplex, else the largest empty ball
/// (clearance from the D+1 vertex balls) centred in the closed simplex.
/// Returns the tangent ball (wherever its centre lies; None if there is
/// none) and the pore (None when no point of the simplex has positive
/// clearance, the vertex balls covering it, or the simplex is degenerate).
pub fn simplex_pore<const D: usize>(
    x: &[SVector<f64, D>],
    r: &[f64],
) -> (Option<Ball<D>>, Option<(Ball<D>, PoreSite)>) {
    let tangent = pore_ball(x, r);
    if let Some(b) = tangent {
        if outside(x, &b.center) <= INSIDE_TOL {
            return (tangent, Some((b, PoreSite::Tangent)));
        }
    }
    (tangent, face_pore(x, r))
}

/// The largest empty ball centred on the boundary of the simplex (see the
/// module documentation).
fn face_pore<const D: usize>(x: &[SVector<f64, D>], r: &[f64]) -> Option<(Ball<D>, PoreSite)> {
    barycentric(x, &x[0])?; // degenerate simplices have no pore
    let n = D + 1;
    let mut best: Option<(f64, SVector<f64, D>)> = None;
    let subsets = |size: usize| (0u32..1 << n).filter(move |s| s.count_ones() as usize == size);
    let members = |mask: u32| -> ([usize; 4], usize) {
        let mut ids = [0usize; 4];
        let mut len = 0;
        for i in (0..n).filter(|i| mask >> i & 1 == 1) {
            ids[len] = i;
            len += 1;
        }
        (ids, len)
    };
    // Facets first: their larger clearances let the bound skip most edges.
    for size in (2..=D).rev() {
        for fm in subsets(size) {
            let (face, len) = members(fm);
            let face = &face[..len];
            let r_min = face.iter().map(|&k| r[k]).fold(f64::INFINITY, f64::min);
            if best.is_some_and(|(g, _)| enclosing_radius(x, face) - r_min <= g) {
                continue;
            }
            for bm in subsets(size) {
                let (balls, blen) = members(bm);
                face_points(x, r, face, &balls[..blen], |c| {
                    let g = clearance(x, r, &c);
                    if g > 0.0 && best.is_none_or(|(b, _)| g > b) {
                        best = Some((g, c));
                    }
                });
            }
        }
    }
    best.map(|(g, c)| {
        (
            Ball {
                center: c,
                radius: g,
            },
            PoreSite::Face,
        )
    })
}

/// Newton's method on f_k = |c - x_k|^2 - (r_k + rho)^2 (two steps suffice
/// from the closed form; stops when the update no longer decreases).
fn polish<const D: usize>(x: &[SVector<f64, D>], r: &[f64], mut ball: Ball<D>) -> Ball<D> {
    let resid = |b: &Ball<D>| -> f64 {
        (0..=D)
            .map(|k| ((b.center - x[k]).norm() - (r[k] + b.radius)).abs())
            .fold(0.0, f64::max)
    };
    let mut res = resid(&ball);
    for _ in 0..4 {
        // Residual and Jacobian of the D+1 equations in (c, rho).
        let n = D + 1;
        let mut jac = [[0.0; 4]; 4];
        let mut f = [0.0; 4];
        for k in 0..n {
            let d = ball.center - x[k];
            f[k] = d.norm_squared() - (r[k] + ball.radius).powi(2);
            for i in 0..D {
                jac[k][i] = 2.0 * d[i];
            }
            jac[k][D] = -2.0 * (r[k] + ball.radius);
        }
        let Some(step) = solve_small(n, jac, f) else {
            break;
        };
        let mut next = ball;
        for i in 0..D {
            next.center[i] -= step[i];
        }
        next.radius -= step[D];
        let rn = resid(&next);
        if !(rn < res) {
            break;
        }
        ball = next;
        res = rn;
    }
    ball
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn equal_radii_give_circumsphere_minus_radius() {
        let x = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
        ];
        let b = pore_ball(&x, &[0.1; 4]).unwrap();
        let cc = Vector3::new(0.5, 0.5, 0.5);
        assert!((b.center - cc).norm() < 1e-14);
        assert!((b.radius - (0.75f64.sqrt() - 0.1)).abs() < 1e-14);
        let z = pore_ball(&x, &[0.0; 4]).unwrap();
        assert!((z.radius - 0.75f64.sqrt()).abs() < 1e-14);
    }
}
