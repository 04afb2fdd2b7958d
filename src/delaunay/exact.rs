//! The in-sphere predicate with a cheap path for near-degenerate input.
//!
//! Shewchuk's adaptive insphere (through `robust`) is exact but, once its
//! floating-point filter fails, zero-fills large fixed buffers on every call.
//! On lattices (millions of exactly cospherical quintuples) that dominated the
//! run time. Here: the same stage-A filter (Shewchuk 1997, isperrboundA), then,
//! when the coordinate differences are exact (always on lattices, by Sterbenz's
//! lemma for nearby points), the determinant is evaluated exactly with
//! zero-eliminating floating-point expansions (Shewchuk 1997, sections 2.5-2.8)
//! in reused buffers; otherwise `robust::insphere` decides.

const EPS: f64 = 1.1102230246251565e-16; // 2^-53
const ISPERRBOUND_A: f64 = (16.0 + 224.0 * EPS) * EPS;

#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let x = a + b;
    let bv = x - a;
    let av = x - bv;
    (x, (a - av) + (b - bv))
}

#[inline]
fn two_diff_tail(a: f64, b: f64, x: f64) -> f64 {
    let bv = a - x;
    let av = x + bv;
    (a - av) + (bv - b)
}

/// Dekker's splitting (Shewchuk's Split): a = hi + lo with 26-bit halves.
#[inline]
fn split(a: f64) -> (f64, f64) {
    let c = 134217729.0 * a; // 2^27 + 1
    let hi = c - (c - a);
    (hi, a - hi)
}

/// a * b = p + e exactly (Dekker; no FMA, which is a library call on the
/// baseline x86-64 target).
#[inline]
fn two_product(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    let (ah, al) = split(a);
    let (bh, bl) = split(b);
    let err = p - ah * bh - al * bh - ah * bl;
    (p, al * bl - err)
}

/// h = e * b (scale-expansion with zero elimination); returns the length.
fn scale(e: &[f64], b: f64, h: &mut [f64]) -> usize {
    let mut n = 0;
    let (mut q, t) = two_product(e[0], b);
    if t != 0.0 {
        h[n] = t;
        n += 1;
    }
    for &ei in &e[1..] {
        let (p1, p0) = two_product(ei, b);
        let (s, t) = two_sum(q, p0);
        if t != 0.0 {
            h[n] = t;
            n += 1;
        }
        let x = p1 + s;
        let t = s - (x - p1);
        if t != 0.0 {
            h[n] = t;
            n += 1;
        }
        q = x;
    }
    if q != 0.0 || n == 0 {
        h[n] = q;
        n += 1;
    }
    n
}

/// h = e + f (Shewchuk's fast expansion sum with zero elimination, with
/// Two-Sum throughout, which equals Fast-Two-Sum where the latter applies).
fn sum(e: &[f64], f: &[f64], h: &mut [f64]) -> usize {
    if f.len() == 1 && f[0] == 0.0 {
        h[..e.len()].copy_from_slice(e);
        return e.len();
    }
    if e.len() == 1 && e[0] == 0.0 {
        h[..f.len()].copy_from_slice(f);
        return f.len();
    }
    let (mut i, mut j, mut n) = (0, 0, 0);
    let next = |i: &mut usize, j: &mut usize| {
        if *j >= f.len() || (*i < e.len() && e[*i].abs() < f[*j].abs()) {
            *i += 1;
            e[*i - 1]
        } else {
            *j += 1;
            f[*j - 1]
        }
    };
    let mut q = next(&mut i, &mut j);
    while i + j < e.len() + f.len() {
        let (s, t) = two_sum(q, next(&mut i, &mut j));
        if t != 0.0 {
            h[n] = t;
            n += 1;
        }
        q = s;
    }
    if q != 0.0 || n == 0 {
        h[n] = q;
        n += 1;
    }
    n
}

