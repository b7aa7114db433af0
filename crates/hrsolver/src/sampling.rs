//! Deterministic low-discrepancy sample points on planar polygons.
//!
//! Transfers are estimated from a fixed number of sample pairs. The points
//! come from a Halton sequence (bases 2, 3, 5, 7), so an estimate is the
//! same on every run and converges faster than independent random samples.

use glam::DVec3;

/// The radical inverse of `i` in `base`: the Halton sequence's coordinate.
pub fn radical_inverse(mut i: u64, base: u64) -> f64 {
    let inv = 1.0 / base as f64;
    let mut f = inv;
    let mut r = 0.0;
    while i > 0 {
        r += (i % base) as f64 * f;
        i /= base;
        f *= inv;
    }
    r
}

/// Point `k` of the 4-D Halton sequence, skipping the first 20 points,
/// which correlate strongly between dimensions. The first
/// [`HALTON_TABLED`] points come from a table (the solver asks for the
/// same few dozen points for every link: 2.6% of an engine solve went to
/// computing them).
#[inline]
pub fn halton4(k: u64) -> [f64; 4] {
    static TABLE: std::sync::OnceLock<Vec<[f64; 4]>> = std::sync::OnceLock::new();
    match usize::try_from(k) {
        Ok(i) if i < HALTON_TABLED => {
            TABLE.get_or_init(|| (0..HALTON_TABLED as u64).map(halton4_computed).collect())[i]
        }
        _ => halton4_computed(k),
    }
}

/// Points of [`halton4`] kept in its table.
pub const HALTON_TABLED: usize = 1024;

fn halton4_computed(k: u64) -> [f64; 4] {
    let i = k + 20;
    [
        radical_inverse(i, 2),
        radical_inverse(i, 3),
        radical_inverse(i, 5),
        radical_inverse(i, 7),
    ]
}

/// A planar convex polygon (counter-clockwise seen from its front) that can
/// be sampled uniformly by area.
#[derive(Clone, Debug, PartialEq)]
pub struct Polygon {
    /// Vertices, counter-clockwise around `normal`.
    pub vertices: Vec<DVec3>,
    /// Fan triangles' cumulative areas, for area-uniform sampling.
    cdf: Vec<f64>,
    /// Total area.
    pub area: f64,
    /// Unit normal (right-handed with the vertex order).
    pub normal: DVec3,
}

impl Polygon {
    /// A polygon from its vertices; returns `None` for fewer than three or a
    /// zero-area polygon.
    pub fn new(vertices: Vec<DVec3>) -> Option<Self> {
        if vertices.len() < 3 {
            return None;
        }
        let mut cdf = Vec::with_capacity(vertices.len() - 2);
        let mut sum = DVec3::ZERO;
        let mut acc = 0.0;
        for k in 1..vertices.len() - 1 {
            let c = (vertices[k] - vertices[0]).cross(vertices[k + 1] - vertices[0]);
            sum += c;
            acc += 0.5 * c.length();
            cdf.push(acc);
        }
        let area = acc;
        (area > 0.0 && sum.length() > 0.0).then(|| Polygon {
            normal: sum.normalize(),
            vertices,
            cdf,
            area,
        })
    }

    /// A rectangle (parallelogram): corner `origin`, edges `u` and `v`.
    ///
    /// # Panics
    /// When `u` and `v` span no area; use [`Polygon::new`] to get `None` instead.
    pub fn rectangle(origin: DVec3, u: DVec3, v: DVec3) -> Self {
        Self::new(vec![origin, origin + u, origin + u + v, origin + v]).expect("non-degenerate rectangle")
    }

