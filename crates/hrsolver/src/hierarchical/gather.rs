//! Gather and push-pull: irradiance over each element's links, pushed
//! down to the leaves and pulled back up as radiosity, the solver's error
//! estimate, and the interleaved iteration (`step`, `solve`).

use super::*;

impl<'a> Solver<'a> {
    pub(super) fn gather(&mut self) {
        for el in &mut self.elements {
            el.gathered = [DVec3::ZERO; 3];
            el.gathered_grad = [DVec3::ZERO; 3];
            el.gathered_self = [DVec3::ZERO; 3];
        }
        let linear = self.settings.linear_push;
        for l in &self.light_links {
            let el = &mut self.elements[l.rcv as usize];
            for c in 0..3 {
                el.gathered[c] += l.e[c];
                if linear {
                    el.gathered_grad[c] += l.grad[c];
                }
            }
        }
        // The radiosity each link carries, in parallel (it reads the
        // source's children); the sums below stay in link order.
        let carried: Vec<DVec3> = {
            use rayon::prelude::*;
            let this = &*self;
            this.links
                .par_iter()
                .with_min_len(4096)
                .map(|l| this.source_radiosity(l.src, l.rcv))
                .collect()
        };
        for (l, &b) in self.links.iter().zip(&carried) {
            let el = &mut self.elements[l.rcv as usize];
            if l.is_self {
                for c in 0..3 {
                    el.gathered_self[c] += l.m * b[c];
                }
                continue;
            }
            let g = &mut el.gathered;
            g[0] += l.m * b.x;
            g[1] += l.m * b.y;
            g[2] += l.m * b.z;
            if linear {
                for c in 0..3 {
                    el.gathered_grad[c] += l.grad * b[c];
                }
            }
        }
    }

    /// The radiosity a link carries from `src` towards `rcv`. A face cluster
    /// whose children differ sends more of what its faces towards the
    /// receiver emit: with d the direction between centres, each child that
    /// faces d brings its power `(P_c · d)⁺` and its projected area
    /// `S_c · d`, and `b_eff = Σ (P_c · d)⁺ / Σ (S_c · d)` over those
    /// children (equal to b when the radiosity is uniform or the cluster is
    /// planar), kept within `[0, b_max]`. Where no child faces d (curved
    /// clusters seen edge-on) and for volume clusters, the mean radiosity b.
    ///
    /// The whole cluster's `(P · d) / (S · d)`, used before, counts the
    /// children turned away with a negative sign in both sums: where they
    /// differ from those turned towards d it overshoots, undershoots or goes
    /// below zero, and the clamp then loses the difference. In the
    /// 2CylinderEngine sealed in a box (ρ 0.85, `fixtures/sealed-engine`)
    /// 11.5% of the light went unaccounted for, 7.6% now; against the
    /// independent reference Sponza went from 6.2% / +1.6% to 4.4% / −0.4%
    /// mean abs. error / bias and the engine under the sky from 12.3% /
    /// −3.3% to 11.9% / −2.7%.
    pub(super) fn source_radiosity(&self, src: u32, rcv: u32) -> DVec3 {
        let s = &self.elements[src as usize];
        if s.is_volume() || s.children[0] == NONE {
            return s.radiosity;
        }
        let d = (self.elements[rcv as usize].centre - s.centre).normalize_or_zero();
        let (mut power, mut area) = (DVec3::ZERO, 0.0);
        for c in s.children {
            let k = &self.elements[c as usize];
            let kd = k.live_sum_normal.dot(d);
            if kd > 0.0 {
                power += DVec3::new(k.power[0].dot(d), k.power[1].dot(d), k.power[2].dot(d)).max(DVec3::ZERO);
                area += kd;
            }
        }
        if area <= 1e-3 * s.live_sum_normal.length() || area <= 0.0 {
            return s.radiosity;
        }
        (power / area).clamp(DVec3::ZERO, s.b_max)
    }

    pub(super) fn push_pull(&mut self) {
        let zero = [DVec3::ZERO; 3];
        if self.top != NONE {
            self.push_pull_element(self.top, zero, zero, zero);
            return;
        }
        for r in 0..self.roots.len() {
            let root = self.roots[r];
            self.push_pull_element(root, zero, zero, zero);
        }
    }

