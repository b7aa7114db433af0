//! Hierarchy construction: dual graph, greedy dual-edge collapse, then a
//! bottom-up pass that fills in each node's area, sum normal, fit error and
//! oriented box.

use std::collections::HashMap;

use glam::{DMat3, DVec2, DVec3, Vec3};
use rayon::prelude::*;

use crate::heap::IndexedHeap;
use crate::obb::{convex_hull, min_area_rect_direction, Obb};
use crate::quadric::{symmetric_eigen, Quadric};
use crate::{ClusterError, ClusterParams, FaceClusters, Node, NodeRef, Surface};

const NONE: u32 = u32::MAX;

/// The dual graph of a triangle set: faces adjacent across a shared
/// (position-welded) edge with the same material.
pub(crate) struct DualGraph {
    /// `(face a, face b, shared edge length)`, a < b, sorted.
    pub edges: Vec<(u32, u32, f64)>,
}

pub(crate) fn weld_positions(positions: &[Vec3]) -> Vec<u32> {
    let mut map: HashMap<[u32; 3], u32> = HashMap::with_capacity(positions.len());
    positions
        .iter()
        .map(|p| {
            let key = [(p.x + 0.0).to_bits(), (p.y + 0.0).to_bits(), (p.z + 0.0).to_bits()];
            let next = map.len() as u32;
            *map.entry(key).or_insert(next)
        })
        .collect()
}

pub(crate) fn dual_graph(positions: &[Vec3], triangles: &[[u32; 3]], materials: Option<&[u32]>) -> DualGraph {
    let weld = weld_positions(positions);
    let mut half: Vec<(u64, u32)> = Vec::with_capacity(triangles.len() * 3);
    for (f, t) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (weld[t[k] as usize], weld[t[(k + 1) % 3] as usize]);
            if a == b {
                continue;
            }
            let key = ((a.min(b) as u64) << 32) | a.max(b) as u64;
            half.push((key, f as u32));
        }
    }
    half.sort_unstable();
    let mat = |f: u32| materials.map_or(0, |m| m[f as usize]);
    let mut edges: Vec<(u32, u32, f64)> = Vec::with_capacity(half.len() / 2);
    let mut i = 0;
    let mut run: Vec<u32> = Vec::new();
    while i < half.len() {
        let key = half[i].0;
        let mut j = i;
        run.clear();
        while j < half.len() && half[j].0 == key {
            run.push(half[j].1);
            j += 1;
        }
        if run.len() >= 2 {
            let (va, vb) = ((key >> 32) as usize, (key & 0xFFFF_FFFF) as usize);
            // Any input vertex with that weld id has the same position; find them via the faces.
            let pos_of = |w: usize, f: u32| {
                let t = triangles[f as usize];
                t.iter()
                    .map(|&v| v as usize)
                    .find(|&v| weld[v] as usize == w)
                    .map(|v| positions[v].as_dvec3())
            };
            let len = match (pos_of(va, run[0]), pos_of(vb, run[0])) {
                (Some(p), Some(q)) => (p - q).length(),
                _ => 0.0,
            };
            // Group by material, then chain consecutive faces: a manifold edge
            // gives one dual edge, a non-manifold edge a path (never a clique).
            run.sort_unstable_by_key(|&f| (mat(f), f));
            for w in run.windows(2) {
                if mat(w[0]) == mat(w[1]) && w[0] != w[1] {
                    edges.push((w[0].min(w[1]), w[0].max(w[1]), len));
                }
            }
        }
        i = j;
    }
    // Faces sharing two edges (folds) get one dual edge with the summed length.
    edges.sort_unstable_by_key(|a| (a.0, a.1));
    let mut merged: Vec<(u32, u32, f64)> = Vec::with_capacity(edges.len());
    for e in edges {
        match merged.last_mut() {
            Some(last) if last.0 == e.0 && last.1 == e.1 => last.2 += e.2,
            _ => merged.push(e),
        }
    }
    DualGraph { edges: merged }
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        parent[x as usize] = parent[parent[x as usize] as usize];
        x = parent[x as usize];
    }
    x
}