    /// A regular `n`-gon approximating a disk of radius `r` at `centre`,
    /// facing `normal`. Its area is slightly below πr².
    ///
    /// # Panics
    /// When `r` is zero, `n < 3` or `normal` is zero; use [`Polygon::new`]
    /// to get `None` instead.
    pub fn disk(centre: DVec3, normal: DVec3, r: f64, n: usize) -> Self {
        let normal = normal.normalize();
        let u = normal.any_orthonormal_vector();
        let v = normal.cross(u);
        let pts = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                centre + (u * a.cos() + v * a.sin()) * r
            })
            .collect();
        Self::new(pts).expect("non-degenerate disk")
    }

    /// Its fan triangles `(v0, vk+1, vk+2)` with their areas.
    pub(crate) fn fan(&self) -> impl Iterator<Item = ([DVec3; 3], f64)> + '_ {
        (0..self.cdf.len()).map(|k| {
            let lo = if k == 0 { 0.0 } else { self.cdf[k - 1] };
            (
                [self.vertices[0], self.vertices[k + 1], self.vertices[k + 2]],
                self.cdf[k] - lo,
            )
        })
    }

    /// The area-weighted normal S = area × normal.
    pub fn sum_normal(&self) -> DVec3 {
        self.normal * self.area
    }

    /// Maps `(s, t)` in the unit square to a point, uniformly by area.
    pub fn sample(&self, s: f64, t: f64) -> DVec3 {
        let target = s * self.area;
        let k = self.cdf.partition_point(|&c| c < target).min(self.cdf.len() - 1);
        let lo = if k == 0 { 0.0 } else { self.cdf[k - 1] };
        let within = ((target - lo) / (self.cdf[k] - lo).max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
        // Uniform point in triangle (v0, vk+1, vk+2) from two numbers.
        triangle_point(
            [self.vertices[0], self.vertices[k + 1], self.vertices[k + 2]],
            within,
            t,
        )
    }
}

/// The point of triangle `[a, b, c]` for two numbers in [0, 1], uniform by
/// area when they are.
pub fn triangle_point([a, b, c]: [DVec3; 3], s: f64, t: f64) -> DVec3 {
    let su = s.sqrt();
    a * (1.0 - su) + b * (su * (1.0 - t)) + c * (su * t)
}

/// Barycentric coordinates of `p` in triangle `t`, clamped into it (a
/// point off its plane is projected onto it first; a degenerate triangle
/// gives its first corner).
pub fn barycentric(p: DVec3, t: [DVec3; 3]) -> DVec3 {
    let (e0, e1, d) = (t[1] - t[0], t[2] - t[0], p - t[0]);
    let (a, b, c) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
    let (x, y) = (d.dot(e0), d.dot(e1));
    let den = a * c - b * b;
    if !(den.abs() > 0.0) {
        return DVec3::new(1.0, 0.0, 0.0);
    }
    let v = ((c * x - b * y) / den).clamp(0.0, 1.0);
    let w = ((a * y - b * x) / den).clamp(0.0, 1.0 - v);
    DVec3::new(1.0 - v - w, v, w)
}

/// The signed solid angle of triangle `a b c` seen from `p` (van Oosterom
/// and Strackee): positive when `p` is in front of it (the triangle runs
/// counter-clockwise seen from `p`), negative behind.
pub fn signed_solid_angle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (a, b, c) = (a - p, b - p, c - p);
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = -a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * num.atan2(den)
}

/// The signed solid angle of a planar polygon seen from `p` (its fan).
pub fn polygon_solid_angle(p: DVec3, poly: &Polygon) -> f64 {
    let v = &poly.vertices;
    (1..v.len().saturating_sub(1))
        .map(|i| signed_solid_angle(p, v[0], v[i], v[i + 1]))
        .sum()
}

/// The signed solid angle of a planar region seen from `p`, from its
/// boundary edges (counter-clockwise seen from its front, holes the other
/// way): the sum over the edges of the triangles each makes with one point
/// of the plane.
pub fn region_solid_angle(p: DVec3, edges: &[[DVec3; 2]]) -> f64 {
    let Some(q) = edges.first().map(|e| e[0]) else {
        return 0.0;
    };
    edges.iter().map(|&[a, b]| signed_solid_angle(p, q, a, b)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table gives the computed points bit for bit, on both sides of
    /// its end.
    #[test]
    fn tabled_halton_points_are_the_computed_ones() {
        for k in (0..HALTON_TABLED as u64 + 8).chain([1 << 20, u64::MAX - 100]) {
            assert_eq!(
                halton4(k).map(f64::to_bits),
                halton4_computed(k).map(f64::to_bits),
                "{k}"
            );
        }
        assert_eq!(
            halton4(0),
            [
                radical_inverse(20, 2),
                radical_inverse(20, 3),
                radical_inverse(20, 5),
                radical_inverse(20, 7)
            ]
        );
    }
}