    /// Push-pull below `e`, which inherits the irradiance vectors
    /// `from_parent` and, for its offset from its siblings, the gradient
    /// share already folded into them; `grad` is the parent's gradient,
    /// passed on to `e`'s own children; `from_self` the light of an
    /// ancestor's link to itself (see [`Element::irradiance_self`]).
    pub(super) fn push_pull_element(
        &mut self,
        e: u32,
        from_parent: [DVec3; 3],
        grad: [DVec3; 3],
        from_self: [DVec3; 3],
    ) -> DVec3 {
        let el = &self.elements[e as usize];
        let s = el.sum_normal;
        let mut irr = el.gathered;
        let mut irr_grad = el.gathered_grad;
        let mut own = [0, 1, 2].map(|c| el.gathered_self[c] + from_self[c]);
        for c in 0..3 {
            // δ: light arriving from behind this element is dropped. A
            // volume cluster passes everything on: its surfaces face every way.
            if el.is_volume() || s.dot(from_parent[c]) > 0.0 {
                irr[c] += from_parent[c];
                if !el.is_volume() {
                    irr_grad[c] += grad[c];
                }
            }
        }
        if el.live == 0.0 {
            // Covered all over (inside a closed object): no light reaches it.
            irr = [DVec3::ZERO; 3];
            own = [DVec3::ZERO; 3];
        }
        let children = el.children;
        let leaf_surface = if children[0] == NONE { el.surface() } else { None };
        // Radiosity and irradiance are those of the part light can reach
        // (`live`); areas weigh by it.
        let (b, power, b_max, b_min, live_s) = if let Some(surface) = leaf_surface {
            let surf = self.surfaces[surface as usize];
            let a = el.area.max(f64::MIN_POSITIVE);
            let ls = s * el.live;
            if self.is_planar(e)
                || !matches!(
                    el.kind,
                    Kind::Face {
                        node: NodeRef::Cluster(_),
                        ..
                    }
                )
            {
                let h = DVec3::new(
                    s.dot(irr[0]).max(0.0) + s.dot(own[0]).max(0.0),
                    s.dot(irr[1]).max(0.0) + s.dot(own[1]).max(0.0),
                    s.dot(irr[2]).max(0.0) + s.dot(own[2]).max(0.0),
                ) / a;
                let b = surf.emission + surf.reflectance * h;
                (b, [0, 1, 2].map(|c| ls * b[c]), b, b, ls)
            } else {
                // A folded cluster no refinement went below: each face takes
                // its own projection `(n · E)⁺` (what the output shows), not
                // the cluster's `(S · E)⁺`, in which opposite faces cancel.
                // Its open receiver samples stand for its faces.
                let (h, p) = self.folded_leaf_light(e, &irr, &own, &surf);
                let b = surf.emission + surf.reflectance * h;
                (b, p.map(|v| v * el.live), b, b, ls)
            }
        } else {
            let mut acc = DVec3::ZERO;
            let mut weight = 0.0;
            let mut power = [DVec3::ZERO; 3];
            let mut b_max = DVec3::ZERO;
            let mut b_min = DVec3::splat(f64::INFINITY);
            let mut live_s = DVec3::ZERO;
            // Each child takes the mean over itself of the linear field
            // (mean + gradient): its offset from the pair's area centroid,
            // so that the two shares cancel and no light is made or lost.
            let pair: [(DVec3, f64, DVec3); 2] = children.map(|c| {
                let k = &self.elements[c as usize];
                (k.centroid, k.area * k.live, k.sum_normal.normalize_or_zero())
            });
            let wsum = pair[0].1 + pair[1].1;
            let centroid = if wsum > 0.0 {
                (pair[0].0 * pair[0].1 + pair[1].0 * pair[1].1) / wsum
            } else {
                el.centroid
            };
            let planar_pair = !el.is_volume() && pair[0].2.dot(pair[1].2) > 0.99;
            for (i, c) in children.into_iter().enumerate() {
                let mut down = irr;
                if planar_pair {
                    let (centre, _, n) = pair[i];
                    for k in 0..3 {
                        let shift = irr_grad[k].dot(centre - centroid);
                        let on = n.dot(down[k]);
                        // Never below zero: the linear field is a correction.
                        down[k] += n * shift.max(-on);
                    }
                }
                let pass = if planar_pair { irr_grad } else { [DVec3::ZERO; 3] };
                let bc = self.push_pull_element(c, down, pass, own);
                let child = &self.elements[c as usize];
                let w = child.area * child.live;
                acc += bc * w;
                weight += w;
                for (p, q) in power.iter_mut().zip(child.power) {
                    *p += q;
                }
                b_max = b_max.max(child.b_max);
                if child.live > 0.0 {
                    b_min = b_min.min(child.b_min);
                }
                live_s += child.live_sum_normal;
            }
            (acc / weight.max(f64::MIN_POSITIVE), power, b_max, b_min, live_s)
        };
        let el = &mut self.elements[e as usize];
        el.irradiance = irr;
        el.irradiance_grad = irr_grad;
        el.irradiance_self = own;
        el.radiosity = b;
        el.power = power;
        el.b_max = b_max;
        el.b_min = b_min;
        el.live_sum_normal = live_s;
        b
    }

