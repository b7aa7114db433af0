//! Transfer vectors between elements (`docs/vector-radiosity.md`).
//!
//! A link from source S to receiver R carries a transfer vector m with
//! `ΔE_R = b_S m`: the irradiance vector that a unit radiosity on S
//! produces at R, averaged over R. For a planar receiver with normal n the
//! form factor is `F_RS = n · m`.
//!
//! Two estimators:
//! - [`estimate_transfer`]: n sample pairs (x on S, y on R) with ray-cast
//!   visibility, `m ≈ (1/n) Σ v A_S (n_x · r̂)⁺ (−r̂) / (π r² + a)`, where
//!   n_x is the normal of the face x lies on and the small area
//!   `a = max(A_S, A_R) / n` bounds the 1/r² kernel where the elements
//!   touch (each sample stands for a disk of that area rather than a point)
//!   and keeps the estimate symmetric, so reciprocity holds. A planar
//!   receiver takes nothing from behind its plane.
//!
//!   The source's faces' own normals, not the cluster's sum normal S: a
//!   folded cluster (the five faces of a box) sends light its way from
//!   every face that faces it, while `(S · r̂)⁺` counts only what the faces'
//!   normals add up to. Below a box, `(S · r̂)⁺` is zero (S points up): a
//!   floor under the Cornell box's blocks got no light from their sides,
//!   and the link carrying it looked empty, so it was never refined. For
//!   planar sources the two are the same.
//!
//!   On the receiving side m stays one irradiance vector, which each face
//!   projects on its own normal (`(n · m)⁺`): right for light from one side,
//!   lossy where a folded receiver takes light from several sides, whose
//!   vectors cancel. So each estimate also carries the form factor with
//!   every receiver sample projected on its own face
//!   ([`Transfer::form_factor`]), which does not cancel, for the error that
//!   decides refinement: such links are refined until the receivers are
//!   flat enough for one vector.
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

    /// What the ray from `origin` along unit `dir` meets first within
    /// `max`: `Some(true)` the back of a surface, `Some(false)` the front
    /// of one, `None` nothing. The solver uses it to find covered points,
    /// whose every ray meets the back of something (the floor under a box
    /// that stands on it, a wall behind a lamp set flush on it): such points
    /// can neither receive nor send light. Implementations without a notion
    /// of sides may keep the default, which meets nothing.
    fn first_hit_is_back(&self, _origin: DVec3, _dir: DVec3, _max: f64) -> Option<bool> {
        None
    }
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
    /// The form factor from R to S, each sample projected on its own face's
    /// normal (`n_y · ΔE`, ≥ 0): unlike `m`, it does not cancel where light
    /// reaches a folded receiver from several sides. Visible samples only.
    pub form_factor: f64,
    /// [`Transfer::form_factor`] with every sample counted as visible.
    pub potential: f64,
}

/// An element that can be sampled uniformly by area.
pub trait AreaSampler {
    /// A point for `(s, t)` in the unit square, uniform by area, and the
    /// unit front normal of the face it lies on.
    fn sample(&self, s: f64, t: f64) -> (DVec3, DVec3);
    /// Total area.
    fn area(&self) -> f64;
    /// S: the area-weighted normal sum.
    fn sum_normal(&self) -> DVec3;
    /// Whether receiver sample `k` (the point `sample(h[2], h[3])` of Halton
    /// point k) is covered: enclosed by back faces, so that no light reaches
    /// it. Estimates average over the other samples only, so that a
    /// transfer gives the irradiance of the part that can be lit.
    fn dead(&self, _k: usize) -> bool {
        false
    }
}

impl AreaSampler for Polygon {
    fn sample(&self, s: f64, t: f64) -> (DVec3, DVec3) {
        (Polygon::sample(self, s, t), self.normal)
    }
    fn area(&self) -> f64 {
        self.area
    }
    fn sum_normal(&self) -> DVec3 {
        Polygon::sum_normal(self)
    }
}

/// Whether an element with sum normal `s` and area `area` is planar: all
/// its faces face one way.
pub fn is_planar(s: DVec3, area: f64) -> bool {
    s.length() >= area * (1.0 - 1e-6) && s.length() > 0.0
}

