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
mod build;
mod final_gather;
mod gather;
mod light_link;
mod link;
mod output;
mod refine;
mod residual;
mod shadow_detail;

pub use audit::{EnergyAudit, LeafTransport};
pub use residual::ResidualEstimate;
pub use shadow_detail::DirectVisibility;

use facecluster::{FaceClusters, NodeRef};
use glam::{DMat3, DMat4, DVec3, Vec3};
use patchmesh::{PatchMesh, SplitRule};

use crate::sampling::Polygon;
use crate::shaft::{Box3, Cap, Shaft, ShaftTest};
use crate::transfer::{
    clipped_irradiance_vector, estimate_transfer, triangle_irradiance_vector, AreaSampler, Visibility, VisibilityState,
};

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

    /// The same tree with every leaf `Surface(i)` renamed `Surface(f(i))`
    /// (a tree built over a subset of items, given the items' own indices).
    pub fn relabel(mut self, f: impl Fn(u32) -> u32) -> Self {
        let map = |c: VolumeChild| match c {
            VolumeChild::Surface(i) => VolumeChild::Surface(f(i)),
            v => v,
        };
        self.nodes.iter_mut().for_each(|n| *n = n.map(map));
        self.root = self.root.map(map);
        self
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
/// | `sky_directions` | 4 | directions each receiver sample of a sky link casts (rays: `samples` × this) |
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
/// | `variation_refinement` | 8 | how much tighter than ε a link is held where its source's parts differ (0 or 1: off) |
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverSettings {
    /// Sample pairs per link.
    pub samples: usize,
    /// Directions each receiver sample of a sky link casts. Partial sky
    /// visibility that one direction per sample misses leaves the element
    /// coarse and its light off (docs/vector-radiosity.md, *Sky links cast
    /// four directions from each receiver sample*).
    pub sky_directions: usize,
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
    /// Point lights as a tree of clusters: light links start from the
    /// tree's root and open towards single lights only where the power a
    /// cluster may bring (a bound over its sphere) exceeds ε, so groups of
    /// lights too dim to matter one by one share a link. Off by default:
    /// in a furnished room with 10 to 1,000 ceiling lights it saved up to
    /// 6% of the links and no time at the default ε, since nearly every
    /// light brings more than ε to the surfaces it sees (docs/benchmarks.md).
    pub light_clusters: bool,
    /// How much a receiver's misfit raises a link's error bound: the bound
    /// (its strength and potential) is multiplied by `1 + misfit_weight ·
    /// misfit`, where the misfit is the RMS residual of the irradiance
    /// vector's fit to the light at the receiver's samples over their mean
    /// ([`crate::transfer::NormalFit::fit_with_misfit`]). On a curved
    /// receiver half in shade, or a plane under a near source's peak, one
    /// vector (with its gradient) misplaces the light between the faces,
    /// which the strength alone does not see. 0 (the default) turns it off;
    /// the `production` preset takes 4, which took the 2CylinderEngine from
    /// 9.0% to 8.0% and the Cornell box from 1.89% to 1.39% at 1.1–1.6
    /// times the bake (docs/vector-radiosity.md, *The misfit bound*).
    pub misfit_weight: f64,
    /// Transport passes at the end of an interleaved solve
    /// ([`Solver::uniform_transport`]): each finds the leaves that, with
    /// every element at radiosity 1, receive more than
    /// `1 + transport_excess` (form factors never sum above one, so their
    /// links make light up), and pushes every link into one of their
    /// ancestors a level down, to that ancestor's children, where push-pull
    /// had handed the leaf its ancestors' mean (a leaf in a concave corner
    /// sees less of the far surfaces than its parents do). 0 (the default)
    /// turns it off. Measured at the default ε with 4 passes
    /// (docs/vector-radiosity.md, *Transport passes*): the furnished room
    /// 3.21% → 2.56% mean abs. error at 2.3 times the links and 2.0 times
    /// the solve, the 2CylinderEngine 9.65% → 8.91% at 2.7 and 2.5 times,
    /// Crytek Sponza 3.82% → 3.79% at 3.9 and 2.7 times.
    pub transport_passes: usize,
    /// The excess over 1 that marks a leaf in a transport pass.
    pub transport_excess: f64,
    /// How much tighter than ε a link is held where its source's parts
    /// differ: its error bound also takes `A_R · |m|₁ · (b_max − b_min)(S) ·
    /// ρ_R` times this, with `b_min` the smallest radiosity among the lit
    /// leaves below the source. A link carries its source's mean, so where
    /// a source is bright at one end and dark at the other the receiver's
    /// light is off, and in a gap those errors add up instead of cancelling
    /// (the gap's mouth lights its inside, which lights the mouth again).
    /// 0 or 1 turns it off (the spread never exceeds `b_max`). Measured at
    /// the default ε against the independent reference
    /// (docs/vector-radiosity.md, *Sources whose parts differ*): 8 took Crytek
    /// Sponza from 4.24% to 3.90% mean abs. error, the 2CylinderEngine from
    /// 9.79% to 9.15% and the Cornell box from 2.50% to 2.26%, at 1.4–1.8
    /// times the links. The presets turn it off (at `production`'s ε it
    /// took Sponza from 3.33% to 3.03% at 1.6 times the bake, past that
    /// preset's 60 s).
    pub variation_refinement: f64,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            samples: 16,
            sky_directions: 4,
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
            light_clusters: false,
            misfit_weight: 0.0,
            transport_passes: 0,
            transport_excess: 0.02,
            variation_refinement: 8.0,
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
    /// The centre of its bounding box (distances, spheres, shafts).
    centre: DVec3,
    /// The area centroid of its faces: where its linear irradiance field
    /// takes its mean (links fit their gradients about their receiver
    /// samples' mean, which is this). A triangle's bounding-box centre lies
    /// up to a sixth of its size away from it, and push-pull shifting each
    /// child's mean by the gradient over that wrong offset put a wall's
    /// light on the wrong side of its diagonal.
    centroid: DVec3,
    radius: f64,
    gathered: [DVec3; 3],
    /// The gradient across the element of the irradiance its own links
    /// gather (per channel, on its faces: see [`Transfer::gradient`]).
    gathered_grad: [DVec3; 3],
    irradiance: [DVec3; 3],
    /// The gradient of the irradiance push-pull left here: its ancestors'
    /// and its own links'. Children take their share of the mean from it.
    irradiance_grad: [DVec3; 3],
    /// The irradiance vectors (per channel) of the element's own link to
    /// itself, kept apart from `gathered`: a fold's light onto itself
    /// arrives from its other side, and summed with the light from outside
    /// the two would cancel where each lights other faces.
    gathered_self: [DVec3; 3],
    /// The self-link light push-pull left here (an ancestor's or its own;
    /// at most one element on a chain keeps a link to itself), projected on
    /// each face on its own.
    irradiance_self: [DVec3; 3],
    radiosity: DVec3,
    /// Power vector per channel, `P = Σ b S` over the children (eq. 4.18):
    /// `b S` at an element without children.
    power: [DVec3; 3],
    /// Largest radiosity per channel among the elements below.
    b_max: DVec3,
    /// Smallest radiosity per channel among the leaves below that light
    /// can reach (`live > 0`); with `b_max`, how much the parts of a
    /// source differ ([`SolverSettings::variation_refinement`]).
    b_min: DVec3,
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
    /// Which ends were sampled too sparsely for the light between them
    /// ([`Solver::undersampled`]): bit 0 the receiver, bit 1 the source.
    /// Such a link's estimate may have missed the peak of the kernel, so its
    /// error is bounded by geometry instead ([`Solver::link_error`]).
    wide: u8,
    /// The gradient of the light it brings across the receiver, per unit
    /// source radiosity ([`Transfer::gradient`]).
    grad: DVec3,
    /// Where its visibility rays run ([`crate::transfer::RayPlan`]), so
    /// that a link estimated without them casts them without being
    /// estimated again.
    plan: crate::transfer::RayPlan,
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
            wide: 0,
            grad: DVec3::ZERO,
            plan: crate::transfer::RayPlan::NONE,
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

/// A node of the light tree: the first `lights.len()` nodes are the lights
/// themselves, in order; the rest are clusters of point lights, each shown
/// as one point light at its power-weighted centre with the summed
/// intensity, inside a sphere of `radius` that holds all its lights.
#[derive(Clone, Copy, Debug)]
struct LightNode {
    input: LightInput,
    children: Option<[u32; 2]>,
    radius: f64,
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
    /// Transport passes made ([`Solver::refine_transport`]).
    transport_passes: usize,
    done: bool,
    level_converged: bool,
    lights: Vec<LightInput>,
    /// The lights and their clusters ([`LightNode`]).
    light_nodes: Vec<LightNode>,
    /// The nodes light links start from: the root of the point-light tree
    /// and every light outside it.
    light_roots: Vec<u32>,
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
    fn on_surface(
        kind: Kind,
        surf: &SurfaceInput,
        area: f64,
        sum_normal: DVec3,
        (centre, centroid): (DVec3, DVec3),
        radius: f64,
    ) -> Self {
        Element {
            kind,
            parent: NONE,
            rho: surf.reflectance.max_element(),
            children: [NONE; 2],
            area,
            sum_normal,
            centre,
            centroid,
            radius,
            gathered: [DVec3::ZERO; 3],
            gathered_grad: [DVec3::ZERO; 3],
            irradiance: [DVec3::ZERO; 3],
            irradiance_grad: [DVec3::ZERO; 3],
            gathered_self: [DVec3::ZERO; 3],
            irradiance_self: [DVec3::ZERO; 3],
            radiosity: surf.emission,
            power: [0, 1, 2].map(|c| sum_normal * surf.emission[c]),
            b_max: surf.emission,
            b_min: surf.emission,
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
    /// Its first receiver samples, where computed once for many links.
    table: Option<&'s [(DVec3, DVec3)]>,
    /// Its first source samples, where computed once for many links.
    source_table: Option<&'s [(DVec3, DVec3)]>,
}

impl<'s, 'a> ElementSampler<'s, 'a> {
    fn new(solver: &'s Solver<'a>, e: u32) -> Self {
        ElementSampler {
            solver,
            e,
            table: None,
            source_table: None,
        }
    }

    /// Sample `k` for Halton point k's coordinates `at`: from `table`
    /// where it holds it, computed otherwise.
    fn tabled(&self, table: Option<&[(DVec3, DVec3)]>, k: usize, at: [usize; 2]) -> (DVec3, DVec3) {
        match table.and_then(|t| t.get(k)) {
            Some(&p) => p,
            None => {
                let h = crate::sampling::halton4(k as u64);
                self.solver.sample_point(self.e, h[at[0]], h[at[1]])
            }
        }
    }

    /// The sampler of a link's receiver, with its row of `rows`.
    fn receiver(solver: &'s Solver<'a>, e: u32, rows: SampleRows<'s>) -> Self {
        ElementSampler {
            table: rows.receiver,
            ..ElementSampler::new(solver, e)
        }
    }

    /// The sampler of a link's source, with its row of `rows`.
    fn source(solver: &'s Solver<'a>, e: u32, rows: SampleRows<'s>) -> Self {
        ElementSampler {
            source_table: rows.source,
            ..ElementSampler::new(solver, e)
        }
    }
}

/// A new link's receiver and source samples where [`Solver::estimate_all`]
/// computed them once for several links (the first `samples` of each).
#[derive(Clone, Copy, Default)]
pub(super) struct SampleRows<'t> {
    /// The receiver's `(point, normal)` for Halton points 0.., last two
    /// coordinates.
    pub receiver: Option<&'t [(DVec3, DVec3)]>,
    /// The source's, first two coordinates.
    pub source: Option<&'t [(DVec3, DVec3)]>,
}

impl AreaSampler for ElementSampler<'_, '_> {
    fn sample(&self, s: f64, t: f64) -> (DVec3, DVec3) {
        self.solver.sample_point(self.e, s, t)
    }
    fn receiver_sample(&self, k: usize) -> (DVec3, DVec3) {
        self.tabled(self.table, k, [2, 3])
    }
    fn source_sample(&self, k: usize) -> (DVec3, DVec3) {
        self.tabled(self.source_table, k, [0, 1])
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
