//! Exact validity tests on UV triangles and the distortion metrics.
//!
//! Orientation uses Shewchuk's adaptive-precision `orient2d` (the `robust`
//! crate), so "flipped" and "overlapping" are decided exactly on the
//! coordinates given, with no tolerance.

use glam::{DVec2, DVec3};
use robust::{orient2d, Coord};

fn coord(p: DVec2) -> Coord<f64> {
    Coord { x: p.x, y: p.y }
}

/// Exact orientation: > 0 counter-clockwise, 0 collinear, < 0 clockwise.
pub fn orientation(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    orient2d(coord(a), coord(b), coord(c))
}

/// Whether two counter-clockwise triangles' interiors intersect, decided
/// exactly. For convex polygons, disjoint interiors always have a weakly
/// separating line through an edge of one of them; triangles that only
/// share an edge or a vertex do not overlap.
pub fn triangles_overlap(t1: [DVec2; 3], t2: [DVec2; 3]) -> bool {
    let separated_by = |a: [DVec2; 3], b: [DVec2; 3]| {
        (0..3).any(|k| {
            let (p, q) = (a[k], a[(k + 1) % 3]);
            b.iter().all(|&r| orientation(p, q, r) <= 0.0)
        })
    };
    !(separated_by(t1, t2) || separated_by(t2, t1))
}

/// Pairs of triangles (by index) whose interiors overlap, found through a
/// uniform grid over their boxes; every candidate pair is tested exactly.
/// Triangles with non-positive orientation are not tested here (see
/// [`flipped`]). Stops after `limit` pairs.
pub fn overlapping_pairs(tris: &[[DVec2; 3]], limit: usize) -> Vec<(u32, u32)> {
    let live: Vec<u32> = (0..tris.len() as u32)
        .filter(|&i| {
            let t = tris[i as usize];
            orientation(t[0], t[1], t[2]) > 0.0
        })
        .collect();
    if live.len() < 2 {
        return Vec::new();
    }
    let boxes: Vec<(DVec2, DVec2)> = tris
        .iter()
        .map(|t| (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2])))
        .collect();
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    let mut side = 0.0;
    for &i in &live {
        let (a, b) = boxes[i as usize];
        lo = lo.min(a);
        hi = hi.max(b);
        side += (b - a).max_element();
    }
    let extent = (hi - lo).max(DVec2::splat(1e-300));
    // Cells as large as the mean box side, so that long slivers cover a
    // few cells each rather than thousands; at most 2048 cells a side.
    let cell = (side / live.len() as f64)
        .max(extent.max_element() / 2048.0)
        .max(1e-300);
    let dims = ((extent / cell).ceil().as_uvec2().max(glam::UVec2::ONE)).min(glam::UVec2::splat(2048));
    let cell_of = |p: DVec2| {
        let c = ((p - lo) / extent * dims.as_dvec2()).floor();
        (
            c.x.clamp(0.0, dims.x as f64 - 1.0) as u32,
            c.y.clamp(0.0, dims.y as f64 - 1.0) as u32,
        )
    };
    // Each live triangle's first cell, and one entry per cell its box covers.
    let mut first_cell = vec![(0u32, 0u32); tris.len()];
    let mut entries: Vec<(u32, u32)> = Vec::new();
    for &i in &live {
        let (a, b) = boxes[i as usize];
        let (c0, c1) = (cell_of(a), cell_of(b));
        first_cell[i as usize] = c0;
        for y in c0.1..=c1.1 {
            for x in c0.0..=c1.0 {
                entries.push((y * dims.x + x, i));
            }
        }
    }
    entries.sort_unstable();
    let mut out = Vec::new();
    let mut s = 0;
    while s < entries.len() {
        let mut e = s + 1;
        while e < entries.len() && entries[e].0 == entries[s].0 {
            e += 1;
        }
        let cell_id = entries[s].0;
        for x in s..e {
            for y in x + 1..e {
                let (i, j) = (entries[x].1, entries[y].1);
                let (bi, bj) = (boxes[i as usize], boxes[j as usize]);
                if bi.0.x > bj.1.x || bj.0.x > bi.1.x || bi.0.y > bj.1.y || bj.0.y > bi.1.y {
                    continue;
                }
                // Test each pair once: in the cell holding the corner where
                // their boxes' intersection starts (the larger of their
                // first cells, as the cell map is monotone).
                let (ci, cj) = (first_cell[i as usize], first_cell[j as usize]);
                if ci.1.max(cj.1) * dims.x + ci.0.max(cj.0) != cell_id {
                    continue;
                }
                if triangles_overlap(tris[i as usize], tris[j as usize]) {
                    out.push((i.min(j), i.max(j)));
                    if out.len() >= limit {
                        return out;
                    }
                }
            }
        }
        s = e;
    }
    out
}