/// What polygons `polys` (unit radiosity) give a receiver sample at `y` on
/// a face with unit normal `ny`: the irradiance vector the link keeps (for
/// a planar receiver, clipped to its plane; for a folded one, unclipped, so
/// that each face can project it on its own normal) and the irradiance on
/// the sample's own face (clipped to it), for the error.
pub fn receiver_irradiance(y: DVec3, ny: DVec3, planar: bool, polys: &[Polygon]) -> (DVec3, f64) {
    let clipped: DVec3 = polys.iter().map(|p| clipped_irradiance_vector(y, ny, p)).sum();
    let on_face = ny.dot(clipped).max(0.0);
    if planar {
        (clipped, on_face)
    } else {
        (polys.iter().map(|p| polygon_irradiance_vector(y, p)).sum(), on_face)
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
    let area_s = src.area();
    let reg = area_s.max(rcv.area()) / n as f64;
    let s_rcv = rcv.sum_normal();
    let rcv_planar = is_planar(s_rcv, rcv.area());
    let mut m = DVec3::ZERO;
    let mut free = DVec3::ZERO;
    let (mut f, mut f_free) = (0.0, 0.0);
    let mut visible = 0usize;
    let mut rays = 0usize;
    let mut live = 0usize;
    for k in 0..n {
        if rcv.dead(k) {
            continue;
        }
        live += 1;
        let h = halton4(k as u64);
        let (x, nx) = src.sample(h[0], h[1]);
        let (y, ny) = rcv.sample(h[2], h[3]);
        let r = y - x;
        let d2 = r.length_squared();
        if d2 == 0.0 {
            continue;
        }
        let dir = r / d2.sqrt();
        let (cos_s, cos_r) = (nx.dot(dir), -ny.dot(dir));
        if cos_s <= 0.0 || (rcv_planar && cos_r <= 0.0) {
            // x's face looks away from y, or y's plane is behind: nothing,
            // and no ray needed.
            continue;
        }
        let v = if skip_visibility {
            true
        } else {
            rays += 1;
            vis.visible(x, y)
        };
        let kernel = area_s * cos_s / (std::f64::consts::PI * d2 + reg);
        let on_face = kernel * cos_r.max(0.0);
        free -= dir * kernel;
        f_free += on_face;
        if v {
            visible += 1;
            m -= dir * kernel;
            f += on_face;
        }
    }
    let considered = if skip_visibility { visible } else { rays };
    let per = 1.0 / live.max(1) as f64;
    Transfer {
        unoccluded: free * per,
        m: m * per,
        form_factor: f * per,
        potential: f_free * per,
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
/// receiver samples, the polygon's irradiance vector (clipped to the front
/// of a planar receiver's plane), times its visibility (one ray to a
/// sampled source point).
pub fn estimate_transfer_from_polygon(
    src: &Polygon,
    rcv: &impl AreaSampler,
    n: usize,
    vis: &impl Visibility,
) -> Transfer {
    let n = n.max(1);
    let mut m = DVec3::ZERO;
    let mut free = DVec3::ZERO;
    let (mut f, mut f_free) = (0.0, 0.0);
    let (mut visible, mut rays, mut live) = (0usize, 0usize, 0usize);
    let rcv_planar = is_planar(rcv.sum_normal(), rcv.area());
    for k in 0..n {
        if rcv.dead(k) {
            continue;
        }
        live += 1;
        let h = halton4(k as u64);
        let (y, ny) = rcv.sample(h[2], h[3]);
        let (phi, on_face) = receiver_irradiance(y, ny, rcv_planar, std::slice::from_ref(src));
        if phi == DVec3::ZERO && on_face == 0.0 {
            continue;
        }
        rays += 1;
        free += phi;
        f_free += on_face;
        if vis.visible(src.sample(h[0], h[1]), y) {
            visible += 1;
            m += phi;
            f += on_face;
        }
    }
    let per = 1.0 / live.max(1) as f64;
    Transfer {
        unoccluded: free * per,
        m: m * per,
        form_factor: f * per,
        potential: f_free * per,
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
