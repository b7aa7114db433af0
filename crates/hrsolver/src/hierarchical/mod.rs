//! Hierarchical face-cluster radiosity over surfaces.
//!
//! Elements are face-cluster nodes of each surface, created lazily as
//! refinement reaches them; the leaves are the input triangles. Links carry
//! a transfer vector, an error estimate and a visibility state. The solver
//! interleaves refinement, gathering and push-pull while lowering ε.
//!
//! Above the surfaces sits a volume-cluster tree (the pipeline's SAH
//! hierarchy, or a median split built here). The solve starts from a
//! single self-link on its root; refining a volume's self-link links its
//! children to each other, so only the transfers that carry light are
//! opened down to surfaces, and far, dim exchanges stay between clusters.
//! A volume cluster shows `(S · r̂)⁺ + (A − |S|)/4` towards a receiver
//! (its surfaces face every way), passes its irradiance to its children
//! unclipped, and is always opened when close to the other end of a link.
//!
//! New links get their unoccluded transfer first, which is all that the
//! refinement decision needs; rays are cast only for the links that stay.
//!
//! Quantities per RGB channel: `b` radiosity (exitance), `e` emitted
//! exitance, ρ reflectance, E the irradiance vector (one 3-vector per
//! channel). Leaf radiosity: `b = e + ρ (S · E)⁺ / A`.

mod audit;

pub use audit::EnergyAudit;

use facecluster::{FaceClusters, NodeRef};
use glam::{DMat3, DMat4, DVec3, Vec3};
use patchmesh::{PatchMesh, SplitRule};

use crate::sampling::Polygon;
use crate::shaft::{Box3, Cap, Shaft, ShaftTest};
use crate::transfer::{clipped_irradiance_vector, estimate_transfer, AreaSampler, Visibility, VisibilityState};

const NONE: u32 = u32::MAX;

/// One mesh's geometry and hierarchy, object space.
#[derive(Clone, Copy, Debug)]
pub struct MeshInput<'a> {
    /// Vertex positions.
    pub positions: &'a [Vec3],
    /// Triangles.
    pub triangles: &'a [[u32; 3]],
    /// Its face-cluster hierarchies.
    pub clusters: &'a FaceClusters,
}

/// One placed surface: a surface of a mesh under a transform, with its material.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceInput {
    /// Index into the meshes.
    pub mesh: u32,
    /// Index into that mesh's `FaceClusters::surfaces`.
    pub surface: u32,
    /// World from object. Similarity transforms are exact; a non-uniform
    /// scale makes areas approximate (S is exact: it transforms by the
    /// cofactor matrix).
    pub world_from_object: DMat4,
    /// Diffuse reflectance per channel, in [0, 1).
    pub reflectance: DVec3,
    /// Emitted exitance per channel (π × emitted radiance).
    pub emission: DVec3,
}

/// A light that is not geometry. Strengths are per RGB channel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightInput {
    /// Point light of radiant intensity `intensity` (W/sr).
    Point {
        /// World position.
        position: DVec3,
        /// Radiant intensity.
        intensity: DVec3,
    },
    /// Spot light: a point light times a smooth cone fall-off.
    Spot {
        /// World position.
        position: DVec3,
        /// Unit direction the spot points along.
        direction: DVec3,
        /// Radiant intensity on the axis.
        intensity: DVec3,
        /// Inner cone half-angle (radians): full intensity inside.
        inner_cone: f64,
        /// Outer cone half-angle (radians): nothing outside.
        outer_cone: f64,
    },
    /// Distant light travelling along `direction`.
    Directional {
        /// Unit travel direction.
        direction: DVec3,
        /// Irradiance on a surface facing the light.
        irradiance: DVec3,
    },
    /// Sky: radiance from every direction, interpolated between horizon and
    /// zenith by the sine of the elevation (equal for a uniform sky).
    Sky {
        /// Radiance straight up.
        zenith: DVec3,
        /// Radiance at and below the horizon.
        horizon: DVec3,
        /// Unit up direction.
        up: DVec3,
    },
}

impl LightInput {
    /// A spot light's fall-off towards a point in unit direction `to_light`
    /// from it (1 inside the inner cone, 0 outside the outer, squared
    /// linear in the cosine between); 1 for every other light.
    pub fn falloff(&self, to_light: DVec3) -> f64 {
        match *self {
            LightInput::Spot {
                direction,
                inner_cone,
                outer_cone,
                ..
            } => {
                let c = direction.dot(-to_light);
                let (ci, co) = (inner_cone.cos(), outer_cone.cos());
                let t = if ci > co {
                    ((c - co) / (ci - co)).clamp(0.0, 1.0)
                } else if c >= co {
                    1.0
                } else {
                    0.0
                };
                t * t
            }
            _ => 1.0,
        }
    }
}

/// A child of a volume cluster: another volume cluster or a surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VolumeChild {
    /// Index into [`VolumeTree::nodes`].
    Volume(u32),
    /// Index into the solver's surfaces.
    Surface(u32),
}

/// A binary volume-cluster tree over the surfaces (thesis §4.3): each node
/// holds its two children. Every surface must appear exactly once, every
/// node must be reachable from `root` exactly once.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VolumeTree {
    /// Inner clusters.
    pub nodes: Vec<[VolumeChild; 2]>,
    /// The root; `None` only without surfaces.
    pub root: Option<VolumeChild>,
}

impl VolumeTree {
    /// A median-split tree over surface boxes (largest axis, box centres),
    /// for callers without a hierarchy of their own. Deterministic.
    pub fn median_split(boxes: &[Box3]) -> Self {
        let mut tree = VolumeTree::default();
        if boxes.is_empty() {
            return tree;
        }
        let mut ids: Vec<u32> = (0..boxes.len() as u32).collect();
        // (range, node to patch, which child); usize::MAX patches the root.
        let mut work = vec![(0usize, ids.len(), usize::MAX, 0usize)];
        while let Some((lo, hi, parent, slot)) = work.pop() {
            let me = if hi - lo == 1 {
                VolumeChild::Surface(ids[lo])
            } else {
                VolumeChild::Volume(tree.nodes.len() as u32)
            };
            if parent == usize::MAX {
                tree.root = Some(me);
            } else {
                tree.nodes[parent][slot] = me;
            }
            let VolumeChild::Volume(v) = me else { continue };
            tree.nodes.push([me; 2]);
            let bounds = ids[lo..hi]
                .iter()
                .fold(Box3::EMPTY, |b, &i| b.union(&boxes[i as usize]));
            let ext = bounds.max - bounds.min;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = lo + (hi - lo) / 2;
            let key = |i: u32| {
                let b = &boxes[i as usize];
                (b.min[axis] + b.max[axis]) * 0.5
            };
            ids[lo..hi].select_nth_unstable_by(mid - lo, |&a, &b| key(a).total_cmp(&key(b)).then(a.cmp(&b)));
            work.push((mid, hi, v as usize, 1));
            work.push((lo, mid, v as usize, 0));
        }
        tree
    }

    /// Checks that the tree covers `surfaces` surfaces exactly once each and
    /// every node exactly once, with no cycles.
    pub fn check(&self, surfaces: usize) -> Result<(), SolverError> {
        let bad = |why: String| Err(SolverError::InvalidVolumeTree(why));
        let Some(root) = self.root else {
            return if surfaces == 0 {
                Ok(())
            } else {
                bad(format!("no root over {surfaces} surfaces"))
            };
        };
        let mut seen_surface = vec![false; surfaces];
        let mut seen_node = vec![false; self.nodes.len()];
        let mut stack = vec![root];
        while let Some(c) = stack.pop() {
            match c {
                VolumeChild::Surface(s) => match seen_surface.get_mut(s as usize) {
                    None => return bad(format!("surface {s} out of range ({surfaces} surfaces)")),
                    Some(true) => return bad(format!("surface {s} appears twice")),
                    Some(x) => *x = true,
                },
                VolumeChild::Volume(v) => match seen_node.get_mut(v as usize) {
                    None => return bad(format!("node {v} out of range ({} nodes)", self.nodes.len())),
                    Some(true) => return bad(format!("node {v} is reached twice")),
                    Some(x) => {
                        *x = true;
                        stack.extend(self.nodes[v as usize]);
                    }
                },
            }
        }
        if let Some(s) = seen_surface.iter().position(|&x| !x) {
            return bad(format!("surface {s} is not in the tree"));
        }
        if let Some(v) = seen_node.iter().position(|&x| !x) {
            return bad(format!("node {v} is not reachable from the root"));
        }
        Ok(())
    }
}

/// A point where [`Solver::final_gather`] evaluates the radiosity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GatherPoint {
    /// The solver surface it lies on.
    pub surface: u32,
    /// A face of that surface's mesh that holds it.
    pub face: u32,
    /// World position.
    pub position: DVec3,
    /// World unit normal.
    pub normal: DVec3,
}

/// One triangle of a surface's output mesh where it was refined below
/// the input triangles ([`Solver::refined_surface`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct OutputTriangle {
    /// The input face it lies in.
    pub face: u32,
    /// Vertices: the mesh's own indices below `RefinedSurface::first_new_vertex`,
    /// new vertices (`new_positions[v - first_new_vertex]`) from there on.
    pub vertices: [u32; 3],
    /// World-space area-weighted normal S.
    pub sum_normal: DVec3,
    /// Radiosity of the patch it lies in.
    pub radiosity: DVec3,
    /// Radiosity at its three vertices, in their order: the linear field
    /// (mean and gradient) of the patch it lies in, evaluated there.
    pub corners: [DVec3; 3],
    /// The share of it that light can reach (the rest is covered: under a
    /// box standing on it, say). Vertex values should weigh triangles by
    /// `live` × area, so that the dark covered part does not bleed into
    /// the open floor beside the box.
    pub live: f64,
}