/// Area of the intersection of two counter-clockwise triangles
/// (Sutherland–Hodgman clipping, f64): how much an overlap matters.
pub fn overlap_area(a: [DVec2; 3], b: [DVec2; 3]) -> f64 {
    let mut poly: Vec<DVec2> = a.to_vec();
    for k in 0..3 {
        let (p, q) = (b[k], b[(k + 1) % 3]);
        let inside = |r: DVec2| (q - p).perp_dot(r - p) >= 0.0;
        let mut out = Vec::with_capacity(poly.len() + 2);
        for i in 0..poly.len() {
            let (c, d) = (poly[i], poly[(i + 1) % poly.len()]);
            let (ic, id) = (inside(c), inside(d));
            if ic {
                out.push(c);
            }
            if ic != id {
                let (sc, sd) = ((q - p).perp_dot(c - p), (q - p).perp_dot(d - p));
                let t = sc / (sc - sd);
                out.push(c + (d - c) * t);
            }
        }
        poly = out;
        if poly.len() < 3 {
            return 0.0;
        }
    }
    let mut area = 0.0;
    for i in 0..poly.len() {
        area += poly[i].perp_dot(poly[(i + 1) % poly.len()]);
    }
    (area / 2.0).abs()
}

/// Triangles whose UV orientation is not strictly counter-clockwise
/// (flipped or collapsed), decided exactly.
pub fn flipped(tris: &[[DVec2; 3]]) -> Vec<u32> {
    (0..tris.len() as u32)
        .filter(|&i| {
            let t = tris[i as usize];
            !(orientation(t[0], t[1], t[2]) > 0.0)
        })
        .collect()
}

/// Distortion of a parameterization against its surface (Sander, Snyder,
/// Gortler, Hoppe 2001), after scaling the UVs so that their total area
/// equals the surface area.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Distortion {
    /// L2 stretch: √(Σ A (Γ² + γ²)/2 / Σ A) over the triangles, Γ ≥ γ the
    /// singular values of the map from UV to the surface. 1 is isometric.
    pub stretch_l2: f64,
    /// L∞ stretch: the largest Γ of any triangle.
    pub stretch_inf: f64,
    /// Area-weighted mean of Γ/γ: 1 is conformal (angles kept).
    pub angle: f64,
    /// Sum of the surface area.
    pub area_3d: f64,
    /// Sum of the UV area before scaling.
    pub area_uv: f64,
}

