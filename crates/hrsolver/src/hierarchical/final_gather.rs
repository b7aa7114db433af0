//! The final gather at given points: each point gathers over its leaf's
//! chain of links, with near sources resolved locally (exact faces,
//! cluster trees) and rays only where a link's own rays disagreed.

use super::*;

impl<'a> Solver<'a> {
    /// Final gather: the radiosity at each point, with the light of every
    /// link that reaches the point's element or any element above it
    /// evaluated afresh at the point itself, with `samples` visibility rays
    /// per link, from the converged radiosities (one more bounce, resolved
    /// at the point instead of per element: shadows and gradients finer
    /// than the elements). Returns the radiosities in input order and the
    /// rays cast. Points whose surface or face is out of range get zero.
    pub fn final_gather(&self, points: &[GatherPoint], samples: usize, vis: &impl Visibility) -> (Vec<DVec3>, u64) {
        self.final_gather_with(points, samples, vis, false)
    }

    /// [`Solver::final_gather`]; with `reuse_visibility`, a link whose rays
    /// all reached its source (or that a shaft proved open) is evaluated at
    /// the point without rays, one whose rays were all blocked adds
    /// nothing, and only partly visible links cast rays: the irradiance
    /// interpolated at the point from the solution's own links, resolved
    /// afresh only where a shadow boundary may pass.
    pub fn final_gather_with(
        &self,
        points: &[GatherPoint],
        samples: usize,
        vis: &impl Visibility,
        reuse_visibility: bool,
    ) -> (Vec<DVec3>, u64) {
        use rayon::prelude::*;
        let samples = samples.max(1);
        let tables = GatherTables::new(self);
        let results: Vec<(DVec3, u64)> = points
            .par_iter()
            .with_min_len(16)
            .map(|p| {
                self.gather_point(p, samples, vis, &tables, reuse_visibility, LOCAL_LEVELS)
                    .map_or((DVec3::ZERO, 0), |g| (g.0, g.3))
            })
            .collect();
        let rays = results.iter().map(|r| r.1).sum();
        (results.into_iter().map(|r| r.0).collect(), rays)
    }

    /// One point's final gather ([`Solver::final_gather_with`]): its
    /// radiosity, the deepest element holding it (a patch where the face
    /// was refined), the position gathered at, and the rays cast. `None`
    /// when its surface or face is out of range.
    pub(super) fn gather_point(
        &self,
        p: &GatherPoint,
        samples: usize,
        vis: &impl Visibility,
        tables: &GatherTables,
        reuse_visibility: bool,
        local: u32,
    ) -> Option<(DVec3, u32, DVec3, u64)> {
        let surf = self.surfaces.get(p.surface as usize)?;
        let n = p.normal.normalize_or_zero();
        let (e, y) = self.point_element(p, tables)?;
        let index = GatherIndex {
            links_in: &tables.links_in,
            link_ids: &tables.link_ids,
            lights_in: &tables.lights_in,
            faces: &tables.faces,
            reuse: reuse_visibility,
        };
        let (irr, rays) = self.gather_chain(e, y, n, samples, vis, &index, local);
        // A fold's link to itself (left out of the chain) as
        // push-pull left its light.
        let h = DVec3::new(n.dot(irr[0]).max(0.0), n.dot(irr[1]).max(0.0), n.dot(irr[2]).max(0.0))
            + super::output::self_light(&self.elements[e as usize], n);
        Some((surf.emission + surf.reflectance * h, e, y, rays))
    }

    /// Where point `p` is gathered: the deepest element holding it, and the
    /// position. A vertex lies on the planes of its neighbours (a floor's
    /// corner on the walls), where their irradiance is 0/0: the gather goes
    /// a thousandth of the way into the face instead, the limit. `None`
    /// when its surface or face is out of range.
    pub(super) fn point_element(&self, p: &GatherPoint, tables: &GatherTables) -> Option<(u32, DVec3)> {
        let surf = self.surfaces.get(p.surface as usize)?;
        let mesh = &self.meshes[surf.mesh as usize];
        let &at = tables.faces.face_pos[surf.mesh as usize].get(p.face as usize)?;
        let centroid = mesh.triangles[p.face as usize]
            .iter()
            .map(|&v| {
                surf.world_from_object
                    .transform_point3(mesh.positions[v as usize].as_dvec3())
            })
            .sum::<DVec3>()
            / 3.0;
        let y = p.position + (centroid - p.position) * 1e-3;
        Some((self.element_at(self.roots[p.surface as usize], p.surface, at, y), y))
    }

