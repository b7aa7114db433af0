//! Links: sample points on elements, the exact, boundary or sampled
//! transfer of a new link and its visibility (probed, deferred or cast).
//! The links from lights are in `light_link.rs`.

use super::*;

impl<'a> Solver<'a> {
    /// Samples a point uniformly by (object-space) area over an element's
    /// faces: the world point and the unit world normal of its face.
    /// The cumulative object-space face areas of `mesh` (in `face_order`)
    /// just before and at the end of `node`'s run of faces: its area is the
    /// difference, and a uniform pick between them is an area-uniform face.
    pub(super) fn area_run(&self, mesh: u32, node: NodeRef) -> (f64, f64) {
        let range = self.meshes[mesh as usize].clusters.face_range(node);
        let cdf = &self.cdf[mesh as usize];
        let lo = if range.start == 0 {
            0.0
        } else {
            cdf[range.start as usize - 1]
        };
        (lo, cdf[range.end as usize - 1])
    }

    pub(super) fn sample_point(&self, e: u32, s: f64, t: f64) -> (DVec3, DVec3) {
        let el = &self.elements[e as usize];
        let (surface, node) = match el.kind {
            Kind::Face { surface, node } => (surface, node),
            Kind::Patch { surface, patch } => {
                let surf = &self.surfaces[surface as usize];
                let sp = self.patches[surface as usize]
                    .as_ref()
                    .expect("a patch element's surface has patches");
                let n = sp.mesh.normal(sp.mesh.patches()[patch as usize].triangle);
                return (
                    surf.world_from_object.transform_point3(sp.mesh.sample(patch, s, t)),
                    (self.cofactors[surface as usize] * n).normalize_or_zero(),
                );
            }
            Kind::Volume(v) => {
                // Pick a surface by area, then a point on it.
                let (lo_i, hi_i) = self.vol_range[v as usize];
                let at = |i: u32| if i == 0 { 0.0 } else { self.vol_cdf[i as usize - 1] };
                let (lo, hi) = (at(lo_i), at(hi_i));
                let target = lo + s * (hi - lo);
                let slice = &self.vol_cdf[lo_i as usize..hi_i as usize];
                let k = lo_i + slice.partition_point(|&c| c < target).min(slice.len() - 1) as u32;
                let within =
                    ((target - at(k)) / (self.vol_cdf[k as usize] - at(k)).max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
                let surface = self.vol_order[k as usize];
                return self.sample_point(self.roots[surface as usize], within, t);
            }
        };
        let surf = &self.surfaces[surface as usize];
        let mesh = &self.meshes[surf.mesh as usize];
        let range = mesh.clusters.face_range(node);
        let cdf = &self.cdf[surf.mesh as usize];
        let (lo, hi) = self.area_run(surf.mesh, node);
        let target = lo + s * (hi - lo);
        let slice = &cdf[range.start as usize..range.end as usize];
        let k = slice.partition_point(|&c| c < target).min(slice.len() - 1);
        let prev = if range.start as usize + k == 0 {
            0.0
        } else {
            cdf[range.start as usize + k - 1]
        };
        let within = ((target - prev) / (cdf[range.start as usize + k] - prev).max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
        let f = mesh.clusters.face_order[range.start as usize + k];
        let [a, b, c] = mesh.triangles[f as usize].map(|v| mesh.positions[v as usize].as_dvec3());
        let p = crate::sampling::triangle_point([a, b, c], within, t);
        let n = self.cofactors[surface as usize] * (b - a).cross(c - a);
        (surf.world_from_object.transform_point3(p), n.normalize_or_zero())
    }

    /// Up to this many source faces, a close link's transfer is computed
    /// exactly in the source (point pairs are unreliable for touching elements).
    pub(super) const EXACT_SOURCE_FACES: usize = 32;
    /// Sources with at most this many faces are always integrated exactly.
    pub(super) const ALWAYS_EXACT_FACES: usize = 2;

    pub(super) fn source_faces(&self, e: u32) -> Option<Vec<Polygon>> {
        let el = &self.elements[e as usize];
        if let Kind::Patch { surface, patch } = el.kind {
            return Some(Polygon::new(self.patch_corners(surface, patch)).into_iter().collect());
        }
        let (surface, node) = el.face()?;
        let surf = &self.surfaces[surface as usize];
        let mesh = &self.meshes[surf.mesh as usize];
        let faces = mesh.clusters.faces(node);
        if faces.len() > Self::EXACT_SOURCE_FACES {
            return None;
        }
        Some(faces.iter().filter_map(|&f| self.face_polygon(surface, f)).collect())
    }

    /// [`Solver::source_faces`] for [`crate::transfer::exact_transfer`]:
    /// a face cluster's triangles prepared, without a [`Polygon`] each.
    pub(super) fn exact_source(&self, e: u32) -> Option<ExactSource> {
        let el = &self.elements[e as usize];
        if let Kind::Patch { .. } = el.kind {
            return self.source_faces(e).map(ExactSource::Polygons);
        }
        let (surface, node) = el.face()?;
        let surf = &self.surfaces[surface as usize];
        let faces = self.meshes[surf.mesh as usize].clusters.faces(node);
        if faces.len() > Self::EXACT_SOURCE_FACES {
            return None;
        }
        Some(ExactSource::Triangles(
            faces
                .iter()
                .filter_map(|&f| crate::transfer::SourceTriangle::new(self.face_triangle(surface, f)))
                .collect(),
        ))
    }

    /// Input triangle `f` of surface `surface`, world space (`None` if degenerate).
    pub(super) fn face_polygon(&self, surface: u32, f: u32) -> Option<Polygon> {
        Polygon::new(self.face_triangle(surface, f).to_vec())
    }

    /// The corners of input triangle `f` of surface `surface`, world space.
    pub(super) fn face_triangle(&self, surface: u32, f: u32) -> [DVec3; 3] {
        let surf = &self.surfaces[surface as usize];
        let mesh = &self.meshes[surf.mesh as usize];
        mesh.triangles[f as usize].map(|v| {
            surf.world_from_object
                .transform_point3(mesh.positions[v as usize].as_dvec3())
        })
    }

    /// The boundary of planar face-cluster element `e` in world space, its
    /// edges counter-clockwise seen from the front (faces' edges that no
    /// neighbour inside `e` shares in the opposite direction), in a fixed
    /// order; `None` for other elements or past [`Self::BOUNDARY_EDGES`].
    pub(super) fn source_boundary(&self, e: u32) -> Option<std::sync::Arc<Vec<[DVec3; 2]>>> {
        if !self.is_planar(e) {
            return None;
        }
        let (surface, node) = self.elements[e as usize].face()?;
        if let Some(b) = self.boundaries.lock().ok()?.get(&e) {
            return (!b.is_empty()).then(|| b.clone());
        }
        let surf = &self.surfaces[surface as usize];
        let mesh = &self.meshes[surf.mesh as usize];
        // Each undirected edge with its net direction (+1: low to high index).
        let mut edges: Vec<((u32, u32), i32)> = Vec::with_capacity(3 * mesh.clusters.faces(node).len());
        for &f in mesh.clusters.faces(node) {
            let t = mesh.triangles[f as usize];
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                edges.push(if a < b { ((a, b), 1) } else { ((b, a), -1) });
            }
        }
        edges.sort_unstable();
        // Transformed points keep the faces' winding about the world normal
        // (the cofactor maps (b − a) × (c − a) exactly), mirrors included.
        let xf = surf.world_from_object;
        let at = |v: u32| xf.transform_point3(mesh.positions[v as usize].as_dvec3());
        let mut out = Vec::new();
        let mut i = 0;
        while i < edges.len() {
            let key = edges[i].0;
            let mut net = 0;
            while i < edges.len() && edges[i].0 == key {
                net += edges[i].1;
                i += 1;
            }
            let (a, b) = if net > 0 { (key.0, key.1) } else { (key.1, key.0) };
            for _ in 0..net.unsigned_abs() {
                out.push([at(a), at(b)]);
            }
        }
        let keep = out.len() <= Self::BOUNDARY_EDGES;
        let b = std::sync::Arc::new(if keep { out } else { Vec::new() });
        if let Ok(mut cache) = self.boundaries.lock() {
            cache.insert(e, b.clone());
        }
        (keep && !b.is_empty()).then_some(b)
    }

    /// A lower bound on the distance from `other`'s centre to element `end`:
    /// its bounding sphere's, and for a planar element its plane's.
    pub(super) fn distance_below(&self, end: u32, other: u32) -> f64 {
        let (x, o) = (&self.elements[end as usize], &self.elements[other as usize]);
        let d = o.centre - x.centre;
        let mut h = (d.length() - x.radius).max(0.0);
        if !x.is_volume() && self.is_planar(end) {
            h = h.max(x.sum_normal.normalize_or_zero().dot(d).abs());
        }
        h
    }

    /// True when the samples on `end` are too far apart to resolve the
    /// light `other` sends it (or takes from it): the kernel between them
    /// varies over about `w = h + r_other` (h the distance from `other` to
    /// `end`, [`Solver::distance_below`]), and the n samples on `end` are
    /// `√(A / n)` apart. Where the spacing exceeds w, the peak under a small
    /// element close to a large one falls between the samples in most
    /// links: the estimate is then mostly far too low and sometimes far too
    /// high, and since the high ones are refined and the low ones kept, the
    /// light is lost on balance. The furnished room (`room:200000`) lost 2%
    /// of its reflected light that way, from the chair seats' undersides to
    /// the whole floor sampled at 16 points. Only planar ends are judged
    /// (their plane bounds the distance); volume clusters are opened by their
    /// closeness, and curved clusters' bounding spheres put every small
    /// element nearby at distance zero: judged by their spheres or boxes,
    /// Sponza took 2.4× or 1.5× the links for no measured change in its
    /// error.
    pub(super) fn undersampled(&self, end: u32, other: u32) -> bool {
        let x = &self.elements[end as usize];
        if !self.is_planar(end) {
            return false;
        }
        let w = self.distance_below(end, other) + self.elements[other as usize].radius;
        x.area * x.live > self.settings.samples.max(1) as f64 * w * w
    }

    /// Estimates a link. `proven`: full visibility is known (no rays).
    /// `defer`: no rays yet either, but the visibility is unknown: the link
    /// gets its unoccluded transfer and state `Unknown`, enough to decide
    /// whether to refine it (the error does not depend on the rays, see
    /// [`Solver::link_error`]); only links that are kept are then sampled.
    /// `rows`: the receiver's and source's first samples, where computed
    /// already.
    pub(super) fn new_link(
        &self,
        src: u32,
        rcv: u32,
        proven: bool,
        defer: bool,
        vis: &impl Visibility,
        rows: SampleRows<'_>,
    ) -> (Link, u64) {
        let skip_visibility = proven || defer;
        let (s_el, r_el) = (&self.elements[src as usize], &self.elements[rcv as usize]);
        let close = (s_el.centre - r_el.centre).length() < 2.0 * (s_el.radius + r_el.radius);
        // Small sources are always integrated exactly (cheap, and it removes
        // the sampling noise that 1/(1 − ρ) amplifies in bright scenes);
        // larger ones only when close, where point pairs are unreliable.
        let small = mesh_faces(self, src) <= Self::ALWAYS_EXACT_FACES;
        let exact = if close || small { self.exact_source(src) } else { None };
        let s = ElementSampler::source(self, src, rows);
        let r = ElementSampler::receiver(self, rcv, rows);
        // A close source too big to integrate face by face: exact by its
        // boundary when it is planar. Point pairs there were biased low
        // (their regularisation dominates near a shared edge): the
        // furnished room at 200k triangles lost 10.8% of its light.
        let by_boundary = match (&exact, close) {
            (None, true) => self.source_boundary(src).and_then(|edges| {
                let normal = s_el.sum_normal.normalize_or_zero();
                crate::transfer::boundary_transfer(&edges, normal, &s, &r, self.settings.samples, vis, skip_visibility)
            }),
            _ => None,
        };
        let unreliable = close && exact.is_none() && by_boundary.is_none();
        // A folded cluster's light onto itself: near each receiver sample
        // the cluster's own faces, integrated exactly, far parts as discs.
        let by_field = if unreliable && src == rcv {
            self.self_field_transfer(src, &r, vis, skip_visibility)
        } else {
            None
        };
        let unreliable = unreliable && by_field.is_none();
        let point_pairs = exact.is_none() && by_boundary.is_none() && by_field.is_none();
        let wide = u8::from(self.undersampled(rcv, src)) | (u8::from(point_pairs && self.undersampled(src, rcv)) << 1);
        let t = match (exact, by_boundary.or(by_field)) {
            (Some(ExactSource::Polygons(polys)), _) => {
                crate::transfer::exact_transfer(&polys, &r, self.settings.samples, vis, skip_visibility)
            }
            (Some(ExactSource::Triangles(tris)), _) => {
                crate::transfer::exact_transfer(&tris, &r, self.settings.samples, vis, skip_visibility)
            }
            (None, Some(t)) => t,
            (None, None) => estimate_transfer(&s, &r, self.settings.samples, vis, skip_visibility),
        };
        let l1 = |v: DVec3| v.x.abs() + v.y.abs() + v.z.abs();
        // Where one irradiance vector stands poorly for the light the
        // receiver's faces take (a curved receiver half in shade, a plane
        // under a near source's peak), the link's error is more than its
        // strength says.
        let misfit_scale = 1.0 + self.settings.misfit_weight * t.misfit;
        let link = Link {
            src,
            rcv,
            m: t.m,
            strength: l1(t.m).max(t.form_factor).max(t.spread) * misfit_scale,
            potential: l1(t.unoccluded).max(t.potential).max(t.spread_potential) * misfit_scale,
            state: if proven || !defer {
                t.state
            } else {
                VisibilityState::Unknown
            },
            proven,
            is_self: false,
            unreliable,
            wide,
            grad: t.gradient,
            plan: t.plan,
        };
        (link, t.rays as u64)
    }

    /// The transfer of face cluster `e` onto itself by its cluster tree
    /// ([`Solver::cluster_field`]); `None` for other elements.
    fn self_field_transfer(
        &self,
        e: u32,
        r: &ElementSampler,
        vis: &impl Visibility,
        skip_visibility: bool,
    ) -> Option<crate::transfer::Transfer> {
        let (surface, node) = self.elements[e as usize].face()?;
        Some(crate::transfer::field_transfer(
            r,
            self.settings.samples,
            vis,
            skip_visibility,
            |y, ny, h, h5| {
                let mut pieces: Vec<(f64, super::final_gather::FieldPiece)> = Vec::new();
                let mut phi = DVec3::ZERO;
                self.cluster_field(surface, node, y, ny, &mut |v, piece| {
                    let share = ny.dot(v);
                    if share > 0.0 {
                        pieces.push((share, piece));
                    }
                    phi += v;
                });
                if pieces.is_empty() {
                    return (phi, None);
                }
                let chosen = pieces[crate::transfer::pick_by_share(pieces.iter().map(|p| p.0), h[0])].1;
                let target = match chosen {
                    super::final_gather::FieldPiece::Face(f) => self
                        .face_polygon(surface, f)
                        .map(|p| crate::transfer::front_point(y, ny, h[1], h5, |s, t| p.sample(s, t))),
                    super::final_gather::FieldPiece::Disc(c, node) => {
                        Some(self.disc_target(surface, node, y, [h[2], h[1], h5]).unwrap_or(c))
                    }
                };
                // Its pieces depend on the sample: no plan.
                (phi, target.map(|t| (t, usize::MAX)))
            },
        ))
    }

    /// Estimates many links (or light links) in parallel with `estimate`,
    /// which returns each link and the rays it cast; the result is in input
    /// order, so it does not depend on the thread count.
    /// Estimates every link of `pending` (source, receiver, proven) with
    /// `estimate`, in parallel. Receivers that get several of them share
    /// their first samples, computed once; so do sources where `sources`
    /// says the sources are elements (not lights).
    pub(super) fn estimate_all<T: Send>(
        &mut self,
        pending: &[(u32, u32, bool)],
        sources: bool,
        estimate: impl Fn(&Self, usize, u32, u32, bool, SampleRows<'_>) -> (T, u64) + Sync,
    ) -> Vec<T> {
        use rayon::prelude::*;
        let this = &*self;
        let n = self.settings.samples.max(1);
        // Elements named more than once, each once, sorted.
        let repeated = |ids: Vec<u32>| {
            let mut ids = ids;
            ids.sort_unstable();
            let mut shared: Vec<u32> = Vec::new();
            for run in ids.chunk_by(|a, b| a == b) {
                if run.len() > 1 {
                    shared.push(run[0]);
                }
            }
            shared
        };
        // Their first `n` samples, for Halton coordinates `at`.
        let table = |shared: &[u32], at: [usize; 2]| -> Vec<(DVec3, DVec3)> {
            shared
                .par_iter()
                .with_min_len(64)
                .flat_map_iter(|&e| {
                    (0..n).map(move |k| {
                        let h = crate::sampling::halton4(k as u64);
                        this.sample_point(e, h[at[0]], h[at[1]])
                    })
                })
                .collect()
        };
        // Receivers that get several new links here (an element just split
        // gets all its parent's): their receiver samples once, not per link.
        let rcvs = repeated(pending.iter().map(|p| p.1).collect());
        let rcv_table = table(&rcvs, [2, 3]);
        // Sources that send several (to the children of a split receiver).
        let srcs = if sources {
            repeated(pending.iter().map(|p| p.0).collect())
        } else {
            Vec::new()
        };
        let src_table = table(&srcs, [0, 1]);
        fn row<'t>(shared: &[u32], t: &'t [(DVec3, DVec3)], e: u32, n: usize) -> Option<&'t [(DVec3, DVec3)]> {
            shared.binary_search(&e).ok().map(|i| &t[i * n..(i + 1) * n])
        }
        let made: Vec<(T, u64)> = pending
            .par_iter()
            .enumerate()
            .with_min_len(64)
            .map(|(i, &(a, b, proven))| {
                let rows = SampleRows {
                    receiver: row(&rcvs, &rcv_table, b, n),
                    source: row(&srcs, &src_table, a, n),
                };
                estimate(this, i, a, b, proven, rows)
            })
            .collect();
        self.stats.rays += made.iter().map(|m| m.1).sum::<u64>();
        made.into_iter().map(|m| m.0).collect()
    }

