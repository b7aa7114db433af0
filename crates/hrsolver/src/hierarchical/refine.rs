//! Refinement: the error of links and light links, which elements can be
//! subdivided (into face-cluster children or BSP patches), and the
//! refine pass that replaces links whose error exceeds ε.

use super::*;

/// How much further than ε a light link whose rays disagreed (a shadow
/// boundary crosses its receiver) is refined: until its error bound is
/// under ε / 16. The bound is the power such a link could carry, but what
/// a viewer sees is the visibility the link cannot resolve, and the
/// boundary's links add up along it. Measured against the independent
/// reference at the default ε (docs/vector-radiosity.md): the
/// 2CylinderEngine under the sky 20.0% → 14.5% mean abs. error for 23%
/// more solve time (×4: 17.1%), Sponza 8.5% → 7.9% and the furnished
/// room 6.5% → 6.3% at the same time. The engine's direct light alone:
/// 19.2% → 10.6% at 1.6 times the time, where ε 1e-5 everywhere gives
/// 11.8% at 3.5 times.
const SHADOW_REFINEMENT: f64 = 16.0;

/// How much tighter than ε an undersampled link's bound is held
/// ([`Solver::undersampled`]): its errors do not cancel (the links whose
/// samples missed the peak are the ones kept), so they add up over the
/// scene like a shadow boundary's.
const WIDE_REFINEMENT: f64 = 16.0;

impl<'a> Solver<'a> {
    pub(super) fn light_error(&self, l: &LightLink) -> f64 {
        let r = &self.elements[l.rcv as usize];
        let rho = r.rho.max(0.05);
        if self.light_nodes[l.light as usize].children.is_some() {
            return self.cluster_bound(l.light, l.rcv) * rho * curvature_weight(r);
        }
        self.light_error_at(l)
    }

    /// [`Solver::light_error`] by what the link itself carries (for a
    /// cluster: all its lights at its centre).
    pub(super) fn light_error_at(&self, l: &LightLink) -> f64 {
        let r = &self.elements[l.rcv as usize];
        let rho = r.rho.max(0.05);
        let e1 = if l.state == VisibilityState::Full {
            l.strength
        } else {
            l.potential
        };
        r.area * r.live * e1 * rho * curvature_weight(r)
    }

    /// The most power a light cluster can bring its receiver, whatever the
    /// arrangement of its lights inside its sphere and whatever blocks them:
    /// the summed intensity over the nearest distance between the two
    /// spheres, squared, times the receiver's open area. Infinite when the
    /// spheres meet. Its own link's value (all lights at the centre) can be
    /// far lower: a receiver beside one of the lights, or a centre behind
    /// the receiver's plane while some lights are in front.
    pub(super) fn cluster_bound(&self, light: u32, rcv: u32) -> f64 {
        let node = &self.light_nodes[light as usize];
        let r = &self.elements[rcv as usize];
        let LightInput::Point { position, intensity } = node.input else {
            return f64::INFINITY;
        };
        let gap = position.distance(r.centre) - r.radius - node.radius;
        if gap <= 0.0 {
            return f64::INFINITY;
        }
        r.area * r.live * intensity.max_element().max(0.0) / (gap * gap)
    }

