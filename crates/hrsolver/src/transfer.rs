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
//!   On the receiving side each sample takes only what reaches the front of
//!   its own face, `h_k = n_k · ΔE_k`, and the link keeps the one
//!   irradiance vector that best predicts those per-face irradiances,
//!   `m = argmin Σ (n_k · m − h_k)²` ([`NormalFit`]), scaled so that
//!   the faces' clipped projections keep the samples' mean (the power the
//!   receiver takes). For a planar receiver that is its normal times the
//!   mean irradiance. A plain average of the arriving vectors, the
//!   textbook estimate, cancels where a folded receiver takes light from
//!   several sides (a chair leg between a lit floor and lit walls came out at
//!   a third of its light) and dilutes where only some of its faces are lit
//!   (an L under the sun). Where no single vector fits (light from all
//!   around), the per-face form factor ([`Transfer::form_factor`]), which
//!   does not cancel, drives refinement until the receivers are flat enough.
//! - [`estimate_transfer_from_polygon`]: exact in the source. For each
//!   receiver sample it takes the polygon's irradiance vector in closed form
//!   (Lambert / Arvo), times the sampled visibility. Use it where the kernel
//!   is too peaked for point pairs: touching or very close elements.

use glam::DVec3;

use crate::sampling::{halton4, Polygon};

mod closed_form;
mod fit;
pub use closed_form::{clipped_irradiance_vector, polygon_irradiance_vector};
use closed_form::{clipped_vector, edges_vector, far_fan_from, reach};
#[cfg(test)]
use closed_form::{far_vector, loop_vector, FAR_RADII};
pub use fit::{GradientFit, NormalFit};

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
    /// How far one vector is from the light the receiver's samples take on
    /// their faces ([`NormalFit::fit_with_misfit`], visible samples).
    pub misfit: f64,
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
    /// The L1 norm of the mean arriving irradiance vector (each sample's
    /// own, before the fit), visible samples: with the form factor, how
    /// much the link may carry into faces of any orientation below the
    /// receiver, for the error.
    pub spread: f64,
    /// [`Transfer::spread`] with every sample counted as visible.
    pub spread_potential: f64,
    /// How the irradiance on the receiver's face changes across it: the
    /// least-squares gradient (world space, per unit source radiosity) of
    /// the unoccluded per-sample values, scaled by the visible share. Zero
    /// where the samples are point pairs (too noisy to fit) or too few.
    pub gradient: DVec3,
    /// Where its visibility rays run, so that a transfer estimated without
    /// them ([`Transfer::state`] from `skip_visibility`) can cast them later
    /// without being estimated again.
    pub plan: RayPlan,
}

/// Most receiver samples a [`RayPlan`] holds; transfers with more get
/// [`RayPlan::NONE`].
pub const PLANNED_SAMPLES: usize = 16;

/// The visibility rays of a transfer, one entry per receiver sample: none,
/// or the ray from a source point to the receiver sample. A transfer
/// estimated without rays is the same transfer, bit for bit, once every
/// ray of its plan is found unblocked (its state then `Full`, or `Hidden`
/// when the plan has no ray); with every ray blocked it is the same with
/// nothing seen; only a partly visible one must be estimated again. In a
/// Sponza solve 535k links were estimated a second time only to cast
/// their rays.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct RayPlan {
    /// Where the rays start, and so what the entries index.
    pub source: RaySource,
    entries: [u8; PLANNED_SAMPLES],
}

/// Where a [`RayPlan`]'s rays start.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum RaySource {
    /// Not planned: the transfer must be estimated again to cast its rays.
    #[default]
    Unplanned,
    /// At the source's own sample for the receiver sample:
    /// `src.sample(h[0], h[1])` with `h` the sample's [`halton4`] point
    /// ([`estimate_transfer`], [`boundary_transfer`]).
    SourceSample,
    /// At a point of one of the source's pieces (an entry indexes them):
    /// `piece.sample(h[1], radical_inverse(k + 21, 11))`, moved to its front
    /// part by [`front_point`] ([`exact_transfer`]).
    Piece,
}

