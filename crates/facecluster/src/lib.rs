//! Stage 2a of the light baker: face-cluster hierarchies.
//!
//! Groups the triangles of a mesh into a binary hierarchy of nearly planar,
//! compact, connected clusters by greedy dual-edge collapse (Willmott's face
//! clustering, as used by face cluster radiosity). The radiosity solver
//! links to clusters instead of triangles, so its cost barely depends on
//! how finely the model is tessellated.
//!
//! The crate works on plain slices and knows nothing about file formats,
//! scenes or the solver.
//!
//! Main types:
//! - [`FaceClusters`]: every hierarchy built from one triangle set: its
//!   internal [`Node`]s, the depth-first face order, and one [`Surface`] per
//!   connected single-material component.
//! - [`NodeRef`]: a child or root, either an input face or a cluster node.
//! - [`Obb`]: each cluster's oriented bounding box.
//! - [`ClusterParams`]: the weights of the collapse cost.
//!
//! ```
//! use facecluster::{ClusterParams, FaceClusters};
//! use glam::Vec3;
//! // A unit square made of two triangles, and a separate triangle.
//! let positions = [
//!     Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0),
//!     Vec3::new(1.0, 1.0, 0.0), Vec3::new(0.0, 1.0, 0.0),
//!     Vec3::new(5.0, 0.0, 0.0), Vec3::new(6.0, 0.0, 0.0), Vec3::new(5.0, 1.0, 0.0),
//! ];
//! let triangles = [[0, 1, 2], [0, 2, 3], [4, 5, 6]];
//! let fc = FaceClusters::build(&positions, &triangles, None, &ClusterParams::default()).unwrap();
//! assert_eq!(fc.surfaces.len(), 2);
//! assert_eq!(fc.nodes.len(), 1); // the square's two faces merged once
//! fc.assert_well_formed(&positions, &triangles, None);
//! ```
#![deny(missing_docs)]

mod build;
mod heap;
mod obb;
mod quadric;
mod validate;

use std::ops::Range;

use glam::{DMat3, Vec3};

pub use heap::IndexedHeap;
pub use obb::{convex_hull, min_area_rect_direction, Obb};
pub use quadric::{smallest_eigenvalue, symmetric_eigen, Quadric};

/// Weights of the collapse cost
/// `E = E_fit + orientation · (A − |S|) + compactness · p² / (4π) + balance · A`
/// (see `docs/facecluster.md`).
///
/// | field | default | effect |
/// |---|---|---|
/// | `compactness` (k) | 0.1 | larger: rounder clusters and a more balanced tree, at some loss of planarity |
/// | `orientation` | 1.0 | larger: clusters whose normals cancel (folds, creases) merge later |
/// | `balance` | 0.3 | larger: a shallower tree where shapes alone cannot tell merges apart (fans of slivers) |
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClusterParams {
    /// k: weight of the compactness term.
    pub compactness: f64,
    /// Weight of the orientation term.
    pub orientation: f64,
    /// Weight of the area term.
    pub balance: f64,
}

impl Default for ClusterParams {
    fn default() -> Self {
        Self {
            compactness: 0.1,
            orientation: 1.0,
            balance: 0.3,
        }
    }
}

/// Why a hierarchy could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ClusterError {
    /// A position is NaN or infinite. Clean the mesh first.
    #[error("vertex {vertex} has a non-finite position")]
    NonFinitePosition {
        /// The vertex.
        vertex: usize,
    },
    /// A triangle names a vertex that does not exist.
    #[error("triangle {triangle} uses vertex {index}, but there are {vertex_count} vertices")]
    IndexOutOfRange {
        /// The triangle.
        triangle: usize,
        /// The bad index.
        index: u32,
        /// Number of positions given.
        vertex_count: usize,
    },
    /// The material slice must have one entry per triangle.
    #[error("{materials} material ids for {triangles} triangles")]
    MaterialCountMismatch {
        /// Length of the material slice.
        materials: usize,
        /// Number of triangles.
        triangles: usize,
    },
    /// Weights must be finite and non-negative.
    #[error("cluster parameters must be finite and non-negative")]
    InvalidParams,
    /// More triangles than a node's packed child index can name (2³¹).
    #[error("{triangles} triangles: at most 2^31 - 1 can be clustered in one mesh")]
    TooManyTriangles {
        /// Number of triangles.
        triangles: usize,
    },
}