    pub(super) fn refine_lights(&mut self, eps: f64, vis: &impl Visibility) -> f64 {
        let mut frontier = std::mem::take(&mut self.light_links);
        let mut kept = Vec::with_capacity(frontier.len());
        let mut max_unrefined = 0.0f64;
        // Breadth-first rounds: decide sequentially, estimate in parallel.
        while !frontier.is_empty() {
            let mut pending = Vec::new();
            let n_front = frontier.len();
            for (i, l) in frontier.drain(..).enumerate() {
                let later = n_front - i - 1;
                let err = self.light_error(&l)
                    * if l.state == VisibilityState::Partial {
                        SHADOW_REFINEMENT
                    } else {
                        1.0
                    };
                if err <= eps {
                    kept.push(l);
                    continue;
                }
                let links = kept.len() + pending.len() + self.links.len() + later + 2;
                if links > self.settings.max_links || self.over_memory(links) {
                    self.stats.budget_hit = true;
                    max_unrefined = max_unrefined.max(self.light_error_at(&l));
                    kept.push(l);
                    continue;
                }
                let node = self.light_nodes[l.light as usize];
                // A cluster of lights opens into its two halves when it is
                // the larger end (by radius), or when the receiver cannot
                // be split; the halves find their own visibility.
                // A cluster of lights that may bring more than ε opens into
                // its two halves, which find their own visibility; receivers
                // are split by the single lights' links, as without clusters,
                // so a cluster saves the links of lights too dim to matter
                // one by one and never costs accuracy where one matters.
                if let Some([a, b]) = node.children {
                    pending.push((a, l.rcv, false));
                    pending.push((b, l.rcv, false));
                    continue;
                }
                let light = node.input;
                // Below the input triangles: at shadow boundaries, and where
                // a nearby light's fall-off varies over the receiver. A link
                // whose rays were all blocked is not taken for a uniform
                // shadow: Sponza's floor is a few triangles of up to 2,000
                // square units, and one whose 16 rays missed the sunlit
                // court (a fifth of it) stayed dark, 13% of the reference.
                let kids = if self.splits_into_patches(l.rcv)
                    && self.elements[l.rcv as usize].children[0] == NONE
                    && !matches!(l.state, VisibilityState::Partial | VisibilityState::Hidden)
                    && err * self.light_variation(&light, l.rcv) <= eps
                {
                    None
                } else {
                    self.ensure_children(l.rcv)
                };
                match kids {
                    None => {
                        if self.refinable(l.rcv) {
                            max_unrefined = max_unrefined.max(err);
                        }
                        kept.push(l);
                    }
                    Some(kids) => {
                        let skip = l.state == VisibilityState::Full;
                        for c in kids {
                            pending.push((l.light, c, skip));
                        }
                    }
                }
            }
            frontier = self.new_light_links(&pending, true, vis);
        }
        // Rays only for the links that stay.
        let unsampled: Vec<usize> = (0..kept.len())
            .filter(|&i| kept[i].state == VisibilityState::Unknown)
            .collect();
        let pending: Vec<(u32, u32, bool)> = unsampled.iter().map(|&i| (kept[i].light, kept[i].rcv, false)).collect();
        let sampled = self.new_light_links(&pending, false, vis);
        for (i, l) in unsampled.into_iter().zip(sampled) {
            kept[i] = l;
        }
        self.light_links = kept;
        max_unrefined
    }

    /// Whether splitting `e` makes patches: it is an input triangle or a patch.
    pub(super) fn splits_into_patches(&self, e: u32) -> bool {
        matches!(
            self.elements[e as usize].kind,
            Kind::Patch { .. }
                | Kind::Face {
                    node: NodeRef::Face(_),
                    ..
                }
        )
    }

    /// Whether `e` could still be split (it is not an input triangle with
    /// patches off, nor a patch at the size or depth limit).
    pub(super) fn refinable(&self, e: u32) -> bool {
        let el = &self.elements[e as usize];
        if !self.splits_into_patches(e) {
            return true;
        }
        let depth = match el.kind {
            Kind::Patch { surface, patch } => self.patches[surface as usize]
                .as_ref()
                .map_or(0, |sp| sp.mesh.patches()[patch as usize].depth),
            _ => 0,
        };
        self.settings.patches.is_some() && el.area >= 2.0 * self.min_patch_area && depth < self.settings.patch_max_depth
    }