/// One connected, single-material component in local numbering.
struct Component {
    faces: Vec<u32>,
    /// Local dual edges.
    edges: Vec<(u32, u32, f64)>,
}

/// The result of collapsing one component: merge k creates node k.
struct Collapsed {
    merges: Vec<[NodeRef; 2]>,
}

pub(crate) fn build(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    materials: Option<&[u32]>,
    params: &ClusterParams,
) -> Result<FaceClusters, ClusterError> {
    for (i, p) in positions.iter().enumerate() {
        if !p.is_finite() {
            return Err(ClusterError::NonFinitePosition { vertex: i });
        }
    }
    for (f, t) in triangles.iter().enumerate() {
        if let Some(&v) = t.iter().find(|&&v| v as usize >= positions.len()) {
            return Err(ClusterError::IndexOutOfRange {
                triangle: f,
                index: v,
                vertex_count: positions.len(),
            });
        }
    }
    if triangles.len() >= 1 << 31 {
        return Err(ClusterError::TooManyTriangles {
            triangles: triangles.len(),
        });
    }
    if let Some(m) = materials {
        if m.len() != triangles.len() {
            return Err(ClusterError::MaterialCountMismatch {
                materials: m.len(),
                triangles: triangles.len(),
            });
        }
    }
    if !(params.compactness.is_finite()
        && params.compactness >= 0.0
        && params.orientation.is_finite()
        && params.orientation >= 0.0
        && params.balance.is_finite()
        && params.balance >= 0.0)
    {
        return Err(ClusterError::InvalidParams);
    }
    let n = triangles.len();
    let graph = dual_graph(positions, triangles, materials);

    // Components by union-find, numbered by their smallest face.
    let mut parent: Vec<u32> = (0..n as u32).collect();
    for &(a, b, _) in &graph.edges {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        if ra != rb {
            parent[ra.max(rb) as usize] = ra.min(rb);
        }
    }
    let mut comp_of_root: Vec<u32> = vec![NONE; n];
    let mut components: Vec<Component> = Vec::new();
    let mut local = vec![0u32; n];
    let mut comp_of_face = vec![0u32; n];
    for f in 0..n as u32 {
        let r = find(&mut parent, f);
        if comp_of_root[r as usize] == NONE {
            comp_of_root[r as usize] = components.len() as u32;
            components.push(Component {
                faces: Vec::new(),
                edges: Vec::new(),
            });
        }
        let c = comp_of_root[r as usize];
        comp_of_face[f as usize] = c;
        local[f as usize] = components[c as usize].faces.len() as u32;
        components[c as usize].faces.push(f);
    }
    drop(parent);
    drop(comp_of_root);
    for &(a, b, len) in &graph.edges {
        let c = comp_of_face[a as usize] as usize;
        components[c].edges.push((local[a as usize], local[b as usize], len));
    }
    drop(graph);
    drop(local);
    drop(comp_of_face);

    // Collapse and fit every component independently; results are gathered
    // in component order, so the output does not depend on thread count.
    let parts: Vec<(Vec<Node>, Vec<u32>, Surface)> = components
        .into_par_iter()
        .map(|c| {
            let collapsed = collapse(&c, positions, triangles, params);
            finish_component(&c, &collapsed, positions, triangles, materials)
        })
        .collect();

    let mut nodes = Vec::with_capacity(n.saturating_sub(1));
    let mut face_order = Vec::with_capacity(n);
    let mut surfaces = Vec::with_capacity(parts.len());
    for (mut part_nodes, order, mut surface) in parts {
        let node_base = nodes.len() as u32;
        let face_base = face_order.len() as u32;
        for node in &mut part_nodes {
            node.faces = (node.faces.start + face_base)..(node.faces.end + face_base);
            let mut children = node.children();
            for ch in &mut children {
                if let NodeRef::Cluster(i) = ch {
                    *i += node_base;
                }
            }
            node.set_children(children);
        }
        if let NodeRef::Cluster(i) = &mut surface.root {
            *i += node_base;
        }
        surface.faces = (surface.faces.start + face_base)..(surface.faces.end + face_base);
        nodes.extend(part_nodes);
        face_order.extend(order);
        surfaces.push(surface);
    }
    let mut face_position = vec![0u32; n];
    for (i, &f) in face_order.iter().enumerate() {
        face_position[f as usize] = i as u32;
    }
    Ok(FaceClusters {
        nodes,
        face_order,
        face_position,
        surfaces,
    })
}