/// A child or root: an input face (triangle index) or an internal node
/// (index into [`FaceClusters::nodes`]). Leaves are not stored as nodes,
/// which halves the hierarchy's memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum NodeRef {
    /// An input triangle.
    Face(u32),
    /// An internal cluster.
    Cluster(u32),
}

/// An internal cluster of the hierarchy.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Node {
    /// The two clusters merged to form this one, packed ([`PackedRef`]):
    /// [`Node::children`] gives them.
    children: [PackedRef; 2],
    /// This cluster's faces: `face_order[faces]`. Children's ranges are
    /// adjacent and cover it.
    pub faces: Range<u32>,
    /// Oriented bounding box of all its faces, object space.
    pub obb: Obb,
    /// S: the sum of area-weighted face normals. `|S| ≤ area`, with equality
    /// for a flat, consistently oriented cluster.
    pub sum_normal: Vec3,
    /// Total face area.
    pub area: f32,
    /// Area-weighted mean squared distance of the faces to their best-fit plane.
    pub fit_error: f32,
}

impl Node {
    /// A node of `children` over `faces` with the given box and sums.
    pub fn new(
        children: [NodeRef; 2],
        faces: Range<u32>,
        obb: Obb,
        sum_normal: Vec3,
        area: f32,
        fit_error: f32,
    ) -> Self {
        Node {
            children: children.map(PackedRef::from),
            faces,
            obb,
            sum_normal,
            area,
            fit_error,
        }
    }

    /// The two clusters merged to form this one.
    pub fn children(&self) -> [NodeRef; 2] {
        self.children.map(NodeRef::from)
    }

    /// Replaces the children (the builder renumbers them when it joins
    /// the components' nodes).
    pub(crate) fn set_children(&mut self, children: [NodeRef; 2]) {
        self.children = children.map(PackedRef::from);
    }
}

/// A [`NodeRef`] in four bytes: a cluster's index, or a face's with the
/// top bit set (an enum of two `u32` cases takes eight). Face and node
/// indices stay below 2³¹: [`FaceClusters::build`] refuses more triangles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
struct PackedRef(u32);

const FACE_BIT: u32 = 1 << 31;

impl From<NodeRef> for PackedRef {
    fn from(r: NodeRef) -> Self {
        match r {
            NodeRef::Face(f) => PackedRef(f | FACE_BIT),
            NodeRef::Cluster(i) => PackedRef(i),
        }
    }
}

impl From<PackedRef> for NodeRef {
    fn from(p: PackedRef) -> Self {
        if p.0 & FACE_BIT != 0 {
            NodeRef::Face(p.0 & !FACE_BIT)
        } else {
            NodeRef::Cluster(p.0)
        }
    }
}

/// One connected, single-material component with its single-rooted hierarchy.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Surface {
    /// The hierarchy's root (a face when the component is one triangle).
    pub root: NodeRef,
    /// The material id shared by all its faces (0 without materials).
    pub material: u32,
    /// Its faces: `face_order[faces]`.
    pub faces: Range<u32>,
    /// Total area.
    pub area: f32,
    /// Sum of area-weighted normals.
    pub sum_normal: Vec3,
}

/// All face-cluster hierarchies of one triangle set.
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct FaceClusters {
    /// Internal nodes; children precede parents.
    pub nodes: Vec<Node>,
    /// Face indices in depth-first order, so every node's faces are one run.
    pub face_order: Vec<u32>,
    /// Inverse of `face_order`: where each face sits in it.
    pub face_position: Vec<u32>,
    /// One per connected single-material component, ordered by smallest face.
    pub surfaces: Vec<Surface>,
}

impl FaceClusters {
    /// Builds the hierarchies.
    ///
    /// - `positions`: vertex positions; vertices at bit-identical positions
    ///   are treated as one for connectivity (meshes split at UV or normal
    ///   seams stay connected).
    /// - `triangles`: vertex indices.
    /// - `materials`: optional material id per triangle; faces of different
    ///   materials never share a cluster.
    ///
    /// Runs in O(n log n) for bounded vertex valence; components are built
    /// in parallel and the result does not depend on the thread count.
    pub fn build(
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        materials: Option<&[u32]>,
        params: &ClusterParams,
    ) -> Result<Self, ClusterError> {
        build::build(positions, triangles, materials, params)
    }

