//! Oriented bounding boxes, 2D convex hulls and minimum-area enclosing
//! rectangles (rotating calipers).

use glam::{DMat3, DVec2, DVec3, Quat, Vec3};

/// An oriented box: `center + rotation * (±half_extents)`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Obb {
    /// Centre, object space.
    pub center: Vec3,
    /// Rotation from box axes to object axes, as a unit quaternion's
    /// `[x, y, z, w]` (four floats without [`Quat`]'s 16-byte alignment,
    /// which padded every cluster node by 8 bytes); [`Obb::rotation`]
    /// gives the [`Quat`].
    pub rotation: [f32; 4],
    /// Half extents along the box's local x, y, z.
    pub half_extents: Vec3,
}

impl Obb {
    /// Rotation from box axes to object axes.
    pub fn rotation(&self) -> Quat {
        Quat::from_array(self.rotation)
    }

    /// The three unit box axes in object space.
    pub fn axes(&self) -> [Vec3; 3] {
        let q = self.rotation();
        [q * Vec3::X, q * Vec3::Y, q * Vec3::Z]
    }

    /// The eight corners.
    pub fn corners(&self) -> [Vec3; 8] {
        let [ax, ay, az] = self.axes();
        let h = self.half_extents;
        let mut out = [Vec3::ZERO; 8];
        for (i, c) in out.iter_mut().enumerate() {
            let sx = if i & 1 == 0 { -h.x } else { h.x };
            let sy = if i & 2 == 0 { -h.y } else { h.y };
            let sz = if i & 4 == 0 { -h.z } else { h.z };
            *c = self.center + ax * sx + ay * sy + az * sz;
        }
        out
    }

    /// True when `p` lies inside, allowing `tol` outside each face.
    pub fn contains(&self, p: Vec3, tol: f32) -> bool {
        let d = p - self.center;
        let [ax, ay, az] = self.axes();
        d.dot(ax).abs() <= self.half_extents.x + tol
            && d.dot(ay).abs() <= self.half_extents.y + tol
            && d.dot(az).abs() <= self.half_extents.z + tol
    }

    /// Box volume.
    pub fn volume(&self) -> f32 {
        8.0 * self.half_extents.x * self.half_extents.y * self.half_extents.z
    }

    /// Exact box of `points` (relative to `origin`) in the right-handed
    /// orthonormal `frame`, returned in absolute coordinates.
    pub(crate) fn fit(frame: DMat3, origin: DVec3, points: impl Iterator<Item = DVec3>) -> Obb {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        let t = frame.transpose();
        for p in points {
            let l = t * p;
            lo = lo.min(l);
            hi = hi.max(l);
        }
        if lo.x > hi.x {
            lo = DVec3::ZERO;
            hi = DVec3::ZERO;
        }
        let center_local = (lo + hi) * 0.5;
        let center = frame * center_local + origin;
        let half = (hi - lo) * 0.5;
        // Round outwards so f32 storage still contains every point.
        let pad = half.max_element().max(center.abs().max_element()) * 4.0 * f32::EPSILON as f64;
        let rotation = Quat::from_mat3(&glam::Mat3::from_cols(
            frame.x_axis.as_vec3(),
            frame.y_axis.as_vec3(),
            frame.z_axis.as_vec3(),
        ))
        .normalize();
        Obb {
            center: center.as_vec3(),
            rotation: rotation.to_array(),
            half_extents: (half + DVec3::splat(pad)).as_vec3(),
        }
    }
}

/// Convex hull of 2D points (Andrew's monotone chain, O(n log n)),
/// counter-clockwise, without collinear points. Returns indices into `pts`.
pub fn convex_hull(pts: &[DVec2]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..pts.len()).collect();
    idx.sort_by(|&a, &b| pts[a].x.total_cmp(&pts[b].x).then(pts[a].y.total_cmp(&pts[b].y)));
    idx.dedup_by(|a, b| pts[*a] == pts[*b]);
    if idx.len() < 3 {
        return idx;
    }
    let cross = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    let mut hull: Vec<usize> = Vec::with_capacity(idx.len() * 2);
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &usize>> = if pass == 0 {
            Box::new(idx.iter())
        } else {
            Box::new(idx.iter().rev())
        };
        for &i in iter {
            while hull.len() >= start + 2 && cross(pts[hull[hull.len() - 2]], pts[hull[hull.len() - 1]], pts[i]) <= 0.0
            {
                hull.pop();
            }
            hull.push(i);
        }
        hull.pop();
    }
    hull
}