    /// Whether point `y` (unit normal `n`) is covered: each of
    /// [`PROBE_RAYS`] cosine-distributed rays (those of receiver sample `k`)
    /// meets the back of a surface first. Also the rays cast (it stops at
    /// the first open one).
    pub(super) fn covered(&self, vis: &impl Visibility, y: DVec3, n: DVec3, k: u64) -> (bool, u64) {
        let u = n.any_orthonormal_vector();
        let v = n.cross(u);
        let mut rays = 0;
        let covered = (0..PROBE_RAYS).all(|j| {
            let i = k * PROBE_RAYS + j + 1;
            let (a, b) = (
                crate::sampling::radical_inverse(i, 11),
                crate::sampling::radical_inverse(i, 13),
            );
            let r = a.sqrt();
            let phi = std::f64::consts::TAU * b;
            let dir = (u * (r * phi.cos()) + v * (r * phi.sin()) + n * (1.0 - a).max(0.0).sqrt()).normalize();
            rays += 1;
            vis.first_hit_is_back(y, dir, self.far) == Some(true)
        });
        (covered, rays)
    }

    /// Probes the cover of every element made since the last call, in
    /// parallel: each of its first receiver samples is covered when all of
    /// [`PROBE_RAYS`] cosine-distributed rays from it meet the back of a
    /// surface first (it lies inside a closed object: under a box standing
    /// on the floor, behind a lamp set flush on a wall). Transfers then skip
    /// covered samples, and the element's light and area are those of its
    /// open part: otherwise light pushed into covered parts is reflected by
    /// them, yet no link can carry it out (3% of the Cornell box's light).
    pub(super) fn probe_pending(&mut self, vis: &impl Visibility) {
        use rayon::prelude::*;
        if self.unprobed.is_empty() {
            return;
        }
        let pending = std::mem::take(&mut self.unprobed);
        let n = self.settings.samples.clamp(1, PROBED_SAMPLES);
        let this = &*self;
        let probed: Vec<(u64, f64, u64)> = pending
            .par_iter()
            .with_min_len(16)
            .map(|&e| {
                let mut dead = 0u64;
                let mut rays = 0u64;
                for k in 0..n {
                    let h = crate::sampling::halton4(k as u64);
                    let (y, ny) = this.sample_point(e, h[2], h[3]);
                    if ny == DVec3::ZERO {
                        continue;
                    }
                    let (covered, cast) = this.covered(vis, y, ny, k as u64);
                    rays += cast;
                    if covered {
                        dead |= 1 << k;
                    }
                }
                let live = 1.0 - dead.count_ones() as f64 / n as f64;
                (dead, live, rays)
            })
            .collect();
        for (&e, (dead, live, rays)) in pending.iter().zip(probed) {
            let el = &mut self.elements[e as usize];
            el.dead = dead;
            el.live = live;
            self.stats.rays += rays;
        }
    }