impl RayPlan {
    /// No plan.
    pub const NONE: RayPlan = RayPlan {
        source: RaySource::Unplanned,
        entries: [RayPlan::NO_RAY; PLANNED_SAMPLES],
    };
    /// The entry of a receiver sample that casts no ray.
    pub const NO_RAY: u8 = u8::MAX;

    fn new(source: RaySource, n: usize) -> Self {
        RayPlan {
            source: if n <= PLANNED_SAMPLES {
                source
            } else {
                RaySource::Unplanned
            },
            entries: [Self::NO_RAY; PLANNED_SAMPLES],
        }
    }

    /// Receiver sample `k` casts a ray from `piece` (0 where the source
    /// is sampled as one); a piece past what an entry holds unplans it.
    fn cast(&mut self, k: usize, piece: usize) {
        if self.source == RaySource::Unplanned {
            return;
        }
        match u8::try_from(piece) {
            Ok(p) if p != Self::NO_RAY && k < PLANNED_SAMPLES => self.entries[k] = p,
            _ => *self = Self::NONE,
        }
    }

    /// The rays: (receiver sample, piece) for each sample that casts one,
    /// in sample order; `None` when unplanned.
    pub fn rays(&self) -> Option<impl Iterator<Item = (usize, usize)> + '_> {
        (self.source != RaySource::Unplanned).then(|| {
            self.entries
                .iter()
                .enumerate()
                .filter(|e| *e.1 != Self::NO_RAY)
                .map(|(k, &p)| (k, p as usize))
        })
    }
}

