//! Building the solver: surfaces and their root elements, volume-cluster
//! elements over the surfaces, lazily created face-cluster and patch
//! elements, and the geometry queries on elements (boxes, shafts, planarity).

use super::*;

impl<'a> Solver<'a> {
    /// Sets up the solver over `surfaces`, with a median-split volume tree
    /// over their boxes (see [`Solver::with_volumes`] to pass the pipeline's
    /// own), and one light link from every light to every surface.
    ///
    /// With [`SolverSettings::volume_clusters`] on (the default) the only
    /// initial link is the volume root's link to itself: refinement opens
    /// it into links between clusters, and only the transfers that carry
    /// light reach the surfaces. Off, every pair of surfaces that can see
    /// each other's front starts with a link.
    ///
    /// `scene_radius` bounds the scene: rays towards distant lights and the
    /// sky are cast four times that far.
    pub fn new(
        meshes: Vec<MeshInput<'a>>,
        surfaces: Vec<SurfaceInput>,
        lights: Vec<LightInput>,
        scene_radius: f64,
        settings: SolverSettings,
        vis: &impl Visibility,
    ) -> Self {
        Self::build(meshes, surfaces, None, lights, None, scene_radius, settings, vis)
    }

    /// As [`Solver::new`], over a given volume-cluster tree (for example
    /// the pipeline's SAH hierarchy); refused when the tree does not hold
    /// every surface exactly once.
    pub fn with_volumes(
        meshes: Vec<MeshInput<'a>>,
        surfaces: Vec<SurfaceInput>,
        volumes: VolumeTree,
        lights: Vec<LightInput>,
        scene_radius: f64,
        settings: SolverSettings,
        vis: &impl Visibility,
    ) -> Result<Self, SolverError> {
        Self::with_trees(
            meshes,
            surfaces,
            Some(volumes),
            lights,
            None,
            scene_radius,
            settings,
            vis,
        )
    }

