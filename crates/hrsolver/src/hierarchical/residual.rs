//! The solution's error estimated from its residual: at points sampled
//! uniformly over the surfaces, what the elements hold there against one
//! more bounce gathered at the point itself.
//!
//! A solution `b` of `b = e + ρKb` that is off by `δ` leaves the residual
//! `r = e + ρKb − b = (I − ρK)δ`, so `δ = r + ρKr + (ρK)²r + …`: the
//! residual is the error of the last bounce, and each bounce after it
//! carries it on, a blur of it over everything a point sees in which
//! errors of opposite sign (light put a little to one side of a shadow
//! boundary, a too-bright element beside a too-dark one) cancel. The
//! estimate keeps the first of those terms at the residual's own size,
//! `(1 + ρ̄) |r|`, with ρ̄ the reflectance the points' light meets; the
//! whole series at that size, `|r| / (1 − ρ̄)`, is the bound were every
//! error of one sign. Measured against the independent reference
//! (docs/trade.md: five scenes, four presets, the reference's noise taken
//! out), `|r|` alone is 0.41–1.10 times the error and 0.53–0.91 at the
//! default settings: the bounces after the last do add error, and more
//! where the scene is bright (the 2CylinderEngine, ρ̄ 0.8, least). The sum
//! of every link's error bound ([`Solver::error_estimate`], kept as a
//! bound) is 10 to 1,400 times what a viewer sees.
//!
//! The gather at each point resolves no near source locally (unlike the
//! final gather's one level, [`LOCAL_LEVELS`](super::final_gather)): one
//! level costs ten times the rays (3.5 s instead of 0.4 s for 256 points
//! on Sponza) for an estimate within 10% of this one.

use super::*;

/// [`Solver::residual_estimate`]'s result.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ResidualEstimate {
    /// Points measured (asked for, less those on emitters and covered ones).
    pub points: usize,
    /// The estimated mean absolute error over the mean radiosity:
    /// `(1 + reflectance) · residual`.
    pub estimate: f64,
    /// Σ |Y(gathered) − Y(held)| over Σ Y(gathered) at the points
    /// (luminance): the relative error of the last bounce.
    pub residual: f64,
    /// The reflectance the points' light meets, weighted by their
    /// irradiance (luminance).
    pub reflectance: f64,
    /// Signed: Σ (Y(held) − Y(gathered)) over Σ Y(gathered); negative when
    /// the elements hold less than they gather (light still to come, or lost).
    pub bias: f64,
    /// Rays cast (cover probes and the gather).
    pub rays: u64,
    /// Seconds taken.
    pub seconds: f64,
}

/// At one point: luminance gathered, held, of the irradiance, of the
/// reflected light; rays cast.
type Measured = (f64, f64, f64, f64, u64);

fn luminance(c: DVec3) -> f64 {
    crate::tonemap::luminance(c)
}