    pub(super) fn new_links(&mut self, pending: &[(u32, u32, bool)], defer: bool, vis: &impl Visibility) -> Vec<Link> {
        self.probe_pending(vis);
        self.estimate_all(pending, true, |s, _, src, rcv, proven, rows| {
            s.new_link(src, rcv, proven, defer, vis, rows)
        })
    }

    /// The links `deferred` (estimated without rays) with their rays cast
    /// from their [`crate::transfer::RayPlan`] ([`Solver::replay_rays`]):
    /// all open or all blocked, the link follows from the deferred one;
    /// partly visible (or unplanned), it is estimated again with rays.
    pub(super) fn sample_deferred(&mut self, deferred: &[Link], vis: &impl Visibility) -> Vec<Link> {
        self.probe_pending(vis);
        let pending: Vec<(u32, u32, bool)> = deferred.iter().map(|l| (l.src, l.rcv, false)).collect();
        self.estimate_all(&pending, true, |s, i, src, rcv, _, rows| {
            let l = &deferred[i];
            let mut known = KnownRays::new(vis);
            match s.replay_rays(l, &mut known, rows) {
                Some(l) => (l, known.cast),
                None => {
                    // Its rays again, answered from those just cast.
                    let (l, _) = s.new_link(src, rcv, false, false, &known, rows);
                    (l, known.cast + known.more.load(std::sync::atomic::Ordering::Relaxed))
                }
            }
        })
    }

