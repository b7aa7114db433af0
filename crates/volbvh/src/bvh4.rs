//! A four-wide BVH for ray queries on the CPU: each node holds its four
//! children's boxes as structure-of-arrays lanes, so one ray meets all four
//! with a handful of 4-lane operations (glam's `Vec4`: SSE2 on x86-64, NEON
//! on AArch64, scalar elsewhere).
//!
//! The tree is collapsed from binary BVHs (obvhs's PLOC builds them, see
//! `rays.rs`): each node takes the two children of a binary node and then
//! keeps opening its largest inner child (by surface area) until it has
//! four, the usual BVH2 → BVH4 collapse (Wald, Benthin and Boulos 2008).
//!
//! The slab test is the robust one of Ize (2013): the far distance is
//! scaled up by `1 + 2γ₃` so that rounding never culls a box the ray
//! touches, and the near planes are chosen by the direction's signs (no
//! min/max, and an empty lane, `lo = +∞, hi = −∞`, never hits).
//! Directions' zero components are replaced by a tiny value of the same
//! sign before taking reciprocals, so no lane computes `0 · ∞`.

use glam::{Vec3, Vec4};
use obvhs::bvh2::node::Bvh2Node;

/// A child reference: an inner node's index, or (top bit set) a leaf: its
/// first triangle pack in the low [`LEAF_FIRST_BITS`] bits and its
/// triangle count − 1 in the four bits above them (the triangles fill that
/// many lanes of consecutive packs, four to a pack).
pub(crate) type ChildRef = u32;

const LEAF: u32 = 1 << 31;
const LEAF_FIRST_BITS: u32 = 27;
/// Most triangles one leaf may hold.
pub(crate) const MAX_LEAF: u32 = 16;
/// Most triangle packs a tree may hold (leaf references index them).
pub(crate) const MAX_REFS: usize = 1 << LEAF_FIRST_BITS;
/// An unused child slot (its box never hits).
const EMPTY: ChildRef = u32::MAX;

/// `1 + 2γ₃` (Ize 2013; γₙ = nε/(1 − nε) with ε = 2⁻²⁴): the far distance's
/// scale that makes the slab test conservative.
const FAR_SCALE: f32 = 1.0 + 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);

/// One node: its four children's boxes, lanes per axis
/// (`[lo.x, lo.y, lo.z, hi.x, hi.y, hi.z]`), and their references.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(crate) struct Node {
    bounds: [Vec4; 6],
    child: [ChildRef; 4],
}

impl Node {
    fn empty() -> Self {
        Node {
            bounds: [
                Vec4::INFINITY,
                Vec4::INFINITY,
                Vec4::INFINITY,
                Vec4::NEG_INFINITY,
                Vec4::NEG_INFINITY,
                Vec4::NEG_INFINITY,
            ],
            child: [EMPTY; 4],
        }
    }

    fn set(&mut self, lane: usize, lo: Vec3, hi: Vec3, child: ChildRef) {
        for a in 0..3 {
            self.bounds[a][lane] = lo[a];
            self.bounds[a + 3][lane] = hi[a];
        }
        self.child[lane] = child;
    }
}

/// The leaf reference for `count` triangles from pack `first` on.
pub(crate) fn leaf(first: u32, count: u32) -> ChildRef {
    debug_assert!((1..=MAX_LEAF).contains(&count) && (first as usize) < MAX_REFS);
    LEAF | ((count - 1) << LEAF_FIRST_BITS) | first
}

/// `Some((first, count))` for a leaf reference.
#[inline(always)]
pub(crate) fn as_leaf(r: ChildRef) -> Option<(u32, u32)> {
    (r & LEAF != 0).then(|| (r & ((1 << LEAF_FIRST_BITS) - 1), ((r >> LEAF_FIRST_BITS) & 0xF) + 1))
}

