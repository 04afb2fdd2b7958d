//! Exact overlap of a ball with an axis-aligned box, for cell porosity \[N8].
//!
//! 2D: the area of a disk inside a rectangle in closed form, by
//! inclusion-exclusion over the four "corner" regions {x >= a, y >= b}.
//! 3D: the volume as the integral over z of that area for the disk slice of
//! radius sqrt(R^2 - z^2). The integrand is analytic between the heights
//! where the slice radius meets a rectangle side or corner; the integral is
//! split there, and each piece is mapped by the smoothstep substitution
//! z = z0 + (z1 - z0)(3u^2 - 2u^3), which removes the square-root endpoint
//! behaviour, then integrated by 32-point Gauss-Legendre (16 points leave 1e-10 relative
//! error on a spherical cap; 32 reach round-off).

/// Area of {x >= a, y >= b} inside the disk of radius `r` at the origin.
fn corner(a: f64, b: f64, r: f64) -> f64 {
    if a < 0.0 {
        return half_plane(b, r) - corner(-a, b, r);
    }
    if b < 0.0 {
        return half_plane(a, r) - corner(a, -b, r);
    }
    if a * a + b * b >= r * r {
        return 0.0;
    }
    // integral from a to xb of (sqrt(r^2 - x^2) - b) dx, xb = sqrt(r^2 - b^2)
    let xb = (r * r - b * b).sqrt();
    let prim = |x: f64| {
        0.5 * (x * (r * r - x * x).max(0.0).sqrt() + r * r * (x / r).clamp(-1.0, 1.0).asin())
    };
    prim(xb) - prim(a) - b * (xb - a)
}

/// sqrt(r^2 - x^2) as sqrt((r - x)(r + x)), accurate near |x| = r.
fn half_chord(x: f64, r: f64) -> f64 {
    ((r - x) * (r + x)).max(0.0).sqrt()
}

/// Area of {y >= b} inside the disk of radius `r` (a circular segment):
/// r^2 acos(b/r) - b sqrt(r^2 - b^2), with acos(b/r) = atan2(c, b) for the
/// half chord c, which stays accurate where the segment is thin.
fn half_plane(b: f64, r: f64) -> f64 {
    if b >= r {
        0.0
    } else if b <= -r {
        std::f64::consts::PI * r * r
    } else if b >= 0.0 {
        let c = half_chord(b, r);
        r * r * c.atan2(b) - b * c
    } else {
        std::f64::consts::PI * r * r - half_plane(-b, r)
    }
}

/// Area of the disk (centre c, radius r) inside [lo, hi] (2D).
pub fn disk_rectangle(c: [f64; 2], r: f64, lo: [f64; 2], hi: [f64; 2]) -> f64 {
    if r <= 0.0 {
        return 0.0;
    }
    let (x0, x1) = (lo[0] - c[0], hi[0] - c[0]);
    let (y0, y1) = (lo[1] - c[1], hi[1] - c[1]);
    if x0 >= r || x1 <= -r || y0 >= r || y1 <= -r {
        return 0.0;
    }
    if x0 <= -r && x1 >= r && y0 <= -r && y1 >= r {
        return std::f64::consts::PI * r * r;
    }
    let a = corner(x0, y0, r) - corner(x1, y0, r) - corner(x0, y1, r) + corner(x1, y1, r);
    a.max(0.0)
}

/// Gauss-Legendre nodes and weights on [-1, 1] (positive half; the rule is
/// symmetric), by Newton's method on the Legendre polynomial P_n.
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for i in 0..n / 2 {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            // Three-term recurrence for P_n(x) and its derivative.
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        out.push((x, 2.0 / ((1.0 - x * x) * dp * dp)));
    }
    out
}

fn gauss32() -> &'static [(f64, f64)] {
    static RULE: std::sync::OnceLock<Vec<(f64, f64)>> = std::sync::OnceLock::new();
    RULE.get_or_init(|| gauss_legendre(32))
}