    /// The deepest element at or below `start` that holds point `y` of the
    /// face at position `at` in its surface's face order: a patch where
    /// refinement went below the triangle.
    pub(super) fn element_at(&self, start: u32, surface: u32, at: u32, y: DVec3) -> u32 {
        let surf = &self.surfaces[surface as usize];
        let mesh = &self.meshes[surf.mesh as usize];
        let mut e = start;
        while self.elements[e as usize].children[0] != NONE {
            let kids = self.elements[e as usize].children;
            if matches!(self.elements[kids[0] as usize].kind, Kind::Patch { .. }) {
                break;
            }
            e = kids
                .into_iter()
                .find(|&c| {
                    self.elements[c as usize]
                        .face()
                        .is_some_and(|(_, node)| mesh.clusters.face_range(node).contains(&at))
                })
                .unwrap_or(kids[0]);
        }
        if self.elements[e as usize].children[0] == NONE {
            return e;
        }
        let Some(sp) = &self.patches[surface as usize] else {
            return e;
        };
        let from = match self.elements[e as usize].kind {
            Kind::Patch { patch, .. } => patch,
            _ => at - sp.first,
        };
        let leaf = sp
            .mesh
            .locate(from, surf.world_from_object.inverse().transform_point3(y));
        // The deepest patch on the way that has an element.
        let mut q = leaf;
        while q != patchmesh::NONE && sp.element.get(q as usize).is_none_or(|&x| x == NONE) {
            q = sp.mesh.patches()[q as usize].parent;
        }
        if q == patchmesh::NONE {
            e
        } else {
            sp.element[q as usize]
        }
    }

    /// The irradiance vectors (per channel) at point `y` (normal `n`) from
    /// every link and light link into `e` and its ancestors. With `local`,
    /// a source near `y` (closer than twice its radius) of at most
    /// [`Solver::LOCAL_SOURCE_FACES`] faces is not taken at its mean
    /// radiosity: each face is cut into pieces that shrink towards `y`, each weighted by its
    /// exact form factor from `y` and lit by a gather of its own at its
    /// centre (one level: constant sources there). At a contact edge the
    /// strip of the neighbour that `y` mostly sees is darker than the
    /// neighbour's mean, and the mean made such vertices 18–27% too bright
    /// against the Monte Carlo reference; resolved one level deep they are
    /// 3–6% bright, two levels 0–2% at about ten times the cost
    /// (`tests/tests/reference.rs`). One level doubles the final gather's
    /// time on the Cornell box.
    #[allow(clippy::too_many_arguments)]
    fn gather_chain(
        &self,
        mut e: u32,
        y: DVec3,
        n: DVec3,
        samples: usize,
        vis: &impl Visibility,
        index: &GatherIndex,
        local: u32,
    ) -> ([DVec3; 3], u64) {
        let mut irr = [DVec3::ZERO; 3];
        let mut rays = 0u64;
        while e != NONE {
            let (start, list) = index.links_in;
            for &li in &list[start[e as usize] as usize..start[e as usize + 1] as usize] {
                let l = &self.links[index.link_ids[li as usize] as usize];
                let open = index.reuse && (l.proven || l.state == VisibilityState::Full);
                if index.reuse && !open && l.state == VisibilityState::Hidden {
                    continue;
                }
                if local > 0 {
                    let frac = open.then_some(1.0);
                    if let Some((g, r)) = self.local_source(l.src, y, n, samples, vis, index, local - 1, frac) {
                        rays += r;
                        for c in 0..3 {
                            irr[c] += g[c];
                        }
                        continue;
                    }
                }
                let (g, r) = if open {
                    self.source_irradiance(l.src, e, y, n, samples, &Open, index.faces)
                } else {
                    self.source_irradiance(l.src, e, y, n, samples, vis, index.faces)
                };
                rays += r;
                for c in 0..3 {
                    irr[c] += g[c];
                }
            }
            let (start, list) = index.lights_in;
            for &li in &list[start[e as usize] as usize..start[e as usize + 1] as usize] {
                let ll = &self.light_links[li as usize];
                let light = &self.light_nodes[ll.light as usize].input;
                let open = index.reuse && ll.state == VisibilityState::Full;
                if index.reuse && ll.state == VisibilityState::Hidden {
                    continue;
                }
                let mixed = ll.state == VisibilityState::Partial;
                let (g, r) = self.light_irradiance(light, y, n, samples, vis, open, mixed);
                rays += r;
                for c in 0..3 {
                    irr[c] += g[c];
                }
            }
            e = self.elements[e as usize].parent;
        }
        (irr, rays)
    }