    /// Casts the rays of deferred link `l`'s plan, in sample order, until
    /// one disagrees with the first (each kept in `known`): `l` as sampled
    /// when all agree. Rays all open leave the transfer as it is (`Full`); rays
    /// all blocked leave only its unoccluded measures (`Hidden`: nothing
    /// seen, no strength, no gradient); a plan without rays is `Hidden` as
    /// [`crate::transfer`]'s estimators call it. `None` for partial
    /// visibility (or no plan), which needs the transfer again.
    fn replay_rays<V: Visibility>(&self, l: &Link, known: &mut KnownRays<'_, V>, rows: SampleRows<'_>) -> Option<Link> {
        use crate::transfer::{AreaSampler, RaySource};
        let plan = l.plan.rays()?;
        let r = ElementSampler::receiver(self, l.rcv, rows);
        let s = ElementSampler::source(self, l.src, rows);
        let pieces = match l.plan.source {
            RaySource::Piece => self.exact_source(l.src)?,
            _ => ExactSource::Triangles(Vec::new()),
        };
        let mut first = None;
        for (k, piece) in plan {
            let h = crate::sampling::halton4(k as u64);
            let (y, ny) = r.receiver_sample(k);
            let from = match l.plan.source {
                RaySource::SourceSample => s.source_sample(k).0,
                RaySource::Piece => {
                    // As `exact_transfer` aims it.
                    let (a, b) = (h[1], crate::transfer::piece_number(k));
                    let first = pieces.point(piece, a, b)?;
                    crate::transfer::front_point(y, ny, a, b, |a, b| pieces.point(piece, a, b).unwrap_or(first))
                }
                RaySource::Unplanned => return None,
            };
            let open = known.cast_once(from, y);
            if *first.get_or_insert(open) != open {
                return None;
            }
        }
        let link = match first {
            Some(true) => Link {
                state: VisibilityState::Full,
                ..*l
            },
            // What `Samples::finish` gives with no sample seen: the fit of
            // zeros is zero, and so are the form factor, the spread and the
            // gradient (scaled by the seen share).
            Some(false) => Link {
                state: VisibilityState::Hidden,
                m: DVec3::ZERO,
                strength: 0.0,
                grad: l.grad * 0.0,
                ..*l
            },
            None => Link {
                state: VisibilityState::Hidden,
                ..*l
            },
        };
        Some(link)
    }
}

