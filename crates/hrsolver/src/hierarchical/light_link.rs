//! Links from lights: a light's samples seen from a receiver point, the
//! light link's irradiance vectors fitted to what its receiver samples
//! see, and the exact solid angle that gives a point light's unoccluded
//! power.

use super::*;

impl<'a> Solver<'a> {
    /// Most faces whose solid angles a light link sums for its receiver's
    /// exact unoccluded power ([`Solver::solid_angle_from`]).
    pub(super) const LIGHT_EXACT_FACES: usize = 256;

    /// The solid angle the front of element `e` subtends at `x` (faces
    /// turned away count nothing): exact for patches, face clusters of at
    /// most [`Self::LIGHT_EXACT_FACES`] faces and planar clusters (by their
    /// boundary); `None` for larger curved clusters.
    pub(super) fn solid_angle_from(&self, e: u32, x: DVec3) -> Option<f64> {
        use crate::sampling::{polygon_solid_angle, region_solid_angle};
        let el = &self.elements[e as usize];
        if let Kind::Patch { surface, patch } = el.kind {
            return Some(
                Polygon::new(self.patch_corners(surface, patch)).map_or(0.0, |p| polygon_solid_angle(x, &p).max(0.0)),
            );
        }
        let (surface, node) = el.face()?;
        let surf = &self.surfaces[surface as usize];
        let faces = self.meshes[surf.mesh as usize].clusters.faces(node);
        if faces.len() <= Self::LIGHT_EXACT_FACES {
            return Some(
                faces
                    .iter()
                    .filter_map(|&f| self.face_polygon(surface, f))
                    .map(|p| polygon_solid_angle(x, &p).max(0.0))
                    .sum(),
            );
        }
        let b = self.source_boundary(e)?;
        Some(region_solid_angle(x, &b).max(0.0))
    }

    /// Most boundary edges a planar source may have for
    /// [`crate::transfer::boundary_transfer`] (its cost per receiver sample).
    pub(super) const BOUNDARY_EDGES: usize = 4096;

    /// One sample of a light seen from `y` on a face with unit normal `n`:
    /// (strength per channel, unit direction towards the light, far end of
    /// the visibility segment), or `None` when it cannot reach y (behind the
    /// face, for `cull`). `strength · (n · dir)⁺` is the sample's
    /// irradiance on its face. `disk`:
    /// the area one sample stands for, which bounds a point light's 1/r² at
    /// contact. `h`: the sample's Halton point (h[0], h[1] pick the sky
    /// direction).
    ///
    /// The sky is sampled with density cos θ / π over the face's
    /// hemisphere, so each sample's strength is `π L / cos θ` along its
    /// direction: its normal component is exactly π L, and a uniform sky
    /// gives a plane exactly π L whatever the samples (uniform hemisphere
    /// directions from a Halton sequence starting at 0 left it 1/(2n) short).
    pub(super) fn light_sample(
        &self,
        light: &LightInput,
        y: DVec3,
        n: DVec3,
        cull: bool,
        h: [f64; 4],
        disk: f64,
    ) -> Option<(DVec3, DVec3, DVec3)> {
        let faces = |dir: DVec3| !cull || n.dot(dir) > 0.0;
        match *light {
            LightInput::Point { position, intensity }
            | LightInput::Spot {
                position, intensity, ..
            } => {
                let d = position - y;
                let d2 = d.length_squared() + disk;
                let dir = d.normalize_or_zero();
                let falloff = light.falloff(dir);
                (falloff > 0.0 && d2 > 0.0 && faces(dir)).then(|| (intensity * (falloff / d2), dir, position))
            }
            LightInput::Directional { direction, irradiance } => {
                let dir = -direction.normalize_or_zero();
                faces(dir).then(|| (irradiance, dir, y + dir * self.far))
            }
            LightInput::Sky { zenith, horizon, up } => {
                // Malley: a uniform disk point lifted onto the hemisphere.
                let r = h[0].sqrt();
                let phi = std::f64::consts::TAU * h[1];
                let cos = (1.0 - h[0]).max(0.0).sqrt().max(1e-6);
                let u = n.any_orthonormal_vector();
                let v = n.cross(u);
                let dir = (u * (r * phi.cos()) + v * (r * phi.sin()) + n * cos).normalize();
                let elevation = dir.dot(up).clamp(0.0, 1.0);
                let radiance = horizon.lerp(zenith, elevation);
                Some((radiance * (std::f64::consts::PI / cos), dir, y + dir * self.far))
            }
        }
    }