/// Per-slot cluster state during the collapse.
#[derive(Clone)]
struct Slot {
    quadric: Quadric,
    sum_normal: DVec3,
    area: f64,
    perimeter: f64,
    node: NodeRef,
}

/// The collapse cost of a candidate merged cluster (see `docs/facecluster.md`):
/// `E = E_fit + orientation · (A − |S|) + compactness · p² / (4π) + balance · A`.
///
/// Every term is an area (length²), so the order of merges does not change
/// with the model's scale, and every term grows with the cluster, so small
/// clusters merge first and the tree stays balanced.
pub(crate) fn merge_cost(q: &Quadric, sum_normal: DVec3, area: f64, perimeter: f64, params: &ClusterParams) -> f64 {
    if !(area > 0.0) {
        return f64::MAX;
    }
    let fit = q.fit_error();
    let orient = (area - sum_normal.length()).max(0.0);
    let shape = perimeter * perimeter / (4.0 * std::f64::consts::PI);
    fit + params.orientation * orient + params.compactness * shape + params.balance * area
}

fn collapse(c: &Component, positions: &[Vec3], triangles: &[[u32; 3]], params: &ClusterParams) -> Collapsed {
    let m = c.faces.len();
    if m <= 1 {
        return Collapsed { merges: Vec::new() };
    }
    let origin = positions[triangles[c.faces[0] as usize][0] as usize].as_dvec3();
    let mut slots: Vec<Slot> = c
        .faces
        .iter()
        .enumerate()
        .map(|(i, &f)| {
            let [p0, p1, p2] = triangles[f as usize].map(|v| positions[v as usize].as_dvec3() - origin);
            let cross = (p1 - p0).cross(p2 - p0);
            Slot {
                quadric: Quadric::triangle(p0, p1, p2),
                sum_normal: cross * 0.5,
                area: cross.length() * 0.5,
                perimeter: (p1 - p0).length() + (p2 - p1).length() + (p0 - p2).length(),
                node: NodeRef::Face(i as u32),
            }
        })
        .collect();
    // Edges: endpoints are slots; shared length accumulates on merges.
    let mut ends: Vec<[u32; 2]> = c.edges.iter().map(|e| [e.0, e.1]).collect();
    let mut shared: Vec<f64> = c.edges.iter().map(|e| e.2).collect();
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); m];
    for (e, &(a, b, _)) in c.edges.iter().enumerate() {
        adj[a as usize].push(e as u32);
        adj[b as usize].push(e as u32);
    }
    let mut heap = IndexedHeap::with_capacity(ends.len());
    let cost_of = |slots: &[Slot], a: u32, b: u32, shared: f64| {
        let (sa, sb) = (&slots[a as usize], &slots[b as usize]);
        merge_cost(
            &sa.quadric.add(&sb.quadric),
            sa.sum_normal + sb.sum_normal,
            sa.area + sb.area,
            sa.perimeter + sb.perimeter - 2.0 * shared,
            params,
        )
    };
    for (e, [a, b]) in ends.iter().enumerate() {
        heap.set(e as u32, cost_of(&slots, *a, *b, shared[e]));
    }
    let mut mark = vec![NONE; m];
    let mut merges = Vec::with_capacity(m - 1);
    while let Some((e, _)) = heap.pop() {
        let [mut a, mut b] = ends[e as usize];
        // Keep the slot with more neighbours; move the other's edges.
        if adj[a as usize].len() < adj[b as usize].len() {
            std::mem::swap(&mut a, &mut b);
        }
        let id = merges.len() as u32;
        merges.push([slots[a as usize].node, slots[b as usize].node]);
        let sb = slots[b as usize].clone();
        let sa = &mut slots[a as usize];
        sa.quadric = sa.quadric.add(&sb.quadric);
        sa.sum_normal += sb.sum_normal;
        sa.area += sb.area;
        sa.perimeter = (sa.perimeter + sb.perimeter - 2.0 * shared[e as usize]).max(0.0);
        sa.node = NodeRef::Cluster(id);

        let other = |ends: &[[u32; 2]], edge: u32, me: u32| {
            let [x, y] = ends[edge as usize];
            if x == me {
                y
            } else {
                x
            }
        };
        adj[a as usize].retain(|&x| x != e);
        for &f in &adj[a as usize] {
            mark[other(&ends, f, a) as usize] = f;
        }
        let moved = std::mem::take(&mut adj[b as usize]);
        for f in moved {
            if f == e {
                continue;
            }
            let x = other(&ends, f, b);
            let existing = mark[x as usize];
            if existing != NONE {
                shared[existing as usize] += shared[f as usize];
                heap.remove(f);
                adj[x as usize].retain(|&y| y != f);
            } else {
                let en = &mut ends[f as usize];
                if en[0] == b {
                    en[0] = a;
                } else {
                    en[1] = a;
                }
                adj[a as usize].push(f);
                mark[x as usize] = f;
            }
        }
        for &f in &adj[a as usize] {
            let x = other(&ends, f, a);
            mark[x as usize] = NONE;
            heap.set(f, cost_of(&slots, a, x, shared[f as usize]));
        }
    }
    Collapsed { merges }
}