/// The children a four-wide node takes from binary node `b`: its two, then
/// the largest inner one (by surface area; ties: the first) opened until
/// there are four or only leaves.
pub(crate) fn open_children(bin: &[Bvh2Node], b: usize, is_leaf: impl Fn(usize) -> bool) -> ([usize; 4], usize) {
    let first = bin[b].first_index as usize;
    let mut open = [first, first + 1, 0, 0];
    let mut len = 2;
    while len < 4 {
        let mut pick = None;
        let mut area = f32::NEG_INFINITY;
        for (k, &c) in open[..len].iter().enumerate() {
            if !is_leaf(c) {
                let a = bin[c].aabb().half_area();
                if a > area {
                    (pick, area) = (Some(k), a);
                }
            }
        }
        let Some(k) = pick else { break };
        let c = bin[open[k]].first_index as usize;
        open[k] = c;
        open[len] = c + 1;
        len += 1;
    }
    (open, len)
}

/// The per-ray constants of the slab test.
#[derive(Clone, Copy)]
pub(crate) struct RayBoxes {
    org: [Vec4; 3],
    rcp: [Vec4; 3],
    /// Per axis, which of `bounds` holds the near planes (0–2 or 3–5).
    near: [usize; 3],
}

impl RayBoxes {
    pub fn new(origin: Vec3, direction: Vec3) -> Self {
        let mut org = [Vec4::ZERO; 3];
        let mut rcp = [Vec4::ZERO; 3];
        let mut near = [0; 3];
        for a in 0..3 {
            let d = direction[a];
            // A zero component (either sign) becomes ±1e-30: its slab is then
            // all of t (origin inside) or none of it, with finite products.
            let d = if d.abs() < 1e-30 { 1e-30f32.copysign(d) } else { d };
            org[a] = Vec4::splat(origin[a]);
            rcp[a] = Vec4::splat(1.0 / d);
            near[a] = if d >= 0.0 { a } else { a + 3 };
        }
        RayBoxes { org, rcp, near }
    }

    /// The lanes of `node` whose boxes the ray meets within
    /// `[t_min, t_max]`, as a bit mask, and their entry distances.
    #[inline(always)]
    pub fn hit(&self, node: &Node, t_min: f32, t_max: f32) -> (u32, Vec4) {
        let b = &node.bounds;
        let t = |a: usize, plane: usize| (b[plane] - self.org[a]) * self.rcp[a];
        let (nx, ny, nz) = (self.near[0], self.near[1], self.near[2]);
        let tn = t(0, nx).max(t(1, ny)).max(t(2, nz)).max(Vec4::splat(t_min));
        let tf = t(0, (nx + 3) % 6)
            .min(t(1, (ny + 3) % 6))
            .min(t(2, (nz + 3) % 6))
            .min(Vec4::splat(t_max));
        (tn.cmple(tf * FAR_SCALE).bitmask(), tn)
    }
}

/// A traversal stack of child references with their entry distances, on
/// the call stack up to its capacity and on the heap beyond (a tree deeper
/// than 40 levels is rare; four-wide nodes push at most three entries per
/// level).
pub(crate) struct Stack {
    items: [(ChildRef, f32); 128],
    len: usize,
    spill: Vec<(ChildRef, f32)>,
}

impl Stack {
    #[inline(always)]
    pub fn new() -> Self {
        Stack {
            items: [(0, 0.0); 128],
            len: 0,
            spill: Vec::new(),
        }
    }

    #[inline(always)]
    pub fn push(&mut self, r: ChildRef, t: f32) {
        if self.len < self.items.len() {
            self.items[self.len] = (r, t);
            self.len += 1;
        } else {
            self.spill.push((r, t));
        }
    }

    #[inline(always)]
    pub fn pop(&mut self) -> Option<(ChildRef, f32)> {
        if let Some(e) = self.spill.pop() {
            return Some(e);
        }
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        Some(self.items[self.len])
    }
}