    /// As [`Solver::new_link`], for a light: each open receiver sample takes
    /// what reaches the front of its face, and the link keeps the
    /// irradiance vectors that best predict those per-face irradiances
    /// ([`crate::transfer::NormalFit`]).
    pub(super) fn new_light_link(
        &self,
        light: u32,
        rcv: u32,
        proven: bool,
        defer: bool,
        vis: &impl Visibility,
        table: Option<&[(DVec3, DVec3)]>,
    ) -> (LightLink, u64) {
        let skip_visibility = proven || defer;
        let n = self.settings.samples.max(1);
        let light_input = self.light_nodes[light as usize].input;
        let area = self.elements[rcv as usize].area;
        let mut seen = crate::transfer::NormalFit::<3>::default();
        let mut free = crate::transfer::NormalFit::<3>::default();
        let mut shape = crate::transfer::GradientFit::default();
        let (mut visible, mut rays) = (0usize, 0usize);
        let (mut arriving_seen, mut arriving_free) = ([DVec3::ZERO; 3], [DVec3::ZERO; 3]);
        let disk = area / (std::f64::consts::PI * n as f64);
        let sampler = ElementSampler {
            table,
            ..ElementSampler::new(self, rcv)
        };
        // The sky is an integral over each sample's hemisphere: each
        // receiver sample casts `sky_directions` of it (consecutive points
        // of one Halton sequence, so the link's directions stay stratified).
        let m = if matches!(light_input, LightInput::Sky { .. }) {
            self.settings.sky_directions.max(1)
        } else {
            1
        };
        for k in 0..n {
            if sampler.dead(k) {
                continue;
            }
            let (y, ny) = sampler.receiver_sample(k);
            let mut on_face = DVec3::ZERO;
            let mut on_face_seen = DVec3::ZERO;
            for j in 0..m {
                let h = crate::sampling::halton4((k * m + j) as u64);
                if let Some((strength, dir, to)) = self.light_sample(&light_input, y, ny, true, h, disk) {
                    let here = strength * ny.dot(dir).max(0.0);
                    on_face += here;
                    let is_seen = skip_visibility || {
                        rays += 1;
                        vis.visible(y, to)
                    };
                    for c in 0..3 {
                        arriving_free[c] += dir * strength[c] / m as f64;
                        if is_seen {
                            arriving_seen[c] += dir * strength[c] / m as f64;
                        }
                    }
                    if is_seen {
                        visible += 1;
                        on_face_seen += here;
                    }
                }
            }
            let (on_face, on_face_seen) = (on_face / m as f64, on_face_seen / m as f64);
            free.push(ny, on_face.to_array());
            seen.push(ny, on_face_seen.to_array());
            shape.push(y, ny, on_face.element_sum());
        }
        let mut e = seen.fit();
        let mut e_free = free.fit();
        let live = seen.count().max(1) as f64;
        let mean = |v: &crate::transfer::NormalFit<3>| v.mean().into_iter().fold(0.0, f64::max);
        let l1 = |v: &DVec3| v.x.abs() + v.y.abs() + v.z.abs();
        let spread = |v: &[DVec3; 3]| v.iter().map(|x| l1(x) / live).fold(0.0, f64::max);
        // The largest of the fitted vectors' L1 norms, the fit's mean and
        // the arriving light's spread: with the visible samples for the
        // strength, all of them for the potential.
        let bound = |e: &[DVec3; 3], fit: &crate::transfer::NormalFit<3>, arriving: &[DVec3; 3]| {
            e.iter()
                .map(l1)
                .fold(0.0, f64::max)
                .max(mean(fit))
                .max(spread(arriving))
        };
        let strength = bound(&e, &seen, &arriving_seen);
        let potential = bound(&e_free, &free, &arriving_free);
        // A point light: the receiver's unoccluded power is exact by the
        // solid angle it subtends (I Ω; a spot's cone would need the
        // solid angle inside it, and keeps its samples). The samples keep the shape and the share
        // that is visible; scaled to the exact power, a light close to a
        // large receiver is no longer judged and carried by the few samples
        // that miss the peak under it (1,000 ceiling lights 0.1 under the
        // ceiling delivered 89% of their power with the samples alone).
        let mut strength = strength;
        let mut potential = potential;
        let mut scale = 1.0;
        if let LightInput::Point { position, intensity } = light_input {
            if let Some(omega) = self.solid_angle_from(rcv, position) {
                let exact = intensity * (omega / area.max(f64::MIN_POSITIVE));
                let sampled: f64 = free.mean().iter().sum();
                if sampled > 0.0 {
                    scale = exact.element_sum() / sampled;
                } else if exact.element_sum() > 0.0 {
                    // Every sample missed what faces the light: its power
                    // bounds the error, so the link is refined.
                    strength = strength.max(exact.max_element());
                    potential = potential.max(exact.max_element());
                }
            }
        }
        if scale.is_finite() && scale != 1.0 {
            for c in 0..3 {
                e[c] *= scale;
                e_free[c] *= scale;
            }
            strength *= scale;
            potential *= scale;
        }
        let state = if defer && !proven {
            VisibilityState::Unknown
        } else if skip_visibility || visible == rays {
            VisibilityState::Full
        } else if visible == 0 {
            VisibilityState::Hidden
        } else {
            VisibilityState::Partial
        };
        // The fall-off of the unoccluded light across the receiver (the
        // same shape in every channel), scaled per channel to the share the
        // visible samples carry, as for links. Only a light at a point
        // falls off: the sun and the sky light a plane evenly where nothing
        // blocks them, and their samples' spread is noise, not a gradient.
        let free_sum: f64 = free.mean().iter().sum();
        let seen_means = seen.mean();
        let g = shape.gradient();
        let at_a_point = matches!(light_input, LightInput::Point { .. } | LightInput::Spot { .. });
        let grad = if free_sum > 0.0 && at_a_point {
            let scale = if scale.is_finite() { scale } else { 1.0 };
            seen_means.map(|m| g * (m * scale / free_sum))
        } else {
            [DVec3::ZERO; 3]
        };
        (
            LightLink {
                light,
                rcv,
                e,
                strength,
                potential,
                state,
                grad,
            },
            rays as u64,
        )
    }

    pub(super) fn new_light_links(
        &mut self,
        pending: &[(u32, u32, bool)],
        defer: bool,
        vis: &impl Visibility,
    ) -> Vec<LightLink> {
        self.probe_pending(vis);
        self.estimate_all(pending, false, |s, _, light, rcv, proven, rows| {
            s.new_light_link(light, rcv, proven, defer, vis, rows.receiver)
        })
    }
}
