//! Irradiance vectors of polygons in closed form (Lambert's loop formula,
//! Arvo's notation), clipped to a receiver's half-space, and the quadrature
//! that replaces the loop formula far from small polygons.

use glam::DVec3;

use crate::sampling::Polygon;

/// The irradiance vector at `y` from a unit-radiosity Lambertian polygon,
/// in closed form: `Φ = (1/2π) Σ θᵢ ûᵢ` over the edges, θᵢ the angle the
/// edge subtends at y and ûᵢ the unit normal of the plane through y and the
/// edge, oriented so that `n · Φ` is the form factor from a differential
/// area at y with normal n (when the polygon is above its horizon). Zero
/// when y is behind the polygon.
pub fn polygon_irradiance_vector(y: DVec3, poly: &Polygon) -> DVec3 {
    if (y - poly.vertices[0]).dot(poly.normal) <= 0.0 {
        return DVec3::ZERO;
    }
    loop_vector(y, &poly.vertices)
}

/// `Φ` of the closed loop `vertices` at `y` (see
/// [`polygon_irradiance_vector`]), without the check for y's side.
pub(super) fn loop_vector(y: DVec3, vertices: &[DVec3]) -> DVec3 {
    let k = vertices.len();
    edges_vector(y, (0..k).map(|i| [vertices[i], vertices[(i + 1) % k]]))
}

/// `Φ` at `y` of a region bounded by `edges` (each from its first to its
/// second point, counter-clockwise seen from the front): the sum of the
/// edges' terms, whatever their order. By Stokes' theorem the region may
/// be any planar set of faces: their shared edges cancel, so only its
/// boundary counts.
pub(super) fn edges_vector(y: DVec3, edges: impl Iterator<Item = [DVec3; 2]>) -> DVec3 {
    let mut phi = DVec3::ZERO;
    for [a, b] in edges {
        let (a, b) = (a - y, b - y);
        let c = a.cross(b);
        let cl = c.length();
        if cl == 0.0 {
            continue;
        }
        let theta = angle(cl, a.dot(b));
        phi += c * (theta / cl);
    }
    // Counter-clockwise vertices seen from the front give Σ θ û pointing away
    // from the polygon; the irradiance vector points towards it.
    -phi / std::f64::consts::TAU
}

/// `atan2(y, x)` for `y ≥ 0` (an angle in [0, π]) to within 1e-8 radians:
/// a minimax polynomial for atan on [0, 1] with the usual octant
/// reductions. Half of an exact transfer's time went to libm's atan2.
pub(super) fn angle(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    if ax == 0.0 && ay == 0.0 {
        return 0.0;
    }
    let (num, den, swap) = if ay > ax { (ax, ay, true) } else { (ay, ax, false) };
    let t = num / den;
    let t2 = t * t;
    // atan(t), t in [0, 1]: t × a degree-8 polynomial in t² (fitted for
    // the least largest error, 6e-9).
    let mut r = 0.002_457_762_226_538_165_5;
    r = r * t2 - 0.014_405_514_936_601_457;
    r = r * t2 + 0.039_788_044_729_009_14;
    r = r * t2 - 0.072_354_475_128_943_54;
    r = r * t2 + 0.104_992_346_374_101_42;
    r = r * t2 - 0.141_613_084_781_067_88;
    r = r * t2 + 0.199_859_181_809_148_4;
    r = r * t2 - 0.333_325_977_546_049;
    r = r * t2 + 0.999_999_886_515_072_2;
    let mut a = r * t;
    if swap {
        a = std::f64::consts::FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = std::f64::consts::PI - a;
    }
    a
}

/// The irradiance vector at `y` on a surface with unit normal `n`: the
/// polygon is first clipped to the half-space in front of that surface, so
/// the part below its horizon contributes nothing (the exact form factor for
/// polygons that straddle the receiver's plane). Allocation-free for
/// polygons of up to 15 vertices (triangles and the solver's patches).
pub fn clipped_irradiance_vector(y: DVec3, n: DVec3, poly: &Polygon) -> DVec3 {
    clipped_vector(y, n, &poly.vertices, poly.normal, || far_vector(y, poly))
}