/// Orders faces depth-first and computes each node's data bottom-up.
fn finish_component(
    c: &Component,
    col: &Collapsed,
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    materials: Option<&[u32]>,
) -> (Vec<Node>, Vec<u32>, Surface) {
    let m = c.faces.len();
    let k = col.merges.len();
    let root = if k == 0 {
        NodeRef::Face(0)
    } else {
        NodeRef::Cluster(k as u32 - 1)
    };
    // Depth-first face order and node ranges.
    let mut ranges = vec![0u32..0u32; k];
    let mut order: Vec<u32> = Vec::with_capacity(m);
    enum Step {
        Enter(NodeRef),
        Exit(u32, u32),
    }
    let mut stack = vec![Step::Enter(root)];
    while let Some(s) = stack.pop() {
        match s {
            Step::Enter(NodeRef::Face(f)) => order.push(c.faces[f as usize]),
            Step::Enter(NodeRef::Cluster(i)) => {
                stack.push(Step::Exit(i, order.len() as u32));
                let [l, r] = col.merges[i as usize];
                stack.push(Step::Enter(r));
                stack.push(Step::Enter(l));
            }
            Step::Exit(i, start) => ranges[i as usize] = start..order.len() as u32,
        }
    }
    let origin = positions[triangles[c.faces[0] as usize][0] as usize].as_dvec3();
    let corner = |f: u32, j: usize| positions[triangles[f as usize][j] as usize].as_dvec3() - origin;
    let face_data = |f: u32| {
        let (p0, p1, p2) = (corner(f, 0), corner(f, 1), corner(f, 2));
        let cross = (p1 - p0).cross(p2 - p0);
        (Quadric::triangle(p0, p1, p2), cross * 0.5, cross.length() * 0.5)
    };
    struct Acc {
        quadric: Quadric,
        sum_normal: DVec3,
        area: f64,
        hull: Vec<DVec3>,
    }
    let mut accs: Vec<Option<Acc>> = (0..k).map(|_| None).collect();
    let mut nodes: Vec<Node> = Vec::with_capacity(k);
    for i in 0..k {
        let mut acc = Acc {
            quadric: Quadric::default(),
            sum_normal: DVec3::ZERO,
            area: 0.0,
            hull: Vec::new(),
        };
        for ch in col.merges[i] {
            match ch {
                NodeRef::Face(f) => {
                    let g = c.faces[f as usize];
                    let (q, s, a) = face_data(g);
                    acc.quadric = acc.quadric.add(&q);
                    acc.sum_normal += s;
                    acc.area += a;
                    acc.hull.extend([corner(g, 0), corner(g, 1), corner(g, 2)]);
                }
                NodeRef::Cluster(j) => {
                    let child = accs[j as usize].take().expect("children are built before parents");
                    acc.quadric = acc.quadric.add(&child.quadric);
                    acc.sum_normal += child.sum_normal;
                    acc.area += child.area;
                    acc.hull.extend(child.hull);
                }
            }
        }
        let range = ranges[i].clone();
        let all_points = || {
            order[range.start as usize..range.end as usize]
                .iter()
                .flat_map(|&f| [corner(f, 0), corner(f, 1), corner(f, 2)])
        };
        let (frame, planar) = cluster_frame(&acc.quadric, acc.sum_normal, acc.area, &acc.hull);
        let obb = Obb::fit(frame, origin, all_points());
        // Keep only points that can matter for the parent's hull: the box's
        // projection hull for planar clusters, its corners otherwise.
        acc.hull = if planar {
            reduce_to_hull(&acc.hull, frame)
        } else {
            obb.corners().iter().map(|p| p.as_dvec3() - origin).collect()
        };
        nodes.push(Node::new(
            col.merges[i].map(|ch| match ch {
                NodeRef::Face(f) => NodeRef::Face(c.faces[f as usize]),
                other => other,
            }),
            range,
            obb,
            acc.sum_normal.as_vec3(),
            acc.area as f32,
            acc.quadric.fit_error() as f32,
        ));
        accs[i] = Some(acc);
    }
    let (area, sum_normal) = match root {
        NodeRef::Cluster(i) => (nodes[i as usize].area, nodes[i as usize].sum_normal),
        NodeRef::Face(_) => {
            let (_, s, a) = face_data(c.faces[0]);
            (a as f32, s.as_vec3())
        }
    };
    let surface = Surface {
        root: match root {
            NodeRef::Face(f) => NodeRef::Face(c.faces[f as usize]),
            other => other,
        },
        material: materials.map_or(0, |mm| mm[c.faces[0] as usize]),
        faces: 0..m as u32,
        area,
        sum_normal,
    };
    (nodes, order, surface)
}

