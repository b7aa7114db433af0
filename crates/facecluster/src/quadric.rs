//! The fit quadric (A, b, c) of a point set, its best-fit plane, and a
//! robust symmetric 3×3 eigen-solver.
//!
//! Points are integrated over triangle areas rather than summed over
//! vertices: `c = Σ area`, `b = Σ ∫x dA`, `A = Σ ∫x xᵀ dA`. A sliver
//! triangle then weighs as much as its area and no more, which matters for
//! CAD tessellations where vertex sums over-weight dense fans.

use glam::{DMat3, DVec3};

/// Ten coefficients: the symmetric matrix A (6), the vector b (3) and c.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Quadric {
    /// Upper triangle of A: xx, xy, xz, yy, yz, zz.
    pub a: [f64; 6],
    /// First moment.
    pub b: DVec3,
    /// Weight (area).
    pub c: f64,
}

impl Quadric {
    /// The area-weighted quadric of one triangle, coordinates already
    /// relative to a local origin.
    pub fn triangle(p0: DVec3, p1: DVec3, p2: DVec3) -> Self {
        let area = 0.5 * (p1 - p0).cross(p2 - p0).length();
        let s = p0 + p1 + p2;
        // ∫ x xᵀ dA = A/12 (Σ vᵢvᵢᵀ + s sᵀ)
        let k = area / 12.0;
        let outer = |u: DVec3, v: DVec3| [u.x * v.x, u.x * v.y, u.x * v.z, u.y * v.y, u.y * v.z, u.z * v.z];
        let mut a = [0.0; 6];
        for m in [outer(p0, p0), outer(p1, p1), outer(p2, p2), outer(s, s)] {
            for i in 0..6 {
                a[i] += k * m[i];
            }
        }
        Self {
            a,
            b: s * (area / 3.0),
            c: area,
        }
    }

    /// Sum of two quadrics (the quadric of the union).
    pub fn add(&self, o: &Quadric) -> Quadric {
        let mut a = self.a;
        for (x, y) in a.iter_mut().zip(o.a) {
            *x += y;
        }
        Quadric {
            a,
            b: self.b + o.b,
            c: self.c + o.c,
        }
    }

    /// Covariance scatter Z = A − b bᵀ / c, as `[xx, xy, xz, yy, yz, zz]`.
    pub fn scatter(&self) -> [f64; 6] {
        if self.c <= 0.0 {
            return [0.0; 6];
        }
        let b = self.b;
        let ic = 1.0 / self.c;
        [
            self.a[0] - b.x * b.x * ic,
            self.a[1] - b.x * b.y * ic,
            self.a[2] - b.x * b.z * ic,
            self.a[3] - b.y * b.y * ic,
            self.a[4] - b.y * b.z * ic,
            self.a[5] - b.z * b.z * ic,
        ]
    }

    /// Mean squared distance of the area to its best-fit plane (E_fit).
    pub fn fit_error(&self) -> f64 {
        if self.c <= 0.0 {
            return 0.0;
        }
        (smallest_eigenvalue(self.scatter()) / self.c).max(0.0)
    }

    /// Area-weighted centroid.
    pub fn centroid(&self) -> DVec3 {
        if self.c > 0.0 {
            self.b / self.c
        } else {
            DVec3::ZERO
        }
    }
}

/// Smallest eigenvalue of a symmetric 3×3 matrix, closed form (Smith 1961).
/// Fast enough for the collapse loop's cost evaluations.
pub fn smallest_eigenvalue(m: [f64; 6]) -> f64 {
    let [a00, a01, a02, a11, a12, a22] = m;
    let p1 = a01 * a01 + a02 * a02 + a12 * a12;
    let q = (a00 + a11 + a22) / 3.0;
    let p2 = (a00 - q).powi(2) + (a11 - q).powi(2) + (a22 - q).powi(2) + 2.0 * p1;
    if !(p2 > 0.0) {
        return q;
    }
    let p = (p2 / 6.0).sqrt();
    let (b00, b11, b22) = ((a00 - q) / p, (a11 - q) / p, (a22 - q) / p);
    let (b01, b02, b12) = (a01 / p, a02 / p, a12 / p);
    let det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02);
    let r = (det / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos()
}