    /// A light's irradiance vectors (per channel) at point `y` (normal `n`),
    /// with rays from `y` unless `open`; the sky with `samples` directions
    /// (only it varies between samples), [`SKY_MIXED_FACTOR`] times as many
    /// where its link is partly visible (`mixed`). Returns them and the
    /// rays cast.
    ///
    /// The sky's directions are the first of one Halton sequence with its
    /// radial coordinate moved up by half a stratum. Before 2026-12-25 at
    /// the default 32 directions none lay within 10° of the horizon, and a
    /// point took more only where its own first ones disagreed: a
    /// point deep in a narrow slot, which sees the sky only near the
    /// horizon, had all its first directions meet the walls and read zero.
    /// Such points read about p/4 + (3/4)·p·P(the first disagree) of their
    /// open share p (two parallel plates 1 apart under a uniform sky, 3.5
    /// units in: 0.71 of the exact sky; now 0.99, `tests/sky_slot.rs`).
    /// Now the count follows the sky's link instead (`mixed`: partly
    /// visible). Every point casts the same directions, so the light maps
    /// stay smooth: a rotation per point made the estimate unbiased too,
    /// but gave each lattice point its own error, which showed as blotches
    /// on Sponza's shaded floor.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn light_irradiance(
        &self,
        light: &LightInput,
        y: DVec3,
        n: DVec3,
        samples: usize,
        vis: &impl Visibility,
        open: bool,
        mixed: bool,
    ) -> ([DVec3; 3], u64) {
        let sky = matches!(light, LightInput::Sky { .. });
        let k_end = match (sky, mixed) {
            (false, _) => 1,
            (true, false) => samples.max(1),
            (true, true) => samples.max(1) * SKY_MIXED_FACTOR,
        };
        // Over the first N points the radial coordinate's values sit near
        // the lower ends of strata 1/N wide, leaving the band nearest the
        // horizon empty (at 32: none above 0.969, 79.8°); moved up by half
        // a stratum they stand near the middles (0.984, 82.8°).
        let shift = if sky { 0.5 / k_end as f64 } else { 0.0 };
        let mut sum = [DVec3::ZERO; 3];
        let mut rays = 0u64;
        for k in 0..k_end {
            let mut h = crate::sampling::halton4(k as u64);
            h[0] = (h[0] + shift).min(1.0 - f64::EPSILON);
            if let Some((strength, dir, to)) = self.light_sample(light, y, n, true, h, 0.0) {
                rays += u64::from(!open);
                if open || vis.visible(y, to) {
                    for c in 0..3 {
                        sum[c] += dir * strength[c];
                    }
                }
            }
        }
        (sum.map(|v| v / k_end as f64), rays)
    }

    /// Most faces a near source may have for [`Solver::gather_chain`]'s
    /// local treatment.
    pub(super) const LOCAL_SOURCE_FACES: usize = 8;

    /// A near, small source's irradiance vectors at `y` with its radiosity
    /// resolved locally (see [`Solver::gather_chain`]); `None` when `src`
    /// is not such a source.
    #[allow(clippy::too_many_arguments)]
    fn local_source(
        &self,
        src: u32,
        y: DVec3,
        n: DVec3,
        samples: usize,
        vis: &impl Visibility,
        index: &GatherIndex,
        local: u32,
        known_fraction: Option<f64>,
    ) -> Option<([DVec3; 3], u64)> {
        let s = &self.elements[src as usize];
        if s.is_volume() || (s.centre - y).length() >= 2.0 * s.radius {
            return None;
        }
        let surface = s.surface()?;
        let surf = &self.surfaces[surface as usize];
        // Each face with its position in the face order (a patch's own
        // position is not needed: the descent below it starts at it).
        let polys: Vec<(Polygon, u32)> = match s.kind {
            Kind::Face { node, .. } => {
                let faces = self.meshes[surf.mesh as usize].clusters.faces(node);
                if faces.len() > Self::LOCAL_SOURCE_FACES {
                    return None;
                }
                faces
                    .iter()
                    .filter_map(|&f| Some((self.face_polygon(surface, f)?, index.faces.pos(self, surface, f))))
                    .collect()
            }
            _ => self.source_faces(src)?.into_iter().map(|p| (p, 0)).collect(),
        };
        let (frac, mut rays) = match known_fraction {
            Some(f) => (f, 0),
            None => (self.visible_fraction(src, y, samples, vis), samples as u64),
        };
        let mut out = [DVec3::ZERO; 3];
        if frac == 0.0 {
            return Some((out, rays));
        }
        let inner = (samples / 4).max(1);
        for (poly, at) in &polys {
            for piece in pieces_toward(poly, y) {
                let phi = clipped_irradiance_vector(y, n, &piece);
                if phi == DVec3::ZERO {
                    continue;
                }
                let x = piece.vertices.iter().sum::<DVec3>() / piece.vertices.len() as f64;
                // The piece's light is all that reaches the deepest element
                // holding it: links into the source's descendants as well
                // as into the source and above, and a fold's self-light.
                let leaf = self.element_at(src, surface, *at, x);
                let (irr, r) = self.gather_chain(leaf, x, piece.normal, inner, vis, index, local);
                rays += r;
                let nx = piece.normal;
                let h = DVec3::new(
                    nx.dot(irr[0]).max(0.0),
                    nx.dot(irr[1]).max(0.0),
                    nx.dot(irr[2]).max(0.0),
                ) + super::output::self_light(&self.elements[leaf as usize], nx);
                let b = surf.emission + surf.reflectance * h;
                for c in 0..3 {
                    out[c] += phi * (b[c] * frac);
                }
            }
        }
        Some((out, rays))
    }

    /// The share of `samples` Halton points on `src` that `y` sees (one ray
    /// each), among those on faces turned towards y (the others send y
    /// nothing, and on a folded source their rays would be blocked by the
    /// source itself).
    pub(super) fn visible_fraction(&self, src: u32, y: DVec3, samples: usize, vis: &impl Visibility) -> f64 {
        let (mut seen, mut facing) = (0usize, 0usize);
        for k in 0..samples {
            let h = crate::sampling::halton4(k as u64);
            let (x, nx) = self.sample_point(src, h[0], h[1]);
            if nx.dot(y - x) <= 0.0 {
                continue;
            }
            facing += 1;
            if vis.visible(x, y) {
                seen += 1;
            }
        }
        if facing == 0 {
            1.0
        } else {
            seen as f64 / facing as f64
        }
    }

    /// The irradiance vectors (per channel) at point `y` (normal `n`) from
    /// source `src` of a link into `rcv`, with `samples` rays. A face-cluster
    /// source near `y` (within [`CLUSTER_FAR`] radii) or of at most
    /// [`Solver::ALWAYS_EXACT_FACES`] faces goes piece by piece
    /// ([`Solver::cluster_field`]), each piece with its own radiosity (its
    /// face's, or its node's mean): the faces nearest `y` weigh most, and
    /// the source's mean there once left the light a point gathers 1–5% off
    /// wherever a source's radiosity varies across it (at a ceiling, against
    /// the walls' brighter upper part). Its visibility is that of `samples`
    /// points picked by their pieces' shares of the light. Other sources go
    /// by point samples of their radiosity as the link carries it
    /// ([`Solver::source_radiosity`]).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn source_irradiance(
        &self,
        src: u32,
        rcv: u32,
        y: DVec3,
        n: DVec3,
        samples: usize,
        vis: &impl Visibility,
        faces: &FaceRadiosity,
    ) -> ([DVec3; 3], u64) {
        if let Some(field) = self.source_field(src, y, n, faces) {
            return field.visible(self, y, samples, vis);
        }
        let (m, rays) = self.point_transfer(src, y, n, samples, vis);
        let b = self.source_radiosity(src, rcv);
        ([m * b.x, m * b.y, m * b.z], rays)
    }

    /// Surface source `src`'s irradiance vectors at point `y` (normal `n`)
    /// unoccluded, in closed form, with the pieces its visibility rays aim
    /// at; `None` for sources that are not integrated exactly (volume
    /// clusters).
    pub(super) fn source_field(&self, src: u32, y: DVec3, n: DVec3, faces: &FaceRadiosity) -> Option<SourceField> {
        let s = &self.elements[src as usize];
        // Surface sources in closed form, near parts face by face and far
        // ones as discs ([`Solver::cluster_field`]), the rays for
        // visibility alone. A few point samples are neither unbiased (their
        // regularisation) nor steady (the kernel varies across the source):
        // within CLUSTER_FAR radii they once left a furnace of 128-face
        // walls 8% dark at its corners and took 10–30% off the
        // 2CylinderEngine's points lit mostly by their neighbours; beyond
        // it, with the shadow detail's one or two rays per link, the same
        // spot of every source cluster stood for it, and the walls of a box
        // around an emitting cylinder came out 11% dark at some corners and
        // 8% bright at others.
        let pieces: Option<Vec<(DVec3, DVec3, Target)>> = match s.kind {
            Kind::Face { surface, node } => {
                let mut out = Vec::new();
                let table = &faces.per_surface[surface as usize];
                let mesh = &self.meshes[self.surfaces[surface as usize].mesh as usize];
                if mesh.clusters.face_range(node).len() <= Self::EXACT_SOURCE_FACES {
                    // Few faces: each exactly, however far (a disc's
                    // error is of order (r/d)², 1.5% at eight radii).
                    for &f in mesh.clusters.faces(node) {
                        let v = triangle_irradiance_vector(y, n, self.face_triangle(surface, f));
                        if v != DVec3::ZERO {
                            out.push((v, table.face(faces.pos(self, surface, f)), Target::Face(surface, f)));
                        }
                    }
                } else {
                    self.cluster_field(surface, node, y, n, &mut |v, piece| {
                        if v == DVec3::ZERO {
                            return;
                        }
                        let (b, target) = match piece {
                            FieldPiece::Face(f) => (table.face(faces.pos(self, surface, f)), Target::Face(surface, f)),
                            FieldPiece::Disc(c, node) => {
                                let mesh = &self.meshes[self.surfaces[surface as usize].mesh as usize];
                                (
                                    table.range(mesh.clusters.face_range(NodeRef::Cluster(node))),
                                    Target::Disc(surface, node, c),
                                )
                            }
                        };
                        out.push((v, b, target));
                    });
                }
                Some(out)
            }
            Kind::Patch { .. } => self.source_faces(src).and_then(|p| p.into_iter().next()).map(|poly| {
                let v = clipped_irradiance_vector(y, n, &poly);
                vec![(v, s.radiosity, Target::Polygon(poly))]
            }),
            _ => None,
        };
        let pieces = pieces?;
        let mut sum = [DVec3::ZERO; 3];
        for (v, b, _) in &pieces {
            for c in 0..3 {
                sum[c] += *v * b[c];
            }
        }
        Some(SourceField { pieces, sum, n })
    }

    /// Where a visibility ray to far cluster node `node` of `surface` (a
    /// disc of [`Solver::cluster_field`]) ends: a point of one of its faces
    /// that faces `y`, the face picked by `h[0]` and the point by `h[1]`,
    /// `h[2]`. The node's centre lies behind a curved node's faces (inside
    /// a cylinder its faces wrap), so a ray to it was blocked by them.
    /// `None` where none of the first faces tried faces `y`.
    pub(super) fn disc_target(&self, surface: u32, node: u32, y: DVec3, h: [f64; 3]) -> Option<DVec3> {
        /// Faces tried from the picked one on.
        const TRIES: usize = 32;
        let mesh = &self.meshes[self.surfaces[surface as usize].mesh as usize];
        let faces = mesh.clusters.faces(NodeRef::Cluster(node));
        let n = faces.len();
        if n == 0 {
            return None;
        }
        let start = ((h[0] * n as f64) as usize).min(n - 1);
        (0..n.min(TRIES)).find_map(|k| {
            let t = self.face_triangle(surface, faces[(start + k) % n]);
            let x = crate::sampling::triangle_point(t, h[1], h[2]);
            ((t[1] - t[0]).cross(t[2] - t[0]).dot(y - x) > 0.0).then_some(x)
        })
    }

    /// The point of input triangle `f` of `surface` (world space) for two
    /// numbers in [0, 1), uniform by area.
    fn face_point(&self, surface: u32, f: u32, s: f64, t: f64) -> DVec3 {
        let surf = &self.surfaces[surface as usize];
        let mesh = &self.meshes[surf.mesh as usize];
        let [a, b, c] = mesh.triangles[f as usize].map(|v| mesh.positions[v as usize].as_dvec3());
        surf.world_from_object
            .transform_point3(crate::sampling::triangle_point([a, b, c], s, t))
    }

    /// The irradiance vector at point `y` (normal `n`) per unit radiosity
    /// of `src` by `samples` point samples of the source, each with its ray
    /// (for sources [`Solver::source_irradiance`] does not integrate
    /// exactly: volume clusters).
    pub(super) fn point_transfer(
        &self,
        src: u32,
        y: DVec3,
        n: DVec3,
        samples: usize,
        vis: &impl Visibility,
    ) -> (DVec3, u64) {
        let s = &self.elements[src as usize];
        let reg = s.area / samples as f64;
        let (mut m, mut rays) = (DVec3::ZERO, 0u64);
        for k in 0..samples {
            let h = crate::sampling::halton4(k as u64);
            let (x, nx) = self.sample_point(src, h[0], h[1]);
            let r = y - x;
            let d2 = r.length_squared();
            if d2 == 0.0 {
                continue;
            }
            let dir = r / d2.sqrt();
            let cos_s = nx.dot(dir);
            if cos_s <= 0.0 || n.dot(dir) >= 0.0 {
                continue;
            }
            rays += 1;
            if vis.visible(x, y) {
                m += -dir * (s.area * cos_s / (std::f64::consts::PI * d2 + reg));
            }
        }
        (m / samples as f64, rays)
    }

    /// The unoccluded irradiance vector at `y` (normal `n`) per unit
    /// radiosity of face-cluster node `node` of `surface`: nodes far from
    /// y (beyond [`CLUSTER_FAR`] times their radius) as a disc of their
    /// area-weighted normal S, nearer ones opened into their children down
    /// to [`Solver::EXACT_SOURCE_FACES`] faces, which are integrated
    /// exactly (clipped to y's horizon).
    pub(super) fn cluster_vector(&self, surface: u32, node: NodeRef, y: DVec3, n: DVec3) -> DVec3 {
        let mut sum = DVec3::ZERO;
        self.cluster_field(surface, node, y, n, &mut |v, _| sum += v);
        sum
    }

    /// [`Solver::cluster_vector`] piece by piece: `each` gets every face's
    /// and every far disc's irradiance vector at `y`, with where it is.
    pub(super) fn cluster_field(
        &self,
        surface: u32,
        node: NodeRef,
        y: DVec3,
        n: DVec3,
        each: &mut impl FnMut(DVec3, FieldPiece),
    ) {
        let surf = &self.surfaces[surface as usize];
        let mesh = &self.meshes[surf.mesh as usize];
        let xf = &surf.world_from_object;
        let mut face = |f: u32| {
            let t = self.face_triangle(surface, f);
            if (t[1] - t[0]).cross(t[2] - t[0]) != DVec3::ZERO {
                each(triangle_irradiance_vector(y, n, t), FieldPiece::Face(f));
            }
        };
        let i = match node {
            NodeRef::Face(f) => return face(f),
            NodeRef::Cluster(i) => i as usize,
        };
        let c = &mesh.clusters.nodes[i];
        let m3 = DMat3::from_mat4(*xf);
        let scale = m3.x_axis.length().max(m3.y_axis.length()).max(m3.z_axis.length());
        let centre = xf.transform_point3(c.obb.center.as_dvec3());
        let radius = f64::from(c.obb.half_extents.length()) * scale;
        let to_y = y - centre;
        let d = to_y.length();
        if d > CLUSTER_FAR * radius {
            // Far: a disc of the projected area S·d̂, if y sees its front
            // and it lies above y's horizon.
            let dir = to_y / d;
            let s_world = cofactor(xf) * c.sum_normal.as_dvec3();
            let cos_s = s_world.dot(dir);
            if cos_s > 0.0 && n.dot(dir) < 0.0 {
                each(
                    -dir * (cos_s / (std::f64::consts::PI * d * d)),
                    FieldPiece::Disc(centre, i as u32),
                );
            }
            return;
        }
        let faces = mesh.clusters.face_range(node);
        if faces.len() <= Self::EXACT_SOURCE_FACES {
            for k in faces {
                face(mesh.clusters.face_order[k as usize]);
            }
            return;
        }
        for &k in &c.children() {
            self.cluster_field(surface, k, y, n, each);
        }
    }
}