/// The radiosity at one face's corners ([`Solver::face_corners`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct FaceCorners {
    /// The face (index in its mesh).
    pub face: u32,
    /// Radiosity at its vertices, in their order.
    pub corners: [DVec3; 3],
    /// The share of it that light can reach (see [`OutputTriangle::live`]).
    pub live: f64,
}

/// A surface's output mesh after patch refinement: conforming (no
/// t-vertices: the faces beside refined ones are re-triangulated through
/// the vertices their neighbours' cuts put on their sides).
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RefinedSurface {
    /// The mesh's vertex count: indices from here on are new vertices.
    pub first_new_vertex: u32,
    /// Object-space positions of the new vertices.
    pub new_positions: Vec<DVec3>,
    /// Triangles, grouped by input face in face order.
    pub triangles: Vec<OutputTriangle>,
    /// Patch leaves (input triangles included) and t-vertices before triangulation.
    pub leaves: usize,
    /// Distinct t-vertices among the leaves, removed by the triangulation.
    pub t_vertices: usize,
}

/// What the solver refuses.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SolverError {
    /// A volume tree that does not cover the surfaces exactly once.
    #[error("invalid volume tree: {0}")]
    InvalidVolumeTree(String),
}

/// How refinement and iteration interleave.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Schedule {
    /// Refine, gather and push-pull once per iteration, lowering ε each time
    /// (fast first pictures).
    #[default]
    Interleaved,
    /// Refine to ε, then gather and push-pull until converged, then lower ε
    /// and repeat.
    Scheduled,
}

/// Solver settings.
///
/// | field | default | meaning |
/// |---|---|---|
/// | `samples` | 16 | sample pairs (and rays) per link |
/// | `epsilon_start` | 1e-2 | first refinement threshold, as a fraction of the total emitted power |
/// | `epsilon` | 1e-4 | final threshold, same units |
/// | `epsilon_factor` | 0.25 | ε is multiplied by this after each iteration until it reaches `epsilon` |
/// | `max_iterations` | 10,000 | iterations of refine (while it changes anything) + gather + push-pull |
/// | `tolerance` | 1e-4 | stop at the final ε when the relative change in total power, times ρ/(1 − ρ) for the largest ρ (the light still to come), falls below this |
/// | `max_links` | 20,000,000 | link budget: refinement stops, with a note in the stats, beyond this |
/// | `max_bytes` | 16 GiB | memory budget: refinement stops, with a note in the stats, once elements and links would take more |
/// | `schedule` | interleaved | [`Schedule`]: interleaved or scheduled refinement |
/// | `volume_clusters` | true | start from one self-link on the volume-cluster root (off: one link per pair of surfaces, quadratic) |
/// | `patches` | BSP, snap 0.2 | refinement below the input triangles ([`patchmesh::SplitRule`]); `None`: input triangles are the leaves |
/// | `patch_min_size` | 1e-3 | patches are not split below an area of (this × the scene radius)² |
/// | `patch_max_depth` | 12 | nor more than this many cuts below their input triangle (at most 2¹² patches each) |
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverSettings {
    /// Sample pairs per link.
    pub samples: usize,
    /// Starting ε (fraction of total emitted power).
    pub epsilon_start: f64,
    /// Final ε.
    pub epsilon: f64,
    /// ε schedule factor.
    pub epsilon_factor: f64,
    /// Iteration cap.
    pub max_iterations: usize,
    /// Convergence tolerance on total power change.
    pub tolerance: f64,
    /// Link budget.
    pub max_links: usize,
    /// Memory budget in bytes (elements and links, see [`Solver::memory_bytes`]).
    pub max_bytes: usize,
    /// Interleaved or scheduled.
    pub schedule: Schedule,
    /// Volume clusters as link end points above the surfaces.
    pub volume_clusters: bool,
    /// How input triangles are refined into patches (`None`: not at all).
    pub patches: Option<SplitRule>,
    /// Smallest patch side, as a fraction of the scene radius.
    pub patch_min_size: f64,
    /// Most cuts below an input triangle.
    pub patch_max_depth: u32,
    /// Push-pull hands each child the mean over itself of a linear
    /// irradiance field (its links' gradients across the receiver) instead
    /// of its parent's constant mean: on the Cornell box 4.7% → 4.4% mean
    /// abs. error against the independent reference, 144× split 2.9% →
    /// 2.4% (over a mean that still included the lamp's points), at 7%
    /// more solve time on Sponza. `false` for the constant push.
    pub linear_push: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            samples: 16,
            epsilon_start: 1e-2,
            epsilon: 1e-4,
            epsilon_factor: 0.25,
            max_iterations: 10_000,
            tolerance: 1e-4,
            max_links: 20_000_000,
            max_bytes: 16 << 30,
            schedule: Schedule::Interleaved,
            volume_clusters: true,
            patches: Some(SplitRule::default()),
            patch_min_size: 1e-3,
            patch_max_depth: 12,
            linear_push: true,
        }
    }
}

/// Per-iteration record.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct IterationStats {
    /// ε used for refinement, absolute (power units).
    pub epsilon: f64,
    /// Links after refinement.
    pub links: usize,
    /// Elements after refinement.
    pub elements: usize,
    /// Total radiosity power Σ b·A (sum of channels).
    pub total_power: f64,
    /// Relative change of total power from the previous iteration.
    pub change: f64,
    /// Largest error estimate among links that could not be refined further.
    pub max_link_error: f64,
    /// The solver's own estimate of its relative error: per link, its BFA
    /// value (the power it carries, at most) times how far its kernel can
    /// vary over its ends, `min(1, (r_s + r_r) / d)`; summed over every
    /// link (self-links count whole, light links their BFA value) and
    /// divided by the total power. It falls as refinement shrinks the links
    /// against their lengths.
    pub error_estimate: f64,
    /// Seconds since the solver was created (initial linking included).
    pub seconds: f64,
    /// Seconds this iteration spent refining (links and light links).
    pub refine_seconds: f64,
    /// Rays cast so far (initial links included).
    pub rays: u64,
}

/// What the solve did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SolveStats {
    /// One record per iteration.
    pub iterations: Vec<IterationStats>,
    /// Rays cast for visibility.
    pub rays: u64,
    /// Whether the link budget stopped refinement.
    pub budget_hit: bool,
    /// Refined links whose full visibility a shaft test proved.
    pub shafts_proven: u64,
    /// Patch elements made below the input triangles.
    pub patches: usize,
}

/// What an element stands for. Each kind knows its children: a face
/// cluster's are made from its face-cluster hierarchy when refinement first
/// reaches it, a volume cluster's exist from the start, and a patch's (or an
/// input triangle's) are cut by `patchmesh` when refinement goes below it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// A face-cluster node, or an input triangle, of a placed surface.
    Face {
        /// Index into the solver's surfaces.
        surface: u32,
        /// The node in that surface's mesh hierarchy.
        node: NodeRef,
    },
    /// A volume-tree node over whole surfaces.
    Volume(u32),
    /// A patch below an input triangle: index into the surface's [`PatchMesh`].
    Patch {
        /// Index into the solver's surfaces.
        surface: u32,
        /// The patch.
        patch: u32,
    },
}

/// A surface's patches, made when refinement first goes below one of its triangles.
#[derive(Clone, Debug)]
struct SurfacePatches {
    mesh: PatchMesh,
    /// Position of the surface's first face in its mesh's `face_order`:
    /// patch `i < triangle count` is face `face_order[first + i]`.
    first: u32,
    /// The element of each patch (`NONE` where none was made).
    element: Vec<u32>,
}

#[derive(Clone, Debug)]
struct Element {
    kind: Kind,
    /// Largest reflectance of any channel below (for error estimates).
    rho: f64,
    /// The parent element (`NONE` at the top).
    parent: u32,
    children: [u32; 2],
    area: f64,
    sum_normal: DVec3,
    centre: DVec3,
    radius: f64,
    gathered: [DVec3; 3],
    /// The gradient across the element of the irradiance its own links
    /// gather (per channel, on its faces: see [`Transfer::gradient`]).
    gathered_grad: [DVec3; 3],
    irradiance: [DVec3; 3],
    /// The gradient of the irradiance push-pull left here: its ancestors'
    /// and its own links'. Children take their share of the mean from it.
    irradiance_grad: [DVec3; 3],
    radiosity: DVec3,
    /// Power vector per channel, `P = Σ b S` over the children (eq. 4.18):
    /// `b S` at an element without children.
    power: [DVec3; 3],
    /// Largest radiosity per channel among the elements below.
    b_max: DVec3,
    /// The part of the element that light can reach: the fraction of its
    /// receiver samples (Halton points k < [`PROBED_SAMPLES`]) that are not
    /// covered ([`Visibility::first_hit_is_back`]). Radiosity and
    /// irradiance are those of that part; its area counts as `live × area`.
    live: f64,
    /// Bit k set: receiver sample k is covered (transfers skip it).
    dead: u64,
    /// S of the part light can reach (Σ over the leaves of `live × S`), for
    /// the directional radiosity a cluster sends.
    live_sum_normal: DVec3,
}

/// Receiver samples whose cover is probed per element (the bits of
/// `Element::dead`); later samples count as open.
const PROBED_SAMPLES: usize = 64;
/// Probe rays per receiver sample: a sample is covered when every one meets
/// the back of a surface.
const PROBE_RAYS: u64 = 4;

#[derive(Clone, Copy, Debug)]
struct Link {
    src: u32,
    rcv: u32,
    m: DVec3,
    /// How much the link carries, per unit source radiosity, for its error:
    /// the larger of the transfer vector's L1 norm and the form factor with
    /// each receiver sample projected on its own face (which does not
    /// cancel where a folded receiver takes light from several sides).
    strength: f64,
    /// The same with every sample counted as visible: the error bound where
    /// visibility is uncertain.
    potential: f64,
    /// True once full visibility is proven (by this link's shaft, or a
    /// parent's): refinement below it casts no rays.
    proven: bool,
    state: VisibilityState,
    /// True for an element's link to itself (a curved cluster), which is
    /// never gathered: it only waits to be refined into its children's links.
    is_self: bool,
    /// True when the ends are close and the transfer came from point
    /// pairs (the source has too many faces to integrate exactly): near
    /// contact the 1/r² kernel peaks where few pairs fall, so the estimate,
    /// and the error computed from it, cannot be trusted.
    unreliable: bool,
    /// The gradient of the light it brings across the receiver, per unit
    /// source radiosity ([`Transfer::gradient`]).
    grad: DVec3,
}