    /// How much of a fully visible light link's error splitting its
    /// receiver below the input triangles can remove: point and spot light
    /// irradiance changes by about 2 r / d over the receiver; distant
    /// lights and the sky light a plane evenly, so nothing is gained.
    pub(super) fn light_variation(&self, light: &LightInput, rcv: u32) -> f64 {
        let r = &self.elements[rcv as usize];
        match *light {
            LightInput::Point { position, .. } | LightInput::Spot { position, .. } => {
                let d = (r.centre - position).length();
                if d > 0.0 {
                    (2.0 * r.radius / d).min(1.0)
                } else {
                    1.0
                }
            }
            LightInput::Directional { .. } | LightInput::Sky { .. } => 0.0,
        }
    }

    /// The children of `e` for refining a link: those it has, else new
    /// ones, except below the input triangles unless the link's rays
    /// disagreed (`partial`: a shadow boundary crosses it).
    /// Patches are for what the input mesh cannot show: shadow boundaries
    /// (partial visibility) and the fall-off of nearby lights (light links).
    /// Fully visible transfers between elements vary smoothly and the
    /// output's vertex interpolation or final gather resolves them; split
    /// into near-field patches they cost links and, in closed bright rooms,
    /// accuracy: a ρ = 0.9 furnace came out 5.2% too bright (local
    /// form-factor sums up to +30% in the smallest corner patches), 0.0%
    /// without them.
    pub(super) fn children_for(&mut self, e: u32, partial: bool) -> Option<[u32; 2]> {
        let el = &self.elements[e as usize];
        if el.children[0] != NONE {
            return Some(el.children);
        }
        if !partial && self.splits_into_patches(e) {
            return None;
        }
        self.ensure_children(e)
    }

    pub(super) fn ensure_children(&mut self, e: u32) -> Option<[u32; 2]> {
        let el = &self.elements[e as usize];
        if el.children[0] != NONE {
            return Some(el.children);
        }
        // Volume clusters have their children from the start; a face
        // cluster makes its own from its hierarchy now, an input triangle
        // or a patch is cut into two patches.
        let (a, b) = match el.kind {
            Kind::Volume(_) => return None,
            Kind::Face {
                surface,
                node: node @ NodeRef::Cluster(_),
            } => {
                let surf = self.surfaces[surface as usize];
                let kids = self.meshes[surf.mesh as usize].clusters.children(node)?;
                (self.make_element(surface, kids[0]), self.make_element(surface, kids[1]))
            }
            Kind::Face { .. } | Kind::Patch { .. } => {
                let [a, b] = self.split_patch(e)?;
                (a, b)
            }
        };
        let parent_b = self.elements[e as usize].radiosity;
        for k in [a, b] {
            let el = &mut self.elements[k as usize];
            el.radiosity = parent_b;
            el.power = [0, 1, 2].map(|c| el.sum_normal * parent_b[c]);
            el.b_max = parent_b;
            el.b_min = parent_b;
            el.parent = e;
        }
        self.elements[e as usize].children = [a, b];
        Some([a, b])
    }