    /// As [`Solver::with_volumes`], with a given tree over the point lights
    /// too (for example the pipeline's SAH light hierarchy): its leaves,
    /// [`VolumeChild::Surface`]`(i)`, are indices into `lights`, and it
    /// must hold every point light exactly once and nothing else. `None`
    /// for either tree: a median split built here.
    #[allow(clippy::too_many_arguments)]
    pub fn with_trees(
        meshes: Vec<MeshInput<'a>>,
        surfaces: Vec<SurfaceInput>,
        volumes: Option<VolumeTree>,
        lights: Vec<LightInput>,
        light_tree: Option<VolumeTree>,
        scene_radius: f64,
        settings: SolverSettings,
        vis: &impl Visibility,
    ) -> Result<Self, SolverError> {
        if let Some(v) = &volumes {
            v.check(surfaces.len())?;
        }
        if let Some(t) = &light_tree {
            check_light_tree(t, &lights)?;
        }
        Ok(Self::build(
            meshes,
            surfaces,
            volumes,
            lights,
            light_tree,
            scene_radius,
            settings,
            vis,
        ))
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn build(
        meshes: Vec<MeshInput<'a>>,
        surfaces: Vec<SurfaceInput>,
        volumes: Option<VolumeTree>,
        lights: Vec<LightInput>,
        light_tree: Option<VolumeTree>,
        scene_radius: f64,
        settings: SolverSettings,
        vis: &impl Visibility,
    ) -> Self {
        let cdf = meshes
            .iter()
            .map(|m| {
                let mut acc = 0.0;
                m.clusters
                    .face_order
                    .iter()
                    .map(|&f| {
                        let [a, b, c] = m.triangles[f as usize].map(|v| m.positions[v as usize].as_dvec3());
                        acc += 0.5 * (b - a).cross(c - a).length();
                        acc
                    })
                    .collect()
            })
            .collect();
        let started = std::time::Instant::now();
        let mut solver = Solver {
            occluders: Vec::new(),
            started,
            eps_rel: settings.epsilon_start.max(settings.epsilon),
            refined_last: true,
            transport_passes: 0,
            done: false,
            level_converged: true,
            light_nodes: lights
                .iter()
                .map(|&input| LightNode {
                    input,
                    children: None,
                    radius: 0.0,
                })
                .collect(),
            light_roots: Vec::new(),
            lights,
            light_links: Vec::new(),
            far: 4.0 * scene_radius.max(f64::MIN_POSITIVE),
            meshes,
            surfaces,
            cdf,
            elements: Vec::new(),
            links: Vec::new(),
            roots: Vec::new(),
            top: NONE,
            vol_boxes: Vec::new(),
            vol_range: Vec::new(),
            vol_order: Vec::new(),
            vol_cdf: Vec::new(),
            fixed_bytes: 0,
            patches: Vec::new(),
            patch_bytes: 0,
            min_patch_area: (settings.patch_min_size * scene_radius).powi(2),
            settings,
            total_emitted: 0.0,
            unprobed: Vec::new(),
            cofactors: Vec::new(),
            boundaries: Default::default(),
            stats: SolveStats::default(),
        };
        solver.cofactors = solver.surfaces.iter().map(|s| cofactor(&s.world_from_object)).collect();
        solver.patches = vec![None; solver.surfaces.len()];
        for s in 0..solver.surfaces.len() {
            let surf = solver.surfaces[s];
            let root = solver.meshes[surf.mesh as usize].clusters.surfaces[surf.surface as usize].root;
            let e = solver.make_element(s as u32, root);
            solver.roots.push(e);
            solver.total_emitted += solver.elements[e as usize].area * surf.emission.element_sum();
        }
        let boxes: Vec<Box3> = solver.roots.iter().map(|&r| solver.element_box(r)).collect();
        let tree = volumes.unwrap_or_else(|| VolumeTree::median_split(&boxes));
        solver.occluders = occluders_from_tree(&tree, &boxes);
        if settings.volume_clusters {
            solver.make_volume_elements(&tree, &boxes);
        }
        solver.fixed_bytes = solver.tables_bytes();
        solver.make_light_tree(light_tree);
        let light_pending: Vec<(u32, u32, bool)> = solver
            .light_roots
            .iter()
            .flat_map(|&l| solver.roots.iter().map(move |&r| (l, r, false)))
            .collect();
        let made = solver.new_light_links(&light_pending, false, vis);
        // ε is relative to the light in the scene: what the lights bring the
        // surfaces, as one link per light carries it. With a light tree the
        // cluster links' own values (all lights at the centre) say too
        // little of it, so each clustered light is counted as its own link
        // would (with visibility, so that ε is the same with the tree and
        // without it: this costs the rays that one link per light would).
        let leaf_pending: Vec<(u32, u32, bool)> = if solver.light_roots.len() == solver.lights.len() {
            Vec::new()
        } else {
            (0..solver.lights.len() as u32)
                .filter(|l| !solver.light_roots.contains(l))
                .flat_map(|l| solver.roots.iter().map(move |&r| (l, r, false)))
                .collect()
        };
        let counted = solver.new_light_links(&leaf_pending, false, vis);
        for ll in made
            .iter()
            .filter(|l| solver.light_nodes[l.light as usize].children.is_none())
            .chain(&counted)
        {
            let el = &solver.elements[ll.rcv as usize];
            solver.total_emitted += el.area * ll.e.iter().map(|v| v.length()).sum::<f64>() * el.rho.max(0.05);
        }
        solver.light_links = made;
        if solver.top != NONE {
            if solver.is_curved(solver.top) {
                solver.links.push(Link::self_link(solver.top));
            }
            return solver;
        }
        let n = solver.roots.len();
        let mut pending = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (a, b) = (solver.roots[i], solver.roots[j]);
                if i == j {
                    if solver.is_curved(a) {
                        solver.links.push(Link::self_link(a));
                    }
                } else if solver.may_exchange(a, b) {
                    pending.push((a, b, false));
                }
            }
        }
        let made = solver.new_links(&pending, true, vis);
        solver.links.extend(made);
        solver
    }

    /// Creates an element for every volume-tree node (there are fewer than
    /// surfaces, and each is needed as soon as the root's self-link is
    /// refined) and sets `top`.
    pub(super) fn make_volume_elements(&mut self, tree: &VolumeTree, boxes: &[Box3]) {
        let Some(root) = tree.root else {
            return;
        };
        // Pre-order: parents before children, surfaces left to right.
        let mut pre = Vec::with_capacity(tree.nodes.len());
        let mut stack = vec![root];
        while let Some(c) = stack.pop() {
            match c {
                VolumeChild::Surface(s) => self.vol_order.push(s),
                VolumeChild::Volume(v) => {
                    pre.push(v);
                    let [a, b] = tree.nodes[v as usize];
                    stack.push(b);
                    stack.push(a);
                }
            }
        }
        let mut acc = 0.0;
        let mut pos = vec![0u32; self.surfaces.len()];
        for (i, &s) in self.vol_order.iter().enumerate() {
            pos[s as usize] = i as u32;
            acc += self.elements[self.roots[s as usize] as usize].area;
            self.vol_cdf.push(acc);
        }
        self.vol_boxes = vec![Box3::EMPTY; tree.nodes.len()];
        self.vol_range = vec![(0, 0); tree.nodes.len()];
        let mut element_of = vec![NONE; tree.nodes.len()];
        for &v in pre.iter().rev() {
            let kids = tree.nodes[v as usize];
            let mut children = [NONE; 2];
            let mut ranges = [(0u32, 0u32); 2];
            let mut bounds = Box3::EMPTY;
            for (k, c) in kids.iter().enumerate() {
                match *c {
                    VolumeChild::Surface(s) => {
                        children[k] = self.roots[s as usize];
                        ranges[k] = (pos[s as usize], pos[s as usize] + 1);
                        bounds = bounds.union(&boxes[s as usize]);
                    }
                    VolumeChild::Volume(w) => {
                        children[k] = element_of[w as usize];
                        ranges[k] = self.vol_range[w as usize];
                        bounds = bounds.union(&self.vol_boxes[w as usize]);
                    }
                }
            }
            self.vol_boxes[v as usize] = bounds;
            self.vol_range[v as usize] = (ranges[0].0.min(ranges[1].0), ranges[0].1.max(ranges[1].1));
            let [a, b] = children.map(|c| &self.elements[c as usize]);
            let area = a.area + b.area;
            let centre = (bounds.min + bounds.max) * 0.5;
            let element = Element {
                kind: Kind::Volume(v),
                parent: NONE,
                rho: a.rho.max(b.rho),
                children,
                area,
                sum_normal: a.sum_normal + b.sum_normal,
                centre,
                centroid: centre,
                radius: (bounds.max - centre).length(),
                gathered: [DVec3::ZERO; 3],
                gathered_grad: [DVec3::ZERO; 3],
                irradiance: [DVec3::ZERO; 3],
                irradiance_grad: [DVec3::ZERO; 3],
                gathered_self: [DVec3::ZERO; 3],
                irradiance_self: [DVec3::ZERO; 3],
                radiosity: (a.radiosity * a.area + b.radiosity * b.area) / area.max(f64::MIN_POSITIVE),
                power: [0, 1, 2].map(|c| a.power[c] + b.power[c]),
                b_max: a.b_max.max(b.b_max),
                b_min: a.b_min.min(b.b_min),
                live: 1.0,
                dead: 0,
                live_sum_normal: a.sum_normal + b.sum_normal,
            };
            let me = self.elements.len() as u32;
            for c in children {
                self.elements[c as usize].parent = me;
            }
            element_of[v as usize] = me;
            self.elements.push(element);
            self.unprobed.push(me);
        }
        self.top = match root {
            VolumeChild::Surface(s) => self.roots[s as usize],
            VolumeChild::Volume(v) => element_of[v as usize],
        };
    }

    /// The area element `e` shows towards `dir`, for choosing which end of
    /// a link to split (transfers weigh each sample by its own face's
    /// normal instead). Face clusters:
    /// `S · dir`. Volume clusters hold surfaces facing every way, so their
    /// normals cancel in S: the part of the area that S does not account
    /// for is taken as isotropic (a quarter of it, the mean projected area
    /// of randomly oriented surfaces), `(S · dir)⁺ + (A − |S|) / 4`.
    pub(super) fn projected_area(&self, e: u32, dir: DVec3) -> f64 {
        let el = &self.elements[e as usize];
        if !el.is_volume() {
            el.sum_normal.dot(dir)
        } else {
            el.sum_normal.dot(dir).max(0.0) + (el.area - el.sum_normal.length()).max(0.0) * 0.25
        }
    }

    /// Whether `e` may send light to itself: a folded face cluster, or any
    /// volume cluster (whose surfaces may face each other).
    pub(super) fn is_curved(&self, e: u32) -> bool {
        let el = &self.elements[e as usize];
        match el.kind {
            Kind::Volume(_) => el.sum_normal.length() < el.area * (1.0 - 1e-9),
            Kind::Face { node, .. } => {
                matches!(node, NodeRef::Cluster(_)) && el.sum_normal.length() < el.area * (1.0 - 1e-9)
            }
            Kind::Patch { .. } => false,
        }
    }

    /// World-space box of an element (its oriented box's corners).
    pub(super) fn element_box(&self, e: u32) -> Box3 {
        let el = &self.elements[e as usize];
        match el.kind {
            Kind::Volume(v) => self.vol_boxes[v as usize],
            Kind::Face { surface, node } => self.node_box(surface, node),
            Kind::Patch { surface, patch } => Box3::around(self.patch_corners(surface, patch)),
        }
    }

    pub(super) fn node_box(&self, surface: u32, node: NodeRef) -> Box3 {
        let surf = &self.surfaces[surface as usize];
        let mesh = &self.meshes[surf.mesh as usize];
        match node {
            NodeRef::Cluster(i) => Box3::around(
                mesh.clusters.nodes[i as usize]
                    .obb
                    .corners()
                    .map(|c| surf.world_from_object.transform_point3(c.as_dvec3())),
            ),
            NodeRef::Face(f) => Box3::around(mesh.triangles[f as usize].map(|v| {
                surf.world_from_object
                    .transform_point3(mesh.positions[v as usize].as_dvec3())
            })),
        }
    }

    pub(super) fn is_planar(&self, e: u32) -> bool {
        let el = &self.elements[e as usize];
        !el.is_volume() && el.sum_normal.length() >= el.area * (1.0 - 1e-6) && el.sum_normal.length() > 0.0
    }

    /// True when no geometry but the two elements can lie in the shaft
    /// between them (Haines), capped by their planes. Only for planar pairs.
    pub(super) fn shaft_clear(&self, a: u32, b: u32) -> bool {
        if !self.is_planar(a) || !self.is_planar(b) {
            return false;
        }
        let (ea, eb) = (&self.elements[a as usize], &self.elements[b as usize]);
        let (ba, bb) = (self.element_box(a), self.element_box(b));
        let scale = (ba.max - ba.min)
            .max(bb.max - bb.min)
            .max_element()
            .max(f64::MIN_POSITIVE);
        // Caps moved a hair into the shaft, so that geometry coplanar with
        // an element (its neighbours on the same wall) falls outside.
        let cap = |e: &Element, other: &Element| {
            let n = e.sum_normal.normalize();
            let n = if n.dot(other.centre - e.centre) >= 0.0 { n } else { -n };
            Cap {
                point: e.centre + n * (scale * 1e-6),
                normal: n,
            }
        };
        let shaft = Shaft::new(ba, bb, &[cap(ea, eb), cap(eb, ea)]);
        let range_of = |e: &Element| {
            let (surface, node) = e.face()?;
            let surf = &self.surfaces[surface as usize];
            Some((surface, self.meshes[surf.mesh as usize].clusters.face_range(node)))
        };
        let (Some(ra), Some(rb)) = (range_of(ea), range_of(eb)) else {
            return false;
        };
        let inside = |surface: u32, r: &std::ops::Range<u32>| {
            [&ra, &rb]
                .iter()
                .any(|(s, x)| *s == surface && x.start <= r.start && r.end <= x.end)
        };
        // A bounded search: a proof that needs more box tests than this is
        // abandoned (the link then just keeps sampling), so the cost of a
        // shaft test does not grow with the tessellation.
        let mut budget = 256usize;
        let mut stack = vec![0u32];
        while let Some(i) = stack.pop() {
            budget = match budget.checked_sub(1) {
                Some(b) => b,
                None => return false,
            };
            let Some(node) = self.occluders.get(i as usize) else {
                break;
            };
            if shaft.test(&node.bounds) == ShaftTest::Outside {
                continue;
            }
            if node.surface == NONE {
                stack.extend(node.children);
                continue;
            }
            // Descend the surface's face clusters, skipping the end points.
            let surface = node.surface;
            let surf = &self.surfaces[surface as usize];
            let mesh = &self.meshes[surf.mesh as usize];
            let root = mesh.clusters.surfaces[surf.surface as usize].root;
            let mut inner = vec![root];
            while let Some(n) = inner.pop() {
                budget = match budget.checked_sub(1) {
                    Some(b) => b,
                    None => return false,
                };
                let range = mesh.clusters.face_range(n);
                if inside(surface, &range) {
                    continue;
                }
                if shaft.test(&self.node_box(surface, n)) == ShaftTest::Outside {
                    continue;
                }
                match mesh.clusters.children(n) {
                    Some(kids) => inner.extend(kids),
                    None => return false, // a face inside the shaft
                }
            }
        }
        true
    }

    /// False when `rcv` lies entirely behind the plane of a planar `src`,
    /// or `src` entirely behind a planar `rcv`.
    pub(super) fn may_exchange(&self, src: u32, rcv: u32) -> bool {
        let (s, r) = (&self.elements[src as usize], &self.elements[rcv as usize]);
        let behind = |a: &Element, b: &Element| {
            let n = a.sum_normal;
            let planar = n.length() >= a.area * (1.0 - 1e-6);
            planar && n.length() > 0.0 && n.normalize().dot(b.centre - a.centre) + b.radius <= 0.0
        };
        !behind(s, r) && !behind(r, s)
    }

    /// World corners of a patch.
    pub(super) fn patch_corners(&self, surface: u32, patch: u32) -> Vec<DVec3> {
        let surf = &self.surfaces[surface as usize];
        let sp = self.patches[surface as usize]
            .as_ref()
            .expect("a patch element's surface has patches");
        sp.mesh
            .corner_positions(patch)
            .into_iter()
            .map(|c| surf.world_from_object.transform_point3(c))
            .collect()
    }

    /// The patch an element stands for: itself for a patch, the root
    /// patch for an input triangle (making the surface's patches first),
    /// `None` for clusters or when patches are off or cannot be made.
    pub(super) fn patch_of(&mut self, e: u32) -> Option<(u32, u32)> {
        self.settings.patches?;
        match self.elements[e as usize].kind {
            Kind::Patch { surface, patch } => Some((surface, patch)),
            Kind::Face {
                surface,
                node: NodeRef::Face(f),
            } => {
                let surf = self.surfaces[surface as usize];
                let mesh = self.meshes[surf.mesh as usize];
                if self.patches[surface as usize].is_none() {
                    let root = mesh.clusters.surfaces[surf.surface as usize].root;
                    let range = mesh.clusters.face_range(root);
                    let tris: Vec<[u32; 3]> = mesh.clusters.face_order[range.start as usize..range.end as usize]
                        .iter()
                        .map(|&f| mesh.triangles[f as usize])
                        .collect();
                    // Refused only for input the scene loader removes
                    // (non-finite or degenerate triangles): the triangle
                    // then simply stays a leaf.
                    let pm = PatchMesh::new(mesh.positions, &tris).ok()?;
                    let n = pm.patches().len();
                    self.patch_bytes += pm.memory_bytes() + n * 4;
                    self.patches[surface as usize] = Some(SurfacePatches {
                        mesh: pm,
                        first: range.start,
                        element: vec![NONE; n],
                    });
                }
                let sp = self.patches[surface as usize].as_mut()?;
                let patch = mesh.clusters.face_range(NodeRef::Face(f)).start - sp.first;
                sp.element[patch as usize] = e;
                Some((surface, patch))
            }
            _ => None,
        }
    }

    pub(super) fn make_patch_element(&mut self, surface: u32, patch: u32) -> u32 {
        let surf = self.surfaces[surface as usize];
        let xf = surf.world_from_object;
        let sp = self.patches[surface as usize].as_ref().expect("patches exist");
        let pa = &sp.mesh.patches()[patch as usize];
        let obj_s = sp.mesh.normal(pa.triangle) * pa.area;
        let sum_normal = cofactor(&xf) * obj_s;
        let det = DMat3::from_mat4(xf).determinant().abs();
        let area = (pa.area * det.powf(2.0 / 3.0)).max(sum_normal.length());
        let corners = self.patch_corners(surface, patch);
        let centre = surf.world_from_object.transform_point3(sp.mesh.centroid(patch));
        let radius = corners.iter().map(|c| (*c - centre).length()).fold(0.0, f64::max);
        let e = self.push_surface_element(
            Kind::Patch { surface, patch },
            area,
            sum_normal,
            (centre, centre),
            radius,
        );
        if let Some(sp) = self.patches[surface as usize].as_mut() {
            if sp.element.len() <= patch as usize {
                sp.element.resize(patch as usize + 1, NONE);
            }
            sp.element[patch as usize] = e;
        }
        self.stats.patches += 1;
        e
    }

    /// Cuts an input triangle or a patch in two (see [`SolverSettings::patches`]).
    pub(super) fn split_patch(&mut self, e: u32) -> Option<[u32; 2]> {
        let rule = self.settings.patches?;
        if self.elements[e as usize].area < 2.0 * self.min_patch_area {
            return None;
        }
        let (surface, patch) = self.patch_of(e)?;
        let sp = self.patches[surface as usize].as_mut()?;
        if sp.mesh.patches()[patch as usize].depth >= self.settings.patch_max_depth {
            return None;
        }
        let before = sp.mesh.memory_bytes() + sp.element.capacity() * 4;
        let kids = sp.mesh.split(patch, rule).ok()?;
        // The element table grows in `make_patch_element`; count it at its
        // final size now, with the mesh's growth.
        let after = sp.mesh.memory_bytes() + sp.mesh.patches().len().max(sp.element.capacity()) * 4;
        self.patch_bytes += after.saturating_sub(before);
        Some(kids.map(|k| self.make_patch_element(surface, k)))
    }

    pub(super) fn make_element(&mut self, surface: u32, node: NodeRef) -> u32 {
        let surf = self.surfaces[surface as usize];
        let mesh = self.meshes[surf.mesh as usize];
        let xf = surf.world_from_object;
        let cof = cofactor(&xf);
        let (lo, hi) = self.area_run(surf.mesh, node);
        let obj_area = hi - lo;
        let (obj_s, obb) = match node {
            NodeRef::Cluster(i) => {
                let n = &mesh.clusters.nodes[i as usize];
                (n.sum_normal.as_dvec3(), n.obb)
            }
            NodeRef::Face(f) => {
                let [a, b, c] = mesh.triangles[f as usize].map(|v| mesh.positions[v as usize].as_dvec3());
                (
                    (b - a).cross(c - a) * 0.5,
                    mesh.clusters.obb(node, mesh.positions, mesh.triangles),
                )
            }
        };
        let sum_normal = cof * obj_s;
        let det = DMat3::from_mat4(xf).determinant().abs();
        let area = (obj_area * det.powf(2.0 / 3.0)).max(sum_normal.length());
        let corners = obb.corners().map(|c| xf.transform_point3(c.as_dvec3()));
        let centre = corners.iter().copied().sum::<DVec3>() / 8.0;
        let radius = corners.iter().map(|c| (*c - centre).length()).fold(0.0, f64::max);
        // The faces' area centroid, in object space (exact in world space
        // for a planar cluster, the only kind whose field has a gradient).
        let (mut w, mut c) = (0.0, DVec3::ZERO);
        for &f in mesh.clusters.faces(node) {
            let [a, b, d] = mesh.triangles[f as usize].map(|v| mesh.positions[v as usize].as_dvec3());
            let t = 0.5 * (b - a).cross(d - a).length();
            w += t;
            c += (a + b + d) * (t / 3.0);
        }
        let centroid = if w > 0.0 { xf.transform_point3(c / w) } else { centre };
        self.push_surface_element(
            Kind::Face { surface, node },
            area,
            sum_normal,
            (centre, centroid),
            radius,
        )
    }

    /// Adds an element on a surface (a face-cluster node or a patch) and
    /// queues it for covered-point probing ([`Solver::probe_pending`]).
    pub(super) fn push_surface_element(
        &mut self,
        kind: Kind,
        area: f64,
        sum_normal: DVec3,
        centres: (DVec3, DVec3),
        radius: f64,
    ) -> u32 {
        let surface = match kind {
            Kind::Face { surface, .. } | Kind::Patch { surface, .. } => surface,
            _ => unreachable!("volume elements are made in make_volume_elements"),
        };
        let surf = self.surfaces[surface as usize];
        self.elements
            .push(Element::on_surface(kind, &surf, area, sum_normal, centres, radius));
        let e = self.elements.len() as u32 - 1;
        self.unprobed.push(e);
        e
    }

    /// The light tree: clusters over the point lights (from `given`, or a
    /// median split of their positions), and the nodes light links start
    /// from. Without [`SolverSettings::light_clusters`], or with fewer than
    /// two point lights, every light is a root of its own.
    pub(super) fn make_light_tree(&mut self, given: Option<VolumeTree>) {
        let points: Vec<u32> = (0..self.lights.len() as u32)
            .filter(|&i| matches!(self.lights[i as usize], LightInput::Point { .. }))
            .collect();
        let tree = if self.settings.light_clusters && points.len() >= 2 {
            given.or_else(|| {
                let boxes: Vec<Box3> = points
                    .iter()
                    .map(|&i| match self.lights[i as usize] {
                        LightInput::Point { position, .. } => Box3 {
                            min: position,
                            max: position,
                        },
                        _ => unreachable!("only point lights"),
                    })
                    .collect();
                Some(VolumeTree::median_split(&boxes).relabel(|k| points[k as usize]))
            })
        } else {
            None
        };
        let in_tree = tree.and_then(|t| t.root.map(|root| self.add_light_cluster(&t, root)));
        let clustered = |i: u32| in_tree.is_some() && matches!(self.lights[i as usize], LightInput::Point { .. });
        self.light_roots = (0..self.lights.len() as u32)
            .filter(|&i| !clustered(i))
            .chain(in_tree)
            .collect();
    }

    /// The light node of `c` (post-order: children first).
    fn add_light_cluster(&mut self, tree: &VolumeTree, c: VolumeChild) -> u32 {
        let (a, b) = match c {
            VolumeChild::Surface(i) => return i,
            VolumeChild::Volume(v) => {
                let [x, y] = tree.nodes[v as usize];
                (self.add_light_cluster(tree, x), self.add_light_cluster(tree, y))
            }
        };
        let at = |n: &LightNode| match n.input {
            LightInput::Point { position, intensity } => (position, intensity),
            _ => unreachable!("clusters hold point lights only"),
        };
        let (na, nb) = (self.light_nodes[a as usize], self.light_nodes[b as usize]);
        let ((pa, ia), (pb, ib)) = (at(&na), at(&nb));
        let (wa, wb) = (ia.element_sum().max(0.0), ib.element_sum().max(0.0));
        let centre = if wa + wb > 0.0 {
            (pa * wa + pb * wb) / (wa + wb)
        } else {
            (pa + pb) * 0.5
        };
        let radius = (pa.distance(centre) + na.radius).max(pb.distance(centre) + nb.radius);
        self.light_nodes.push(LightNode {
            input: LightInput::Point {
                position: centre,
                intensity: ia + ib,
            },
            children: Some([a, b]),
            radius,
        });
        (self.light_nodes.len() - 1) as u32
    }
}

