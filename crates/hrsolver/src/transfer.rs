//! Transfer vectors between elements (`docs/vector-radiosity.md`).
//!
//! A link from source S to receiver R carries a transfer vector m with
//! `ΔE_R = b_S m`: the irradiance vector that a unit radiosity on S
//! produces at R, averaged over R. For a planar receiver with normal n the
//! form factor is `F_RS = n · m`.
//!
//! Two estimators:
//! - [`estimate_transfer`]: n sample pairs (x on S, y on R) with ray-cast
//!   visibility, `m ≈ (1/n) Σ v (S_S · r̂)⁺ (−r̂) / (π r² + a)`, where the
//!   small area `a = max(A_S, A_R) / n` bounds the 1/r² kernel where the
//!   elements touch (each sample stands for a disk of that area rather than
//!   a point) and keeps the estimate symmetric, so reciprocity holds.
//! - [`estimate_transfer_from_polygon`]: exact in the source. For each
//!   receiver sample it takes the polygon's irradiance vector in closed form
//!   (Lambert / Arvo), times the sampled visibility. Use it where the kernel
//!   is too peaked for point pairs: touching or very close elements.

use glam::DVec3;

use crate::sampling::{halton4, Polygon};

/// Answers whether a segment is unblocked. The solver sees visibility only
/// through this trait, so it runs against ray casting, an analytic blocker
/// in a test, or nothing at all.
pub trait Visibility: Sync {
    /// True when nothing blocks the open segment from `a` to `b`.
    fn visible(&self, a: DVec3, b: DVec3) -> bool;
}

/// Everything sees everything.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoOcclusion;

impl Visibility for NoOcclusion {
    fn visible(&self, _a: DVec3, _b: DVec3) -> bool {
        true
    }
}

/// What sampling found out about a link's visibility.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VisibilityState {
    /// Not yet sampled.
    Unknown,
    /// Every sample ray was blocked.
    Hidden,
    /// Some sample rays were blocked.
    Partial,
    /// No sample ray was blocked (or a shaft test proved it).
    Full,
}

/// A transfer estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transfer {
    /// The transfer vector m: irradiance vector at R per unit radiosity of S.
    pub m: DVec3,
    /// Fraction of sample rays that were unblocked.
    pub visible_fraction: f64,
    /// The visibility state that fraction implies.
    pub state: VisibilityState,
    /// Rays cast.
    pub rays: usize,
    /// The transfer vector with every sample counted as visible: what could
    /// get through. Error estimates use it where visibility is uncertain,
    /// so that a link whose few rays all hit a blocker is still refined.
    pub unoccluded: DVec3,
}

/// An element that can be sampled uniformly by area.
pub trait AreaSampler {
    /// A point for `(s, t)` in the unit square, uniform by area.
    fn sample(&self, s: f64, t: f64) -> DVec3;
    /// Total area.
    fn area(&self) -> f64;
    /// S: the area-weighted normal sum.
    fn sum_normal(&self) -> DVec3;
    /// The area this element shows towards unit direction `dir`, as a
    /// source: `S · dir` (exact for planar elements; non-positive means it
    /// sends nothing that way). Volume clusters override it.
    fn projected_area(&self, dir: DVec3) -> f64 {
        self.sum_normal().dot(dir)
    }
}

impl AreaSampler for Polygon {
    fn sample(&self, s: f64, t: f64) -> DVec3 {
        Polygon::sample(self, s, t)
    }
    fn area(&self) -> f64 {
        self.area
    }
    fn sum_normal(&self) -> DVec3 {
        Polygon::sum_normal(self)
    }
}

fn state_of(visible: usize, n: usize) -> VisibilityState {
    match visible {
        0 => VisibilityState::Hidden,
        v if v == n => VisibilityState::Full,
        _ => VisibilityState::Partial,
    }
}