    /// The BFA error estimate of a link: the power it may carry,
    /// `A_R · |m|₁ · b_max(S) · max(ρ_R)`, with b_max the largest radiosity
    /// below the source (ρ_R ≥ 0.05 so that the light reaching dark surfaces
    /// is still resolved).
    pub(super) fn link_error(&self, l: &Link) -> f64 {
        let r = &self.elements[l.rcv as usize];
        let s = &self.elements[l.src as usize];
        // Point pairs cannot estimate a transfer between close elements
        // (the kernel peaks where they nearly touch), and only surfaces
        // have an exact estimator: a volume cluster near the other end is
        // always opened.
        let rho = r.rho.max(0.05);
        let volume_end = s.is_volume() || r.is_volume();
        if l.unreliable || volume_end && (s.centre - r.centre).length() < CLOSE * (s.radius + r.radius) {
            // Bounded by what could pass at all: no more than S sends, no
            // more than R can take (F ≤ 1). Zero while S is dark, so dark
            // clusters stay closed until light reaches them.
            let close = r.area.min(s.area) * s.radiosity.max_element() * rho * curvature_weight(r);
            return close.max(self.wide_error(l));
        }
        // Where rays disagreed or all hit something, the light that could get
        // through bounds the error: a shadow boundary is refined, and a link
        // whose few samples were all blocked is not trusted at face value.
        let m1 = if l.state == VisibilityState::Full {
            l.strength
        } else {
            l.potential
        };
        // The source's brightest part, not its mean: a cluster lit on one
        // side and dark on the other sends its mean from whichever faces the
        // receiver sees. Sponza's outer walls (one closed surface, sunlit
        // outside) lit the enclosed spaces behind them that way, through
        // links whose receivers saw only the dark inner faces: the points
        // the reference finds unlit got 12.6% of the scene's mean, and
        // Sponza's error over all points went from 9.7% to 6.8% with this
        // (20% more links; the engine, the room and the Cornell box within
        // their noise).
        let sampled = r.area * r.live * m1 * s.b_max.max_element() * rho * curvature_weight(r);
        // Where the source's parts differ, the mean it carries is wrong over
        // the receiver, and those errors do not cancel: a gap's faces bright
        // at its mouth and dark inside hand their mouth's light to the
        // inside, which then sends it back, so the bound is held tighter by
        // the spread below the source (`variation_refinement`).
        let spread = (s.b_max - s.b_min).max(DVec3::ZERO).max_element();
        let varied = r.area * r.live * m1 * spread * rho * curvature_weight(r) * self.settings.variation_refinement;
        sampled.max(varied).max(self.wide_error(l)).max(self.blind_error(l))
    }

    /// The error of a link with an end sampled too sparsely for the light
    /// between them ([`Solver::undersampled`]; zero for others): bounded by
    /// what could pass, no more than S sends and no more than R takes at the
    /// largest form factor a point of R can have to S, held to ε /
    /// [`WIDE_REFINEMENT`].
    fn wide_error(&self, l: &Link) -> f64 {
        if l.wide == 0 {
            return 0.0;
        }
        let s = &self.elements[l.src as usize];
        let h = (self.distance_below(l.rcv, l.src) - s.radius).max(0.0);
        self.reach_bound(l, h) * curvature_weight(&self.elements[l.rcv as usize]) * WIDE_REFINEMENT
    }

    /// What link `l` could carry at most with its ends `h` apart: no more
    /// than its source sends, no more than its receiver takes at the
    /// largest form factor a point of it can have to the source, `A_S / (π h²)`
    /// (at most 1), times the receiver's reflectance (at least 0.05).
    fn reach_bound(&self, l: &Link, h: f64) -> f64 {
        let (r, s) = (&self.elements[l.rcv as usize], &self.elements[l.src as usize]);
        let f_max = (s.area / (std::f64::consts::PI * h * h)).min(1.0);
        let rho = r.rho.max(0.05);
        s.area.min(r.area * r.live * f_max) * s.b_max.max_element() * rho
    }

    /// The error of a link none of whose sample pairs could exchange light
    /// (each had a face turned away from the other) while an end is not
    /// planar: zero by its samples, yet a curved cluster's faces that face
    /// the other end may be a small part of its area that no sample landed
    /// on, and such a link, kept, carries nothing for good. Bounded by
    /// geometry instead: no more than the source sends, no more than the
    /// receiver takes at the largest form factor the gap between their
    /// bounding spheres allows. Under the sky the 2CylinderEngine's links
    /// of this kind got nothing where rays from their sources found 3.3% of
    /// the light the sampled leaves send (docs/vector-radiosity.md, *Energy
    /// audit*); bounded, the engine measured 10.5% / −3.0% → 10.3% / −2.6%
    /// against the independent reference with 9% more links, Sponza and
    /// the furnished room the same (+1% links), the Cornell box within
    /// 1.3e-7 of its mean. (Weighted by the receiver's curvature as other
    /// links are: 10.5% / −1.8% before the sky change, at 2.3 times the links and
    /// the solve time.)
    fn blind_error(&self, l: &Link) -> f64 {
        if l.potential > 0.0 || self.is_planar(l.src) && self.is_planar(l.rcv) {
            return 0.0;
        }
        let (r, s) = (&self.elements[l.rcv as usize], &self.elements[l.src as usize]);
        self.reach_bound(l, ((r.centre - s.centre).length() - r.radius - s.radius).max(0.0))
    }