    /// The faces under `r`.
    pub fn faces(&self, r: NodeRef) -> &[u32] {
        match r {
            NodeRef::Face(f) => {
                let p = self.face_position[f as usize] as usize;
                &self.face_order[p..p + 1]
            }
            NodeRef::Cluster(i) => {
                let range = &self.nodes[i as usize].faces;
                &self.face_order[range.start as usize..range.end as usize]
            }
        }
    }

    /// Where the faces under `r` sit in [`FaceClusters::face_order`].
    pub fn face_range(&self, r: NodeRef) -> Range<u32> {
        match r {
            NodeRef::Face(f) => {
                let p = self.face_position[f as usize];
                p..p + 1
            }
            NodeRef::Cluster(i) => self.nodes[i as usize].faces.clone(),
        }
    }

    /// The children of `r` (none for a face).
    pub fn children(&self, r: NodeRef) -> Option<[NodeRef; 2]> {
        match r {
            NodeRef::Face(_) => None,
            NodeRef::Cluster(i) => Some(self.nodes[i as usize].children()),
        }
    }

    /// Oriented box of `r`. Faces get a tight box in their own plane.
    pub fn obb(&self, r: NodeRef, positions: &[Vec3], triangles: &[[u32; 3]]) -> Obb {
        match r {
            NodeRef::Cluster(i) => self.nodes[i as usize].obb,
            NodeRef::Face(f) => {
                let [a, b, c] = triangles[f as usize].map(|v| positions[v as usize].as_dvec3());
                let e = [(b - a), (c - b), (a - c)];
                let longest = e
                    .iter()
                    .copied()
                    .max_by(|x, y| x.length_squared().total_cmp(&y.length_squared()))
                    .unwrap_or(glam::DVec3::X);
                let n = e[0].cross(-e[2]).normalize_or(longest.any_orthonormal_vector());
                let u = (longest - n * n.dot(longest)).normalize_or(n.any_orthonormal_vector());
                let v = n.cross(u);
                Obb::fit(DMat3::from_cols(u, v, n), glam::DVec3::ZERO, [a, b, c].into_iter())
            }
        }
    }

    /// Depth of the deepest leaf below any surface root (a lone face is 0).
    pub fn max_depth(&self) -> usize {
        let mut depth = vec![0usize; self.nodes.len()];
        let mut best = 0;
        for i in 0..self.nodes.len() {
            let d = self.nodes[i]
                .children()
                .iter()
                .map(|c| match c {
                    NodeRef::Face(_) => 1,
                    NodeRef::Cluster(j) => depth[*j as usize] + 1,
                })
                .max()
                .unwrap_or(1);
            depth[i] = d;
            best = best.max(d);
        }
        best
    }

    /// The clusters at `level` below each surface root (or the leaves above
    /// it), in depth-first order: a cut through all hierarchies.
    pub fn cut_at_level(&self, level: usize) -> Vec<NodeRef> {
        let mut out = Vec::new();
        for s in &self.surfaces {
            let mut stack = vec![(s.root, 0usize)];
            while let Some((r, d)) = stack.pop() {
                match self.children(r) {
                    Some([a, b]) if d < level => {
                        stack.push((b, d + 1));
                        stack.push((a, d + 1));
                    }
                    _ => out.push(r),
                }
            }
        }
        out
    }

    /// Approximate heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>()
            + (self.face_order.capacity() + self.face_position.capacity()) * 4
            + self.surfaces.capacity() * std::mem::size_of::<Surface>()
    }
}

#[cfg(test)]
mod packed_tests {
    use super::*;

    /// Both kinds of child survive packing at the ends of their range, and
    /// a node takes no padding for its box's rotation.
    #[test]
    fn children_pack_into_four_bytes_each() {
        for r in [
            NodeRef::Face(0),
            NodeRef::Face(FACE_BIT - 1),
            NodeRef::Cluster(0),
            NodeRef::Cluster(FACE_BIT - 1),
        ] {
            assert_eq!(NodeRef::from(PackedRef::from(r)), r);
        }
        assert_eq!(std::mem::size_of::<PackedRef>(), 4);
        assert_eq!(std::mem::size_of::<Obb>(), 40);
        assert_eq!(std::mem::size_of::<Node>(), 76);
    }
}