/// The fifth sampling number of receiver sample `k` in a transfer exact in
/// the source: with `h[1]`, it picks the point on the chosen piece that its
/// visibility ray starts from.
pub fn piece_number(k: usize) -> f64 {
    crate::sampling::radical_inverse(k as u64 + 21, 11)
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
    /// A central point, for the shape of the light it sends far away (see
    /// [`Transfer::gradient`]); `None` leaves that out.
    fn centre(&self) -> Option<DVec3> {
        None
    }
    /// Whether receiver sample `k` (the point `sample(h[2], h[3])` of Halton
    /// point k) is covered: enclosed by back faces, so that no light reaches
    /// it. Estimates average over the other samples only, so that a
    /// transfer gives the irradiance of the part that can be lit.
    fn dead(&self, _k: usize) -> bool {
        false
    }
    /// Receiver sample `k`: the point for Halton point k's last two
    /// coordinates, `sample(h[2], h[3])`. Implementations may answer from a
    /// table (an element that receives many new links at once).
    fn receiver_sample(&self, k: usize) -> (DVec3, DVec3) {
        let h = halton4(k as u64);
        self.sample(h[2], h[3])
    }
    /// Source sample `k`: the point for Halton point k's first two
    /// coordinates, `sample(h[0], h[1])`. Implementations may answer from a
    /// table (an element that sends many new links at once).
    fn source_sample(&self, k: usize) -> (DVec3, DVec3) {
        let h = halton4(k as u64);
        self.sample(h[0], h[1])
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

/// Per receiver sample, per unit source radiosity: the fit of the light
/// reaching its face (visible and unoccluded) and the arriving vectors.
#[derive(Default)]
struct Samples {
    fit: NormalFit<2>,
    /// Σ of the arriving irradiance vectors, visible and all.
    vec_seen: DVec3,
    vec_free: DVec3,
    /// The positioned samples (see [`Samples::push_at`]), for the gradient.
    at: GradientFit,
    /// The fit's values are a stand-in of the source's shape (point pairs:
    /// its disc), to be scaled to the mean of the real ones.
    stand_in: bool,
}

impl Samples {
    /// [`Samples::push`] for a sample at `y`: its unoccluded value on its
    /// face also enters the gradient fit.
    fn push_at(&mut self, y: DVec3, n: DVec3, arriving: DVec3, visible: bool) {
        self.fit_value(y, n, n.dot(arriving).max(0.0));
        self.push(n, arriving, visible);
    }

    /// A value `f` at `y` (normal `n`) for the gradient fit alone.
    fn fit_value(&mut self, y: DVec3, n: DVec3, f: f64) {
        self.at.push(y, n, f);
    }

    /// A sample on a face with normal `n` whose light (per unit source
    /// radiosity) arrives as `arriving`, visible or not.
    fn push(&mut self, n: DVec3, arriving: DVec3, visible: bool) {
        let on_face = n.dot(arriving).max(0.0);
        self.fit.push(n, [if visible { on_face } else { 0.0 }, on_face]);
        self.vec_free += arriving;
        if visible {
            self.vec_seen += arriving;
        }
    }

    /// The transfer: its fitted vectors, its scalar measures, and its
    /// visibility from `visible` of `rays` rays (every sample counts as
    /// visible with `skip_visibility`; no ray at all is `Hidden`, so that
    /// no child takes the link for proven visible).
    fn finish(&self, visible: usize, rays: usize, skip_visibility: bool, plan: RayPlan) -> Transfer {
        let ([m, free], [misfit, _]) = self.fit.fit_with_misfit();
        let [seen_mean, free_mean] = self.fit.mean();
        let seen_share = if free_mean > 0.0 { seen_mean / free_mean } else { 0.0 };
        let live = self.fit.count().max(1) as f64;
        let l1 = |v: DVec3| (v.x.abs() + v.y.abs() + v.z.abs()) / live;
        Transfer {
            m,
            misfit,
            unoccluded: free,
            form_factor: seen_mean,
            potential: free_mean,
            spread: l1(self.vec_seen),
            spread_potential: l1(self.vec_free),
            visible_fraction: if skip_visibility || rays == 0 {
                1.0
            } else {
                visible as f64 / rays as f64
            },
            state: if skip_visibility {
                VisibilityState::Full
            } else {
                state_of(visible, rays.max(1))
            },
            rays,
            gradient: self.at.gradient()
                * seen_share
                * if self.stand_in {
                    let mean = self.at.mean();
                    if mean > 0.0 {
                        free_mean / mean
                    } else {
                        0.0
                    }
                } else {
                    1.0
                },
            plan,
        }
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
    let mut samples = Samples {
        stand_in: true,
        ..Default::default()
    };
    // The source as a disc of its S at its centre: smooth where the pairs
    // are noisy, it gives the transfer's shape across the receiver.
    let disc = src.centre().map(|c| (c, src.sum_normal()));
    let mut visible = 0usize;
    let mut rays = 0usize;
    let mut plan = RayPlan::new(RaySource::SourceSample, n);
    for k in 0..n {
        if rcv.dead(k) {
            continue;
        }
        let (x, nx) = src.source_sample(k);
        let (y, ny) = rcv.receiver_sample(k);
        if let Some((c, sn)) = disc {
            let r = y - c;
            let d2 = r.length_squared();
            let f = if d2 > 0.0 {
                let dir = r / d2.sqrt();
                sn.dot(dir).max(0.0) * (-ny.dot(dir)).max(0.0) / (std::f64::consts::PI * d2)
            } else {
                0.0
            };
            samples.fit_value(y, ny, f);
        }
        let r = y - x;
        let d2 = r.length_squared();
        let dir = r / d2.sqrt().max(f64::MIN_POSITIVE);
        let (cos_s, cos_r) = (nx.dot(dir), -ny.dot(dir));
        if d2 == 0.0 || cos_s <= 0.0 || cos_r <= 0.0 {
            // x's face looks away from y, or the light would reach the back
            // of y's face: nothing, and no ray needed.
            samples.push(ny, DVec3::ZERO, false);
            continue;
        }
        plan.cast(k, 0);
        let v = if skip_visibility {
            true
        } else {
            rays += 1;
            vis.visible(x, y)
        };
        if v {
            visible += 1;
        }
        samples.push(ny, -dir * (area_s * cos_s / (std::f64::consts::PI * d2 + reg)), v);
    }
    samples.finish(visible, rays, skip_visibility, plan)
}

/// [`clipped_irradiance_vector`] of the triangle `t` (counter-clockwise
/// seen from its front) without building a [`Polygon`]: no allocation, and
/// the same value bit for bit. Zero for a degenerate triangle.
pub fn triangle_irradiance_vector(y: DVec3, n: DVec3, t: [DVec3; 3]) -> DVec3 {
    SourceTriangle::new(t).map_or(DVec3::ZERO, |s| s.irradiance_vector(y, n))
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
    exact_transfer(std::slice::from_ref(src), rcv, n, vis, false)
}

/// The index whose share (of `shares`, each ≥ 0) holds the fraction `u`
/// of their sum: the first whose running sum reaches `u × sum`, else the
/// last. For picking which piece of a source a visibility ray aims at.
pub fn pick_by_share(shares: impl Iterator<Item = f64> + Clone, u: f64) -> usize {
    let pick = u * shares.clone().sum::<f64>();
    let mut acc = 0.0;
    let mut last = 0;
    for (i, share) in shares.enumerate() {
        acc += share;
        last = i;
        if acc >= pick {
            return i;
        }
    }
    last
}

/// A transfer from a source given as a field: `field(y, n, h)` returns
/// the unoccluded irradiance vector at receiver point `y` (normal `n`) per
/// unit source radiosity, and a point of the source to test visibility
/// against with the piece it lies on (for the [`RayPlan`]; `usize::MAX`
/// where the pieces cannot be named again), picked with the sample's
/// Halton numbers `h` (and a fifth number, [`piece_number`]) by each
/// piece's share of the light. One ray per receiver sample, as in
/// [`exact_transfer`].
pub fn field_transfer(
    rcv: &impl AreaSampler,
    n: usize,
    vis: &impl Visibility,
    skip_visibility: bool,
    field: impl Fn(DVec3, DVec3, [f64; 4], f64) -> (DVec3, Option<(DVec3, usize)>),
) -> Transfer {
    let n = n.max(1);
    let mut samples = Samples::default();
    let (mut visible, mut rays) = (0usize, 0usize);
    let mut plan = RayPlan::new(RaySource::Piece, n);
    for k in 0..n {
        if rcv.dead(k) {
            continue;
        }
        let h = halton4(k as u64);
        let (y, ny) = rcv.receiver_sample(k);
        let (phi, target) = field(y, ny, h, piece_number(k));
        let Some((target, piece)) = target.filter(|_| ny.dot(phi) > 0.0) else {
            samples.push_at(y, ny, DVec3::ZERO, false);
            continue;
        };
        plan.cast(k, piece);
        let v = skip_visibility || {
            rays += 1;
            vis.visible(target, y)
        };
        if v {
            visible += 1;
        }
        samples.push_at(y, ny, phi, v);
    }
    samples.finish(visible, rays, skip_visibility, plan)
}

/// Transfer exact in a source made of planar polygons `polys`: for each
/// receiver sample, the polygons' irradiance vector clipped to the front of
/// the sample's face (the exact form factor where a source straddles that
/// plane), times sampled visibility: one ray to a point on one of the
/// polygons that light the sample, chosen in proportion to what it gives
/// (a point anywhere on a folded source would often lie on a face turned
/// away, its ray blocked by the source itself: the top of a table seemed
/// half hidden from the ceiling). `skip_visibility` casts none.
pub fn exact_transfer<P: SourcePiece>(
    polys: &[P],
    rcv: &impl AreaSampler,
    n: usize,
    vis: &impl Visibility,
    skip_visibility: bool,
) -> Transfer {
    field_transfer(rcv, n, vis, skip_visibility, |y, ny, h, h5| {
        // Each polygon's share, on the stack for the usual few.
        let mut stack = [0.0f64; 64];
        let mut heap = Vec::new();
        let shares: &mut [f64] = if polys.len() <= stack.len() {
            &mut stack[..polys.len()]
        } else {
            heap.resize(polys.len(), 0.0);
            &mut heap
        };
        let mut phi = DVec3::ZERO;
        for (p, share) in polys.iter().zip(shares.iter_mut()) {
            let v = p.irradiance_vector(y, ny);
            *share = ny.dot(v).max(0.0);
            phi += v;
        }
        if polys.is_empty() {
            return (phi, None);
        }
        // The polygon by its share of the irradiance, then a point on it.
        let chosen = pick_by_share(shares.iter().copied(), h[0]);
        let target = front_point(y, ny, h[1], h5, |s, t| polys[chosen].point(s, t));
        (phi, Some((target, chosen)))
    })
}

/// Most points [`front_point`] tries.
const FRONT_TRIES: usize = 8;

/// A point `point(s, t)` of a source piece in front of the receiver's
/// plane (through `y`, normal `ny`), for a visibility ray: the first of
/// `(s, t)` and up to [`FRONT_TRIES`] − 1 others moved by a Kronecker
/// step, so about uniform over the piece's front part (a Halton point
/// stepped by a fixed sequence); the first one where none is. A piece that straddles the plane sends light from its front part
/// alone (the closed form clips it), and a ray to its back part crossed
/// the receiver's own object: the sides of a box standing on a floor read
/// the floor as partly hidden.
pub fn front_point(y: DVec3, ny: DVec3, s: f64, t: f64, point: impl Fn(f64, f64) -> DVec3) -> DVec3 {
    let first = point(s, t);
    if ny.dot(first - y) > 0.0 {
        return first;
    }
    // The plastic number's Kronecker steps (a low-discrepancy 2D sequence).
    const A: [f64; 2] = [0.754_877_666_246_692_7, 0.569_840_290_998_053_3];
    (1..FRONT_TRIES)
        .map(|i| point((s + A[0] * i as f64).fract(), (t + A[1] * i as f64).fract()))
        .find(|x| ny.dot(*x - y) > 0.0)
        .unwrap_or(first)
}

/// A planar piece of a source that [`exact_transfer`] integrates in closed
/// form.
pub trait SourcePiece {
    /// [`clipped_irradiance_vector`] at `y` on a face with unit normal `n`.
    fn irradiance_vector(&self, y: DVec3, n: DVec3) -> DVec3;
    /// A point for `(s, t)` in the unit square, uniform by area.
    fn point(&self, s: f64, t: f64) -> DVec3;
}

impl SourcePiece for Polygon {
    fn irradiance_vector(&self, y: DVec3, n: DVec3) -> DVec3 {
        clipped_irradiance_vector(y, n, self)
    }
    fn point(&self, s: f64, t: f64) -> DVec3 {
        self.sample(s, t)
    }
}

/// A triangle prepared for [`exact_transfer`]: what the [`Polygon`] of
/// the same corners gives, bit for bit, without its two allocations and
/// with the quadrature's reach computed once rather than at every receiver
/// sample (sources of up to 32 faces are integrated face by face, and a
/// Sponza solve spent a third of its time there).
#[derive(Clone, Copy, Debug)]
pub struct SourceTriangle {
    corners: [DVec3; 3],
    normal: DVec3,
    area: f64,
    centre: DVec3,
    reach2: f64,
}

impl SourceTriangle {
    /// The triangle of corners `t` (counter-clockwise seen from its front);
    /// `None` where [`Polygon::new`] gives none (no area).
    pub fn new(t: [DVec3; 3]) -> Option<Self> {
        // The same arithmetic as `Polygon::new` for three corners.
        let c = (t[1] - t[0]).cross(t[2] - t[0]);
        let sum = DVec3::ZERO + c;
        let area = 0.0 + 0.5 * c.length();
        let (centre, reach2) = reach(&t);
        (area > 0.0 && sum.length() > 0.0).then(|| SourceTriangle {
            corners: t,
            normal: sum.normalize(),
            area,
            centre,
            reach2,
        })
    }

    /// Its area.
    pub fn area(&self) -> f64 {
        self.area
    }
}

impl SourcePiece for SourceTriangle {
    fn irradiance_vector(&self, y: DVec3, n: DVec3) -> DVec3 {
        let t = &self.corners;
        clipped_vector(y, n, t, self.normal, || {
            far_fan_from(
                y,
                self.centre,
                self.reach2,
                self.normal,
                std::iter::once((*t, self.area)),
            )
        })
    }
    fn point(&self, s: f64, t: f64) -> DVec3 {
        // `Polygon::sample` with one fan triangle.
        let target = s * self.area;
        let within = ((target - 0.0) / (self.area - 0.0).max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
        crate::sampling::triangle_point(self.corners, within, t)
    }
}

/// The transfer from a planar source region given by its boundary `edges`
/// (see [`edges_vector`]; `normal` is its unit front normal), exact in the
/// source at each receiver sample like [`exact_transfer`], at the cost of
/// its boundary rather than its faces: a wall of 20,000 triangles next to a
/// floor. Visibility rays start at points of `src` (the same region).
/// `None` where a receiver sample's tangent plane cuts the region (its
/// front part would need clipping, which the boundary alone cannot give):
/// the caller then estimates otherwise.
#[allow(clippy::too_many_arguments)]
pub fn boundary_transfer(
    edges: &[[DVec3; 2]],
    normal: DVec3,
    src: &impl AreaSampler,
    rcv: &impl AreaSampler,
    n: usize,
    vis: &impl Visibility,
    skip_visibility: bool,
) -> Option<Transfer> {
    let origin = edges.first()?[0];
    let n = n.max(1);
    let mut samples = Samples::default();
    let (mut visible, mut rays) = (0usize, 0usize);
    let mut plan = RayPlan::new(RaySource::SourceSample, n);
    for k in 0..n {
        if rcv.dead(k) {
            continue;
        }
        let (y, ny) = rcv.receiver_sample(k);
        let above = (y - origin).dot(normal);
        if above <= 1e-9 * (y - origin).length() {
            // Behind the region, or in its plane: nothing arrives.
            samples.push_at(y, ny, DVec3::ZERO, false);
            continue;
        }
        if edges.iter().any(|e| ny.dot(e[0] - y) < -1e-9 * (e[0] - y).length()) {
            return None;
        }
        let phi = edges_vector(y, edges.iter().copied());
        if ny.dot(phi) <= 0.0 {
            samples.push_at(y, ny, DVec3::ZERO, false);
            continue;
        }
        plan.cast(k, 0);
        let v = skip_visibility || {
            rays += 1;
            vis.visible(src.source_sample(k).0, y)
        };
        if v {
            visible += 1;
        }
        samples.push_at(y, ny, phi, v);
    }
    Some(samples.finish(visible, rays, skip_visibility, plan))
}

/// The form factor from a planar receiver with unit normal `n` to the
/// source of transfer `t`: `F_RS = n · m`, clamped at 0.
pub fn form_factor(n: DVec3, t: &Transfer) -> f64 {
    n.dot(t.m).max(0.0)
}

#[cfg(test)]
mod far_tests {
    use super::*;

    /// The allocation-free triangle path gives the polygon path's value bit
    /// for bit: near, far, clipped by the receiver's plane, behind it, in
    /// its plane, and degenerate.
    #[test]
    fn a_triangle_without_a_polygon_gives_the_same_vector() {
        let mut cases = [0usize; 3];
        for i in 0..4000u64 {
            let h = |b: u64| crate::sampling::radical_inverse(i + 1, b) * 2.0 - 1.0;
            let mut t = [
                DVec3::new(h(2), h(3), h(5)),
                DVec3::new(h(7), h(11), h(13)),
                DVec3::new(h(17), h(19), h(23)),
            ];
            if i % 97 == 0 {
                t[2] = t[0] + (t[1] - t[0]) * 0.5; // degenerate
            }
            let scale = [0.5, 3.0, 40.0][(i % 3) as usize];
            let y = DVec3::new(h(29), h(31), h(37)) * scale;
            let n = DVec3::new(h(41), h(43), h(47)).normalize_or_zero();
            let by_polygon = Polygon::new(t.to_vec()).map_or(DVec3::ZERO, |p| clipped_irradiance_vector(y, n, &p));
            let by_triangle = triangle_irradiance_vector(y, n, t);
            assert_eq!(
                by_polygon.to_array().map(f64::to_bits),
                by_triangle.to_array().map(f64::to_bits),
                "{i}"
            );
            cases[usize::from(by_triangle != DVec3::ZERO) + usize::from(scale > 10.0 && by_triangle != DVec3::ZERO)] +=
                1;
        }
        assert!(cases.iter().all(|&c| c > 300), "{cases:?}");
    }

    /// Triangles and a quad at [`FAR_RADII`] and beyond, seen from
    /// directions all over their front: the quadrature against the loop
    /// formula, within 0.3% (measured 0.19% worst at 8 radii).
    #[test]
    fn far_triangles_by_quadrature_match_the_loop_formula() {
        let mut worst = 0.0f64;
        let mut taken = 0;
        for i in 0..2000u64 {
            let h = |b: u64| crate::sampling::radical_inverse(i + 1, b) * 2.0 - 1.0;
            let verts = vec![
                DVec3::new(h(2), h(3), h(5)),
                DVec3::new(h(7), h(11), h(13)),
                DVec3::new(h(17), h(19), h(23)),
            ];
            let quad = Polygon::rectangle(DVec3::ZERO, DVec3::new(h(29), 0.3, 0.0), DVec3::new(0.0, 0.2, h(31)));
            for poly in Polygon::new(verts).into_iter().chain([quad]) {
                let c = poly.vertices.iter().sum::<DVec3>() / poly.vertices.len() as f64;
                let r = poly.vertices.iter().map(|&v| v.distance(c)).fold(0.0, f64::max);
                let mut d = DVec3::new(h(37), h(41), h(43)).normalize_or_zero();
                if d.dot(poly.normal) < 0.0 {
                    d = -d;
                }
                if d.dot(poly.normal) < 0.05 {
                    continue;
                }
                for ratio in [FAR_RADII * 1.0001, 20.0] {
                    let y = c + d * (ratio * r);
                    // A receiver facing the polygon: nothing clipped.
                    let n = -d;
                    let got = clipped_irradiance_vector(y, n, &poly);
                    let want = loop_vector(y, &poly.vertices);
                    assert!(far_vector(y, &poly).is_some());
                    worst = worst.max((got - want).length() / want.length());
                    taken += 1;
                }
            }
        }
        assert!(taken > 3000, "{taken}");
        assert!(worst < 3e-3, "worst relative difference {worst:.2e}");
    }
}

#[cfg(test)]
mod plan_tests {
    use super::*;
    use std::sync::Mutex;

    /// Records every segment asked about; blocks those whose receiver end
    /// lies below `x = cut` (no cut: none, `-inf`: all).
    struct Recorder {
        cut: f64,
        asked: Mutex<Vec<[DVec3; 2]>>,
    }

    impl Recorder {
        fn new(cut: f64) -> Self {
            Recorder {
                cut,
                asked: Mutex::new(Vec::new()),
            }
        }
        fn taken(&self) -> Vec<[DVec3; 2]> {
            std::mem::take(&mut *self.asked.lock().unwrap())
        }
    }

    impl Visibility for Recorder {
        fn visible(&self, a: DVec3, b: DVec3) -> bool {
            self.asked.lock().unwrap().push([a, b]);
            b.x >= self.cut
        }
    }

    /// The segments a plan names, rebuilt as the solver does.
    fn planned(
        t: &Transfer,
        src: &impl AreaSampler,
        pieces: &[SourceTriangle],
        rcv: &impl AreaSampler,
    ) -> Vec<[DVec3; 2]> {
        t.plan
            .rays()
            .expect("planned")
            .map(|(k, piece)| {
                let h = halton4(k as u64);
                let from = match t.plan.source {
                    RaySource::SourceSample => src.sample(h[0], h[1]).0,
                    RaySource::Piece => pieces[piece].point(h[1], piece_number(k)),
                    RaySource::Unplanned => unreachable!(),
                };
                [from, rcv.receiver_sample(k).0]
            })
            .collect()
    }

    fn bits(t: &Transfer) -> Vec<u64> {
        [t.m, t.unoccluded, t.gradient]
            .iter()
            .flat_map(|v| v.to_array())
            .chain([t.form_factor, t.potential, t.spread, t.spread_potential])
            .map(f64::to_bits)
            .collect()
    }

    /// A transfer estimated without rays names, in its plan, exactly the
    /// rays the estimate with rays casts, in order; with every ray open it
    /// is that estimate bit for bit, and with every ray blocked it is that
    /// estimate with nothing seen (zero vector, form factor, spread and
    /// gradient, the unoccluded measures kept). This is what lets the
    /// solver cast a deferred link's rays without estimating it again.
    #[test]
    fn a_plan_names_the_rays_the_estimate_casts() {
        // A floor, a wall standing on it (sharing the edge x = 0), and
        // the wall as triangles for the exact estimate.
        let floor = Polygon::rectangle(DVec3::ZERO, DVec3::new(2.0, 0.0, 0.0), DVec3::new(0.0, 1.0, 0.0));
        let (a, b, c, d) = (
            DVec3::ZERO,
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 1.0),
            DVec3::new(0.0, 0.0, 1.0),
        );
        let wall = Polygon::new(vec![a, b, c, d]).unwrap();
        let tris = [
            SourceTriangle::new([a, b, c]).unwrap(),
            SourceTriangle::new([a, c, d]).unwrap(),
        ];
        let edges = [[a, b], [b, c], [c, d], [d, a]];
        let n = 16;
        let mut checked = 0;
        for estimate in 0..3 {
            let run = |vis: &Recorder, skip: bool| match estimate {
                0 => estimate_transfer(&wall, &floor, n, vis, skip),
                1 => exact_transfer(&tris, &floor, n, vis, skip),
                _ => boundary_transfer(&edges, wall.normal, &wall, &floor, n, vis, skip).expect("no cut"),
            };
            let deferred = run(&Recorder::new(0.0), true);
            let names = planned(&deferred, &wall, &tris, &floor);
            assert!(names.len() >= n / 2, "{estimate}: {}", names.len());
            for cut in [f64::NEG_INFINITY, 1.0, f64::INFINITY] {
                let vis = Recorder::new(cut);
                let sampled = run(&vis, false);
                assert_eq!(vis.taken(), names, "{estimate}: the plan's rays");
                match cut {
                    c if c == f64::NEG_INFINITY => {
                        assert_eq!(sampled.state, VisibilityState::Full);
                        assert_eq!(bits(&sampled), bits(&deferred), "{estimate}: all open");
                    }
                    c if c == f64::INFINITY => {
                        assert_eq!(sampled.state, VisibilityState::Hidden);
                        let mut want = deferred;
                        want.m = DVec3::ZERO;
                        want.form_factor = 0.0;
                        want.spread = 0.0;
                        want.gradient = deferred.gradient * 0.0;
                        assert_eq!(bits(&sampled), bits(&want), "{estimate}: all blocked");
                    }
                    _ => assert_eq!(sampled.state, VisibilityState::Partial, "{estimate}"),
                }
                checked += 1;
            }
        }
        assert_eq!(checked, 9);
        // Past the samples a plan holds, none.
        let many = estimate_transfer(&wall, &floor, PLANNED_SAMPLES + 1, &NoOcclusion, true);
        assert!(many.plan.rays().is_none());
    }

    /// A prepared triangle gives its polygon's irradiance vector and points
    /// bit for bit: near, far, clipped by the receiver's plane, behind it.
    #[test]
    fn source_triangles_match_their_polygons_bit_for_bit() {
        let mut nonzero = 0;
        for i in 0..4000u64 {
            let h = |b: u64| crate::sampling::radical_inverse(i + 1, b) * 2.0 - 1.0;
            let t = [
                DVec3::new(h(2), h(3), h(5)),
                DVec3::new(h(7), h(11), h(13)),
                DVec3::new(h(17), h(19), h(23)),
            ];
            let (Some(poly), Some(tri)) = (Polygon::new(t.to_vec()), SourceTriangle::new(t)) else {
                panic!("{i}: both or neither");
            };
            let y = DVec3::new(h(29), h(31), h(37)) * [0.5, 3.0, 40.0][(i % 3) as usize];
            let n = DVec3::new(h(41), h(43), h(47)).normalize_or_zero();
            let (got, want) = (tri.irradiance_vector(y, n), clipped_irradiance_vector(y, n, &poly));
            assert_eq!(
                got.to_array().map(f64::to_bits),
                want.to_array().map(f64::to_bits),
                "{i}"
            );
            let (s, u) = ((h(53) + 1.0) / 2.0, (h(59) + 1.0) / 2.0);
            assert_eq!(
                tri.point(s, u).to_array().map(f64::to_bits),
                poly.sample(s, u).to_array().map(f64::to_bits)
            );
            nonzero += usize::from(got != DVec3::ZERO);
        }
        assert!(nonzero > 1000, "{nonzero}");
        assert!(SourceTriangle::new([DVec3::ZERO, DVec3::X, DVec3::X * 2.0]).is_none());
    }
}
