//! Stage 2c of the light baker: patch refinement below the input triangles.
//!
//! A [`PatchMesh`] is built over one connected triangle set (a surface) from
//! plain position and index slices. Every input triangle is the root of a
//! binary patch tree; [`PatchMesh::split`] cuts a leaf patch in two along a
//! straight line, chosen by a [`SplitRule`]:
//!
//! - [`SplitRule::Bsp`] (thesis §4.4.2): the line perpendicular to the long
//!   side of the patch's minimum-area enclosing rectangle (rotating
//!   calipers), through its middle, then moved onto a boundary vertex on
//!   each side when one lies within the snap tolerance. Long, thin input
//!   triangles become well-shaped patches, and snapping to the vertices that
//!   neighbours already made keeps t-vertices few.
//! - [`SplitRule::Regular`]: quadtree midpoint refinement, for comparison:
//!   three cuts through edge midpoints give the four similar sub-triangles
//!   (the tree stays binary: a trapezoid and a parallelogram are the two
//!   intermediate patches).
//!
//! Patches are convex polygons. The leaves live in a half-edge mesh over
//! the whole triangle set, updated at every split: a cut that ends inside an
//! edge splits that edge for the neighbour too (where it becomes a
//! t-vertex). [`PatchMesh::triangulate`] turns the current leaves into a
//! watertight triangle mesh with no t-vertices at any time, by a constrained
//! Delaunay triangulation of each leaf with its boundary chain as
//! constraints (spade).
//!
//! Validators: [`PatchMesh::check`] proves that the leaves tile every input
//! triangle exactly (convex, counter-clockwise leaves whose half-edges
//! cancel inside the triangle, and areas that sum to it);
//! [`Triangulation::check_watertight`] proves the output conforming.
//!
//! ```
//! use glam::Vec3;
//! use patchmesh::{PatchMesh, SplitRule};
//! // A long, thin triangle and its neighbour.
//! let p = [Vec3::ZERO, Vec3::new(100.0, 0.0, 0.0), Vec3::new(0.0, 1.0, 0.0), Vec3::new(100.0, 1.0, 0.0)];
//! let t = [[0, 1, 2], [1, 3, 2]];
//! let mut mesh = PatchMesh::new(&p, &t).unwrap();
//! let rule = SplitRule::Bsp { snap: 0.2 };
//! let [a, _b] = mesh.split(0, rule).unwrap();
//! mesh.split(a, rule).unwrap();
//! mesh.check().unwrap();
//! let out = mesh.triangulate();
//! out.check_watertight(&mesh).unwrap();
//! // The cut across the long side split the shared edge: the neighbour is
//! // triangulated through that vertex too.
//! assert!(out.triangles.len() > 4);
//! ```

use std::collections::HashMap;

use glam::{DVec2, DVec3, Vec3};

mod triangulate;

pub use triangulate::Triangulation;

/// "No index".
pub const NONE: u32 = u32::MAX;

/// How a leaf patch is cut.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SplitRule {
    /// Cut perpendicular to the long side of the minimum-area enclosing
    /// rectangle at its middle; on each side, snap the cut to the boundary
    /// vertex nearest to the line when it is within `snap` × the rectangle's
    /// long side (0 never snaps; 0.5 may move the cut anywhere).
    Bsp {
        /// Snap tolerance, a fraction of the rectangle's long side.
        snap: f64,
    },
    /// Quadtree midpoint refinement (the shape of the input triangle is kept).
    Regular,
}

impl Default for SplitRule {
    fn default() -> Self {
        SplitRule::Bsp { snap: DEFAULT_SNAP }
    }
}

/// The default snap tolerance of [`SplitRule::Bsp`] (see `docs/patchmesh.md`
/// for how it was chosen).
pub const DEFAULT_SNAP: f64 = 0.2;

/// What [`PatchMesh`] refuses.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PatchError {
    /// An index past the positions.
    #[error("triangle {triangle} uses vertex {vertex}, but there are {count} positions")]
    VertexOutOfRange {
        /// The triangle.
        triangle: u32,
        /// The bad index.
        vertex: u32,
        /// How many positions there are.
        count: usize,
    },
    /// A NaN or infinite coordinate.
    #[error("triangle {0} has a non-finite vertex position")]
    NonFinite(u32),
    /// A triangle without area.
    #[error("triangle {0} is degenerate (no area)")]
    Degenerate(u32),
    /// A patch index past the patches.
    #[error("patch {0} does not exist")]
    NoSuchPatch(u32),
    /// The patch cannot be cut into two patches with area (it is too thin
    /// or too small for floating point).
    #[error("patch {0} cannot be split further")]
    Unsplittable(u32),
}