impl<'a> Solver<'a> {
    /// Estimates the solution's error at `points` points sampled uniformly
    /// by area over the surfaces that do not emit (a low-discrepancy
    /// sequence: the same points every call), leaving out covered points
    /// (every probe ray meets the back of a surface: inside closed
    /// objects, where no viewer looks). At each, the value the elements
    /// hold (the leaf's linear field, or its patch's) is set against a
    /// final gather there with `samples` rays per partly visible link
    /// ([`Solver::final_gather_with`], visibility reused). Deterministic
    /// whatever the thread count.
    pub fn residual_estimate(&self, points: usize, samples: usize, vis: &impl Visibility) -> ResidualEstimate {
        use rayon::prelude::*;
        let t0 = std::time::Instant::now();
        // World areas of every face of every surface that does not emit.
        let mut faces: Vec<(u32, u32, [DVec3; 3])> = Vec::new();
        let mut cdf: Vec<f64> = Vec::new();
        let mut total = 0.0;
        for (s, surf) in self.surfaces.iter().enumerate() {
            if surf.emission.max_element() > 0.0 {
                continue;
            }
            let Some((_, node)) = self.elements[self.roots[s] as usize].face() else {
                continue;
            };
            let mesh = &self.meshes[surf.mesh as usize];
            for &f in mesh.clusters.faces(node) {
                let c = mesh.triangles[f as usize].map(|v| {
                    surf.world_from_object
                        .transform_point3(mesh.positions[v as usize].as_dvec3())
                });
                let a = 0.5 * (c[1] - c[0]).cross(c[2] - c[0]).length();
                if !(a > 0.0 && a.is_finite()) {
                    continue;
                }
                total += a;
                faces.push((s as u32, f, c));
                cdf.push(total);
            }
        }
        if faces.is_empty() || points == 0 {
            return ResidualEstimate::default();
        }
        let picked: Vec<(Option<GatherPoint>, u64)> = (0..points.min(u32::MAX as usize) as u32)
            .into_par_iter()
            .with_min_len(16)
            .map(|k| {
                let k = u64::from(k);
                let (u, s, t) = (
                    crate::sampling::radical_inverse(k + 1, 2),
                    crate::sampling::radical_inverse(k + 1, 3),
                    crate::sampling::radical_inverse(k + 1, 5),
                );
                let i = cdf.partition_point(|&c| c < u * total).min(faces.len() - 1);
                let (surface, face, c) = faces[i];
                let y = crate::sampling::triangle_point(c, s, t);
                let n = (c[1] - c[0]).cross(c[2] - c[0]).normalize_or_zero();
                let (covered, cast) = self.covered(vis, y, n, k);
                let point = GatherPoint {
                    surface,
                    face,
                    position: y,
                    normal: n,
                };
                ((!covered).then_some(point), cast)
            })
            .collect();
        let mut rays: u64 = picked.iter().map(|p| p.1).sum();
        let pts: Vec<GatherPoint> = picked.into_iter().filter_map(|p| p.0).collect();
        let tables = super::final_gather::GatherTables::new(self);
        let samples = samples.max(1);
        let measured: Vec<Option<Measured>> = pts
            .par_iter()
            .with_min_len(4)
            .map(|p| {
                let (b, e, y, r) = self.gather_point(p, samples, vis, &tables, true, 0)?;
                let surf = &self.surfaces[p.surface as usize];
                let held = self.held_value(e, p, y)?;
                let h = b - surf.emission;
                // ρ's luminance share of the light arriving.
                let irr = DVec3::new(
                    h.x / surf.reflectance.x.max(1e-12),
                    h.y / surf.reflectance.y.max(1e-12),
                    h.z / surf.reflectance.z.max(1e-12),
                );
                Some((luminance(b), luminance(held), luminance(irr), luminance(h), r))
            })
            .collect();
        let (mut sum_b, mut sum_abs, mut sum_signed, mut sum_e, mut sum_rho_e) =
            (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let mut n = 0usize;
        for (b, held, e, rho_e, r) in measured.into_iter().flatten() {
            n += 1;
            sum_b += b;
            sum_abs += (held - b).abs();
            sum_signed += held - b;
            sum_e += e;
            sum_rho_e += rho_e;
            rays += r;
        }
        let residual = sum_abs / sum_b.max(f64::MIN_POSITIVE);
        let reflectance = (sum_rho_e / sum_e.max(f64::MIN_POSITIVE)).clamp(0.0, 0.99);
        ResidualEstimate {
            points: n,
            estimate: residual * (1.0 + reflectance),
            residual,
            reflectance,
            bias: sum_signed / sum_b.max(f64::MIN_POSITIVE),
            rays,
            seconds: t0.elapsed().as_secs_f64(),
        }
    }

    /// The radiosity element `e` holds at point `p` (gathered at `y`): a
    /// patch's linear field, a leaf cluster's on `p`'s face, or the mean of
    /// a face refined into patches where the point's patch has none.
    fn held_value(&self, e: u32, p: &GatherPoint, y: DVec3) -> Option<DVec3> {
        let el = &self.elements[e as usize];
        let surf = &self.surfaces[p.surface as usize];
        if let (Kind::Face { .. }, true) = (el.kind, el.children[0] != NONE) {
            return Some(el.radiosity);
        }
        let (n, centre, grad) = self.leaf_field(e, p)?;
        Some(super::output::field_radiosity(
            surf,
            el,
            super::output::projected(el, n),
            &grad,
            y - centre,
            n,
        ))
    }

    /// The irradiance leaf element `e`'s linear field puts at `y` on the
    /// face of point `p`, per channel, before the output clips it at zero
    /// (and without the light of the element's links to itself); `None`
    /// where the element shows a mean instead (a face refined into
    /// patches) or is a volume.
    pub(super) fn held_irradiance(&self, e: u32, p: &GatherPoint, y: DVec3) -> Option<DVec3> {
        let el = &self.elements[e as usize];
        if el.children[0] != NONE {
            return None;
        }
        let (n, centre, grad) = self.leaf_field(e, p)?;
        let on = super::output::projected(el, n);
        let shift = y - centre;
        Some(DVec3::new(
            on.x + grad[0].dot(shift),
            on.y + grad[1].dot(shift),
            on.z + grad[2].dot(shift),
        ))
    }

    /// The normal, centre and gradient of the linear field leaf element
    /// `e` shows at point `p`, as the output evaluates it: a patch's about
    /// its centre, a leaf cluster's about its faces' area centroid (on
    /// `p`'s face, with the gradient only on a planar leaf).
    fn leaf_field(&self, e: u32, p: &GatherPoint) -> Option<(DVec3, DVec3, [DVec3; 3])> {
        let el = &self.elements[e as usize];
        let grad = if self.settings.linear_push {
            el.irradiance_grad
        } else {
            [DVec3::ZERO; 3]
        };
        match el.kind {
            Kind::Patch { .. } => Some((el.sum_normal.normalize_or_zero(), el.centre, grad)),
            Kind::Face { .. } => {
                // As `face_values`: the gradient about the leaf's faces'
                // area centroid, and only on a planar leaf.
                let grad = if self.is_planar(e) { grad } else { [DVec3::ZERO; 3] };
                Some((p.normal.normalize_or_zero(), el.centroid, grad))
            }
            Kind::Volume(_) => None,
        }
    }
}