    /// The mean irradiance over leaf element `e`'s open part, as push-pull
    /// took it (per face for a folded cluster).
    pub(super) fn leaf_irradiance(&self, e: u32) -> DVec3 {
        let el = &self.elements[e as usize];
        let Some(surface) = el.surface() else {
            return DVec3::ZERO;
        };
        let surf = self.surfaces[surface as usize];
        if !self.is_planar(e)
            && matches!(
                el.kind,
                Kind::Face {
                    node: NodeRef::Cluster(_),
                    ..
                }
            )
        {
            return self.folded_leaf_light(e, &el.irradiance, &el.irradiance_self, &surf).0;
        }
        let s = el.sum_normal;
        let own = &el.irradiance_self;
        DVec3::new(
            s.dot(el.irradiance[0]).max(0.0) + s.dot(own[0]).max(0.0),
            s.dot(el.irradiance[1]).max(0.0) + s.dot(own[1]).max(0.0),
            s.dot(el.irradiance[2]).max(0.0) + s.dot(own[2]).max(0.0),
        ) / el.area.max(f64::MIN_POSITIVE)
    }

    /// The mean irradiance over a folded leaf cluster's faces, each face
    /// projecting `irr` on its own normal, and its power vectors `Σ b S`
    /// per channel, both from its open receiver samples.
    pub(super) fn folded_leaf_light(
        &self,
        e: u32,
        irr: &[DVec3; 3],
        own: &[DVec3; 3],
        surf: &SurfaceInput,
    ) -> (DVec3, [DVec3; 3]) {
        let el = &self.elements[e as usize];
        let n = self.settings.samples.max(1);
        let sampler = ElementSampler::new(self, e);
        let (mut h, mut p, mut live) = (DVec3::ZERO, [DVec3::ZERO; 3], 0usize);
        for k in 0..n {
            if sampler.dead(k) {
                continue;
            }
            live += 1;
            let q = crate::sampling::halton4(k as u64);
            let (_, nk) = self.sample_point(e, q[2], q[3]);
            let hk = DVec3::new(
                nk.dot(irr[0]).max(0.0) + nk.dot(own[0]).max(0.0),
                nk.dot(irr[1]).max(0.0) + nk.dot(own[1]).max(0.0),
                nk.dot(irr[2]).max(0.0) + nk.dot(own[2]).max(0.0),
            );
            h += hk;
            let bk = surf.emission + surf.reflectance * hk;
            for c in 0..3 {
                p[c] += nk * bk[c];
            }
        }
        let per = 1.0 / live.max(1) as f64;
        (h * per, p.map(|v| v * (per * el.area)))
    }

    /// Σ of every link's error estimate over `total` power (see
    /// [`IterationStats::error_estimate`]).
    pub(super) fn error_estimate(&self, total: f64) -> f64 {
        use rayon::prelude::*;
        // Fixed chunks summed in order: the same bits whatever the thread count.
        let chunks: Vec<f64> = self
            .links
            .par_chunks(4096)
            .map(|c| {
                c.iter()
                    .map(|l| {
                        if l.is_self {
                            return self.self_error(l.src);
                        }
                        let (a, b) = (&self.elements[l.src as usize], &self.elements[l.rcv as usize]);
                        let d = (a.centre - b.centre).length();
                        let spread = ((a.radius + b.radius) / d.max(f64::MIN_POSITIVE)).min(1.0);
                        self.link_error(l) * spread
                    })
                    .sum()
            })
            .collect();
        let links: f64 = chunks.iter().sum();
        let lights: f64 = self
            .light_links
            .iter()
            .map(|l| {
                Some(self.light_error(l))
                    .filter(|e| e.is_finite())
                    .unwrap_or_else(|| self.light_error_at(l))
            })
            .sum();
        (links + lights) / total.abs().max(f64::MIN_POSITIVE)
    }