/// Volume of the ball (centre c, radius r) inside the box [lo, hi] (3D).
pub fn ball_box(c: [f64; 3], r: f64, lo: [f64; 3], hi: [f64; 3]) -> f64 {
    if r <= 0.0 {
        return 0.0;
    }
    let rel: [(f64, f64); 3] = std::array::from_fn(|k| (lo[k] - c[k], hi[k] - c[k]));
    if rel.iter().any(|&(a, b)| a >= r || b <= -r) {
        return 0.0;
    }
    if rel.iter().all(|&(a, b)| a <= -r && b >= r) {
        return 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    }
    let (z0, z1) = (rel[2].0.max(-r), rel[2].1.min(r));
    let (xs, ys) = ([rel[0].0, rel[0].1], [rel[1].0, rel[1].1]);
    // Heights where the slice radius rho(z) = sqrt(r^2 - z^2) crosses |x|,
    // |y| or a corner distance: the integrand is analytic in between.
    let mut cuts = vec![z0, z1];
    let mut add = |s2: f64| {
        if s2 < r * r {
            let z = (r * r - s2).sqrt();
            for zz in [z, -z] {
                if zz > z0 && zz < z1 {
                    cuts.push(zz);
                }
            }
        }
    };
    for &x in &xs {
        add(x * x);
        for &y in &ys {
            add(x * x + y * y);
        }
    }
    for &y in &ys {
        add(y * y);
    }
    cuts.sort_by(|a, b| a.total_cmp(b));
    let area = |z: f64| {
        let rho = (r * r - z * z).max(0.0).sqrt();
        disk_rectangle([0.0, 0.0], rho, [xs[0], ys[0]], [xs[1], ys[1]])
    };
    let mut vol = 0.0;
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let h = b - a;
        if h <= 0.0 {
            continue;
        }
        for &(x, wt) in gauss32() {
            for u in [0.5 * (1.0 - x), 0.5 * (1.0 + x)] {
                let z = a + h * u * u * (3.0 - 2.0 * u);
                let dz = h * 6.0 * u * (1.0 - u);
                vol += 0.5 * wt * area(z) * dz;
            }
        }
    }
    vol
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn disk_and_ball_pieces_match_closed_forms_and_partition() {
        // Half, quarter and eighth pieces through the centre.
        let r = 0.3;
        assert!(
            (disk_rectangle([0.0, 0.0], r, [0.0, -1.0], [1.0, 1.0]) - PI * r * r / 2.0).abs()
                < 1e-15
        );
        assert!(
            (disk_rectangle([0.0, 0.0], r, [0.0, 0.0], [1.0, 1.0]) - PI * r * r / 4.0).abs()
                < 1e-15
        );
        let v = 4.0 / 3.0 * PI * r.powi(3);
        assert!((ball_box([0.0; 3], r, [0.0; 3], [1.0; 3]) - v / 8.0).abs() < 1e-15);
        // A spherical cap: h = r - a, V = pi h^2 (3r - h) / 3.
        let a = 0.1;
        let h = r - a;
        let cap = PI * h * h * (3.0 * r - h) / 3.0;
        let got = ball_box([0.0; 3], r, [a, -1.0, -1.0], [1.0, 1.0, 1.0]);
        assert!((got - cap).abs() < 1e-15 * v.max(1.0), "{got} vs {cap}");
        // Any grid cut through a ball: the pieces add up to the ball.
        let c = [0.37, 0.52, 0.44];
        let r = 0.23;
        let cuts = [0.0, 0.3, 0.45, 0.61, 1.0];
        let mut total = 0.0;
        for i in 0..4 {
            for j in 0..4 {
                for k in 0..4 {
                    total += ball_box(
                        c,
                        r,
                        [cuts[i], cuts[j], cuts[k]],
                        [cuts[i + 1], cuts[j + 1], cuts[k + 1]],
                    );
                }
            }
        }
        let v = 4.0 / 3.0 * PI * r.powi(3);
        assert!(((total - v) / v).abs() < 1e-13, "{total} vs {v}");
        let mut area = 0.0;
        for i in 0..4 {
            for j in 0..4 {
                area += disk_rectangle(
                    [c[0], c[1]],
                    r,
                    [cuts[i], cuts[j]],
                    [cuts[i + 1], cuts[j + 1]],
                );
            }
        }
        assert!(((area - PI * r * r) / (PI * r * r)).abs() < 1e-14);
    }
}