impl Link {
    /// The not-gathered link of an element to itself.
    fn self_link(e: u32) -> Link {
        Link {
            src: e,
            rcv: e,
            m: DVec3::ZERO,
            strength: 0.0,
            potential: 0.0,
            state: VisibilityState::Unknown,
            proven: false,
            is_self: true,
            unreliable: false,
            grad: DVec3::ZERO,
        }
    }
}

/// A light's fixed contribution to one element: an irradiance vector per channel.
#[derive(Clone, Copy, Debug)]
struct LightLink {
    light: u32,
    rcv: u32,
    e: [DVec3; 3],
    /// What the link carries for its error: the larger of the irradiance
    /// vector's L1 norm and the irradiance on each sample's own face, for
    /// the largest channel.
    strength: f64,
    /// The same with every sample counted as visible.
    potential: f64,
    state: VisibilityState,
    /// The gradient across the receiver of the irradiance it brings, per
    /// channel (see [`Link::grad`]).
    grad: [DVec3; 3],
}

/// A node of the solver's own box tree over surfaces, for shaft tests.
#[derive(Clone, Debug)]
struct OccluderNode {
    bounds: Box3,
    children: [u32; 2],
    /// The surface at a leaf, `NONE` inside.
    surface: u32,
}

/// The occluder tree for shaft tests: the volume tree with boxes; node 0
/// is the root, children follow their parents.
fn occluders_from_tree(tree: &VolumeTree, boxes: &[Box3]) -> Vec<OccluderNode> {
    let mut nodes: Vec<OccluderNode> = Vec::with_capacity(boxes.len() * 2);
    let Some(root) = tree.root else {
        return nodes;
    };
    let mut work = vec![(root, usize::MAX, 0usize)];
    while let Some((c, parent, slot)) = work.pop() {
        let me = nodes.len();
        if parent != usize::MAX {
            nodes[parent].children[slot] = me as u32;
        }
        match c {
            VolumeChild::Surface(s) => nodes.push(OccluderNode {
                bounds: boxes[s as usize],
                children: [NONE; 2],
                surface: s,
            }),
            VolumeChild::Volume(v) => {
                nodes.push(OccluderNode {
                    bounds: Box3::EMPTY,
                    children: [NONE; 2],
                    surface: NONE,
                });
                let [a, b] = tree.nodes[v as usize];
                work.push((b, me, 1));
                work.push((a, me, 0));
            }
        }
    }
    for i in (0..nodes.len()).rev() {
        if nodes[i].surface == NONE {
            let [a, b] = nodes[i].children;
            nodes[i].bounds = nodes[a as usize].bounds.union(&nodes[b as usize].bounds);
        }
    }
    nodes
}

/// The hierarchical solver's state.
pub struct Solver<'a> {
    occluders: Vec<OccluderNode>,
    started: std::time::Instant,
    eps_rel: f64,
    refined_last: bool,
    done: bool,
    level_converged: bool,
    lights: Vec<LightInput>,
    light_links: Vec<LightLink>,
    /// Length of rays towards distant lights and the sky.
    far: f64,
    meshes: Vec<MeshInput<'a>>,
    surfaces: Vec<SurfaceInput>,
    /// Per mesh: cumulative object-space face areas in `face_order` order.
    cdf: Vec<Vec<f64>>,
    elements: Vec<Element>,
    links: Vec<Link>,
    roots: Vec<u32>,
    /// The element everything hangs from: the volume root (or the only
    /// surface); `NONE` without volume clusters or without surfaces.
    top: u32,
    /// Per volume-tree node: its box and its run of `vol_order`.
    vol_boxes: Vec<Box3>,
    vol_range: Vec<(u32, u32)>,
    /// Surfaces in the volume tree's leaf order, and their cumulative areas.
    vol_order: Vec<u32>,
    vol_cdf: Vec<f64>,
    /// Bytes of the tables that do not grow while solving.
    fixed_bytes: usize,
    /// Per surface: its patches, once refinement went below a triangle.
    patches: Vec<Option<SurfacePatches>>,
    /// Patches are not split below this world area.
    min_patch_area: f64,
    /// Bytes the patch meshes hold (kept up to date at every split, for the
    /// memory budget).
    patch_bytes: usize,
    settings: SolverSettings,
    total_emitted: f64,
    /// Elements whose cover is not probed yet ([`Solver::probe_pending`]).
    unprobed: Vec<u32>,
    /// Per surface: the cofactor of its transform (normals to world).
    cofactors: Vec<DMat3>,
    /// Boundary edges of planar face clusters that were sources of close
    /// links ([`Solver::source_boundary`]), by element.
    boundaries: std::sync::Mutex<std::collections::HashMap<u32, std::sync::Arc<Vec<[DVec3; 2]>>>>,
    /// Statistics so far.
    pub stats: SolveStats,
}

/// Sampling view of one element in world space.
impl Element {
    /// A new face-cluster or patch element of `surf`, glowing with its
    /// emission until the first push-pull.
    fn on_surface(kind: Kind, surf: &SurfaceInput, area: f64, sum_normal: DVec3, centre: DVec3, radius: f64) -> Self {
        Element {
            kind,
            parent: NONE,
            rho: surf.reflectance.max_element(),
            children: [NONE; 2],
            area,
            sum_normal,
            centre,
            radius,
            gathered: [DVec3::ZERO; 3],
            gathered_grad: [DVec3::ZERO; 3],
            irradiance: [DVec3::ZERO; 3],
            irradiance_grad: [DVec3::ZERO; 3],
            radiosity: surf.emission,
            power: [0, 1, 2].map(|c| sum_normal * surf.emission[c]),
            b_max: surf.emission,
            live: 1.0,
            dead: 0,
            live_sum_normal: sum_normal,
        }
    }

    fn is_volume(&self) -> bool {
        matches!(self.kind, Kind::Volume(_))
    }

    /// The surface and node of a face-cluster element.
    fn face(&self) -> Option<(u32, NodeRef)> {
        match self.kind {
            Kind::Face { surface, node } => Some((surface, node)),
            Kind::Volume(_) | Kind::Patch { .. } => None,
        }
    }

    /// The surface of a face-cluster or patch element.
    fn surface(&self) -> Option<u32> {
        match self.kind {
            Kind::Face { surface, .. } | Kind::Patch { surface, .. } => Some(surface),
            Kind::Volume(_) => None,
        }
    }
}

struct ElementSampler<'s, 'a> {
    solver: &'s Solver<'a>,
    e: u32,
}

impl AreaSampler for ElementSampler<'_, '_> {
    fn sample(&self, s: f64, t: f64) -> (DVec3, DVec3) {
        self.solver.sample_point(self.e, s, t)
    }
    fn centre(&self) -> Option<DVec3> {
        let el = &self.solver.elements[self.e as usize];
        (!el.is_volume()).then_some(el.centre)
    }
    fn area(&self) -> f64 {
        self.solver.elements[self.e as usize].area
    }
    fn sum_normal(&self) -> DVec3 {
        self.solver.elements[self.e as usize].sum_normal
    }
    fn dead(&self, k: usize) -> bool {
        k < PROBED_SAMPLES && self.solver.elements[self.e as usize].dead >> k & 1 == 1
    }
}

/// How much more a link into a curved receiver may be in error: one
/// irradiance vector per channel cannot hold light arriving from opposite
/// sides, and δ-clipping then drops it, so links into folded clusters are
/// refined until the receivers are nearly flat: `1 + 1000 (1 − |S| / A)`.
/// (20 left the shadowed sides of Sponza's columns black; 1000 costs about
/// 2× the solve time there.)
const CURVATURE_WEIGHT: f64 = 1000.0;

/// A link with a volume-cluster end is "close" when the centres are nearer
/// than this many times the sum of the bounding radii; close volume links
/// are opened whenever any light could pass (1.0 instead: 1.7× the error
/// against linking all pairs in `tests/volume_clusters.rs`, for 2% fewer links).
const CLOSE: f64 = 2.0;