/// Where a piece of [`Solver::cluster_field`] lies.
#[derive(Clone, Copy, Debug)]
pub(super) enum FieldPiece {
    /// An input face of the surface.
    Face(u32),
    /// A far node, as a disc at this centre, and the node.
    Disc(DVec3, u32),
}

/// A surface source's light at one point ([`Solver::source_field`]): its
/// pieces (irradiance vector per unit radiosity, radiosity, where a ray
/// aims) and their sum, unoccluded.
pub(super) struct SourceField {
    pieces: Vec<(DVec3, DVec3, Target)>,
    /// The irradiance vectors per channel, unoccluded.
    pub(super) sum: [DVec3; 3],
    n: DVec3,
}

impl SourceField {
    /// Each piece's share of the rays: its light projected on the normal,
    /// in luminance.
    fn share(&self, (v, b, _): &(DVec3, DVec3, Target)) -> f64 {
        self.n.dot(*v).max(0.0) * (b.x + b.y + b.z)
    }

    /// The source's light at `y` seen through `samples` rays, and the rays
    /// cast: each aims at a point of a piece picked by its share, and the
    /// unoccluded light is scaled by the fraction that get through. A point
    /// behind the receiver's plane sends it nothing (the closed form clips
    /// the piece there), so it takes no ray and does not count: rays to
    /// such points from a curved receiver met the receiver itself, and a
    /// source across its horizon read as partly hidden (`cad:64k:1:40`'s
    /// shadow detail 6.6% / −2.9% mean abs. error / bias → 5.2% / −1.1%).
    /// Where every sample lies behind (a source just over the horizon), all
    /// of it counts as seen: its light there is a sliver of the closed form.
    pub(super) fn visible(
        &self,
        solver: &Solver,
        y: DVec3,
        samples: usize,
        vis: &impl Visibility,
    ) -> ([DVec3; 3], u64) {
        if self.pieces.is_empty() || self.sum.iter().all(|v| *v == DVec3::ZERO) {
            return (self.sum, 0);
        }
        if self.pieces.iter().map(|p| self.share(p)).sum::<f64>() <= 0.0 {
            return (self.sum, 0);
        }
        let (mut seen, mut counted) = (0usize, 0usize);
        for k in 0..samples {
            let h = crate::sampling::halton4(k as u64);
            let i = crate::transfer::pick_by_share(self.pieces.iter().map(|p| self.share(p)), h[0]);
            let x = match &self.pieces[i].2 {
                Target::Face(su, f) => Some(solver.face_point(*su, *f, h[1], h[2])),
                Target::Polygon(p) => Some(p.sample(h[1], h[2])),
                Target::Disc(su, node, c) => Some(solver.disc_target(*su, *node, y, [h[3], h[1], h[2]]).unwrap_or(*c)),
            };
            if x.is_some_and(|x| self.n.dot(x - y) <= 0.0) {
                continue;
            }
            counted += 1;
            if x.is_none_or(|x| vis.visible(x, y)) {
                seen += 1;
            }
        }
        if counted == 0 {
            return (self.sum, 0);
        }
        let frac = seen as f64 / counted as f64;
        (self.sum.map(|v| v * frac), counted as u64)
    }
}