/// A source integrated exactly, piece by piece: a patch's polygon, or a
/// small face cluster's triangles.
pub(super) enum ExactSource {
    Polygons(Vec<Polygon>),
    Triangles(Vec<crate::transfer::SourceTriangle>),
}

impl ExactSource {
    /// The point for `(s, t)` on piece `i`.
    fn point(&self, i: usize, s: f64, t: f64) -> Option<DVec3> {
        use crate::transfer::SourcePiece;
        match self {
            ExactSource::Polygons(p) => p.get(i).map(|p| p.point(s, t)),
            ExactSource::Triangles(p) => p.get(i).map(|p| p.point(s, t)),
        }
    }
}

/// Visibility that remembers the rays a deferred link's plan cast
/// ([`Solver::replay_rays`]), so that estimating the link again asks the
/// ray caster only for the others. A segment is answered from memory only
/// when it is the same segment, bit for bit, so the answers are the ray
/// caster's own.
struct KnownRays<'v, V> {
    inner: &'v V,
    segments: [[DVec3; 2]; crate::transfer::PLANNED_SAMPLES],
    open: [bool; crate::transfer::PLANNED_SAMPLES],
    len: usize,
    /// Rays cast by the replay, and later ones asked of the ray caster.
    cast: u64,
    more: std::sync::atomic::AtomicU64,
}