    pub(super) fn total_power(&self) -> f64 {
        self.roots
            .iter()
            .map(|&r| {
                let el = &self.elements[r as usize];
                el.radiosity.element_sum() * el.area * el.live
            })
            .sum()
    }

    /// Runs the interleaved loop: refine to the current ε, gather, push-pull,
    /// lower ε; stop when ε is final and the total power changes less than
    /// the tolerance. `progress` is called after every iteration and may
    /// return `false` to stop early (the solution so far is kept).
    pub fn solve(&mut self, vis: &impl Visibility, mut progress: impl FnMut(&IterationStats) -> bool) {
        while let Some(it) = self.step(vis) {
            if !progress(&it) {
                break;
            }
        }
    }

    /// Runs one iteration (refine while it changes anything, gather,
    /// push-pull) and returns its record, or `None` once converged or at the
    /// iteration cap. Between steps the solution can be read (for example
    /// with [`Solver::face_radiosity`]) for a progressive preview.
    pub fn step(&mut self, vis: &impl Visibility) -> Option<IterationStats> {
        if self.done || self.stats.iterations.len() >= self.settings.max_iterations {
            return None;
        }
        let scale = self.total_emitted.max(f64::MIN_POSITIVE);
        let eps = self.eps_rel * scale;
        let at_final = self.eps_rel <= self.settings.epsilon * (1.0 + 1e-12);
        // Interleaved: refine every iteration until, at the final ε, a pass
        // changes nothing; then only gather and push-pull remain (cheap).
        // Scheduled: refine only once the current ε level has converged.
        let refine_now = match self.settings.schedule {
            Schedule::Interleaved => self.refined_last || !at_final,
            Schedule::Scheduled => self.level_converged,
        };
        if refine_now {
            self.level_converged = false;
        }
        let mut refine_seconds = 0.0;
        let max_err = if refine_now {
            let before = (self.links.len(), self.light_links.len(), self.elements.len());
            let t0 = std::time::Instant::now();
            let e = self.refine(eps, vis).max(self.refine_lights(eps, vis));
            refine_seconds = t0.elapsed().as_secs_f64();
            self.refined_last = before != (self.links.len(), self.light_links.len(), self.elements.len());
            e
        } else {
            self.stats.iterations.last().map_or(0.0, |i| i.max_link_error)
        };
        self.gather();
        self.push_pull();
        let total = self.total_power();
        let last = self.stats.iterations.last().map_or(0.0, |i| i.total_power);
        let change = (total - last).abs() / total.abs().max(f64::MIN_POSITIVE);
        let error_estimate = self.error_estimate(total);
        let it = IterationStats {
            epsilon: eps,
            links: self.links.len() + self.light_links.len(),
            elements: self.elements.len(),
            total_power: total,
            change,
            max_link_error: max_err,
            error_estimate,
            seconds: self.started.elapsed().as_secs_f64(),
            refine_seconds,
            rays: self.stats.rays,
        };
        self.stats.iterations.push(it);
        // The light still to come after a sweep that changed the total by Δ
        // is at most Δ ρ/(1 − ρ) (a geometric series), so the stop test uses
        // that bound: bright, closed scenes (ρ → 1) keep sweeping.
        let rho_max = self
            .surfaces
            .iter()
            .map(|s| s.reflectance.max_element())
            .fold(0.0, f64::max)
            .min(0.999_999);
        let tail = (rho_max / (1.0 - rho_max)).max(1.0);
        let converged = change * tail < self.settings.tolerance;
        match self.settings.schedule {
            Schedule::Interleaved => {
                if at_final && !self.refined_last && converged {
                    // Transport passes once the solve has converged; each
                    // that moves links is followed by refinement and sweeps.
                    let excess = self.settings.transport_excess;
                    if self.transport_passes < self.settings.transport_passes && self.refine_transport(excess, vis) {
                        self.transport_passes += 1;
                        self.refined_last = true;
                    } else {
                        self.done = true;
                    }
                }
                self.eps_rel = (self.eps_rel * self.settings.epsilon_factor).max(self.settings.epsilon);
            }
            Schedule::Scheduled => {
                if converged && !refine_now {
                    self.level_converged = true;
                    if at_final {
                        self.done = true;
                    } else {
                        self.eps_rel = (self.eps_rel * self.settings.epsilon_factor).max(self.settings.epsilon);
                    }
                }
            }
        }
        Some(it)
    }
}