/// The clipped irradiance vector of the convex loop `vertices` (unit
/// normal `normal`); `far` gives the quadrature where it applies, for a
/// loop wholly in front.
#[inline(always)]
pub(super) fn clipped_vector(
    y: DVec3,
    n: DVec3,
    vertices: &[DVec3],
    normal: DVec3,
    far: impl FnOnce() -> Option<DVec3>,
) -> DVec3 {
    // In the polygon's plane (its own face, in a cluster's link to itself,
    // or a coplanar neighbour) y sees it edge-on: nothing, where the loop
    // formula would give half the normal.
    let above = (y - vertices[0]).dot(normal);
    if above <= 0.0 || above <= 1e-9 * (y - vertices[0]).length() {
        return DVec3::ZERO;
    }
    let side = |p: DVec3| n.dot(p - y);
    let k = vertices.len();
    let mut behind = 0;
    for &p in vertices {
        if side(p) < 0.0 {
            behind += 1;
        }
    }
    if behind == 0 {
        return far().unwrap_or_else(|| loop_vector(y, vertices));
    }
    if behind == k {
        return DVec3::ZERO;
    }
    let mut clipped = [DVec3::ZERO; 16];
    let mut m = 0;
    if k >= 16 {
        let mut v = Vec::with_capacity(k + 1);
        clip_into(vertices, side, |p| v.push(p));
        return if v.len() >= 3 { loop_vector(y, &v) } else { DVec3::ZERO };
    }
    clip_into(vertices, side, |p| {
        clipped[m] = p;
        m += 1;
    });
    if m < 3 {
        return DVec3::ZERO;
    }
    loop_vector(y, &clipped[..m])
}

/// How far, in the polygon's radii (from its vertex centroid to its
/// farthest vertex), [`far_vector`] takes over from the loop formula. On
/// 2,000 random triangles seen from random directions at 8 radii the
/// quadrature is within 0.19% of the loop formula (mean 0.05%; 0.44% at 6
/// radii, 1.6% at 4); see `far_triangles_by_quadrature_match_the_loop_formula`.
pub(crate) const FAR_RADII: f64 = 8.0;

/// `Φ` at `y` of a polygon wholly in front of `y`'s tangent plane and at
/// least [`FAR_RADII`] of its radii away, by the edge-midpoint rule on each
/// fan triangle (exact for a quadratic kernel): Σ (A/3) (x − y) cos θ_x /
/// (π |x − y|³) over the midpoints x. `None` when nearer. The loop formula
/// costs three cross products, square roots and arctangents per edge; a
/// quarter of a Sponza solve went to it, mostly for small sources far
/// from their receivers.
pub(super) fn far_vector(y: DVec3, poly: &Polygon) -> Option<DVec3> {
    far_fan(y, &poly.vertices, poly.normal, poly.fan())
}

/// [`far_vector`] of the loop `vertices` (unit normal `normal`) with its
/// fan triangles and their areas.
pub(super) fn far_fan(
    y: DVec3,
    vertices: &[DVec3],
    normal: DVec3,
    fan: impl Iterator<Item = ([DVec3; 3], f64)>,
) -> Option<DVec3> {
    let (c, r2) = reach(vertices);
    far_fan_from(y, c, r2, normal, fan)
}

/// The vertex centroid of a loop and its largest squared distance to a
/// vertex (the reach [`FAR_RADII`] is measured in).
pub(super) fn reach(vertices: &[DVec3]) -> (DVec3, f64) {
    let k = vertices.len() as f64;
    let c = vertices.iter().sum::<DVec3>() / k;
    let r2 = vertices.iter().map(|&v| (v - c).length_squared()).fold(0.0, f64::max);
    (c, r2)
}

/// [`far_fan`] with the loop's [`reach`] known.
pub(super) fn far_fan_from(
    y: DVec3,
    c: DVec3,
    r2: f64,
    normal: DVec3,
    fan: impl Iterator<Item = ([DVec3; 3], f64)>,
) -> Option<DVec3> {
    if (c - y).length_squared() < FAR_RADII * FAR_RADII * r2 {
        return None;
    }
    let mut phi = DVec3::ZERO;
    for ([a, b, d], area) in fan {
        for x in [(a + b) * 0.5, (b + d) * 0.5, (d + a) * 0.5] {
            let r = x - y;
            let d2 = r.length_squared();
            // cos θ_x |x − y| = n · (y − x).
            phi += r * (area * normal.dot(-r) / (3.0 * std::f64::consts::PI * d2 * d2));
        }
    }
    Some(phi)
}

/// Sutherland–Hodgman against one plane: the vertices of the part of the
/// convex loop `vertices` where `side ≥ 0`, in order.
pub(super) fn clip_into(vertices: &[DVec3], side: impl Fn(DVec3) -> f64, mut out: impl FnMut(DVec3)) {
    let k = vertices.len();
    for i in 0..k {
        let (a, b) = (vertices[i], vertices[(i + 1) % k]);
        let (da, db) = (side(a), side(b));
        if da >= 0.0 {
            out(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            out(a + (b - a) * (da / (da - db)));
        }
    }
}

#[cfg(test)]
mod angle_tests {
    #[test]
    fn the_fast_angle_matches_atan2() {
        let mut worst = 0.0f64;
        for i in 0..=20_000 {
            let phi = std::f64::consts::PI * i as f64 / 20_000.0;
            for r in [1e-9, 1.0, 3e7] {
                let (y, x) = (r * phi.sin(), r * phi.cos());
                worst = worst.max((super::angle(y.abs(), x) - y.abs().atan2(x)).abs());
            }
        }
        assert!(worst < 1e-8, "{worst}");
        assert_eq!(super::angle(0.0, 0.0), 0.0);
    }
}