impl<'v, V: Visibility> KnownRays<'v, V> {
    fn new(inner: &'v V) -> Self {
        KnownRays {
            inner,
            segments: [[DVec3::ZERO; 2]; crate::transfer::PLANNED_SAMPLES],
            open: [false; crate::transfer::PLANNED_SAMPLES],
            len: 0,
            cast: 0,
            more: std::sync::atomic::AtomicU64::new(0),
        }
    }

    /// Casts the segment from `a` to `b`, and remembers it.
    fn cast_once(&mut self, a: DVec3, b: DVec3) -> bool {
        let open = self.inner.visible(a, b);
        self.cast += 1;
        if self.len < self.segments.len() {
            self.segments[self.len] = [a, b];
            self.open[self.len] = open;
            self.len += 1;
        }
        open
    }
}

impl<V: Visibility> Visibility for KnownRays<'_, V> {
    fn visible(&self, a: DVec3, b: DVec3) -> bool {
        let same = |p: DVec3, q: DVec3| p.to_array().map(f64::to_bits) == q.to_array().map(f64::to_bits);
        match self.segments[..self.len]
            .iter()
            .position(|s| same(s[0], a) && same(s[1], b))
        {
            Some(i) => self.open[i],
            None => {
                self.more.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                self.inner.visible(a, b)
            }
        }
    }
    fn first_hit_is_back(&self, origin: DVec3, dir: DVec3, max: f64) -> Option<bool> {
        self.inner.first_hit_is_back(origin, dir, max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicU64, Ordering};

    /// Open where the segment ends at x ≥ 0; counts what it is asked.
    struct Counting(AtomicU64);

    impl Visibility for Counting {
        fn visible(&self, _a: DVec3, b: DVec3) -> bool {
            self.0.fetch_add(1, Ordering::Relaxed);
            b.x >= 0.0
        }
    }

    /// A screen at x = 0.55 (y in 0.1..0.9, up to z = 0.6): segments through it
    /// are blocked.
    struct Post;

    impl Visibility for Post {
        fn visible(&self, a: DVec3, b: DVec3) -> bool {
            if (a.x - 0.55) * (b.x - 0.55) >= 0.0 {
                return true;
            }
            let t = (a.x - 0.55) / (a.x - b.x);
            let p = a + (b - a) * t;
            !((0.1..0.9).contains(&p.y) && p.z < 0.6)
        }
    }

    /// A floor and a wall on its edge, as `n × n` grids of triangles each.
    fn corner(n: u32) -> (Vec<glam::Vec3>, Vec<[u32; 3]>) {
        let (mut p, mut t) = (Vec::new(), Vec::new());
        for (o, u, v) in [
            (glam::Vec3::ZERO, glam::Vec3::X, glam::Vec3::Y),
            (glam::Vec3::ZERO, glam::Vec3::Y, glam::Vec3::Z),
        ] {
            let base = p.len() as u32;
            for j in 0..=n {
                for i in 0..=n {
                    p.push(o + u * (i as f32 / n as f32) + v * (j as f32 / n as f32));
                }
            }
            let at = |i: u32, j: u32| base + j * (n + 1) + i;
            for j in 0..n {
                for i in 0..n {
                    t.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                    t.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
                }
            }
        }
        (p, t)
    }

    /// What the refinement pass does for every link it keeps: the deferred
    /// estimate's planned rays, replayed, give the link the estimate with
    /// rays gives, bit for bit, where they all agree; where they do not,
    /// the estimate again with the replayed rays remembered is that
    /// estimate too. Checked on every link of a solved floor and wall with
    /// a post between them (links fully, partly and not at all visible).
    #[test]
    fn replayed_rays_give_the_links_estimated_with_rays() {
        let (p, t) = corner(8);
        let fc = facecluster::FaceClusters::build(&p, &t, None, &facecluster::ClusterParams::default()).unwrap();
        let mesh = MeshInput {
            positions: &p,
            triangles: &t,
            clusters: &fc,
        };
        let surfaces: Vec<SurfaceInput> = (0..fc.surfaces.len() as u32)
            .map(|surface| SurfaceInput {
                mesh: 0,
                surface,
                world_from_object: DMat4::IDENTITY,
                reflectance: DVec3::splat(0.5),
                emission: DVec3::ZERO,
            })
            .collect();
        let light = LightInput::Point {
            position: DVec3::new(0.8, 0.5, 0.8),
            intensity: DVec3::ONE,
        };
        let settings = SolverSettings {
            epsilon: 1e-3,
            ..SolverSettings::default()
        };
        let mut solver = Solver::new(vec![mesh], surfaces, vec![light], 1.0, settings, &Post);
        solver.solve(&Post, |_| true);
        let bits = |l: &Link| {
            let mut v: Vec<u64> = [l.m, l.grad]
                .iter()
                .flat_map(|x| x.to_array())
                .map(f64::to_bits)
                .collect();
            v.extend([l.strength.to_bits(), l.potential.to_bits()]);
            (v, l.state, l.wide, l.unreliable)
        };
        let mut seen = [0usize; 3];
        for l in solver.links.iter().filter(|l| !l.is_self) {
            let (deferred, _) = solver.new_link(l.src, l.rcv, false, true, &Post, SampleRows::default());
            let (sampled, _) = solver.new_link(l.src, l.rcv, false, false, &Post, SampleRows::default());
            let mut known = KnownRays::new(&Post);
            match solver.replay_rays(&deferred, &mut known, SampleRows::default()) {
                Some(r) => {
                    assert_eq!(bits(&r), bits(&sampled), "{} -> {}", l.src, l.rcv);
                    seen[usize::from(r.state == VisibilityState::Hidden)] += 1;
                }
                None if deferred.plan.rays().is_some() => {
                    let (again, _) = solver.new_link(l.src, l.rcv, false, false, &known, SampleRows::default());
                    assert_eq!(bits(&again), bits(&sampled), "{} -> {} again", l.src, l.rcv);
                    assert_eq!(sampled.state, VisibilityState::Partial);
                    seen[2] += 1;
                }
                None => {}
            }
        }
        assert!(seen.iter().all(|&c| c >= 5), "full, hidden, partial: {seen:?}");
    }

    /// Remembered segments are answered as cast, without the ray caster;
    /// any other segment, even one off by a bit, is asked of it.
    #[test]
    fn known_rays_answer_only_the_segments_they_cast() {
        let inner = Counting(AtomicU64::new(0));
        let mut known = KnownRays::new(&inner);
        let (a, open, shut) = (DVec3::ZERO, DVec3::new(1.0, 2.0, 3.0), DVec3::new(-1.0, 2.0, 3.0));
        assert!(known.cast_once(a, open));
        assert!(!known.cast_once(a, shut));
        assert_eq!((known.cast, inner.0.load(Ordering::Relaxed)), (2, 2));
        assert!(known.visible(a, open));
        assert!(!known.visible(a, shut));
        assert_eq!(inner.0.load(Ordering::Relaxed), 2, "answered from memory");
        let nudged = DVec3::new(f64::from_bits(1.0f64.to_bits() + 1), 2.0, 3.0);
        assert!(known.visible(a, nudged));
        assert!(!known.visible(open, shut), "the same ends, another segment");
        assert_eq!(inner.0.load(Ordering::Relaxed), 4);
        assert_eq!(known.more.load(Ordering::Relaxed), 2);
    }
}