/// A short expansion on the stack.
#[derive(Clone, Copy)]
struct Short<const N: usize> {
    c: [f64; N],
    n: usize,
}

impl<const N: usize> Short<N> {
    fn sum_of_products(pairs: &[(f64, f64)]) -> Self {
        let mut acc = Short { c: [0.0; N], n: 1 };
        let mut tmp = [0.0; N];
        for &(a, b) in pairs {
            let (hi, lo) = two_product(a, b);
            let pair = [lo, hi];
            let m = sum(&acc.c[..acc.n], &pair, &mut tmp);
            acc.c[..m].copy_from_slice(&tmp[..m]);
            acc.n = m;
        }
        acc
    }
    fn as_slice(&self) -> &[f64] {
        &self.c[..self.n]
    }
}

/// Reusable buffers for the exact evaluation (no per-call zero-filling).
pub(crate) struct Scratch {
    acc: Vec<f64>,
    tmp: Vec<f64>,
    prod: Vec<f64>,
}

impl Default for Scratch {
    fn default() -> Self {
        Scratch {
            acc: vec![0.0; 4096],
            tmp: vec![0.0; 4096],
            prod: vec![0.0; 256],
        }
    }
}

/// Sign-valued in-sphere determinant with `robust::insphere`'s convention
/// (positive when e is inside the sphere through a, b, c, d if those are
/// positively oriented in Shewchuk's orient3d sense).
pub(crate) fn insphere(
    s: &mut Scratch,
    pa: &[f64; 3],
    pb: &[f64; 3],
    pc: &[f64; 3],
    pd: &[f64; 3],
    pe: &[f64; 3],
) -> f64 {
    let d = |p: &[f64; 3], k: usize| p[k] - pe[k];
    let (aex, aey, aez) = (d(pa, 0), d(pa, 1), d(pa, 2));
    let (bex, bey, bez) = (d(pb, 0), d(pb, 1), d(pb, 2));
    let (cex, cey, cez) = (d(pc, 0), d(pc, 1), d(pc, 2));
    let (dex, dey, dez) = (d(pd, 0), d(pd, 1), d(pd, 2));
    let ab = aex * bey - bex * aey;
    let bc = bex * cey - cex * bey;
    let cd = cex * dey - dex * cey;
    let da = dex * aey - aex * dey;
    let ac = aex * cey - cex * aey;
    let bd = bex * dey - dex * bey;
    let abc = aez * bc - bez * ac + cez * ab;
    let bcd = bez * cd - cez * bd + dez * bc;
    let cda = cez * da + dez * ac + aez * cd;
    let dab = dez * ab + aez * bd + bez * da;
    let alift = aex * aex + aey * aey + aez * aez;
    let blift = bex * bex + bey * bey + bez * bez;
    let clift = cex * cex + cey * cey + cez * cez;
    let dlift = dex * dex + dey * dey + dez * dez;
    let det = (dlift * abc - clift * dab) + (blift * cda - alift * bcd);
    let m = |x: f64, y: f64| (x * y).abs();
    let permanent = ((m(cex, dey) + m(dex, cey)) * bez.abs()
        + (m(dex, bey) + m(bex, dey)) * cez.abs()
        + (m(bex, cey) + m(cex, bey)) * dez.abs())
        * alift
        + ((m(dex, aey) + m(aex, dey)) * cez.abs()
            + (m(aex, cey) + m(cex, aey)) * dez.abs()
            + (m(cex, dey) + m(dex, cey)) * aez.abs())
            * blift
        + ((m(aex, bey) + m(bex, aey)) * dez.abs()
            + (m(bex, dey) + m(dex, bey)) * aez.abs()
            + (m(dex, aey) + m(aex, dey)) * bez.abs())
            * clift
        + ((m(bex, cey) + m(cex, bey)) * aez.abs()
            + (m(cex, aey) + m(aex, cey)) * bez.abs()
            + (m(aex, bey) + m(bex, aey)) * cez.abs())
            * dlift;
    let bound = ISPERRBOUND_A * permanent;
    if det > bound || -det > bound {
        return det;
    }
    let exact = [
        (pa[0], aex),
        (pa[1], aey),
        (pa[2], aez),
        (pb[0], bex),
        (pb[1], bey),
        (pb[2], bez),
        (pc[0], cex),
        (pc[1], cey),
        (pc[2], cez),
        (pd[0], dex),
        (pd[1], dey),
        (pd[2], dez),
    ]
    .iter()
    .enumerate()
    .all(|(k, &(p, x))| two_diff_tail(p, pe[k % 3], x) == 0.0);
    if !exact {
        return robust::insphere(c3(pa), c3(pb), c3(pc), c3(pd), c3(pe));
    }
    if let Some(det) = without_rounding(
        [aex, aey, aez],
        [bex, bey, bez],
        [cex, cey, cez],
        [dex, dey, dez],
    ) {
        return det;
    }
    // All differences are exact doubles: evaluate the same cofactor expansion
    // with expansions. Each 3x3 minor is a sum of 12 products of three doubles.
    let minor3 = |z: [f64; 3], x: [f64; 3], y: [f64; 3]| {
        // z0 (x1 y2 - x2 y1) - z1 (x0 y2 - x2 y0) + z2 (x0 y1 - x1 y0)
        let mut parts = [[0.0; 8]; 3];
        let mut lens = [0; 3];
        for (k, (zi, (p, q), sg)) in [
            (z[0], (1, 2), 1.0),
            (z[1], (0, 2), -1.0),
            (z[2], (0, 1), 1.0),
        ]
        .into_iter()
        .enumerate()
        {
            let (h1, l1) = two_product(x[p], y[q]);
            let (h2, l2) = two_product(x[q], y[p]);
            let mut m2 = [0.0; 4];
            let n2 = sum(&[l1, h1], &[-l2, -h2], &mut m2);
            lens[k] = scale(&m2[..n2], zi * sg, &mut parts[k]);
        }
        let mut t = [0.0; 16];
        let nt = sum(&parts[0][..lens[0]], &parts[1][..lens[1]], &mut t);
        let mut out = Short::<24> { c: [0.0; 24], n: 0 };
        out.n = sum(&t[..nt], &parts[2][..lens[2]], &mut out.c);
        out
    };
    let abc_e = minor3([aez, bez, cez], [aex, bex, cex], [aey, bey, cey]);
    let bcd_e = minor3([bez, cez, dez], [bex, cex, dex], [bey, cey, dey]);
    let cda_e = minor3([cez, dez, aez], [cex, dex, aex], [cey, dey, aey]);
    let dab_e = minor3([dez, aez, bez], [dex, aex, bex], [dey, aey, bey]);
    let lift = |x: f64, y: f64, z: f64| Short::<8>::sum_of_products(&[(x, x), (y, y), (z, z)]);
    let terms = [
        (abc_e, lift(dex, dey, dez), 1.0),
        (dab_e, lift(cex, cey, cez), -1.0),
        (cda_e, lift(bex, bey, bez), 1.0),
        (bcd_e, lift(aex, aey, aez), -1.0),
    ];
    let Scratch { acc, tmp, prod } = s;
    acc[0] = 0.0;
    let mut n = 1;
    for (minor, lift, sign) in &terms {
        if minor.n == 1 && minor.c[0] == 0.0 {
            continue;
        }
        for &l in lift.as_slice() {
            let m = scale(minor.as_slice(), l * sign, prod);
            let k = sum(&acc[..n], &prod[..m], tmp);
            std::mem::swap(acc, tmp);
            n = k;
        }
    }
    acc[..n]
        .iter()
        .rev()
        .copied()
        .find(|&x| x != 0.0)
        .unwrap_or(0.0)
}