/// One patch: an input triangle or a convex piece of one.
#[derive(Clone, Debug)]
pub struct Patch {
    /// The input triangle it lies in.
    pub triangle: u32,
    /// The patch it was cut from (`NONE` for an input triangle).
    pub parent: u32,
    /// Its two halves once split (`[NONE; 2]` while a leaf).
    pub children: [u32; 2],
    /// Area (in the positions' units squared).
    pub area: f64,
    /// Cuts between it and its input triangle (0 for the triangle).
    pub depth: u32,
    corner_start: u32,
    corner_len: u32,
    /// A half-edge of its boundary while it is a leaf.
    edge: u32,
    /// Once split: the cut line `n · p = offset` in the triangle's frame;
    /// child 0 lies on the side where `n · p ≥ offset`.
    cut: (DVec2, f64),
    /// Position in the regular refinement pattern (0 triangle, 1 trapezoid,
    /// 2 parallelogram).
    stage: u8,
}

impl Patch {
    /// Whether it has no children.
    pub fn is_leaf(&self) -> bool {
        self.children[0] == NONE
    }
}

/// Orthonormal frame of an input triangle's plane.
#[derive(Clone, Copy, Debug)]
struct Frame {
    origin: DVec3,
    e1: DVec3,
    e2: DVec3,
    normal: DVec3,
    /// Longest edge.
    scale: f64,
}

/// Patch hierarchies over one triangle set, with a half-edge mesh of the
/// current leaves. See the crate documentation.
#[derive(Clone, Debug)]
pub struct PatchMesh {
    positions: Vec<DVec3>,
    /// Caller's vertex id of each of the first `input_vertices.len()` vertices.
    input_vertices: Vec<u32>,
    frames: Vec<Frame>,
    patches: Vec<Patch>,
    corners: Vec<u32>,
    he_origin: Vec<u32>,
    he_next: Vec<u32>,
    he_twin: Vec<u32>,
    he_face: Vec<u32>,
}

/// Where a cut line meets the corner polygon.
#[derive(Clone, Copy, Debug)]
enum Crossing {
    /// At corner `i`.
    Corner(usize),
    /// Inside the corner edge `i → i + 1`, at parameter `t`.
    Edge(usize, f64),
}

/// A cut end point after snapping.
#[derive(Clone, Copy, Debug)]
enum End {
    /// An existing boundary vertex, on corner edge `chain` (or a corner).
    Vertex { vertex: u32, chain: usize },
    /// A new vertex splitting the boundary half-edge `he`, at parameter `t`
    /// of corner edge `chain`.
    New { he: u32, chain: usize, t: f64 },
}

fn polygon_area(p: &[DVec2]) -> f64 {
    let n = p.len();
    (0..n).map(|i| p[i].perp_dot(p[(i + 1) % n])).sum::<f64>() * 0.5
}

impl PatchMesh {
    /// One patch tree per triangle of `triangles` (indices into
    /// `positions`), patch `i` being triangle `i`; the leaves' half-edge mesh
    /// joins triangles that share an edge (in either orientation).
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<Self, PatchError> {
        let mut local: HashMap<u32, u32> = HashMap::new();
        let mut mesh = PatchMesh {
            positions: Vec::new(),
            input_vertices: Vec::new(),
            frames: Vec::with_capacity(triangles.len()),
            patches: Vec::with_capacity(triangles.len()),
            corners: Vec::with_capacity(triangles.len() * 3),
            he_origin: Vec::with_capacity(triangles.len() * 3),
            he_next: Vec::with_capacity(triangles.len() * 3),
            he_twin: Vec::with_capacity(triangles.len() * 3),
            he_face: Vec::with_capacity(triangles.len() * 3),
        };
        let mut edges: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
        for (ti, tri) in triangles.iter().enumerate() {
            let ti = ti as u32;
            let mut ids = [0u32; 3];
            for (k, &v) in tri.iter().enumerate() {
                let p = *positions.get(v as usize).ok_or(PatchError::VertexOutOfRange {
                    triangle: ti,
                    vertex: v,
                    count: positions.len(),
                })?;
                if !p.is_finite() {
                    return Err(PatchError::NonFinite(ti));
                }
                ids[k] = *local.entry(v).or_insert_with(|| {
                    mesh.positions.push(p.as_dvec3());
                    mesh.input_vertices.push(v);
                    mesh.positions.len() as u32 - 1
                });
            }
            let [a, b, c] = ids.map(|i| mesh.positions[i as usize]);
            let n = (b - a).cross(c - a);
            let scale = (b - a).length().max((c - b).length()).max((a - c).length());
            if !(n.length() > 0.0) || ids[0] == ids[1] || ids[1] == ids[2] || ids[0] == ids[2] {
                return Err(PatchError::Degenerate(ti));
            }
            let normal = n.normalize();
            let e1 = (b - a).normalize();
            mesh.frames.push(Frame {
                origin: a,
                e1,
                e2: normal.cross(e1),
                normal,
                scale,
            });
            let base = mesh.he_origin.len() as u32;
            for k in 0..3u32 {
                mesh.he_origin.push(ids[k as usize]);
                mesh.he_next.push(base + (k + 1) % 3);
                mesh.he_twin.push(NONE);
                mesh.he_face.push(ti);
                let (u, v) = (ids[k as usize], ids[(k as usize + 1) % 3]);
                edges.entry((u.min(v), u.max(v))).or_default().push(base + k);
            }
            let corner_start = mesh.corners.len() as u32;
            mesh.corners.extend(ids);
            mesh.patches.push(Patch {
                triangle: ti,
                parent: NONE,
                children: [NONE; 2],
                area: n.length() * 0.5,
                depth: 0,
                corner_start,
                corner_len: 3,
                edge: base,
                cut: (DVec2::ZERO, 0.0),
                stage: 0,
            });
        }
        // Twins: edges shared by exactly two triangles (non-manifold edges
        // stay boundaries: a cut there is not carried across).
        let mut shared: Vec<_> = edges.into_values().filter(|h| h.len() == 2).collect();
        shared.sort_unstable();
        for h in shared {
            mesh.he_twin[h[0] as usize] = h[1];
            mesh.he_twin[h[1] as usize] = h[0];
        }
        Ok(mesh)
    }