/// Where a visibility ray of [`Solver::source_irradiance`] aims.
enum Target {
    Face(u32, u32),
    Polygon(Polygon),
    /// A far node of a surface, with its centre.
    Disc(u32, u32, DVec3),
}

/// Every face's radiosity as the solution holds it
/// ([`Solver::face_radiosity`]), per surface in its face order, with running
/// sums for the area-weighted mean of any run of them (a cluster node).
pub(super) struct FaceRadiosity {
    per_surface: Vec<SurfaceRadiosity>,
    /// Each face's position in its mesh's face order, per mesh.
    pub(super) face_pos: Vec<Vec<u32>>,
}

#[derive(Default)]
struct SurfaceRadiosity {
    /// Position of the surface's first face in its mesh's face order.
    first: u32,
    /// Radiosity per face, by face-order position from `first`.
    b: Vec<DVec3>,
    /// Running sums (from 0) of area × radiosity and of area.
    ab: Vec<DVec3>,
    a: Vec<f64>,
}

impl SurfaceRadiosity {
    fn face(&self, pos: u32) -> DVec3 {
        self.b
            .get(pos.wrapping_sub(self.first) as usize)
            .copied()
            .unwrap_or_default()
    }

    /// The area-weighted mean over face-order positions `r`.
    fn range(&self, r: std::ops::Range<u32>) -> DVec3 {
        let (i, j) = (
            r.start.saturating_sub(self.first) as usize,
            r.end.saturating_sub(self.first) as usize,
        );
        let (i, j) = (i.min(self.b.len()), j.min(self.b.len()));
        let a = self.a[j] - self.a[i];
        if a > 0.0 {
            (self.ab[j] - self.ab[i]) / a
        } else {
            DVec3::ZERO
        }
    }
}

