//! The leaves as a conforming triangle mesh: each convex leaf triangulated
//! (constrained Delaunay through spade, or a fan where that fails) with
//! every vertex on its boundary kept, so that no t-vertex or crack remains.

use super::*;

impl PatchMesh {
    /// Triangulates the current leaves: each leaf by a constrained Delaunay
    /// triangulation of its boundary (t-vertices included, its sides as
    /// constraints), so neighbours share every vertex on their common
    /// sides. Leaves spade cannot triangulate (coordinates below its range)
    /// get a fan over their boundary instead, counted in `fallbacks`.
    pub fn triangulate(&self) -> Triangulation {
        let mut out = Triangulation::default();
        for p in 0..self.patches.len() as u32 {
            if !self.patches[p as usize].is_leaf() {
                continue;
            }
            let vs = self.boundary_vertices(p);
            let before = out.triangles.len();
            if vs.len() == 3 {
                out.triangles.push([vs[0], vs[1], vs[2]]);
            } else if !self.cdt_leaf(p, &vs, &mut out.triangles) {
                out.triangles.truncate(before);
                out.fallbacks += 1;
                self.fan_leaf(p, &vs, &mut out.triangles);
            }
            out.patch.resize(out.triangles.len(), p);
        }
        out
    }

    fn cdt_leaf(&self, p: u32, vs: &[u32], tris: &mut Vec<[u32; 3]>) -> bool {
        use spade::handles::FixedVertexHandle;
        use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation as _};
        let pa = &self.patches[p as usize];
        let tri = pa.triangle;
        let q: Vec<DVec2> = vs.iter().map(|&v| self.v2d(tri, v)).collect();
        let centre = q.iter().sum::<DVec2>() / q.len() as f64;
        let scale = q.iter().map(|x| (*x - centre).length()).fold(0.0, f64::max);
        if !(scale > 0.0) {
            return false;
        }
        let mut cdt: ConstrainedDelaunayTriangulation<Point2<f64>> = ConstrainedDelaunayTriangulation::new();
        let mut handles: Vec<FixedVertexHandle> = Vec::with_capacity(vs.len());
        for x in &q {
            let y = (*x - centre) / scale;
            match cdt.insert(Point2::new(y.x, y.y)) {
                Ok(h) => handles.push(h),
                Err(_) => return false,
            }
        }
        // Duplicate points (coincident vertices) cannot be triangulated.
        let mut sorted: Vec<usize> = handles.iter().map(|h| h.index()).collect();
        sorted.sort_unstable();
        sorted.dedup();
        if sorted.len() != handles.len() {
            return false;
        }
        let n = handles.len();
        for i in 0..n {
            let (a, b) = (handles[i], handles[(i + 1) % n]);
            if cdt.try_add_constraint(a, b).is_empty() && !cdt.exists_constraint(a, b) {
                return false;
            }
        }
        let vertex_of: HashMap<usize, u32> = handles.iter().zip(vs).map(|(h, &v)| (h.index(), v)).collect();
        // Faces outside the boundary chain: reachable from the outer face
        // without crossing a constraint.
        let faces: Vec<_> = cdt.inner_faces().collect();
        let mut outside = vec![false; cdt.num_all_faces()];
        let mut stack = Vec::new();
        for f in &faces {
            for e in f.adjacent_edges() {
                if e.rev().face().is_outer() && !e.is_constraint_edge() {
                    stack.push(*f);
                }
            }
        }
        while let Some(f) = stack.pop() {
            if std::mem::replace(&mut outside[f.fix().index()], true) {
                continue;
            }
            for e in f.adjacent_edges() {
                if let Some(g) = e.rev().face().as_inner() {
                    if !e.is_constraint_edge() && !outside[g.fix().index()] {
                        stack.push(g);
                    }
                }
            }
        }
        let mut area = 0.0;
        for f in &faces {
            if outside[f.fix().index()] {
                continue;
            }
            let [a, b, c] = f.vertices().map(|v| vertex_of[&v.fix().index()]);
            let [pa2, pb2, pc2] = [a, b, c].map(|v| self.v2d(tri, v));
            area += (pb2 - pa2).perp_dot(pc2 - pa2) * 0.5;
            tris.push([a, b, c]);
        }
        // The triangles must cover the leaf (a leak through a missing
        // constraint would drop it).
        (area - pa.area).abs() <= 1e-9 * pa.area
    }

    /// A fan over the boundary from the first corner, skipping the sides
    /// that meet at it (no triangle there has area).
    fn fan_leaf(&self, p: u32, vs: &[u32], tris: &mut Vec<[u32; 3]>) {
        let corners = self.corners(p);
        let apex = corners[0];
        let (second, last) = (corners[1 % corners.len()], corners[corners.len() - 1]);
        let start = vs.iter().position(|&v| v == apex).unwrap_or(0);
        let n = vs.len();
        let ring: Vec<u32> = (0..n).map(|i| vs[(start + i) % n]).collect();
        // Vertices on the apex's two sides: from apex to `second`, and from `last` back to apex.
        let first_side_end = ring.iter().position(|&v| v == second).unwrap_or(1);
        let last_side_start = ring.iter().rposition(|&v| v == last).unwrap_or(n - 1);
        for i in first_side_end..last_side_start {
            tris.push([apex, ring[i], ring[i + 1]]);
        }
    }
}