/// Minimum-area enclosing rectangle of a convex polygon (counter-clockwise)
/// by rotating calipers, O(h). Returns the unit direction of one rectangle
/// side; the other is its perpendicular.
pub fn min_area_rect_direction(hull: &[DVec2]) -> DVec2 {
    let h = hull.len();
    if h < 3 {
        return if h == 2 {
            (hull[1] - hull[0]).normalize_or(DVec2::X)
        } else {
            DVec2::X
        };
    }
    let mut best = (f64::INFINITY, DVec2::X);
    // Calipers: for edge i, indices of the extreme points along +e, +n, -e.
    let (mut j, mut k, mut m) = (1usize, 1usize, 1usize);
    for i in 0..h {
        let e = (hull[(i + 1) % h] - hull[i]).normalize_or_zero();
        if e == DVec2::ZERO {
            continue;
        }
        let n = e.perp();
        let base = hull[i];
        let along = |p: DVec2| (p - base).dot(e);
        let up = |p: DVec2| (p - base).dot(n);
        while along(hull[(j + 1) % h]) > along(hull[j % h]) {
            j += 1;
        }
        k = k.max(j);
        while up(hull[(k + 1) % h]) > up(hull[k % h]) {
            k += 1;
        }
        m = m.max(k);
        while along(hull[(m + 1) % h]) < along(hull[m % h]) {
            m += 1;
        }
        let width = along(hull[j % h]) - along(hull[m % h]);
        let height = up(hull[k % h]);
        let area = width * height;
        if area < best.0 {
            best = (area, e);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_square_with_inner_points() {
        let pts = [
            DVec2::new(0., 0.),
            DVec2::new(1., 0.),
            DVec2::new(1., 1.),
            DVec2::new(0., 1.),
            DVec2::new(0.5, 0.5),
            DVec2::new(0.5, 0.0),
        ];
        let h = convex_hull(&pts);
        assert_eq!(h.len(), 4);
        assert!(!h.contains(&4) && !h.contains(&5));
    }

    #[test]
    fn calipers_find_the_rotated_rectangle_exactly() {
        for deg in [0.0f64, 17.0, 45.0, 71.0, 89.9] {
            let a = deg.to_radians();
            let (e, n) = (DVec2::new(a.cos(), a.sin()), DVec2::new(-a.sin(), a.cos()));
            let pts: Vec<DVec2> = [(0., 0.), (3., 0.), (3., 1.), (0., 1.), (1.5, 0.0), (2., 1.)]
                .iter()
                .map(|&(x, y)| e * x + n * y + DVec2::new(5.0, -2.0))
                .collect();
            let hull: Vec<DVec2> = convex_hull(&pts).into_iter().map(|i| pts[i]).collect();
            let d = min_area_rect_direction(&hull);
            assert!(d.dot(e).abs() > 1.0 - 1e-9 || d.dot(n).abs() > 1.0 - 1e-9, "{deg}: {d}");
        }
    }

    #[test]
    fn calipers_beat_every_sampled_direction_on_random_hulls() {
        let mut s = 99u64;
        let mut r = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..50 {
            let pts: Vec<DVec2> = (0..30).map(|_| DVec2::new(r() * 4.0, r())).collect();
            let hull: Vec<DVec2> = convex_hull(&pts).into_iter().map(|i| pts[i]).collect();
            let area = |d: DVec2| {
                let n = d.perp();
                let (a0, a1) = hull
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(l, h), p| (l.min(p.dot(d)), h.max(p.dot(d))));
                let (b0, b1) = hull
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(l, h), p| (l.min(p.dot(n)), h.max(p.dot(n))));
                (a1 - a0) * (b1 - b0)
            };
            let best = area(min_area_rect_direction(&hull));
            for k in 0..720 {
                let a = k as f64 * std::f64::consts::PI / 720.0;
                assert!(best <= area(DVec2::new(a.cos(), a.sin())) + 1e-9);
            }
        }
    }
}