/// Eigen-decomposition of a symmetric 3×3 matrix by cyclic Jacobi
/// rotations: robust for repeated and zero eigenvalues. Returns eigenvalues
/// in ascending order and the matching unit eigenvectors as matrix columns,
/// forming a right-handed frame.
#[allow(clippy::needless_range_loop)] // the rotation indexes rows and columns alike
pub fn symmetric_eigen(m: [f64; 6]) -> (DVec3, DMat3) {
    let mut a = [[m[0], m[1], m[2]], [m[1], m[3], m[4]], [m[2], m[4], m[5]]];
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let scale = a.iter().flatten().fold(0.0f64, |s, x| s.max(x.abs()));
    if scale > 0.0 && scale.is_finite() {
        for _sweep in 0..32 {
            let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
            if off <= 1e-300 || off <= scale * 1e-17 {
                break;
            }
            for (p, q) in [(0, 1), (0, 2), (1, 2)] {
                if a[p][q].abs() <= f64::MIN_POSITIVE {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..3 {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..3 {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]));
    let col = |i: usize| DVec3::new(v[0][i], v[1][i], v[2][i]).normalize_or(DVec3::X);
    let (e0, e1) = (col(order[0]), col(order[1]));
    let e1 = (e1 - e0 * e0.dot(e1)).normalize_or(e0.any_orthonormal_vector());
    let e2 = e0.cross(e1);
    (
        DVec3::new(a[order[0]][order[0]], a[order[1]][order[1]], a[order[2]][order[2]]),
        DMat3::from_cols(e0, e1, e2),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sym(m: DMat3) -> [f64; 6] {
        [m.x_axis.x, m.y_axis.x, m.z_axis.x, m.y_axis.y, m.z_axis.y, m.z_axis.z]
    }

    #[test]
    fn eigen_recovers_rotated_diagonals_including_repeated_and_zero() {
        let r = DMat3::from_quat(glam::DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -1.1, 2.0));
        for diag in [
            [1.0, 2.0, 3.0],
            [0.0, 1.0, 1.0],
            [0.0, 0.0, 5.0],
            [1e-12, 1.0, 1e6],
            [2.0, 2.0, 2.0],
        ] {
            let m = r * DMat3::from_diagonal(DVec3::from_array(diag)) * r.transpose();
            let (vals, vecs) = symmetric_eigen(sym(m));
            let mut d = diag;
            d.sort_by(f64::total_cmp);
            for i in 0..3 {
                let tol = 1e-9 * d[2].abs().max(1.0);
                assert!((vals[i] - d[i]).abs() < tol, "{diag:?}: {vals:?}");
                let v = vecs.col(i);
                assert!(
                    ((m * v) - v * vals[i]).length() < 1e-8 * d[2].max(1.0),
                    "{diag:?} vec {i}"
                );
            }
            assert!((vecs.determinant() - 1.0).abs() < 1e-9);
            let small = smallest_eigenvalue(sym(m));
            assert!((small - d[0]).abs() < 1e-9 * d[2].max(1.0), "{diag:?}: {small}");
        }
    }

    #[test]
    fn planar_triangles_have_zero_fit_error_and_a_tilted_pair_does_not() {
        let q1 = Quadric::triangle(DVec3::ZERO, DVec3::X, DVec3::Y);
        let q2 = Quadric::triangle(DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y);
        assert!(q1.add(&q2).fit_error() < 1e-15);
        let q3 = Quadric::triangle(DVec3::X, DVec3::new(1.0, 1.0, 1.0), DVec3::Y);
        assert!(q1.add(&q3).fit_error() > 1e-3);
        assert!((q1.c - 0.5).abs() < 1e-15);
        assert!((q1.centroid() - DVec3::new(1.0 / 3.0, 1.0 / 3.0, 0.0)).length() < 1e-15);
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn triangle_second_moment_matches_monte_carlo() {
        let (p0, p1, p2) = (
            DVec3::new(0.2, -1.0, 0.5),
            DVec3::new(2.0, 0.3, -0.4),
            DVec3::new(-0.7, 1.5, 1.0),
        );
        let q = Quadric::triangle(p0, p1, p2);
        let mut acc = [0.0f64; 6];
        let n = 200_000;
        let mut state = 12345u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..n {
            let (mut u, mut v) = (rnd(), rnd());
            if u + v > 1.0 {
                u = 1.0 - u;
                v = 1.0 - v;
            }
            let x = p0 + (p1 - p0) * u + (p2 - p0) * v;
            let o = [x.x * x.x, x.x * x.y, x.x * x.z, x.y * x.y, x.y * x.z, x.z * x.z];
            for i in 0..6 {
                acc[i] += o[i];
            }
        }
        for i in 0..6 {
            let mc = acc[i] / n as f64 * q.c;
            assert!(
                (mc - q.a[i]).abs() < 0.02 * q.a.iter().fold(0.0f64, |m, x| m.max(x.abs())),
                "{i}: {mc} vs {}",
                q.a[i]
            );
        }
    }
}