impl FaceRadiosity {
    fn new(solver: &Solver, face_pos: Vec<Vec<u32>>) -> Self {
        use rayon::prelude::*;
        let per_surface = (0..solver.surfaces.len())
            .into_par_iter()
            .map(|s| {
                let surf = &solver.surfaces[s];
                let mesh = &solver.meshes[surf.mesh as usize];
                let Some((_, node)) = solver.elements[solver.roots[s] as usize].face() else {
                    return SurfaceRadiosity::default();
                };
                let range = mesh.clusters.face_range(node);
                let len = (range.end - range.start) as usize;
                let mut b = vec![DVec3::ZERO; len];
                let mut area = vec![0.0; len];
                let pos = &face_pos[surf.mesh as usize];
                for (f, _, bf) in solver.face_radiosity(s) {
                    let i = (pos[f as usize] - range.start) as usize;
                    b[i] = bf;
                    area[i] = solver.face_polygon(s as u32, f).map_or(0.0, |p| p.area);
                }
                let mut ab = vec![DVec3::ZERO; len + 1];
                let mut a = vec![0.0; len + 1];
                for i in 0..len {
                    ab[i + 1] = ab[i] + b[i] * area[i];
                    a[i + 1] = a[i] + area[i];
                }
                SurfaceRadiosity {
                    first: range.start,
                    b,
                    ab,
                    a,
                }
            })
            .collect();
        FaceRadiosity { per_surface, face_pos }
    }