    /// All patches; `0..triangle_count()` are the input triangles.
    pub fn patches(&self) -> &[Patch] {
        &self.patches
    }

    /// Number of input triangles.
    pub fn triangle_count(&self) -> usize {
        self.frames.len()
    }

    /// Number of vertices (input vertices first, then those cuts made).
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// A vertex's position.
    pub fn position(&self, v: u32) -> DVec3 {
        self.positions[v as usize]
    }

    /// Number of input vertices (they come first).
    pub fn input_vertex_count(&self) -> usize {
        self.input_vertices.len()
    }

    /// The caller's index of an input vertex; `None` for a vertex a cut made.
    pub fn input_vertex(&self, v: u32) -> Option<u32> {
        self.input_vertices.get(v as usize).copied()
    }

    /// Unit normal of input triangle `t` (counter-clockwise winding).
    pub fn normal(&self, t: u32) -> DVec3 {
        self.frames[t as usize].normal
    }

    /// Corner vertices of a patch, counter-clockwise (its convex outline,
    /// without the t-vertices on its sides).
    pub fn corners(&self, p: u32) -> &[u32] {
        let pa = &self.patches[p as usize];
        &self.corners[pa.corner_start as usize..(pa.corner_start + pa.corner_len) as usize]
    }

    /// Corner positions of a patch.
    pub fn corner_positions(&self, p: u32) -> Vec<DVec3> {
        self.corners(p).iter().map(|&v| self.positions[v as usize]).collect()
    }

    /// Area centroid of a patch.
    pub fn centroid(&self, p: u32) -> DVec3 {
        let c = self.corner_positions(p);
        let (mut sum, mut area) = (DVec3::ZERO, 0.0);
        for i in 1..c.len() - 1 {
            let a = (c[i] - c[0]).cross(c[i + 1] - c[0]).length();
            sum += (c[0] + c[i] + c[i + 1]) * (a / 3.0);
            area += a;
        }
        if area > 0.0 {
            sum / area
        } else {
            c.iter().sum::<DVec3>() / c.len() as f64
        }
    }