    /// Error of keeping a curved cluster's link to itself: the power its
    /// "folded" area `A − |S|` could exchange, weighted by the cluster's
    /// curvature as a link into a folded receiver is ([`curvature_weight`]).
    /// A kept self-link hands its light to every face of the cluster alike
    /// (one irradiance vector per channel, each face taking its own
    /// projection), so light the concave part sends itself lands on convex
    /// and open parts too, and the power it hands out is not bounded by the
    /// fold's: on the 2CylinderEngine one self-link, 2,243 square units and
    /// |S|/A 0.6, handed out 3.6 times its fold's bound, and fully open
    /// points under it showed up to 63% more than ρπL. With the weight,
    /// self-links are opened until their clusters are nearly flat; the
    /// engine's mean abs. error against the independent reference went from
    /// 14.3% to 12.3% (median point 8.5% to 4.3%), Sponza's from 6.7% to
    /// 6.2%, the Cornell boxes and the furnished room unchanged, with 7%
    /// fewer links on the engine. (Bounding instead by the power the link
    /// hands out, from its own estimate, measured the same at the cost of
    /// estimating every self-link before deciding.)
    pub(super) fn self_error(&self, e: u32) -> f64 {
        let el = &self.elements[e as usize];
        let rho = el.rho.max(0.05);
        (el.area - el.sum_normal.length()).max(0.0) * el.radiosity.max_element() * rho * curvature_weight(el)
    }