/// Triangles of the current leaves (vertex indices of the [`PatchMesh`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Triangulation {
    /// Counter-clockwise triangles.
    pub triangles: Vec<[u32; 3]>,
    /// The leaf each triangle lies in.
    pub patch: Vec<u32>,
    /// Leaves triangulated by the fan fallback instead of spade.
    pub fallbacks: usize,
}

impl Triangulation {
    /// Proves the triangulation conforming and exact: every triangle
    /// counter-clockwise with area in its input triangle's plane; an edge
    /// that appears once lies on the mesh boundary (an input edge with no
    /// twin), any other appears exactly twice (a t-vertex would leave its
    /// long edge once); per input triangle the areas sum to its area.
    pub fn check_watertight(&self, mesh: &PatchMesh) -> Result<(), String> {
        let mut count: HashMap<(u32, u32), u32> = HashMap::new();
        let mut area = vec![0.0f64; mesh.triangle_count()];
        for (i, t) in self.triangles.iter().enumerate() {
            let tri = mesh.patches[self.patch[i] as usize].triangle;
            let [a, b, c] = t.map(|v| mesh.v2d(tri, v));
            let ar = (b - a).perp_dot(c - a) * 0.5;
            if !(ar > 0.0) {
                return Err(format!("output triangle {i} {t:?} has area {ar:e}"));
            }
            area[tri as usize] += ar;
            for k in 0..3 {
                let (u, v) = (t[k], t[(k + 1) % 3]);
                *count.entry((u.min(v), u.max(v))).or_default() += 1;
            }
        }
        for (t, &a) in area.iter().enumerate() {
            let want = mesh.patches[t].area;
            if (a - want).abs() > 1e-9 * want {
                return Err(format!(
                    "output triangles of triangle {t} cover {a:e}, the triangle {want:e}"
                ));
            }
        }
        // Boundary edges of the leaf mesh: half-edges with no twin.
        let mut boundary: HashMap<(u32, u32), ()> = HashMap::new();
        for h in 0..mesh.he_origin.len() {
            if mesh.he_twin[h] == NONE && mesh.patches[mesh.he_face[h] as usize].is_leaf() {
                let (u, v) = (mesh.he_origin[h], mesh.he_origin[mesh.he_next[h] as usize]);
                boundary.insert((u.min(v), u.max(v)), ());
            }
        }
        for (&(u, v), &c) in &count {
            match c {
                1 if boundary.contains_key(&(u, v)) => {}
                2 => {}
                1 => {
                    return Err(format!(
                        "edge {u}–{v} has one triangle but is not on the boundary (a crack or t-vertex)"
                    ))
                }
                _ => return Err(format!("edge {u}–{v} has {c} triangles")),
            }
        }
        Ok(())
    }

    /// Smallest angle (radians) of each triangle, in 3D.
    pub fn min_angles(&self, mesh: &PatchMesh) -> Vec<f64> {
        self.triangles
            .iter()
            .map(|t| {
                let p = t.map(|v| mesh.position(v));
                (0..3)
                    .map(|k| {
                        let (a, b, c) = (p[k], p[(k + 1) % 3], p[(k + 2) % 3]);
                        (b - a).angle_between(c - a)
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }
}