/// The box frame for a cluster: for nearly planar, consistently oriented
/// clusters the sum normal plus the minimum-area rectangle of the projected
/// hull (PCA is unstable there); otherwise the PCA axes. Columns are
/// right-handed and orthonormal; the third is the normal.
pub(crate) fn cluster_frame(q: &Quadric, sum_normal: DVec3, area: f64, hull: &[DVec3]) -> (DMat3, bool) {
    let (vals, vecs) = symmetric_eigen(q.scatter());
    let s_len = sum_normal.length();
    let planar = s_len > 0.5 * area && vals.x.max(0.0) <= 1e-2 * vals.z.max(0.0) && s_len > 0.0;
    if planar {
        let n = sum_normal / s_len;
        let u0 = n.any_orthonormal_vector();
        let v0 = n.cross(u0);
        let pts: Vec<DVec2> = hull.iter().map(|p| DVec2::new(p.dot(u0), p.dot(v0))).collect();
        let h: Vec<DVec2> = convex_hull(&pts).into_iter().map(|i| pts[i]).collect();
        let d = min_area_rect_direction(&h);
        let u = (u0 * d.x + v0 * d.y).normalize_or(u0);
        let v = n.cross(u);
        (DMat3::from_cols(u, v, n), true)
    } else {
        // PCA: largest variance first, smallest (normal) last, right-handed.
        let (e_min, e_mid, e_max) = (vecs.col(0), vecs.col(1), vecs.col(2));
        let mut n = e_min;
        if s_len > 0.0 && n.dot(sum_normal) < 0.0 {
            n = -n;
        }
        let u = e_max;
        let v = n.cross(u);
        let _ = e_mid;
        (DMat3::from_cols(u, v, n), false)
    }
}

fn reduce_to_hull(points: &[DVec3], frame: DMat3) -> Vec<DVec3> {
    let (u, v) = (frame.x_axis, frame.y_axis);
    let pts: Vec<DVec2> = points.iter().map(|p| DVec2::new(p.dot(u), p.dot(v))).collect();
    convex_hull(&pts).into_iter().map(|i| points[i]).collect()
}