fn curvature_weight(e: &Element) -> f64 {
    let folded = (1.0 - e.sum_normal.length() / e.area.max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
    1.0 + CURVATURE_WEIGHT * folded
}

/// Number of input faces under element `e`.
fn mesh_faces(solver: &Solver, e: u32) -> usize {
    let el = &solver.elements[e as usize];
    if matches!(el.kind, Kind::Patch { .. }) {
        return 1;
    }
    let Some((surface, node)) = el.face() else {
        return usize::MAX;
    };
    let surf = &solver.surfaces[surface as usize];
    solver.meshes[surf.mesh as usize].clusters.face_range(node).len()
}

fn cofactor(m: &DMat4) -> DMat3 {
    let a = DMat3::from_mat4(*m);
    let det = a.determinant();
    if det == 0.0 {
        return DMat3::ZERO;
    }
    a.inverse().transpose() * det
}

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
        Self::build(meshes, surfaces, None, lights, scene_radius, settings, vis)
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
        volumes.check(surfaces.len())?;
        Ok(Self::build(
            meshes,
            surfaces,
            Some(volumes),
            lights,
            scene_radius,
            settings,
            vis,
        ))
    }

    fn build(
        meshes: Vec<MeshInput<'a>>,
        surfaces: Vec<SurfaceInput>,
        volumes: Option<VolumeTree>,
        lights: Vec<LightInput>,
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
            done: false,
            level_converged: true,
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
        let light_pending: Vec<(u32, u32, bool)> = (0..solver.lights.len() as u32)
            .flat_map(|l| solver.roots.iter().map(move |&r| (l, r, false)))
            .collect();
        let made = solver.new_light_links(&light_pending, false, vis);
        for ll in &made {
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
    fn make_volume_elements(&mut self, tree: &VolumeTree, boxes: &[Box3]) {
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
                radius: (bounds.max - centre).length(),
                gathered: [DVec3::ZERO; 3],
                gathered_grad: [DVec3::ZERO; 3],
                irradiance: [DVec3::ZERO; 3],
                irradiance_grad: [DVec3::ZERO; 3],
                radiosity: (a.radiosity * a.area + b.radiosity * b.area) / area.max(f64::MIN_POSITIVE),
                power: [0, 1, 2].map(|c| a.power[c] + b.power[c]),
                b_max: a.b_max.max(b.b_max),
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
    fn projected_area(&self, e: u32, dir: DVec3) -> f64 {
        let el = &self.elements[e as usize];
        if !el.is_volume() {
            el.sum_normal.dot(dir)
        } else {
            el.sum_normal.dot(dir).max(0.0) + (el.area - el.sum_normal.length()).max(0.0) * 0.25
        }
    }

    /// Whether `e` may send light to itself: a folded face cluster, or any
    /// volume cluster (whose surfaces may face each other).
    fn is_curved(&self, e: u32) -> bool {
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
    fn element_box(&self, e: u32) -> Box3 {
        let el = &self.elements[e as usize];
        match el.kind {
            Kind::Volume(v) => self.vol_boxes[v as usize],
            Kind::Face { surface, node } => self.node_box(surface, node),
            Kind::Patch { surface, patch } => Box3::around(self.patch_corners(surface, patch)),
        }
    }

    fn node_box(&self, surface: u32, node: NodeRef) -> Box3 {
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

    fn is_planar(&self, e: u32) -> bool {
        let el = &self.elements[e as usize];
        !el.is_volume() && el.sum_normal.length() >= el.area * (1.0 - 1e-6) && el.sum_normal.length() > 0.0
    }

    /// True when no geometry but the two elements can lie in the shaft
    /// between them (Haines), capped by their planes. Only for planar pairs.
    fn shaft_clear(&self, a: u32, b: u32) -> bool {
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
    fn may_exchange(&self, src: u32, rcv: u32) -> bool {
        let (s, r) = (&self.elements[src as usize], &self.elements[rcv as usize]);
        let behind = |a: &Element, b: &Element| {
            let n = a.sum_normal;
            let planar = n.length() >= a.area * (1.0 - 1e-6);
            planar && n.length() > 0.0 && n.normalize().dot(b.centre - a.centre) + b.radius <= 0.0
        };
        !behind(s, r) && !behind(r, s)
    }

    /// World corners of a patch.
    fn patch_corners(&self, surface: u32, patch: u32) -> Vec<DVec3> {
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
    fn patch_of(&mut self, e: u32) -> Option<(u32, u32)> {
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

    fn make_patch_element(&mut self, surface: u32, patch: u32) -> u32 {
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
        let e = self.push_surface_element(Kind::Patch { surface, patch }, area, sum_normal, centre, radius);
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
    fn split_patch(&mut self, e: u32) -> Option<[u32; 2]> {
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

    fn make_element(&mut self, surface: u32, node: NodeRef) -> u32 {
        let surf = self.surfaces[surface as usize];
        let mesh = self.meshes[surf.mesh as usize];
        let xf = surf.world_from_object;
        let cof = cofactor(&xf);
        let range = mesh.clusters.face_range(node);
        let cdf = &self.cdf[surf.mesh as usize];
        let lo = if range.start == 0 {
            0.0
        } else {
            cdf[range.start as usize - 1]
        };
        let obj_area = cdf[range.end as usize - 1] - lo;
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
        self.push_surface_element(Kind::Face { surface, node }, area, sum_normal, centre, radius)
    }

    /// Adds an element on a surface (a face-cluster node or a patch) and
    /// queues it for covered-point probing ([`Solver::probe_pending`]).
    fn push_surface_element(&mut self, kind: Kind, area: f64, sum_normal: DVec3, centre: DVec3, radius: f64) -> u32 {
        let surface = match kind {
            Kind::Face { surface, .. } | Kind::Patch { surface, .. } => surface,
            _ => unreachable!("volume elements are made in make_volume_elements"),
        };
        let surf = self.surfaces[surface as usize];
        self.elements
            .push(Element::on_surface(kind, &surf, area, sum_normal, centre, radius));
        let e = self.elements.len() as u32 - 1;
        self.unprobed.push(e);
        e
    }

    /// Samples a point uniformly by (object-space) area over an element's
    /// faces: the world point and the unit world normal of its face.
    fn sample_point(&self, e: u32, s: f64, t: f64) -> (DVec3, DVec3) {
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
        let lo = if range.start == 0 {
            0.0
        } else {
            cdf[range.start as usize - 1]
        };
        let hi = cdf[range.end as usize - 1];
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
        let su = within.sqrt();
        let p = a * (1.0 - su) + b * (su * (1.0 - t)) + c * (su * t);
        let n = self.cofactors[surface as usize] * (b - a).cross(c - a);
        (surf.world_from_object.transform_point3(p), n.normalize_or_zero())
    }

    /// Up to this many source faces, a close link's transfer is computed
    /// exactly in the source (point pairs are unreliable for touching elements).
    const EXACT_SOURCE_FACES: usize = 32;
    /// Sources with at most this many faces are always integrated exactly.
    const ALWAYS_EXACT_FACES: usize = 2;

    fn source_faces(&self, e: u32) -> Option<Vec<Polygon>> {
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

    /// Input triangle `f` of surface `surface`, world space (`None` if degenerate).
    fn face_polygon(&self, surface: u32, f: u32) -> Option<Polygon> {
        let surf = &self.surfaces[surface as usize];
        let mesh = &self.meshes[surf.mesh as usize];
        let corners = mesh.triangles[f as usize].map(|v| {
            surf.world_from_object
                .transform_point3(mesh.positions[v as usize].as_dvec3())
        });
        Polygon::new(corners.to_vec())
    }

    /// Most boundary edges a planar source may have for
    /// [`crate::transfer::boundary_transfer`] (its cost per receiver sample).
    const BOUNDARY_EDGES: usize = 4096;

    /// The boundary of planar face-cluster element `e` in world space, its
    /// edges counter-clockwise seen from the front (faces' edges that no
    /// neighbour inside `e` shares in the opposite direction), in a fixed
    /// order; `None` for other elements or past [`Self::BOUNDARY_EDGES`].
    fn source_boundary(&self, e: u32) -> Option<std::sync::Arc<Vec<[DVec3; 2]>>> {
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

    /// Estimates a link. `proven`: full visibility is known (no rays).
    /// `defer`: no rays yet either, but the visibility is unknown: the link
    /// gets its unoccluded transfer and state `Unknown`, enough to decide
    /// whether to refine it (the error does not depend on the rays, see
    /// [`Solver::link_error`]); only links that are kept are then sampled.
    fn new_link(&self, src: u32, rcv: u32, proven: bool, defer: bool, vis: &impl Visibility) -> (Link, u64) {
        let skip_visibility = proven || defer;
        let (s_el, r_el) = (&self.elements[src as usize], &self.elements[rcv as usize]);
        let close = (s_el.centre - r_el.centre).length() < 2.0 * (s_el.radius + r_el.radius);
        // Small sources are always integrated exactly (cheap, and it removes
        // the sampling noise that 1/(1 − ρ) amplifies in bright scenes);
        // larger ones only when close, where point pairs are unreliable.
        let small = mesh_faces(self, src) <= Self::ALWAYS_EXACT_FACES;
        let exact = if close || small { self.source_faces(src) } else { None };
        let s = ElementSampler { solver: self, e: src };
        let r = ElementSampler { solver: self, e: rcv };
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
        let t = match (exact, by_boundary) {
            (Some(polys), _) => {
                crate::transfer::exact_transfer(&polys, &r, self.settings.samples, vis, skip_visibility)
            }
            (None, Some(t)) => t,
            (None, None) => estimate_transfer(&s, &r, self.settings.samples, vis, skip_visibility),
        };
        let l1 = |v: DVec3| v.x.abs() + v.y.abs() + v.z.abs();
        let link = Link {
            src,
            rcv,
            m: t.m,
            strength: l1(t.m).max(t.form_factor).max(t.spread),
            potential: l1(t.unoccluded).max(t.potential).max(t.spread_potential),
            state: if proven || !defer {
                t.state
            } else {
                VisibilityState::Unknown
            },
            proven,
            is_self: false,
            unreliable,
            grad: t.gradient,
        };
        (link, t.rays as u64)
    }

    /// Estimates many links (or light links) in parallel with `estimate`,
    /// which returns each link and the rays it cast; the result is in input
    /// order, so it does not depend on the thread count.
    fn estimate_all<T: Send>(
        &mut self,
        pending: &[(u32, u32, bool)],
        estimate: impl Fn(&Self, u32, u32, bool) -> (T, u64) + Sync,
    ) -> Vec<T> {
        use rayon::prelude::*;
        let this = &*self;
        let made: Vec<(T, u64)> = pending
            .par_iter()
            .with_min_len(64)
            .map(|&(a, b, proven)| estimate(this, a, b, proven))
            .collect();
        self.stats.rays += made.iter().map(|m| m.1).sum::<u64>();
        made.into_iter().map(|m| m.0).collect()
    }

    /// Probes the cover of every element made since the last call, in
    /// parallel: each of its first receiver samples is covered when all of
    /// [`PROBE_RAYS`] cosine-distributed rays from it meet the back of a
    /// surface first (it lies inside a closed object: under a box standing
    /// on the floor, behind a lamp set flush on a wall). Transfers then skip
    /// covered samples, and the element's light and area are those of its
    /// open part: otherwise light pushed into covered parts is reflected by
    /// them, yet no link can carry it out (3% of the Cornell box's light).
    fn probe_pending(&mut self, vis: &impl Visibility) {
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
                    let u = ny.any_orthonormal_vector();
                    let v = ny.cross(u);
                    let covered = (0..PROBE_RAYS).all(|j| {
                        let i = k as u64 * PROBE_RAYS + j + 1;
                        let (a, b) = (
                            crate::sampling::radical_inverse(i, 11),
                            crate::sampling::radical_inverse(i, 13),
                        );
                        let r = a.sqrt();
                        let phi = std::f64::consts::TAU * b;
                        let dir =
                            (u * (r * phi.cos()) + v * (r * phi.sin()) + ny * (1.0 - a).max(0.0).sqrt()).normalize();
                        rays += 1;
                        vis.first_hit_is_back(y, dir, this.far) == Some(true)
                    });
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

    fn new_links(&mut self, pending: &[(u32, u32, bool)], defer: bool, vis: &impl Visibility) -> Vec<Link> {
        self.probe_pending(vis);
        self.estimate_all(pending, |s, src, rcv, proven| s.new_link(src, rcv, proven, defer, vis))
    }

    /// One sample of a light seen from `y` on a face with unit normal `n`:
    /// (strength per channel, unit direction towards the light, far end of
    /// the visibility segment), or `None` when it cannot reach y (behind the
    /// face, for `cull`). `strength · (n · dir)⁺` is the sample's
    /// irradiance on its face. `disk`:
    /// the area one sample stands for, which bounds a point light's 1/r² at
    /// contact. `h`: the sample's Halton point (h[0], h[1] pick the sky
    /// direction).
    ///
    /// The sky is sampled with density cos θ / π over the face's
    /// hemisphere, so each sample's strength is `π L / cos θ` along its
    /// direction: its normal component is exactly π L, and a uniform sky
    /// gives a plane exactly π L whatever the samples (uniform hemisphere
    /// directions from a Halton sequence starting at 0 left it 1/(2n) short).
    fn light_sample(
        &self,
        light: &LightInput,
        y: DVec3,
        n: DVec3,
        cull: bool,
        h: [f64; 4],
        disk: f64,
    ) -> Option<(DVec3, DVec3, DVec3)> {
        let faces = |dir: DVec3| !cull || n.dot(dir) > 0.0;
        match *light {
            LightInput::Point { position, intensity }
            | LightInput::Spot {
                position, intensity, ..
            } => {
                let d = position - y;
                let d2 = d.length_squared() + disk;
                let dir = d.normalize_or_zero();
                let falloff = light.falloff(dir);
                (falloff > 0.0 && d2 > 0.0 && faces(dir)).then(|| (intensity * (falloff / d2), dir, position))
            }
            LightInput::Directional { direction, irradiance } => {
                let dir = -direction.normalize_or_zero();
                faces(dir).then(|| (irradiance, dir, y + dir * self.far))
            }
            LightInput::Sky { zenith, horizon, up } => {
                // Malley: a uniform disk point lifted onto the hemisphere.
                let r = h[0].sqrt();
                let phi = std::f64::consts::TAU * h[1];
                let cos = (1.0 - h[0]).max(0.0).sqrt().max(1e-6);
                let u = n.any_orthonormal_vector();
                let v = n.cross(u);
                let dir = (u * (r * phi.cos()) + v * (r * phi.sin()) + n * cos).normalize();
                let elevation = dir.dot(up).clamp(0.0, 1.0);
                let radiance = horizon.lerp(zenith, elevation);
                Some((radiance * (std::f64::consts::PI / cos), dir, y + dir * self.far))
            }
        }
    }

    /// As [`Solver::new_link`], for a light: each open receiver sample takes
    /// what reaches the front of its face, and the link keeps the
    /// irradiance vectors that best predict those per-face irradiances
    /// ([`crate::transfer::NormalFit`]).
    fn new_light_link(
        &self,
        light: u32,
        rcv: u32,
        proven: bool,
        defer: bool,
        vis: &impl Visibility,
    ) -> (LightLink, u64) {
        let skip_visibility = proven || defer;
        let n = self.settings.samples.max(1);
        let light_input = self.lights[light as usize];
        let area = self.elements[rcv as usize].area;
        let mut seen = crate::transfer::NormalFit::<3>::default();
        let mut free = crate::transfer::NormalFit::<3>::default();
        let mut shape = crate::transfer::GradientFit::default();
        let (mut visible, mut rays) = (0usize, 0usize);
        let (mut arriving_seen, mut arriving_free) = ([DVec3::ZERO; 3], [DVec3::ZERO; 3]);
        let disk = area / (std::f64::consts::PI * n as f64);
        let sampler = ElementSampler { solver: self, e: rcv };
        for k in 0..n {
            if sampler.dead(k) {
                continue;
            }
            let h = crate::sampling::halton4(k as u64);
            let (y, ny) = self.sample_point(rcv, h[2], h[3]);
            let mut on_face = DVec3::ZERO;
            let mut is_seen = false;
            if let Some((strength, dir, to)) = self.light_sample(&light_input, y, ny, true, h, disk) {
                on_face = strength * ny.dot(dir).max(0.0);
                is_seen = skip_visibility || {
                    rays += 1;
                    vis.visible(y, to)
                };
                for c in 0..3 {
                    arriving_free[c] += dir * strength[c];
                    if is_seen {
                        arriving_seen[c] += dir * strength[c];
                    }
                }
                if is_seen {
                    visible += 1;
                }
            }
            free.push(ny, on_face.to_array());
            seen.push(ny, if is_seen { on_face.to_array() } else { [0.0; 3] });
            shape.push(y, ny, on_face.element_sum());
        }
        let e = seen.fit();
        let e_free = free.fit();
        let live = seen.count().max(1) as f64;
        let mean = |v: &crate::transfer::NormalFit<3>| v.mean().into_iter().fold(0.0, f64::max);
        let l1 = |v: &DVec3| v.x.abs() + v.y.abs() + v.z.abs();
        let spread = |v: &[DVec3; 3]| v.iter().map(|x| l1(x) / live).fold(0.0, f64::max);
        let strength = e
            .iter()
            .map(l1)
            .fold(0.0, f64::max)
            .max(mean(&seen))
            .max(spread(&arriving_seen));
        let potential = e_free
            .iter()
            .map(l1)
            .fold(0.0, f64::max)
            .max(mean(&free))
            .max(spread(&arriving_free));
        let state = if defer && !proven {
            VisibilityState::Unknown
        } else if skip_visibility || visible == rays {
            VisibilityState::Full
        } else if visible == 0 {
            VisibilityState::Hidden
        } else {
            VisibilityState::Partial
        };
        // The fall-off of the unoccluded light across the receiver (the
        // same shape in every channel), scaled per channel to the share the
        // visible samples carry, as for links. Only a light at a point
        // falls off: the sun and the sky light a plane evenly where nothing
        // blocks them, and their samples' spread is noise, not a gradient.
        let free_sum: f64 = free.mean().iter().sum();
        let seen_means = seen.mean();
        let g = shape.gradient();
        let at_a_point = matches!(light_input, LightInput::Point { .. } | LightInput::Spot { .. });
        let grad = if free_sum > 0.0 && at_a_point {
            seen_means.map(|m| g * (m / free_sum))
        } else {
            [DVec3::ZERO; 3]
        };
        (
            LightLink {
                light,
                rcv,
                e,
                strength,
                potential,
                state,
                grad,
            },
            rays as u64,
        )
    }

    fn new_light_links(&mut self, pending: &[(u32, u32, bool)], defer: bool, vis: &impl Visibility) -> Vec<LightLink> {
        self.probe_pending(vis);
        self.estimate_all(pending, |s, light, rcv, proven| {
            s.new_light_link(light, rcv, proven, defer, vis)
        })
    }

    fn light_error(&self, l: &LightLink) -> f64 {
        let r = &self.elements[l.rcv as usize];
        let rho = r.rho.max(0.05);
        let e1 = if l.state == VisibilityState::Full {
            l.strength
        } else {
            l.potential
        };
        r.area * r.live * e1 * rho * curvature_weight(r)
    }

    fn refine_lights(&mut self, eps: f64, vis: &impl Visibility) -> f64 {
        let mut frontier = std::mem::take(&mut self.light_links);
        let mut kept = Vec::with_capacity(frontier.len());
        let mut max_unrefined = 0.0f64;
        // Breadth-first rounds: decide sequentially, estimate in parallel.
        while !frontier.is_empty() {
            let mut pending = Vec::new();
            let n_front = frontier.len();
            for (i, l) in frontier.drain(..).enumerate() {
                let later = n_front - i - 1;
                let err = self.light_error(&l);
                if err <= eps {
                    kept.push(l);
                    continue;
                }
                let links = kept.len() + pending.len() + self.links.len() + later + 2;
                if links > self.settings.max_links || self.over_memory(links) {
                    self.stats.budget_hit = true;
                    max_unrefined = max_unrefined.max(err);
                    kept.push(l);
                    continue;
                }
                let light = self.lights[l.light as usize];
                // Below the input triangles: at shadow boundaries, and where
                // a nearby light's fall-off varies over the receiver.
                let kids = if self.splits_into_patches(l.rcv)
                    && self.elements[l.rcv as usize].children[0] == NONE
                    && l.state != VisibilityState::Partial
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
    fn splits_into_patches(&self, e: u32) -> bool {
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
    fn refinable(&self, e: u32) -> bool {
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
    fn light_variation(&self, light: &LightInput, rcv: u32) -> f64 {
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
    fn children_for(&mut self, e: u32, partial: bool) -> Option<[u32; 2]> {
        let el = &self.elements[e as usize];
        if el.children[0] != NONE {
            return Some(el.children);
        }
        if !partial && self.splits_into_patches(e) {
            return None;
        }
        self.ensure_children(e)
    }

    fn ensure_children(&mut self, e: u32) -> Option<[u32; 2]> {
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
            el.parent = e;
        }
        self.elements[e as usize].children = [a, b];
        Some([a, b])
    }

    /// The BFA error estimate of a link: the power it may carry,
    /// `A_R · |m|₁ · max(b_S) · max(ρ_R)` (ρ_R ≥ 0.05 so that the light
    /// reaching dark surfaces is still resolved).
    fn link_error(&self, l: &Link) -> f64 {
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
            return r.area.min(s.area) * s.radiosity.max_element() * rho * curvature_weight(r);
        }
        // Where rays disagreed or all hit something, the light that could get
        // through bounds the error: a shadow boundary is refined, and a link
        // whose few samples were all blocked is not trusted at face value.
        let m1 = if l.state == VisibilityState::Full {
            l.strength
        } else {
            l.potential
        };
        r.area * r.live * m1 * s.radiosity.max_element() * rho * curvature_weight(r)
    }

    /// Error of ignoring a curved cluster's light onto itself: the power its
    /// "folded" area `A − |S|` could exchange.
    fn self_error(&self, e: u32) -> f64 {
        let el = &self.elements[e as usize];
        let rho = el.rho.max(0.05);
        (el.area - el.sum_normal.length()).max(0.0) * el.radiosity.max_element() * rho
    }

    fn refine(&mut self, eps: f64, vis: &impl Visibility) -> f64 {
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
        let unsampled: Vec<usize> = (0..kept.len())
            .filter(|&i| kept[i].state == VisibilityState::Unknown)
            .collect();
        let pending: Vec<(u32, u32, bool)> = unsampled.iter().map(|&i| (kept[i].src, kept[i].rcv, false)).collect();
        let sampled = self.new_links(&pending, false, vis);
        for (i, mut l) in unsampled.into_iter().zip(sampled) {
            l.is_self = kept[i].is_self;
            kept[i] = l;
        }
        self.links = kept;
        max_unrefined
    }

    fn gather(&mut self) {
        for el in &mut self.elements {
            el.gathered = [DVec3::ZERO; 3];
            el.gathered_grad = [DVec3::ZERO; 3];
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
        for l in &self.links {
            let b = self.source_radiosity(l.src, l.rcv);
            let el = &mut self.elements[l.rcv as usize];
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
    /// receiver emit: with d the direction between centres,
    /// `b_eff = (P · d) / (S · d)` per channel (equal to b when the
    /// radiosity is uniform or the cluster is planar), kept within
    /// `[0, b_max]`. Where S barely faces d (curved clusters seen edge-on)
    /// and for volume clusters, the mean radiosity b.
    fn source_radiosity(&self, src: u32, rcv: u32) -> DVec3 {
        let s = &self.elements[src as usize];
        if s.is_volume() || s.children[0] == NONE {
            return s.radiosity;
        }
        let d = (self.elements[rcv as usize].centre - s.centre).normalize_or_zero();
        let sd = s.live_sum_normal.dot(d);
        if sd <= 0.1 * s.live_sum_normal.length() || sd <= 0.0 {
            return s.radiosity;
        }
        let eff = DVec3::new(s.power[0].dot(d), s.power[1].dot(d), s.power[2].dot(d)) / sd;
        eff.clamp(DVec3::ZERO, s.b_max)
    }

    fn push_pull(&mut self) {
        let zero = [DVec3::ZERO; 3];
        if self.top != NONE {
            self.push_pull_element(self.top, zero, zero);
            return;
        }
        for r in 0..self.roots.len() {
            let root = self.roots[r];
            self.push_pull_element(root, zero, zero);
        }
    }

    /// Push-pull below `e`, which inherits the irradiance vectors
    /// `from_parent` and, for its offset from its siblings, the gradient
    /// share already folded into them; `grad` is the parent's gradient,
    /// passed on to `e`'s own children.
    fn push_pull_element(&mut self, e: u32, from_parent: [DVec3; 3], grad: [DVec3; 3]) -> DVec3 {
        let el = &self.elements[e as usize];
        let s = el.sum_normal;
        let mut irr = el.gathered;
        let mut irr_grad = el.gathered_grad;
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
        }
        let children = el.children;
        let leaf_surface = if children[0] == NONE { el.surface() } else { None };
        // Radiosity and irradiance are those of the part light can reach
        // (`live`); areas weigh by it.
        let (b, power, b_max, live_s) = if let Some(surface) = leaf_surface {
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
                let h = DVec3::new(s.dot(irr[0]).max(0.0), s.dot(irr[1]).max(0.0), s.dot(irr[2]).max(0.0)) / a;
                let b = surf.emission + surf.reflectance * h;
                (b, [0, 1, 2].map(|c| ls * b[c]), b, ls)
            } else {
                // A folded cluster no refinement went below: each face takes
                // its own projection `(n · E)⁺` (what the output shows), not
                // the cluster's `(S · E)⁺`, in which opposite faces cancel.
                // Its open receiver samples stand for its faces.
                let (h, p) = self.folded_leaf_light(e, &irr, &surf);
                let b = surf.emission + surf.reflectance * h;
                (b, p.map(|v| v * el.live), b, ls)
            }
        } else {
            let mut acc = DVec3::ZERO;
            let mut weight = 0.0;
            let mut power = [DVec3::ZERO; 3];
            let mut b_max = DVec3::ZERO;
            let mut live_s = DVec3::ZERO;
            // Each child takes the mean over itself of the linear field
            // (mean + gradient): its offset from the pair's area centroid,
            // so that the two shares cancel and no light is made or lost.
            let pair: [(DVec3, f64, DVec3); 2] = children.map(|c| {
                let k = &self.elements[c as usize];
                (k.centre, k.area * k.live, k.sum_normal.normalize_or_zero())
            });
            let wsum = pair[0].1 + pair[1].1;
            let centroid = if wsum > 0.0 {
                (pair[0].0 * pair[0].1 + pair[1].0 * pair[1].1) / wsum
            } else {
                el.centre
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
                let bc = self.push_pull_element(c, down, pass);
                let child = &self.elements[c as usize];
                let w = child.area * child.live;
                acc += bc * w;
                weight += w;
                for (p, q) in power.iter_mut().zip(child.power) {
                    *p += q;
                }
                b_max = b_max.max(child.b_max);
                live_s += child.live_sum_normal;
            }
            (acc / weight.max(f64::MIN_POSITIVE), power, b_max, live_s)
        };
        let el = &mut self.elements[e as usize];
        el.irradiance = irr;
        el.irradiance_grad = irr_grad;
        el.radiosity = b;
        el.power = power;
        el.b_max = b_max;
        el.live_sum_normal = live_s;
        b
    }

    /// The mean irradiance over leaf element `e`'s open part, as push-pull
    /// took it (per face for a folded cluster).
    fn leaf_irradiance(&self, e: u32) -> DVec3 {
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
            return self.folded_leaf_light(e, &el.irradiance, &surf).0;
        }
        let s = el.sum_normal;
        DVec3::new(
            s.dot(el.irradiance[0]).max(0.0),
            s.dot(el.irradiance[1]).max(0.0),
            s.dot(el.irradiance[2]).max(0.0),
        ) / el.area.max(f64::MIN_POSITIVE)
    }

    /// The mean irradiance over a folded leaf cluster's faces, each face
    /// projecting `irr` on its own normal, and its power vectors `Σ b S`
    /// per channel, both from its open receiver samples.
    fn folded_leaf_light(&self, e: u32, irr: &[DVec3; 3], surf: &SurfaceInput) -> (DVec3, [DVec3; 3]) {
        let el = &self.elements[e as usize];
        let n = self.settings.samples.max(1);
        let sampler = ElementSampler { solver: self, e };
        let (mut h, mut p, mut live) = (DVec3::ZERO, [DVec3::ZERO; 3], 0usize);
        for k in 0..n {
            if sampler.dead(k) {
                continue;
            }
            live += 1;
            let q = crate::sampling::halton4(k as u64);
            let (_, nk) = self.sample_point(e, q[2], q[3]);
            let hk = DVec3::new(
                nk.dot(irr[0]).max(0.0),
                nk.dot(irr[1]).max(0.0),
                nk.dot(irr[2]).max(0.0),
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
    fn error_estimate(&self, total: f64) -> f64 {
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
        let lights: f64 = self.light_links.iter().map(|l| self.light_error(l)).sum();
        (links + lights) / total.abs().max(f64::MIN_POSITIVE)
    }

    fn total_power(&self) -> f64 {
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
                    self.done = true;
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

    /// Radiosity of every face of surface `s`, resolved per face from the
    /// deepest element holding it: `b = e + ρ (n_face · E)⁺`, so a cluster's
    /// irradiance vector shades each of its faces by its own orientation.
    /// Returned as `(face index, area-weighted normal, radiosity)`, sorted
    /// by face index.
    pub fn face_radiosity(&self, s: usize) -> Vec<(u32, DVec3, DVec3)> {
        self.face_values(s)
            .into_iter()
            .map(|(f, sn, b, _, _)| (f, sn, b))
            .collect()
    }

    /// [`Solver::face_radiosity`] with the radiosity at each face's three
    /// corners too (in the order of its vertices): the leaf's linear field
    /// (its mean and gradient) evaluated there, with the face's own normal.
    /// A face refined into patches takes its mean at every corner (its
    /// patches' own corners are in [`Solver::refined_surface`]).
    pub fn face_corners(&self, s: usize) -> Vec<FaceCorners> {
        self.face_values(s)
            .into_iter()
            .map(|(face, _, _, corners, live)| FaceCorners { face, corners, live })
            .collect()
    }

    /// Per face: index, S, radiosity at its centroid and at its corners,
    /// and the open share of its leaf.
    fn face_values(&self, s: usize) -> Vec<(u32, DVec3, DVec3, [DVec3; 3], f64)> {
        let surf = self.surfaces[s];
        let mesh = &self.meshes[surf.mesh as usize];
        let cof = cofactor(&surf.world_from_object);
        let mut out = Vec::new();
        let mut stack = vec![self.roots[s]];
        while let Some(e) = stack.pop() {
            let el = &self.elements[e as usize];
            let Some((_, node)) = el.face() else { continue };
            if let (NodeRef::Face(f), true) = (node, el.children[0] != NONE) {
                // Refined into patches: the mean over them (push-pull's).
                out.push((f, el.sum_normal, el.radiosity, [el.radiosity; 3], el.live));
                continue;
            }
            if el.children[0] != NONE {
                stack.extend(el.children);
                continue;
            }
            // Each face takes the leaf's linear field at its centroid (the
            // gradient about the faces' area centroid: their mean is the leaf's).
            let faces = mesh.clusters.faces(node);
            let geo: Vec<(DVec3, DVec3, [DVec3; 3])> = faces
                .iter()
                .map(|&f| {
                    let [a, b, c] = mesh.triangles[f as usize].map(|v| mesh.positions[v as usize].as_dvec3());
                    let corners = [a, b, c].map(|p| surf.world_from_object.transform_point3(p));
                    let centroid = (corners[0] + corners[1] + corners[2]) / 3.0;
                    (cof * ((b - a).cross(c - a) * 0.5), centroid, corners)
                })
                .collect();
            let wsum: f64 = geo.iter().map(|g| g.0.length()).sum();
            let mean_centre = if wsum > 0.0 {
                geo.iter().map(|g| g.1 * g.0.length()).sum::<DVec3>() / wsum
            } else {
                el.centre
            };
            let grad = if self.settings.linear_push && self.is_planar(e) {
                el.irradiance_grad
            } else {
                [DVec3::ZERO; 3]
            };
            for (&f, &(sn, centroid, corners)) in faces.iter().zip(&geo) {
                let area = sn.length().max(f64::MIN_POSITIVE);
                let at = |p: DVec3| {
                    let shift = p - mean_centre;
                    let h = DVec3::new(
                        (sn.dot(el.irradiance[0]) / area + grad[0].dot(shift)).max(0.0),
                        (sn.dot(el.irradiance[1]) / area + grad[1].dot(shift)).max(0.0),
                        (sn.dot(el.irradiance[2]) / area + grad[2].dot(shift)).max(0.0),
                    );
                    surf.emission + surf.reflectance * h
                };
                out.push((f, sn, at(centroid), corners.map(at), el.live));
            }
        }
        // In face order, whatever the refinement: outputs built from this
        // keep one vertex layout across settings and re-solves.
        out.sort_unstable_by_key(|x| x.0);
        out
    }

    /// The output mesh of surface `s` where refinement went below its input
    /// triangles; `None` where it did not (use [`Solver::face_radiosity`]).
    pub fn refined_surface(&self, s: usize) -> Option<RefinedSurface> {
        let sp = self.patches.get(s)?.as_ref()?;
        if sp.mesh.leaf_count() == sp.mesh.triangle_count() {
            return None;
        }
        let surf = self.surfaces[s];
        let mesh = &self.meshes[surf.mesh as usize];
        let cof = cofactor(&surf.world_from_object);
        let faces: std::collections::HashMap<u32, (DVec3, [DVec3; 3], f64)> = self
            .face_values(s)
            .into_iter()
            .map(|(f, _, b, c, l)| (f, (b, c, l)))
            .collect();
        let first_new = mesh.positions.len() as u32;
        let n_in = sp.mesh.input_vertex_count() as u32;
        let map = |v: u32| sp.mesh.input_vertex(v).unwrap_or(first_new + (v - n_in));
        let tri = sp.mesh.triangulate();
        let mut triangles: Vec<OutputTriangle> = tri
            .triangles
            .iter()
            .zip(&tri.patch)
            .map(|(t, &leaf)| {
                let pa = &sp.mesh.patches()[leaf as usize];
                let face = mesh.clusters.face_order[(sp.first + pa.triangle) as usize];
                let e = sp.element.get(leaf as usize).copied().unwrap_or(NONE);
                let [a, b, c] = t.map(|v| sp.mesh.position(v));
                let (radiosity, corners, live) = if e != NONE && leaf >= sp.mesh.triangle_count() as u32 {
                    let el = &self.elements[e as usize];
                    let n = el.sum_normal.normalize_or_zero();
                    let g = if self.settings.linear_push {
                        el.irradiance_grad
                    } else {
                        [DVec3::ZERO; 3]
                    };
                    let at = |p: DVec3| {
                        let shift = surf.world_from_object.transform_point3(p) - el.centre;
                        let h = DVec3::new(
                            (n.dot(el.irradiance[0]) + g[0].dot(shift)).max(0.0),
                            (n.dot(el.irradiance[1]) + g[1].dot(shift)).max(0.0),
                            (n.dot(el.irradiance[2]) + g[2].dot(shift)).max(0.0),
                        );
                        surf.emission + surf.reflectance * h
                    };
                    (el.radiosity, [a, b, c].map(at), el.live)
                } else {
                    match faces.get(&face) {
                        Some(&(mean, fc, live)) => {
                            // The input face's corner field at each vertex
                            // (t-vertices on its sides included).
                            let tri = mesh.triangles[face as usize].map(|v| mesh.positions[v as usize].as_dvec3());
                            let at = |p: DVec3| {
                                let w = crate::sampling::barycentric(p, tri);
                                fc[0] * w.x + fc[1] * w.y + fc[2] * w.z
                            };
                            (mean, [a, b, c].map(at), live)
                        }
                        None => (surf.emission, [surf.emission; 3], 1.0),
                    }
                };
                OutputTriangle {
                    face,
                    vertices: t.map(map),
                    sum_normal: cof * ((b - a).cross(c - a) * 0.5),
                    radiosity,
                    corners,
                    live,
                }
            })
            .collect();
        triangles.sort_by_key(|t| t.face);
        Some(RefinedSurface {
            first_new_vertex: first_new,
            new_positions: (n_in..sp.mesh.vertex_count() as u32)
                .map(|v| sp.mesh.position(v))
                .collect(),
            triangles,
            leaves: sp.mesh.leaf_count(),
            t_vertices: sp.mesh.t_vertex_count(),
        })
    }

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
        // Incoming links and light links per receiver, as CSR lists.
        let csr = |rcvs: &mut dyn Iterator<Item = u32>| {
            let rcvs: Vec<u32> = rcvs.collect();
            let mut start = vec![0u32; self.elements.len() + 1];
            for &r in &rcvs {
                start[r as usize + 1] += 1;
            }
            for i in 0..self.elements.len() {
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
        let links_in = csr(&mut self
            .links
            .iter()
            .map(|l| if l.is_self { NONE } else { l.rcv })
            .filter(|&r| r != NONE));
        let link_ids: Vec<u32> = (0..self.links.len() as u32)
            .filter(|&i| !self.links[i as usize].is_self)
            .collect();
        let lights_in = csr(&mut self.light_links.iter().map(|l| l.rcv));
        // Each face's position in its mesh's face order.
        let face_pos: Vec<Vec<u32>> = self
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
        let results: Vec<(DVec3, u64)> = points
            .par_iter()
            .with_min_len(16)
            .map(|p| {
                let Some(surf) = self.surfaces.get(p.surface as usize) else {
                    return (DVec3::ZERO, 0);
                };
                let mesh = &self.meshes[surf.mesh as usize];
                let Some(&at) = face_pos[surf.mesh as usize].get(p.face as usize) else {
                    return (DVec3::ZERO, 0);
                };
                // The deepest element holding the face.
                let mut e = self.roots[p.surface as usize];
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
                let n = p.normal.normalize_or_zero();
                // A vertex lies on the planes of its neighbours (a floor's
                // corner on the walls), where their irradiance is 0/0: gather
                // a thousandth of the way into the face instead, the limit.
                let centroid = mesh.triangles[p.face as usize]
                    .iter()
                    .map(|&v| {
                        surf.world_from_object
                            .transform_point3(mesh.positions[v as usize].as_dvec3())
                    })
                    .sum::<DVec3>()
                    / 3.0;
                let y = p.position + (centroid - p.position) * 1e-3;
                // Below the triangle: the patch holding the point.
                if self.elements[e as usize].children[0] != NONE {
                    if let Some(sp) = &self.patches[p.surface as usize] {
                        let root = at - sp.first;
                        let leaf = sp
                            .mesh
                            .locate(root, surf.world_from_object.inverse().transform_point3(y));
                        // The deepest patch on the way that has an element.
                        let mut q = leaf;
                        while q != patchmesh::NONE && sp.element.get(q as usize).is_none_or(|&x| x == NONE) {
                            q = sp.mesh.patches()[q as usize].parent;
                        }
                        if q != patchmesh::NONE {
                            e = sp.element[q as usize];
                        }
                    }
                }
                let index = GatherIndex {
                    links_in: &links_in,
                    link_ids: &link_ids,
                    lights_in: &lights_in,
                    reuse: reuse_visibility,
                };
                let (irr, rays) = self.gather_chain(e, y, n, samples, vis, &index, LOCAL_LEVELS);
                let h = DVec3::new(n.dot(irr[0]).max(0.0), n.dot(irr[1]).max(0.0), n.dot(irr[2]).max(0.0));
                (surf.emission + surf.reflectance * h, rays)
            })
            .collect();
        let rays = results.iter().map(|r| r.1).sum();
        (results.into_iter().map(|r| r.0).collect(), rays)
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
                let (m, r) = if open {
                    self.point_transfer(l.src, y, n, samples, &Open)
                } else {
                    self.point_transfer(l.src, y, n, samples, vis)
                };
                rays += r;
                let b = self.source_radiosity(l.src, e);
                irr[0] += m * b.x;
                irr[1] += m * b.y;
                irr[2] += m * b.z;
            }
            let (start, list) = index.lights_in;
            for &li in &list[start[e as usize] as usize..start[e as usize + 1] as usize] {
                let ll = &self.light_links[li as usize];
                let light = &self.lights[ll.light as usize];
                let open = index.reuse && ll.state == VisibilityState::Full;
                if index.reuse && ll.state == VisibilityState::Hidden {
                    continue;
                }
                // Only the sky varies between samples.
                let k_max = if matches!(light, LightInput::Sky { .. }) {
                    samples
                } else {
                    1
                };
                let mut sum = [DVec3::ZERO; 3];
                for k in 0..k_max {
                    let h = crate::sampling::halton4(k as u64);
                    if let Some((strength, dir, to)) = self.light_sample(light, y, n, true, h, 0.0) {
                        rays += u64::from(!open);
                        if open || vis.visible(y, to) {
                            for c in 0..3 {
                                sum[c] += dir * strength[c];
                            }
                        }
                    }
                }
                for c in 0..3 {
                    irr[c] += sum[c] / k_max as f64;
                }
            }
            e = self.elements[e as usize].parent;
        }
        (irr, rays)
    }

    /// Most faces a near source may have for [`Solver::gather_chain`]'s
    /// local treatment.
    const LOCAL_SOURCE_FACES: usize = 8;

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
        let polys = self.source_faces(src)?;
        if polys.len() > Self::LOCAL_SOURCE_FACES {
            return None;
        }
        let surf = &self.surfaces[surface as usize];
        let (frac, mut rays) = match known_fraction {
            Some(f) => (f, 0),
            None => (self.visible_fraction(src, y, samples, vis), samples as u64),
        };
        let mut out = [DVec3::ZERO; 3];
        if frac == 0.0 {
            return Some((out, rays));
        }
        let inner = (samples / 4).max(1);
        for poly in &polys {
            for piece in pieces_toward(poly, y) {
                let phi = clipped_irradiance_vector(y, n, &piece);
                if phi == DVec3::ZERO {
                    continue;
                }
                let x = piece.vertices.iter().sum::<DVec3>() / piece.vertices.len() as f64;
                let (irr, r) = self.gather_chain(src, x, piece.normal, inner, vis, index, local);
                rays += r;
                let nx = piece.normal;
                let h = DVec3::new(
                    nx.dot(irr[0]).max(0.0),
                    nx.dot(irr[1]).max(0.0),
                    nx.dot(irr[2]).max(0.0),
                );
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
    fn visible_fraction(&self, src: u32, y: DVec3, samples: usize, vis: &impl Visibility) -> f64 {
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

    /// The irradiance vector at point `y` (normal `n`) per unit radiosity
    /// of `src`, with `samples` rays: exact in the source (clipped polygon
    /// irradiance vectors, times the visible fraction) for sources of at
    /// most [`Solver::EXACT_SOURCE_FACES`] faces near y, point samples
    /// otherwise.
    fn point_transfer(&self, src: u32, y: DVec3, n: DVec3, samples: usize, vis: &impl Visibility) -> (DVec3, u64) {
        let s = &self.elements[src as usize];
        // Within CLUSTER_FAR radii a few point samples are neither unbiased
        // (their regularisation) nor steady (the kernel varies across the
        // source): there the source is integrated exactly, face by face, or
        // through its cluster tree opened towards y when it has too many
        // faces. A final gather with 4 samples once left a furnace of
        // 128-face walls 8% dark at its corners, and took 10–30% off the
        // 2CylinderEngine's points lit mostly by their neighbours.
        let near = (s.centre - y).length() < CLUSTER_FAR * s.radius;
        let small = mesh_faces(self, src) <= Self::ALWAYS_EXACT_FACES;
        if near || small {
            let phi = match (self.source_faces(src), s.face()) {
                (Some(polys), _) => Some(polys.iter().map(|p| clipped_irradiance_vector(y, n, p)).sum()),
                (None, Some((surface, node))) if near => Some(self.cluster_vector(surface, node, y, n)),
                _ => None,
            };
            if let Some(phi) = phi {
                if phi == DVec3::ZERO {
                    return (DVec3::ZERO, 0);
                }
                return (phi * self.visible_fraction(src, y, samples, vis), samples as u64);
            }
        }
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
    fn cluster_vector(&self, surface: u32, node: NodeRef, y: DVec3, n: DVec3) -> DVec3 {
        let surf = &self.surfaces[surface as usize];
        let mesh = &self.meshes[surf.mesh as usize];
        let xf = &surf.world_from_object;
        let face = |f: u32| {
            self.face_polygon(surface, f)
                .map_or(DVec3::ZERO, |p| clipped_irradiance_vector(y, n, &p))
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
            if cos_s <= 0.0 || n.dot(dir) >= 0.0 {
                return DVec3::ZERO;
            }
            return -dir * (cos_s / (std::f64::consts::PI * d * d));
        }
        let faces = mesh.clusters.face_range(node);
        if faces.len() <= Self::EXACT_SOURCE_FACES {
            return faces.map(|k| face(mesh.clusters.face_order[k as usize])).sum();
        }
        c.children.iter().map(|&k| self.cluster_vector(surface, k, y, n)).sum()
    }

    /// Area-weighted mean radiosity of surface `s`.
    pub fn surface_radiosity(&self, s: usize) -> DVec3 {
        self.elements[self.roots[s] as usize].radiosity
    }

    #[doc(hidden)]
    pub fn debug_face_chain(&self, s: usize, f: u32) -> String {
        use std::fmt::Write;
        let mesh = &self.meshes[self.surfaces[s].mesh as usize];
        let pos = mesh.clusters.face_order.iter().position(|&x| x == f).unwrap() as u32;
        let mut e = self.roots[s];
        let mut chain = vec![e];
        while self.elements[e as usize].children[0] != NONE {
            let kids = self.elements[e as usize].children;
            let Some(k) = kids.into_iter().find(|&c| {
                self.elements[c as usize]
                    .face()
                    .is_some_and(|(_, node)| mesh.clusters.face_range(node).contains(&pos))
            }) else {
                break;
            };
            e = k;
            chain.push(e);
        }
        let leaf = *chain.last().unwrap();
        let lp = self.source_faces(leaf).unwrap();
        let n = self.elements[leaf as usize].sum_normal.normalize_or_zero();
        let mut out = String::new();
        let (mut total, mut total_leaf) = (0.0, 0.0);
        for &e in &chain {
            for l in self.links.iter().filter(|l| l.rcv == e) {
                let f = n.dot(l.m);
                // The source's form factor from the leaf: mean over 4096 points of the leaf.
                let mut acc = 0.0;
                let m = 4096;
                for k in 0..m {
                    let h = crate::sampling::halton4(k as u64);
                    let y = lp[0].sample(h[0], h[1]);
                    let phi = match self.source_faces(l.src) {
                        Some(sp) => sp.iter().map(|p| clipped_irradiance_vector(y, n, p)).sum::<DVec3>(),
                        None => match self.elements[l.src as usize].face() {
                            Some((su, node)) => self.cluster_vector(su, node, y, n),
                            None => DVec3::ZERO,
                        },
                    };
                    acc += n.dot(phi).max(0.0);
                }
                let fl = acc / m as f64;
                total += f;
                total_leaf += fl;
                let _ = writeln!(out, "  rcv {e} src {}: F {f:.5} from the leaf {fl:.5}", l.src);
            }
        }
        let _ = writeln!(out, "chain sum {total:.5}, as seen from the leaf {total_leaf:.5}");
        out
    }

    /// Number of links (between elements, and from lights).
    pub fn link_count(&self) -> usize {
        self.links.len() + self.light_links.len()
    }

    /// Whether elements plus `links` links (of either kind) would exceed
    /// the memory budget (a refinement opens at most two elements).
    fn over_memory(&self, links: usize) -> bool {
        use std::mem::size_of;
        let need = self.fixed_bytes
            + self.patch_bytes
            + (self.elements.len() + 2) * size_of::<Element>()
            + links * size_of::<Link>().max(size_of::<LightLink>());
        need > self.settings.max_bytes
    }

    /// Bytes the solver holds: elements, links, light links, the per-face
    /// area tables used for sampling, and the volume tables.
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        self.elements.capacity() * size_of::<Element>()
            + self.links.capacity() * size_of::<Link>()
            + self.light_links.capacity() * size_of::<LightLink>()
            + self.fixed_bytes
            + self.patch_bytes
    }

    /// The tables that do not grow while solving.
    fn tables_bytes(&self) -> usize {
        use std::mem::size_of;
        self.cdf.iter().map(|c| c.capacity() * 8).sum::<usize>()
            + self.occluders.capacity() * size_of::<OccluderNode>()
            + self.vol_boxes.capacity() * size_of::<Box3>()
            + (self.vol_range.capacity() + self.vol_order.capacity() + self.vol_cdf.capacity()) * 8
            + self.roots.capacity() * 4
    }

    /// Number of elements created.
    pub fn element_count(&self) -> usize {
        self.elements.len()
    }
}

/// Levels of local source treatment in the final gather (see
/// `Solver::gather_chain`).
const LOCAL_LEVELS: u32 = 1;

/// The incoming links and light links per element, for the final gather.
/// Beyond this many radii a face-cluster node is one disc for
/// [`Solver::cluster_vector`] (its error there is of order (r/d)², under 2%).
const CLUSTER_FAR: f64 = 8.0;

struct GatherIndex<'a> {
    /// CSR over elements: (start, link positions).
    links_in: &'a (Vec<u32>, Vec<u32>),
    /// Link positions → link indices (self-links left out).
    link_ids: &'a [u32],
    /// CSR over elements of light links.
    lights_in: &'a (Vec<u32>, Vec<u32>),
    /// Reuse each link's visibility where its rays agreed (see
    /// [`Solver::final_gather_with`]).
    reuse: bool,
}

/// Nothing blocks anything: for links whose visibility is known to be full.
struct Open;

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