    fn pos(&self, solver: &Solver, surface: u32, f: u32) -> u32 {
        self.face_pos[solver.surfaces[surface as usize].mesh as usize][f as usize]
    }
}

/// How many times its directions a point takes of the sky where the sky's
/// link is partly visible ([`Solver::light_irradiance`]; until 2026-12-25,
/// where the point's own first directions disagreed): a partly hidden sky is
/// the direct light's only sampled part, and its error is what a viewer
/// sees on the shadow detail's lattice. On the 2CylinderEngine's direct
/// light alone (its reflectances × 0.05, 4,000 points at 4,096 paths
/// against the independent reference) the mean abs. error went from 5.5%
/// at 32 directions to 4.4% (×4) and 4.1% (×8), the detail's time from
/// 2.0 s to 6.6 s and 12.6 s; 256 directions everywhere gave 4.1% in
/// 13.9 s.
pub(super) const SKY_MIXED_FACTOR: usize = 4;

/// Levels of local source treatment in the final gather (see
/// `Solver::gather_chain`).
pub(super) const LOCAL_LEVELS: u32 = 1;

/// The incoming links and light links per element, for the final gather.
/// Beyond this many radii a face-cluster node is one disc for
/// [`Solver::cluster_vector`] (its error there is of order (r/d)², under 2%).
const CLUSTER_FAR: f64 = 8.0;