    pub(super) fn refine(&mut self, eps: f64, vis: &impl Visibility) -> f64 {
        let mut frontier: Vec<Link> = std::mem::take(&mut self.links);
        let mut kept = Vec::with_capacity(frontier.len());
        let mut max_unrefined = 0.0f64;
        // Breadth-first rounds: every decision (and element creation) is
        // sequential and in a fixed order; the transfers of the new links
        // are estimated in parallel.
        while !frontier.is_empty() {
            let mut pending: Vec<(u32, u32, bool)> = Vec::new();
            let mut next_self: Vec<Link> = Vec::new();
            let n_front = frontier.len();
            for (i, l) in frontier.drain(..).enumerate() {
                // Links that exist or will: the budget counts them all.
                let later = n_front - i - 1;
                if l.is_self {
                    // A volume cluster's self-link always opens (into
                    // links between its children, which then carry an
                    // estimate however small): kept, it would drop that light.
                    if !self.elements[l.src as usize].is_volume() && self.self_error(l.src) <= eps {
                        kept.push(l);
                        continue;
                    }
                    let links = kept.len() + pending.len() + next_self.len() + self.light_links.len() + later;
                    if links + 4 > self.settings.max_links || self.over_memory(links + 4) {
                        self.stats.budget_hit = true;
                        max_unrefined = max_unrefined.max(self.self_error(l.src));
                        kept.push(l);
                        continue;
                    }
                    // A face cannot see itself; a curved cluster's self-link
                    // becomes links between its children and their own self-links.
                    if let Some([a, b]) = self.ensure_children(l.src) {
                        for (s, r) in [(a, b), (b, a)] {
                            if self.may_exchange(s, r) {
                                pending.push((s, r, false));
                            }
                        }
                        for c in [a, b] {
                            if self.is_curved(c) {
                                next_self.push(Link::self_link(c));
                            }
                        }
                    }
                    continue;
                }
                let err = self.link_error(&l);
                let links = kept.len() + pending.len() + next_self.len() + self.light_links.len() + later + 1;
                let over_budget = links >= self.settings.max_links || self.over_memory(links);
                if err <= eps || over_budget {
                    if over_budget && err > eps {
                        self.stats.budget_hit = true;
                        max_unrefined = max_unrefined.max(err);
                    }
                    kept.push(l);
                    continue;
                }
                // Split the end with the larger projected area along the link.
                let (s, r) = (&self.elements[l.src as usize], &self.elements[l.rcv as usize]);
                let dir = (r.centre - s.centre).normalize_or_zero();
                let proj_s = self.projected_area(l.src, dir).abs().max(s.area * 1e-3);
                let proj_r = self.projected_area(l.rcv, -dir).abs().max(r.area * 1e-3);
                // A volume cluster opposite a surface is opened first.
                // An unreliable link (close, source too big to integrate
                // exactly) splits its source first, towards sources it can.
                // A folded receiver splits first: its single irradiance vector
                // is what is in error there, and splitting the source would
                // only spread that error over many links each under ε (a
                // table leg took half its light through 6,000 links to its
                // unsplit root).
                let folded_receiver = !r.is_volume() && curvature_weight(r) > 2.0;
                let first_is_src = match (s.is_volume(), r.is_volume()) {
                    (true, false) => true,
                    (false, true) => false,
                    _ if l.unreliable => true,
                    // The end sampled too sparsely splits first.
                    _ if l.wide & 1 != 0 => false,
                    _ if l.wide & 2 != 0 => true,
                    _ if folded_receiver => false,
                    _ => proj_s >= proj_r,
                };
                let end_of = |is_src: bool| if is_src { l.src } else { l.rcv };
                let partial = l.state == VisibilityState::Partial;
                let (kids, splitting_src) = match self.children_for(end_of(first_is_src), partial) {
                    Some(k) => (Some(k), first_is_src),
                    None => (self.children_for(end_of(!first_is_src), partial), !first_is_src),
                };
                match kids {
                    None => {
                        // Neither end can be split (or, below the input
                        // triangles, a split would not pay): the link stays.
                        if self.refinable(l.src) || self.refinable(l.rcv) {
                            max_unrefined = max_unrefined.max(err);
                        }
                        kept.push(l);
                    }
                    Some(k) => {
                        // Every sample ray got through: that is only a
                        // sample. Its children skip rays only when the
                        // shaft, capped by the element planes, provably holds
                        // no other geometry (tested here, lazily: only links
                        // that are refined need the proof).
                        let maybe_clear = matches!(l.state, VisibilityState::Full | VisibilityState::Unknown);
                        let skip = l.proven || (maybe_clear && self.shaft_clear(l.src, l.rcv));
                        if skip {
                            self.stats.shafts_proven += 1;
                        }
                        for c in k {
                            let (ns, nr) = if splitting_src { (c, l.rcv) } else { (l.src, c) };
                            if self.may_exchange(ns, nr) {
                                pending.push((ns, nr, skip));
                            }
                        }
                    }
                }
            }
            frontier = self.new_links(&pending, true, vis);
            frontier.extend(next_self);
        }
        // Rays only for the links that stay (most new links are refined at
        // once, and their rays would be wasted).
        // A curved cluster's self-link that stays carries the light its faces
        // exchange: its error bound (A − |S|) B ρ is what a concave cluster
        // sends itself, so dropping it lost up to ε of the power per kept
        // self-link, always the same way (inside a sphere, 2.4% of the light).
        self.cast_deferred(&mut kept, vis);
        self.links = kept;
        max_unrefined
    }

    /// Casts the rays of the links in `links` estimated without them
    /// ([`Solver::sample_deferred`]), in place.
    pub(super) fn cast_deferred(&mut self, links: &mut [Link], vis: &impl Visibility) {
        let unsampled: Vec<usize> = (0..links.len())
            .filter(|&i| links[i].state == VisibilityState::Unknown)
            .collect();
        let deferred: Vec<Link> = unsampled.iter().map(|&i| links[i]).collect();
        let sampled = self.sample_deferred(&deferred, vis);
        for (i, mut l) in unsampled.into_iter().zip(sampled) {
            l.is_self = links[i].is_self;
            links[i] = l;
        }
    }
}