/// The in-sphere determinant of exact differences in plain floating point,
/// returned only if no operation rounded (every product and sum error-free,
/// checked with Dekker's product and Knuth's sum): then it is exact. This
/// decides integer and other dyadic grids (lattices) without expansions.
fn without_rounding(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> Option<f64> {
    /// Arithmetic that remembers whether anything rounded.
    struct Checked(bool);
    impl Checked {
        #[inline]
        fn mul(&mut self, x: f64, y: f64) -> f64 {
            let (p, e) = two_product(x, y);
            self.0 &= e == 0.0;
            p
        }
        #[inline]
        fn add(&mut self, x: f64, y: f64) -> f64 {
            let (s, e) = two_sum(x, y);
            self.0 &= e == 0.0;
            s
        }
        #[inline]
        fn m2(&mut self, p: [f64; 3], q: [f64; 3]) -> f64 {
            let (u, v) = (self.mul(p[0], q[1]), self.mul(q[0], p[1]));
            self.add(u, -v)
        }
        #[inline]
        fn lift(&mut self, p: [f64; 3]) -> f64 {
            let (x, y, z) = (
                self.mul(p[0], p[0]),
                self.mul(p[1], p[1]),
                self.mul(p[2], p[2]),
            );
            let s = self.add(x, y);
            self.add(s, z)
        }
        #[inline]
        fn m3(&mut self, z: [f64; 3], m: [f64; 3], sign: [f64; 3]) -> f64 {
            let t0 = self.mul(z[0], m[0]);
            let t1 = self.mul(z[1], m[1]);
            let t2 = self.mul(z[2], m[2]);
            let s = self.add(sign[0] * t0, sign[1] * t1);
            self.add(s, sign[2] * t2)
        }
    }
    let mut k = Checked(true);
    let (ab, bc, cd) = (k.m2(a, b), k.m2(b, c), k.m2(c, d));
    let (da, ac, bd) = (k.m2(d, a), k.m2(a, c), k.m2(b, d));
    let (p, m) = (1.0, -1.0);
    let abc = k.m3([a[2], b[2], c[2]], [bc, ac, ab], [p, m, p]);
    let bcd = k.m3([b[2], c[2], d[2]], [cd, bd, bc], [p, m, p]);
    let cda = k.m3([c[2], d[2], a[2]], [da, ac, cd], [p, p, p]);
    let dab = k.m3([d[2], a[2], b[2]], [ab, bd, da], [p, p, p]);
    let (al, bl, cl, dl) = (k.lift(a), k.lift(b), k.lift(c), k.lift(d));
    let t = [
        k.mul(dl, abc),
        k.mul(cl, dab),
        k.mul(bl, cda),
        k.mul(al, bcd),
    ];
    let u = k.add(t[0], -t[1]);
    let v = k.add(t[2], -t[3]);
    let det = k.add(u, v);
    k.0.then_some(det)
}

fn c3(p: &[f64; 3]) -> robust::Coord3D<f64> {
    robust::Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_robust_on_random_and_degenerate_quintuples() {
        let mut s = Scratch::default();
        let mut rng = crate::rng::Rng::new(11);
        let mut u = || rng.uniform();
        for trial in 0..20000 {
            let mut p = [[0.0; 3]; 5];
            for q in &mut p {
                for c in q.iter_mut() {
                    *c = match trial % 3 {
                        0 => 0.0025 + 0.005 * (u() * 4.0).floor(),
                        1 => (u() * 4.0).floor() - 1.0,
                        _ => u(),
                    };
                }
            }
            let mine = insphere(&mut s, &p[0], &p[1], &p[2], &p[3], &p[4]);
            let theirs = robust::insphere(c3(&p[0]), c3(&p[1]), c3(&p[2]), c3(&p[3]), c3(&p[4]));
            assert_eq!(
                mine.partial_cmp(&0.0),
                theirs.partial_cmp(&0.0),
                "trial {trial}: {p:?}"
            );
        }
    }
}