/// What every point's gather looks up: incoming links and light links per
/// receiver (CSR lists), and each face's position in its mesh's face order.
pub(super) struct GatherTables {
    pub(super) links_in: (Vec<u32>, Vec<u32>),
    pub(super) link_ids: Vec<u32>,
    pub(super) lights_in: (Vec<u32>, Vec<u32>),
    pub(super) faces: FaceRadiosity,
}

impl GatherTables {
    pub(super) fn new(solver: &Solver) -> Self {
        let n_el = solver.elements.len();
        let csr = |rcvs: &mut dyn Iterator<Item = u32>| {
            let rcvs: Vec<u32> = rcvs.collect();
            let mut start = vec![0u32; n_el + 1];
            for &r in &rcvs {
                start[r as usize + 1] += 1;
            }
            for i in 0..n_el {
                start[i + 1] += start[i];
            }
            let mut fill = start.clone();
            let mut list = vec![0u32; rcvs.len()];
            for (i, &r) in rcvs.iter().enumerate() {
                list[fill[r as usize] as usize] = i as u32;
                fill[r as usize] += 1;
            }
            (start, list)
        };
        let links_in = csr(&mut solver
            .links
            .iter()
            .map(|l| if l.is_self { NONE } else { l.rcv })
            .filter(|&r| r != NONE));
        let link_ids: Vec<u32> = (0..solver.links.len() as u32)
            .filter(|&i| !solver.links[i as usize].is_self)
            .collect();
        let lights_in = csr(&mut solver.light_links.iter().map(|l| l.rcv));
        let face_pos: Vec<Vec<u32>> = solver
            .meshes
            .iter()
            .map(|m| {
                let mut pos = vec![0u32; m.triangles.len()];
                for (i, &f) in m.clusters.face_order.iter().enumerate() {
                    pos[f as usize] = i as u32;
                }
                pos
            })
            .collect();
        GatherTables {
            links_in,
            link_ids,
            lights_in,
            faces: FaceRadiosity::new(solver, face_pos),
        }
    }
}

struct GatherIndex<'a> {
    /// CSR over elements: (start, link positions).
    links_in: &'a (Vec<u32>, Vec<u32>),
    /// Link positions → link indices (self-links left out).
    link_ids: &'a [u32],
    /// CSR over elements of light links.
    lights_in: &'a (Vec<u32>, Vec<u32>),
    /// Every face's radiosity, for near sources.
    faces: &'a FaceRadiosity,
    /// Reuse each link's visibility where its rays agreed (see
    /// [`Solver::final_gather_with`]).
    reuse: bool,
}

/// Nothing blocks anything: for links whose visibility is known to be full.
pub(super) struct Open;

impl Visibility for Open {
    fn visible(&self, _: DVec3, _: DVec3) -> bool {
        true
    }
}

/// A triangle cut into pieces that shrink towards `y`: a piece whose
/// centre is nearer `y` than twice its radius is cut into four by its edge
/// midpoints, up to six times (at most about 4 + 3·6 pieces near an edge or
/// corner; other polygons are returned whole).
fn pieces_toward(p: &Polygon, y: DVec3) -> Vec<Polygon> {
    fn go(t: [DVec3; 3], y: DVec3, depth: u32, out: &mut Vec<Polygon>) {
        let c = (t[0] + t[1] + t[2]) / 3.0;
        let r = t.iter().map(|v| (*v - c).length()).fold(0.0, f64::max);
        if depth < 6 && (c - y).length() < 2.0 * r {
            let [a, b, cc] = t;
            let (ab, bc, ca) = ((a + b) * 0.5, (b + cc) * 0.5, (cc + a) * 0.5);
            for q in [[a, ab, ca], [ab, b, bc], [ca, bc, cc], [ab, bc, ca]] {
                go(q, y, depth + 1, out);
            }
        } else if let Some(q) = Polygon::new(t.to_vec()) {
            out.push(q);
        }
    }
    if p.vertices.len() != 3 {
        return vec![p.clone()];
    }
    let mut out = Vec::new();
    go([p.vertices[0], p.vertices[1], p.vertices[2]], y, 0, &mut out);
    out
}