    /// A point of patch `p`, uniform by area for `(s, t)` uniform in the unit square.
    pub fn sample(&self, p: u32, s: f64, t: f64) -> DVec3 {
        let c = self.corner_positions(p);
        let areas: Vec<f64> = (1..c.len() - 1)
            .map(|i| (c[i] - c[0]).cross(c[i + 1] - c[0]).length())
            .collect();
        let total: f64 = areas.iter().sum();
        let mut target = s * total;
        let mut k = 0;
        while k + 1 < areas.len() && target > areas[k] {
            target -= areas[k];
            k += 1;
        }
        let within = if areas[k] > 0.0 {
            (target / areas[k]).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let su = within.sqrt();
        c[0] * (1.0 - su) + c[k + 1] * (su * (1.0 - t)) + c[k + 2] * (su * t)
    }

    fn to2d(&self, tri: u32, p: DVec3) -> DVec2 {
        let f = &self.frames[tri as usize];
        let d = p - f.origin;
        DVec2::new(d.dot(f.e1), d.dot(f.e2))
    }

    fn v2d(&self, tri: u32, v: u32) -> DVec2 {
        self.to2d(tri, self.positions[v as usize])
    }

    /// The leaf below `p` that holds point `x` (object space, projected
    /// onto the triangle's plane), following the cuts.
    pub fn locate(&self, mut p: u32, x: DVec3) -> u32 {
        let Some(pa) = self.patches.get(p as usize) else {
            return p;
        };
        let q = self.to2d(pa.triangle, x);
        while !self.patches[p as usize].is_leaf() {
            let pa = &self.patches[p as usize];
            let (n, off) = pa.cut;
            p = pa.children[usize::from(n.dot(q) < off)];
        }
        p
    }

    /// The leaves below patch `p` (itself if it is one), in tree order.
    pub fn leaves(&self, p: u32) -> Vec<u32> {
        let mut out = Vec::new();
        let mut stack = vec![p];
        while let Some(q) = stack.pop() {
            let pa = &self.patches[q as usize];
            if pa.is_leaf() {
                out.push(q);
            } else {
                stack.push(pa.children[1]);
                stack.push(pa.children[0]);
            }
        }
        out
    }

    /// A leaf's boundary half-edges in order, starting at its first corner.
    fn boundary(&self, p: u32) -> Vec<u32> {
        let pa = &self.patches[p as usize];
        let first = self.corners[pa.corner_start as usize];
        let mut h = pa.edge;
        let mut out = Vec::new();
        // Rotate to the first corner.
        let mut guard = 0;
        while self.he_origin[h as usize] != first {
            h = self.he_next[h as usize];
            guard += 1;
            if guard > 1 << 20 {
                break;
            }
        }
        let start = h;
        loop {
            out.push(h);
            h = self.he_next[h as usize];
            if h == start || out.len() > 1 << 20 {
                break;
            }
        }
        out
    }

    /// A leaf's boundary vertices in order, t-vertices included.
    pub fn boundary_vertices(&self, p: u32) -> Vec<u32> {
        self.boundary(p).iter().map(|&h| self.he_origin[h as usize]).collect()
    }

    fn new_vertex(&mut self, p: DVec3) -> u32 {
        self.positions.push(p);
        self.positions.len() as u32 - 1
    }

    fn new_he(&mut self, origin: u32, next: u32, face: u32) -> u32 {
        self.he_origin.push(origin);
        self.he_next.push(next);
        self.he_twin.push(NONE);
        self.he_face.push(face);
        self.he_origin.len() as u32 - 1
    }

    /// Splits half-edge `h` (and its twin) at new vertex `w`.
    fn split_edge(&mut self, h: u32, w: u32) {
        let a = self.he_origin[h as usize];
        let h2 = self.new_he(w, self.he_next[h as usize], self.he_face[h as usize]);
        self.he_next[h as usize] = h2;
        let g = self.he_twin[h as usize];
        if g == NONE {
            return;
        }
        let g2 = self.new_he(w, self.he_next[g as usize], self.he_face[g as usize]);
        self.he_next[g as usize] = g2;
        let pairs = if self.he_origin[g as usize] == a {
            [(h, g), (h2, g2)]
        } else {
            [(h, g2), (h2, g)]
        };
        for (x, y) in pairs {
            self.he_twin[x as usize] = y;
            self.he_twin[y as usize] = x;
        }
    }

    /// Cuts leaf `p` in two by `rule` and returns the halves (child 0 on
    /// the positive side of the cut); a patch already split returns its
    /// children. Fails for a patch too thin to cut.
    pub fn split(&mut self, p: u32, rule: SplitRule) -> Result<[u32; 2], PatchError> {
        let pa = self.patches.get(p as usize).ok_or(PatchError::NoSuchPatch(p))?;
        if !pa.is_leaf() {
            return Ok(pa.children);
        }
        let tri = pa.triangle;
        let corners: Vec<u32> = self.corners(p).to_vec();
        let c2: Vec<DVec2> = corners.iter().map(|&v| self.v2d(tri, v)).collect();
        let k = c2.len();
        let extent = c2
            .iter()
            .flat_map(|a| c2.iter().map(move |b| (*a - *b).length()))
            .fold(0.0, f64::max);
        if !(extent > 0.0) {
            return Err(PatchError::Unsplittable(p));
        }
        // The cut line n · x = off, and the snap tolerance.
        let (n, off, tol, stage_pts) = match rule {
            SplitRule::Bsp { snap } => {
                let dir = facecluster::min_area_rect_direction(&c2);
                let perp = dir.perp();
                let span = |u: DVec2| {
                    c2.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                        (lo.min(p.dot(u)), hi.max(p.dot(u)))
                    })
                };
                let (a, b) = (span(dir), span(perp));
                let (u, (lo, hi)) = if a.1 - a.0 >= b.1 - b.0 { (dir, a) } else { (perp, b) };
                (u, (lo + hi) * 0.5, snap.clamp(0.0, 0.5) * (hi - lo), None)
            }
            SplitRule::Regular => {
                let mid = |i: usize, j: usize| (c2[i % k] + c2[j % k]) * 0.5;
                let stage = pa.stage;
                let (pa, pb) = match (stage, k) {
                    (0, 3) => (mid(0, 1), mid(0, 2)),
                    (1, 4) => (c2[0], mid(1, 2)),
                    (2, 4) => (c2[1], c2[3]),
                    // A patch not made by regular refinement: halve it
                    // across its first corner edge's middle and the opposite side.
                    _ => (mid(0, 1), mid(k / 2, k / 2 + 1)),
                };
                let n = (pb - pa).perp().normalize_or_zero();
                if n == DVec2::ZERO {
                    return Err(PatchError::Unsplittable(p));
                }
                (n, n.dot(pa), 1e-9 * extent, Some(stage))
            }
        };
        let ends = self
            .cut_ends(p, &corners, &c2, n, off, tol, true)
            .or_else(|| self.cut_ends(p, &corners, &c2, n, off, 0.0, false))
            .ok_or(PatchError::Unsplittable(p))?;
        // Apply: new vertices first, then the diagonal.
        let mut verts = [0u32; 2];
        let mut chains = [0usize; 2];
        for (i, e) in ends.iter().enumerate() {
            match *e {
                End::Vertex { vertex, chain } => {
                    verts[i] = vertex;
                    chains[i] = chain;
                }
                End::New { he, chain, t } => {
                    let (a, b) = (
                        self.positions[corners[chain] as usize],
                        self.positions[corners[(chain + 1) % k] as usize],
                    );
                    let w = self.new_vertex(a + (b - a) * t);
                    self.split_edge(he, w);
                    verts[i] = w;
                    chains[i] = chain;
                }
            }
        }
        let bnd = self.boundary(p);
        let find = |me: &Self, v: u32| bnd.iter().copied().find(|&h| me.he_origin[h as usize] == v);
        // `boundary` was taken after the edge splits, so both are on it.
        let (Some(hu), Some(hv)) = (find(self, verts[0]), find(self, verts[1])) else {
            return Err(PatchError::Unsplittable(p));
        };
        let prev = |me: &Self, h: u32| {
            let mut q = h;
            while me.he_next[q as usize] != h {
                q = me.he_next[q as usize];
            }
            q
        };
        let (pu, pv) = (prev(self, hu), prev(self, hv));
        let ca = self.patches.len() as u32;
        let cb = ca + 1;
        let x = self.new_he(verts[0], hv, ca);
        let y = self.new_he(verts[1], hu, cb);
        self.he_twin[x as usize] = y;
        self.he_twin[y as usize] = x;
        self.he_next[pu as usize] = x;
        self.he_next[pv as usize] = y;
        for (start, face) in [(x, ca), (y, cb)] {
            let mut h = start;
            loop {
                self.he_face[h as usize] = face;
                h = self.he_next[h as usize];
                if h == start {
                    break;
                }
            }
        }
        // Corner lists: cycle x runs v0 → v1 → (corners after v1's chain) → v0.
        let walk = |from: usize, from_v: u32, to: usize, to_v: u32, to_corner: bool| {
            // from_v, then the corners after position `from` up to `to_v`.
            let mut list = vec![from_v];
            let mut i = (from + 1) % k;
            let stop = if to_corner { to } else { (to + 1) % k };
            while i != stop {
                list.push(corners[i]);
                i = (i + 1) % k;
            }
            list.push(to_v);
            list.dedup();
            if list.len() > 1 && list.first() == list.last() {
                list.pop();
            }
            list
        };
        // Normalise each end to (chain index, whether it sits on corner `chain`).
        let norm = |v: u32, chain: usize| -> (usize, bool) {
            if corners[chain] == v {
                (chain, true)
            } else if corners[(chain + 1) % k] == v {
                ((chain + 1) % k, true)
            } else {
                (chain, false)
            }
        };
        let (i0, c0) = norm(verts[0], chains[0]);
        let (i1, c1) = norm(verts[1], chains[1]);
        // Cycle x: v0 → v1, then from v1 along the boundary to v0.
        let list_x = walk(i1, verts[1], i0, verts[0], c0);
        let list_y = walk(i0, verts[0], i1, verts[1], c1);
        let mut lists = [list_x, list_y];
        // Regular refinement keeps its pattern: rotate so the next cut is known.
        let mut stages = [0u8, 0u8];
        if let Some(stage) = stage_pts {
            let has = |l: &[u32], v: u32| l.contains(&v);
            let rot = |l: &mut Vec<u32>, v: u32| {
                if let Some(i) = l.iter().position(|&x| x == v) {
                    l.rotate_left(i);
                }
            };
            let (kc, other) = if lists[0].len() == 3 && has(&lists[0], corners[stage_corner(stage)]) {
                (0, 1)
            } else {
                (1, 0)
            };
            match stage {
                0 if k == 3 => {
                    rot(&mut lists[kc], corners[0]);
                    rot(&mut lists[other], verts[0]);
                    stages[other] = 1;
                }
                1 if k == 4 => {
                    rot(&mut lists[kc], corners[0]);
                    rot(&mut lists[other], corners[0]);
                    stages[other] = 2;
                }
                2 if k == 4 => {
                    rot(&mut lists[kc], corners[1]);
                    rot(&mut lists[other], corners[0]);
                }
                _ => {}
            }
        }
        let mut kids = [ca, cb];
        let depth = self.patches[p as usize].depth + 1;
        for (li, list) in lists.iter().enumerate() {
            let area = polygon_area(&list.iter().map(|&v| self.v2d(tri, v)).collect::<Vec<_>>());
            let corner_start = self.corners.len() as u32;
            self.corners.extend(list);
            self.patches.push(Patch {
                triangle: tri,
                parent: p,
                children: [NONE; 2],
                area: area.abs(),
                depth,
                corner_start,
                corner_len: list.len() as u32,
                edge: if li == 0 { x } else { y },
                cut: (DVec2::ZERO, 0.0),
                stage: stages[li],
            });
        }
        // The cut as made (snapping moves it off the candidate line);
        // child 0 on its positive side.
        let (q0, q1) = (self.v2d(tri, verts[0]), self.v2d(tri, verts[1]));
        let n = (q1 - q0).perp().normalize_or_zero();
        let off = n.dot(q0);
        let side = |me: &Self, c: u32| n.dot(me.to2d(tri, me.centroid(c))) - off;
        if side(self, ca) < side(self, cb) {
            kids = [cb, ca];
        }
        let pa = &mut self.patches[p as usize];
        pa.children = kids;
        pa.edge = NONE;
        pa.cut = (n, off);
        Ok(kids)
    }

    /// Where the line `n · x = off` cuts leaf `p`, with each end snapped to
    /// a boundary vertex within `tol` of the line; `None` when the line
    /// misses or a snapped cut would leave a half with almost no area.
    /// Ends within a billionth of the patch's size of a vertex always snap
    /// to it (a new vertex there would only make slivers).
    #[allow(clippy::too_many_arguments)]
    fn cut_ends(
        &self,
        p: u32,
        corners: &[u32],
        c2: &[DVec2],
        n: DVec2,
        off: f64,
        tol: f64,
        snapping: bool,
    ) -> Option<[End; 2]> {
        let tri = self.patches[p as usize].triangle;
        let k = corners.len();
        let scale = c2.iter().map(|q| q.length()).fold(0.0, f64::max).max(1e-300);
        let zero = 1e-13 * scale.max(self.frames[tri as usize].scale);
        let size = (0..k).map(|i| (c2[i] - c2[(i + 1) % k]).length()).fold(0.0, f64::max);
        let near = 1e-9 * size;
        let tol = tol.max(near);
        let d: Vec<f64> = c2.iter().map(|q| n.dot(*q) - off).collect();
        let is_zero = |x: f64| x.abs() <= zero;
        let mut crossings = Vec::with_capacity(2);
        for i in 0..k {
            let j = (i + 1) % k;
            if is_zero(d[i]) {
                crossings.push(Crossing::Corner(i));
            } else if !is_zero(d[j]) && (d[i] > 0.0) != (d[j] > 0.0) {
                crossings.push(Crossing::Edge(i, d[i] / (d[i] - d[j])));
            }
        }
        if crossings.len() != 2 {
            return None;
        }
        let bnd = self.boundary(p);
        // Boundary half-edges by corner edge (chain).
        let mut chain_of = Vec::with_capacity(bnd.len());
        let mut ci = 0usize;
        for &h in &bnd {
            if ci + 1 < k && self.he_origin[h as usize] == corners[ci + 1] {
                ci += 1;
            }
            chain_of.push(ci);
        }
        let mut ends = [End::Vertex { vertex: 0, chain: 0 }; 2];
        for (slot, c) in crossings.iter().enumerate() {
            ends[slot] = match *c {
                Crossing::Corner(i) => End::Vertex {
                    vertex: corners[i],
                    chain: i,
                },
                Crossing::Edge(i, t) => {
                    // The chain's vertices: corner i, its t-vertices, corner i + 1.
                    let hs: Vec<u32> = bnd
                        .iter()
                        .zip(&chain_of)
                        .filter(|(_, &c)| c == i)
                        .map(|(&h, _)| h)
                        .collect();
                    let a = c2[i];
                    let ab = c2[(i + 1) % k] - a;
                    let len2 = ab.length_squared().max(1e-300);
                    let param = |v: u32| (self.v2d(tri, v) - a).dot(ab) / len2;
                    let mut best: Option<(f64, u32)> = None;
                    let mut chain_vs: Vec<u32> = hs.iter().map(|&h| self.he_origin[h as usize]).collect();
                    chain_vs.push(corners[(i + 1) % k]);
                    for &v in &chain_vs {
                        let dist = (n.dot(self.v2d(tri, v)) - off).abs();
                        if dist <= tol && best.is_none_or(|b| dist < b.0) {
                            best = Some((dist, v));
                        }
                    }
                    match best {
                        Some((_, v)) => End::Vertex { vertex: v, chain: i },
                        None => {
                            // A point on the chain next to a vertex is that vertex.
                            let x = a + ab * t;
                            if let Some(&v) = chain_vs.iter().find(|&&v| (self.v2d(tri, v) - x).length() <= near) {
                                ends[slot] = End::Vertex { vertex: v, chain: i };
                                continue;
                            }
                            // The sub-edge holding t.
                            let mut he = hs[0];
                            for &h in &hs {
                                if param(self.he_origin[h as usize]) <= t {
                                    he = h;
                                }
                            }
                            End::New { he, chain: i, t }
                        }
                    }
                }
            };
        }
        // Reject cuts that leave a half (almost) empty.
        let pos = |e: &End| match *e {
            End::Vertex { vertex, .. } => self.v2d(tri, vertex),
            End::New { chain, t, .. } => c2[chain] + (c2[(chain + 1) % k] - c2[chain]) * t,
        };
        let (p0, p1) = (pos(&ends[0]), pos(&ends[1]));
        if (p0 - p1).length() <= zero {
            return None;
        }
        let m = (p1 - p0).perp();
        let total = polygon_area(c2).abs();
        let mut side_area = [0.0f64; 2];
        // Area on each side of the actual (snapped) cut, by clipping.
        for (s, sign) in [(0usize, 1.0f64), (1, -1.0)] {
            let mut poly = Vec::new();
            for i in 0..k {
                let (a, b) = (c2[i], c2[(i + 1) % k]);
                let (da, db) = (sign * m.dot(a - p0), sign * m.dot(b - p0));
                if da >= 0.0 {
                    poly.push(a);
                }
                if (da >= 0.0) != (db >= 0.0) {
                    poly.push(a + (b - a) * (da / (da - db)));
                }
            }
            if poly.len() >= 3 {
                side_area[s] = polygon_area(&poly).abs();
            }
        }
        let min_frac = if snapping { 0.02 } else { 1e-9 };
        if side_area.iter().any(|&a| a < min_frac * total) {
            return None;
        }
        Some(ends)
    }

    /// Number of distinct t-vertices among the current leaves: vertices on
    /// a leaf's side that are not corners of that leaf.
    pub fn t_vertex_count(&self) -> usize {
        let mut t = vec![false; self.positions.len()];
        for p in 0..self.patches.len() as u32 {
            if !self.patches[p as usize].is_leaf() {
                continue;
            }
            let corners = self.corners(p);
            for v in self.boundary_vertices(p) {
                if !corners.contains(&v) {
                    t[v as usize] = true;
                }
            }
        }
        t.iter().filter(|&&x| x).count()
    }

    /// Number of leaves.
    pub fn leaf_count(&self) -> usize {
        self.patches.iter().filter(|p| p.is_leaf()).count()
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.positions.capacity() * 24
            + self.input_vertices.capacity() * 4
            + self.frames.capacity() * std::mem::size_of::<Frame>()
            + self.patches.capacity() * std::mem::size_of::<Patch>()
            + self.corners.capacity() * 4
            + (self.he_origin.capacity() + self.he_next.capacity() + self.he_twin.capacity() + self.he_face.capacity())
                * 4
    }

    /// Proves that the leaves tile every input triangle exactly: each leaf
    /// is convex and counter-clockwise, its boundary a closed half-edge
    /// cycle of its own, with every t-vertex on a corner edge; inside a
    /// triangle every half-edge has its twin on another leaf of the same
    /// triangle, and the rest lie on the triangle's sides; the leaf areas
    /// sum to the triangle's. (Oriented convex pieces whose boundaries
    /// cancel up to the triangle's cover each point exactly once.)
    pub fn check(&self) -> Result<(), String> {
        let mut leaf_area = vec![0.0f64; self.frames.len()];
        for p in 0..self.patches.len() as u32 {
            let pa = &self.patches[p as usize];
            if !pa.is_leaf() {
                if pa.edge != NONE {
                    return Err(format!("patch {p} is split but still owns a boundary"));
                }
                continue;
            }
            let tri = pa.triangle;
            let f = &self.frames[tri as usize];
            let tol = 1e-9 * f.scale;
            let corners = self.corners(p);
            let c2: Vec<DVec2> = corners.iter().map(|&v| self.v2d(tri, v)).collect();
            let k = c2.len();
            for i in 0..k {
                let turn = (c2[(i + 1) % k] - c2[i]).perp_dot(c2[(i + 2) % k] - c2[(i + 1) % k]);
                let l = (c2[(i + 1) % k] - c2[i]).length() * (c2[(i + 2) % k] - c2[(i + 1) % k]).length();
                if !(turn > -1e-9 * l) {
                    return Err(format!(
                        "leaf {p} of triangle {tri} is not convex and counter-clockwise at corner {}",
                        (i + 1) % k
                    ));
                }
            }
            let bnd = self.boundary(p);
            let vs: Vec<u32> = bnd.iter().map(|&h| self.he_origin[h as usize]).collect();
            let mut ci = 0;
            for (j, &h) in bnd.iter().enumerate() {
                if self.he_face[h as usize] != p {
                    return Err(format!(
                        "half-edge {h} on leaf {p}'s boundary names face {}",
                        self.he_face[h as usize]
                    ));
                }
                let v = vs[j];
                if ci < k && v == corners[ci] {
                    ci += 1;
                    continue;
                }
                // A t-vertex: on the corner edge it interrupts.
                let (a, b) = (c2[ci - 1], c2[ci % k]);
                let q = self.v2d(tri, v);
                let dist = (b - a).perp_dot(q - a).abs() / (b - a).length().max(1e-300);
                if dist > tol {
                    return Err(format!("t-vertex {v} of leaf {p} is {dist:e} off its side"));
                }
            }
            if ci != k {
                return Err(format!("leaf {p}'s boundary misses corners ({ci} of {k} found)"));
            }
            leaf_area[tri as usize] += polygon_area(&c2);
            // Twins inside the triangle; the rest on its sides.
            let tri_corners = self.corners(tri);
            let t2: Vec<DVec2> = tri_corners.iter().map(|&v| self.v2d(tri, v)).collect();
            for (j, &h) in bnd.iter().enumerate() {
                let (u, w) = (vs[j], vs[(j + 1) % vs.len()]);
                let g = self.he_twin[h as usize];
                let twin_here = g != NONE && self.patches[self.he_face[g as usize] as usize].triangle == tri;
                if twin_here {
                    let (gu, gw) = (
                        self.he_origin[g as usize],
                        self.he_origin[self.he_next[g as usize] as usize],
                    );
                    if (gu, gw) != (w, u) {
                        return Err(format!("half-edge {h} ({u}→{w}) and its twin ({gu}→{gw}) disagree"));
                    }
                    if self.he_twin[g as usize] != h {
                        return Err(format!("half-edge {h}'s twin does not point back"));
                    }
                    continue;
                }
                let on_side = (0..3).any(|s| {
                    let (a, b) = (t2[s], t2[(s + 1) % 3]);
                    let l = (b - a).length();
                    [u, w]
                        .iter()
                        .all(|&x| (b - a).perp_dot(self.v2d(tri, x) - a).abs() / l <= tol)
                });
                if !on_side {
                    return Err(format!(
                        "half-edge {h} ({u}→{w}) of leaf {p} has no twin inside triangle {tri}"
                    ));
                }
            }
        }
        for (t, &a) in leaf_area.iter().enumerate() {
            let want = self.patches[t].area;
            if (a - want).abs() > 1e-9 * want {
                return Err(format!("leaves of triangle {t} cover {a:e}, the triangle {want:e}"));
            }
        }
        Ok(())
    }
}

/// Which corner a regular stage's corner child keeps.
fn stage_corner(stage: u8) -> usize {
    match stage {
        0 => 0,
        1 => 1,
        _ => 2,
    }
}