/// Estimates the transfer vector from `src` to `rcv` with `n` sample pairs
/// (see the module docs). `skip_visibility` treats every pair as visible,
/// for links below a fully visible link.
pub fn estimate_transfer(
    src: &impl AreaSampler,
    rcv: &impl AreaSampler,
    n: usize,
    vis: &impl Visibility,
    skip_visibility: bool,
) -> Transfer {
    let n = n.max(1);
    // A planar receiver takes no light from behind its plane (a curved one
    // keeps every direction: its faces face many ways).
    let s_rcv = rcv.sum_normal();
    let rcv_planar = s_rcv.length() >= rcv.area() * (1.0 - 1e-6) && s_rcv.length() > 0.0;
    let reg = src.area().max(rcv.area()) / n as f64;
    let mut m = DVec3::ZERO;
    let mut free = DVec3::ZERO;
    let mut visible = 0usize;
    let mut rays = 0usize;
    for k in 0..n {
        let h = halton4(k as u64);
        let x = src.sample(h[0], h[1]);
        let y = rcv.sample(h[2], h[3]);
        let r = y - x;
        let d2 = r.length_squared();
        if d2 == 0.0 {
            continue;
        }
        let dir = r / d2.sqrt();
        let cos_s = src.projected_area(dir);
        if cos_s <= 0.0 || (rcv_planar && s_rcv.dot(dir) >= 0.0) {
            // The source faces away, or lies behind a planar receiver: no
            // light, and no ray needed.
            continue;
        }
        let v = if skip_visibility {
            true
        } else {
            rays += 1;
            vis.visible(x, y)
        };
        let contribution = -dir * (cos_s / (std::f64::consts::PI * d2 + reg));
        free += contribution;
        if v {
            visible += 1;
            m += contribution;
        }
    }
    let considered = if skip_visibility { visible } else { rays };
    Transfer {
        unoccluded: free / n as f64,
        m: m / n as f64,
        visible_fraction: if considered == 0 {
            1.0
        } else {
            visible as f64 / considered as f64
        },
        state: if skip_visibility {
            VisibilityState::Full
        } else {
            state_of(visible, rays.max(1))
        },
        rays,
    }
}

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
    let mut phi = DVec3::ZERO;
    let k = poly.vertices.len();
    for i in 0..k {
        let a = poly.vertices[i] - y;
        let b = poly.vertices[(i + 1) % k] - y;
        let c = a.cross(b);
        let cl = c.length();
        if cl == 0.0 {
            continue;
        }
        let theta = cl.atan2(a.dot(b));
        phi += c * (theta / cl);
    }
    // Counter-clockwise vertices seen from the front give Σ θ û pointing away
    // from the polygon; the irradiance vector points towards it.
    -phi / std::f64::consts::TAU
}

/// The irradiance vector at `y` on a surface with unit normal `n`: the
/// polygon is first clipped to the half-space in front of that surface, so
/// the part below its horizon contributes nothing (the exact form factor for
/// polygons that straddle the receiver's plane).
pub fn clipped_irradiance_vector(y: DVec3, n: DVec3, poly: &Polygon) -> DVec3 {
    let side = |p: DVec3| n.dot(p - y);
    let k = poly.vertices.len();
    if poly.vertices.iter().all(|&p| side(p) >= 0.0) {
        return polygon_irradiance_vector(y, poly);
    }
    let mut clipped = Vec::with_capacity(k + 1);
    for i in 0..k {
        let (a, b) = (poly.vertices[i], poly.vertices[(i + 1) % k]);
        let (da, db) = (side(a), side(b));
        if da >= 0.0 {
            clipped.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            clipped.push(a + (b - a) * (da / (da - db)));
        }
    }
    match Polygon::new(clipped) {
        Some(c) => polygon_irradiance_vector(y, &c),
        None => DVec3::ZERO,
    }
}

/// Transfer from a planar polygon, exact in the source: for each of `n`
/// receiver samples, the polygon's irradiance vector times its visibility
/// (one ray to a sampled source point).
pub fn estimate_transfer_from_polygon(
    src: &Polygon,
    rcv: &impl AreaSampler,
    n: usize,
    vis: &impl Visibility,
) -> Transfer {
    let n = n.max(1);
    let s_rcv = rcv.sum_normal();
    let rcv_planar = s_rcv.length() >= rcv.area() * (1.0 - 1e-6) && s_rcv.length() > 0.0;
    let mut m = DVec3::ZERO;
    let mut free = DVec3::ZERO;
    let (mut visible, mut rays) = (0usize, 0usize);
    for k in 0..n {
        let h = halton4(k as u64);
        let y = rcv.sample(h[2], h[3]);
        let phi = if rcv_planar {
            clipped_irradiance_vector(y, s_rcv.normalize(), src)
        } else {
            polygon_irradiance_vector(y, src)
        };
        if phi == DVec3::ZERO {
            continue;
        }
        rays += 1;
        free += phi;
        if vis.visible(src.sample(h[0], h[1]), y) {
            visible += 1;
            m += phi;
        }
    }
    Transfer {
        unoccluded: free / n as f64,
        m: m / n as f64,
        visible_fraction: if rays == 0 { 1.0 } else { visible as f64 / rays as f64 },
        state: state_of(visible, rays.max(1)),
        rays,
    }
}

/// The form factor from a planar receiver with unit normal `n` to the
/// source of transfer `t`: `F_RS = n · m`, clamped at 0.
pub fn form_factor(n: DVec3, t: &Transfer) -> f64 {
    n.dot(t.m).max(0.0)
}