/// Distortion of UV triangles against surface triangles (corner for corner).
pub fn distortion(surface: &[[DVec3; 3]], uv: &[[DVec2; 3]]) -> Distortion {
    let area_3d: f64 = surface
        .iter()
        .map(|p| 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length())
        .sum();
    let area_uv: f64 = uv.iter().map(|t| 0.5 * (t[1] - t[0]).perp_dot(t[2] - t[0])).sum();
    if !(area_3d > 0.0) || !(area_uv > 0.0) {
        return Distortion {
            stretch_l2: f64::INFINITY,
            stretch_inf: f64::INFINITY,
            angle: f64::INFINITY,
            area_3d,
            area_uv,
        };
    }
    let scale = (area_3d / area_uv).sqrt();
    let (mut l2, mut inf, mut angle) = (0.0f64, 0.0f64, 0.0f64);
    for (p, t) in surface.iter().zip(uv) {
        let a3 = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
        if !(a3 > 0.0) {
            continue;
        }
        let (s1, s2, s3) = (t[0] * scale, t[1] * scale, t[2] * scale);
        let au = 0.5 * (s2 - s1).perp_dot(s3 - s1);
        if !(au > 0.0) {
            l2 += a3 * 1e30;
            inf = f64::INFINITY;
            angle += a3 * 1e30;
            continue;
        }
        // Sander's Ss, St: partial derivatives of the surface point in u, v.
        let ss = (p[0] * (s2.y - s3.y) + p[1] * (s3.y - s1.y) + p[2] * (s1.y - s2.y)) / (2.0 * au);
        let st = (p[0] * (s3.x - s2.x) + p[1] * (s1.x - s3.x) + p[2] * (s2.x - s1.x)) / (2.0 * au);
        let (a, b, c) = (ss.dot(ss), ss.dot(st), st.dot(st));
        let root = ((a - c) * (a - c) + 4.0 * b * b).sqrt();
        let big = (0.5 * (a + c + root)).max(0.0).sqrt();
        let small = (0.5 * (a + c - root)).max(0.0).sqrt();
        l2 += a3 * 0.5 * (a + c);
        inf = inf.max(big);
        angle += a3 * if small > 0.0 { big / small } else { 1e30 };
    }
    Distortion {
        stretch_l2: (l2 / area_3d).sqrt(),
        stretch_inf: inf,
        angle: angle / area_3d,
        area_3d,
        area_uv,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlap_is_exact_at_shared_edges_and_touching_vertices() {
        let a = [DVec2::new(0.0, 0.0), DVec2::new(1.0, 0.0), DVec2::new(0.0, 1.0)];
        let b = [DVec2::new(1.0, 0.0), DVec2::new(1.0, 1.0), DVec2::new(0.0, 1.0)];
        assert!(!triangles_overlap(a, b));
        // b pushed 1 ulp across the shared edge overlaps.
        let eps = f64::EPSILON;
        let c = [
            DVec2::new(1.0 - eps, 0.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0 - eps),
        ];
        assert!(triangles_overlap(a, c));
        assert!(triangles_overlap(a, a));
        let far = [DVec2::new(5.0, 5.0), DVec2::new(6.0, 5.0), DVec2::new(5.0, 6.0)];
        assert!(!triangles_overlap(a, far));
        // One inside the other.
        let inner = [DVec2::new(0.1, 0.1), DVec2::new(0.2, 0.1), DVec2::new(0.1, 0.2)];
        assert!(triangles_overlap(a, inner));
        assert_eq!(overlapping_pairs(&[a, b, far], 10), vec![]);
        assert!((overlap_area(a, a) - 0.5).abs() < 1e-12);
        assert!((overlap_area(a, inner) - 0.005).abs() < 1e-12);
        assert_eq!(overlap_area(a, b), 0.0);
        assert!(overlap_area(a, c) < 1e-15 && overlap_area(a, c) > 0.0);
        assert_eq!(overlapping_pairs(&[a, b, inner, far], 10), vec![(0, 2)]);
    }

    #[test]
    fn the_grid_finds_overlaps_among_long_slivers() {
        // A strip of 5,000 slivers 1 wide and 10,000 long, side by side
        // (integer coordinates: neighbours share their edges exactly), then
        // one sliver shifted half a width onto its neighbour.
        let (w, l) = (1.0, 1e4);
        let mut tris = Vec::new();
        for k in 0..5000 {
            let x = k as f64;
            tris.push([DVec2::new(x, 0.0), DVec2::new(x + w, 0.0), DVec2::new(x + w, l)]);
            tris.push([DVec2::new(x, 0.0), DVec2::new(x + w, l), DVec2::new(x, l)]);
        }
        assert_eq!(overlapping_pairs(&tris, 10), vec![]);
        let shifted = tris[4000].map(|p| p + DVec2::new(0.5 * w, 0.0));
        tris.push(shifted);
        let pairs = overlapping_pairs(&tris, 10);
        assert!(pairs.contains(&(4000, 10_000)), "{pairs:?}");
    }

    #[test]
    fn an_isometric_map_has_unit_stretch() {
        let p = [[DVec3::ZERO, DVec3::X, DVec3::Y]];
        let uv = [[DVec2::ZERO, DVec2::X * 3.0, DVec2::Y * 3.0]];
        let d = distortion(&p, &uv);
        assert!(
            (d.stretch_l2 - 1.0).abs() < 1e-12 && (d.angle - 1.0).abs() < 1e-12,
            "{d:?}"
        );
        let squashed = [[DVec2::ZERO, DVec2::X * 2.0, DVec2::Y * 0.5]];
        let d = distortion(&p, &squashed);
        assert!(d.stretch_l2 > 1.2 && (d.angle - 4.0).abs() < 1e-9, "{d:?}");
    }
}