/// The four-wide tree: its nodes and the root's reference.
pub(crate) struct Bvh4 {
    pub nodes: Vec<Node>,
    pub root: ChildRef,
}

impl Bvh4 {
    /// An empty tree (no node; the root reference is an empty slot).
    pub fn empty() -> Self {
        Bvh4 {
            nodes: Vec::new(),
            root: EMPTY,
        }
    }

    /// Appends the four-wide version of the binary tree `bin` (root at 0,
    /// children of an inner node at `first_index` and `first_index + 1`, as
    /// obvhs lays it out) to `self.nodes`, and returns its root's reference.
    /// Binary nodes for which `is_leaf` holds become leaves, through `leaf`.
    pub fn collapse(
        &mut self,
        bin: &[Bvh2Node],
        is_leaf: impl Fn(usize) -> bool,
        mut leaf: impl FnMut(usize) -> ChildRef,
    ) -> ChildRef {
        if bin.is_empty() {
            return EMPTY;
        }
        if is_leaf(0) {
            return leaf(0);
        }
        let root = self.nodes.len() as u32;
        self.nodes.push(Node::empty());
        // (binary node, four-wide node that receives its children)
        let mut work = vec![(0, root)];
        while let Some((b, into)) = work.pop() {
            let (open, len) = open_children(bin, b, &is_leaf);
            for (lane, &c) in open[..len].iter().enumerate() {
                let r = if is_leaf(c) {
                    leaf(c)
                } else {
                    let idx = self.nodes.len() as u32;
                    self.nodes.push(Node::empty());
                    work.push((c, idx));
                    idx
                };
                let bb = bin[c].aabb();
                self.nodes[into as usize].set(lane, bb.min.into(), bb.max.into(), r);
            }
        }
        root
    }

    /// The node of an inner reference.
    #[inline(always)]
    pub fn node(&self, r: ChildRef) -> &Node {
        &self.nodes[r as usize]
    }

    /// Walks the tree for a ray, children nearest first:
    /// `leaf(first, count, t_max)` tests a leaf's triangles and returns
    /// the new far limit (smaller after a closer hit; `None` ends the walk
    /// at once: an occlusion query's first hit). `visits` counts the nodes
    /// tested.
    #[inline(always)]
    pub fn traverse(
        &self,
        ray: &RayBoxes,
        t_min: f32,
        mut t_max: f32,
        visits: &mut u64,
        mut leaf_fn: impl FnMut(u32, u32, f32) -> Option<f32>,
    ) {
        if self.root == EMPTY {
            return;
        }
        let mut stack = Stack::new();
        stack.push(self.root, t_min);
        while let Some((mut r, t_enter)) = stack.pop() {
            if t_enter > t_max * FAR_SCALE {
                continue;
            }
            loop {
                if let Some((first, count)) = as_leaf(r) {
                    match leaf_fn(first, count, t_max) {
                        Some(t) => t_max = t,
                        None => return,
                    }
                    break;
                }
                let node = self.node(r);
                *visits += 1;
                let (mut mask, tn) = ray.hit(node, t_min, t_max);
                if mask == 0 {
                    break;
                }
                let first = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                if mask == 0 {
                    r = node.child[first];
                    continue;
                }
                let tn = tn.to_array();
                // Two or more: the far ones go on the stack, farthest first,
                // and the walk goes on into the nearest.
                let mut hits = [(0u32, 0f32); 4];
                hits[0] = (node.child[first], tn[first]);
                let mut n = 1;
                while mask != 0 {
                    let l = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    let e = (node.child[l], tn[l]);
                    // Insertion, keeping `hits` by decreasing distance.
                    let mut k = n;
                    while k > 0 && hits[k - 1].1 < e.1 {
                        hits[k] = hits[k - 1];
                        k -= 1;
                    }
                    hits[k] = e;
                    n += 1;
                }
                for &(c, t) in &hits[..n - 1] {
                    stack.push(c, t);
                }
                r = hits[n - 1].0;
            }
        }
    }
}