/// Checks a given point-light tree: every leaf a point light of `lights`,
/// every point light exactly once, every node reached once.
fn check_light_tree(t: &VolumeTree, lights: &[LightInput]) -> Result<(), SolverError> {
    let bad = |why: String| Err(SolverError::InvalidVolumeTree(format!("light tree: {why}")));
    let mut seen = vec![false; lights.len()];
    let mut nodes = vec![false; t.nodes.len()];
    let mut stack: Vec<VolumeChild> = t.root.into_iter().collect();
    while let Some(c) = stack.pop() {
        match c {
            VolumeChild::Surface(i) => match (seen.get_mut(i as usize), lights.get(i as usize)) {
                (Some(s), Some(LightInput::Point { .. })) if !*s => *s = true,
                (Some(true), _) => return bad(format!("light {i} appears twice")),
                (Some(_), Some(_)) => return bad(format!("light {i} is not a point light")),
                _ => return bad(format!("light {i} out of range ({} lights)", lights.len())),
            },
            VolumeChild::Volume(v) => match nodes.get_mut(v as usize) {
                Some(n) if !*n => {
                    *n = true;
                    stack.extend(t.nodes[v as usize]);
                }
                Some(_) => return bad(format!("node {v} is reached twice")),
                None => return bad(format!("node {v} out of range ({} nodes)", t.nodes.len())),
            },
        }
    }
    for (i, l) in lights.iter().enumerate() {
        if matches!(l, LightInput::Point { .. }) && !seen[i] {
            return bad(format!("point light {i} is not in the tree"));
        }
    }
    Ok(())
}
