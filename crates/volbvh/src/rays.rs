//! Ray casting over every scene triangle. obvhs builds binary BVHs (PLOC
//! with reinsertion, its `medium_build`); they are collapsed into this
//! crate's four-wide tree ([`crate::bvh4`]) whose leaves hold up to four
//! triangles as one structure-of-arrays pack, tested at once by a
//! watertight ray/triangle test (Woop, Benthin and Wald 2013). Closest-hit
//! and occlusion queries walk the tree nearest child first; occlusion stops
//! at its first hit. On Crytek Sponza this traces 1.6× (closest hit) and
//! 1.6× (occlusion) the rays per second of obvhs's own CWBVH traversal,
//! which it replaced (docs/benchmarks.md, *Ray casting*).
//!
//! What the tree guards against (see `../shared/STACK-NOTES.md`):
//! - Leaks: the watertight test never misses a ray through a shared edge or
//!   vertex of a closed mesh; a ray that hits an edge exactly hits both
//!   triangles, never neither. Boxes are padded outwards and the slab test
//!   is conservative, so no box the ray touches is culled.
//! - Morton collapse: a triangle centre on the scene's maximum bounding
//!   face wraps to Morton code 0 in obvhs's PLOC and ruins the tree for
//!   closed axis-aligned rooms. The padding keeps every box centre off the
//!   bounding box's faces.
//! - obvhs's own traversal lost hits closer than 1e-4 to the origin and
//!   rays along −0.0 directions; this traversal has neither problem (the
//!   tests keep both cases).
//!
//! Ties: of hits at the same distance, the lowest global triangle index
//! wins, so the answer is a function of the scene, not of the tree.
//!
//! Memory: obvhs's builder needs about 180 bytes per primitive while it
//! runs (with its `small_bvh2_node` feature, which the workspace turns on:
//! 32-byte nodes). The triangles are therefore split into spatially coherent chunks
//! of at most [`CHUNK_TRIANGLES`] (recursive median splits on the longest
//! axis), each with its own binary BVH, joined under the median splits'
//! own tree. The build's transient memory is bounded by one chunk.
//!
//! Slivers: large triangle boxes are split spatially before the build
//! (obvhs's `split_aabbs_preset`), and where a chunk's boxes are still
//! dense (CAD fans of needles), the worst-fitting ones are split further
//! ([`RayBuild::split_density`]); so one triangle may sit in several
//! leaves (once per leaf).

use glam::{Mat4, Vec3, Vec3A, Vec4};
use obvhs::bvh2::node::Bvh2Node;
use rayon::prelude::*;

use crate::bvh4::{self, Bvh4, RayBoxes};

/// A ray with a parametric interval `[t_min, t_max]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Origin, world space.
    pub origin: Vec3,
    /// Direction (need not be unit length; `t` is in its units).
    pub direction: Vec3,
    /// Hits below this `t` are ignored.
    pub t_min: f32,
    /// Hits beyond this `t` are ignored.
    pub t_max: f32,
}

impl Ray {
    /// A ray over `[0, ∞)`.
    pub fn new(origin: Vec3, direction: Vec3) -> Self {
        Self {
            origin,
            direction,
            t_min: 0.0,
            t_max: f32::INFINITY,
        }
    }

    /// The segment from `a` to `b`, shortened by `eps` (a fraction of its
    /// length) at both ends so the end points' own surfaces do not count.
    pub fn segment(a: Vec3, b: Vec3, eps: f32) -> Self {
        Self {
            origin: a,
            direction: b - a,
            t_min: eps,
            t_max: 1.0 - eps,
        }
    }
}

/// The closest hit of a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the ray, in units of its direction.
    pub t: f32,
    /// Which instance was hit (index into the instances given to the builder).
    pub instance: u32,
    /// Which triangle of that instance's mesh.
    pub triangle: u32,
    /// Barycentric coordinates of the hit on the triangle (of v1 and v2).
    pub uv: [f32; 2],
    /// The hit triangle's world-space geometric normal, `(v1 − v0) × (v2 −
    /// v0)` (not normalized; its front side, by counter-clockwise winding).
    pub normal: Vec3,
}

/// One mesh's geometry, object space.
#[derive(Clone, Copy, Debug)]
pub struct MeshRef<'a> {
    /// Vertex positions.
    pub positions: &'a [Vec3],
    /// Triangles.
    pub triangles: &'a [[u32; 3]],
}

/// Counters from [`RayScene::intersect_counted`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraversalStats {
    /// Ray/triangle tests performed (each lane of a leaf's pack counts).
    pub triangle_tests: u64,
    /// Four-wide nodes whose child boxes the ray was tested against.
    pub node_visits: u64,
}

/// Most triangles per bottom-level BVH: bounds the builder's transient memory.
pub const CHUNK_TRIANGLES: usize = 1 << 18;

/// The box density (see [`RayBuild::split_density`]) above which a chunk's
/// sliver boxes are split. Measured 2026-12-25: Crytek Sponza 17.7, the
/// 2CylinderEngine 17.4, the furnished room 4.9, `cad:250k` 23.6 and
/// `cad:64k:1:40` 23.4 stay whole; the chunks of `cad:1M:1:40` (108–217,
/// CAD fans whose needles' boxes overlap at their apex) are split, and its
/// rays run 2.5–3 times as fast (docs/benchmarks.md, *Slivers*).
pub const SPLIT_DENSITY: f32 = 32.0;

/// Most boxes the density splits may add, per triangle of the chunk.
pub const SPLIT_BUDGET: f32 = 2.0;

/// How [`RayScene`] builds its tree.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayBuild {
    /// Most triangles per bottom-level tree ([`CHUNK_TRIANGLES`]): smaller
    /// uses less memory while building, larger gives faster rays.
    pub chunk_triangles: usize,
    /// A chunk's box density is the summed half areas of its triangles'
    /// boxes over its bounds' half area: about how many boxes a ray
    /// through it meets. Above this, the boxes that fit their triangles
    /// worst are cut in two (each triangle then sits in several leaves)
    /// until the density is down to it, or [`SPLIT_BUDGET`] boxes per
    /// triangle were added. 0 turns these splits off; large triangles'
    /// boxes are still split as obvhs's preset does.
    pub split_density: f32,
}

impl Default for RayBuild {
    fn default() -> Self {
        RayBuild {
            chunk_triangles: CHUNK_TRIANGLES,
            split_density: SPLIT_DENSITY,
        }
    }
}

/// Every triangle of the scene in world space, ready for ray queries.
pub struct RayScene {
    /// The four-wide tree over every chunk.
    tree: Bvh4,
    /// The leaves' triangles, world space, four to a pack in leaf order
    /// (a triangle that spatial splits put in several leaves is stored once
    /// per leaf); a leaf's references are lanes of consecutive packs.
    packs: Vec<Pack>,
    /// The original global triangle index of each pack lane (`u32::MAX`
    /// for an unused lane).
    global: Vec<u32>,
    /// First global triangle index of each instance (prefix sums).
    instance_start: Vec<u32>,
    /// Bottom-level chunks built.
    chunks: usize,
    /// Boxes the density splits added.
    split_boxes: usize,
}

/// Most triangles a leaf holds: the binary tree's leaves are merged up to
/// this many where the surface-area cost says so (obvhs's leaf collapser).
/// Most triangles a leaf holds (one pack): the binary tree's leaves are
/// merged up to this many where the surface-area cost says so (obvhs's
/// leaf collapser).
const LEAF_TRIANGLES: u32 = 4;
/// A node visit's cost in triangle tests, for the leaf collapser. Measured
/// on Sponza and the Cornell boxes (triangle tests per closest-hit ray): 3,
/// obvhs's default, merged the bundled box's 36 triangles into leaves that
/// cost 8.8 tests per ray (2.2 at 2), for no gain on Sponza; 1 and below
/// cost Sponza 2–5% of its closest-hit rate.
const LEAF_NODE_COST: f32 = 2.0;

impl RayScene {
    /// Flattens `instances` (mesh index and world-from-object transform) of
    /// `meshes` into world-space triangles and builds the BVH.
    pub fn build(meshes: &[MeshRef], instances: &[(u32, Mat4)]) -> Self {
        Self::build_chunked(meshes, instances, CHUNK_TRIANGLES)
    }

    /// As [`RayScene::build`], with at most `chunk` triangles per bottom-level
    /// BVH (smaller chunks: less build memory, slightly slower rays).
    pub fn build_chunked(meshes: &[MeshRef], instances: &[(u32, Mat4)], chunk: usize) -> Self {
        let build = RayBuild {
            chunk_triangles: chunk,
            ..RayBuild::default()
        };
        Self::build_with(meshes, instances, &build)
    }

    /// As [`RayScene::build`], built as `build` says.
    pub fn build_with(meshes: &[MeshRef], instances: &[(u32, Mat4)], build: &RayBuild) -> Self {
        let mut instance_start = Vec::with_capacity(instances.len() + 1);
        let total: usize = instances.iter().map(|&(m, _)| meshes[m as usize].triangles.len()).sum();
        let mut world: Vec<[Vec3; 3]> = Vec::with_capacity(total);
        for &(m, xf) in instances {
            instance_start.push(world.len() as u32);
            let mesh = meshes[m as usize];
            world.extend(
                mesh.triangles
                    .iter()
                    .map(|t| t.map(|v| xf.transform_point3(mesh.positions[v as usize]))),
            );
        }
        instance_start.push(world.len() as u32);
        Self::from_world_triangles(world, instance_start, build)
    }

    /// The box around every triangle (empty for an empty scene).
    pub fn bounds(&self) -> crate::Aabb {
        crate::Aabb::from_points(self.lanes().flat_map(|(_, t)| t))
    }

    /// Builds over world-space triangles directly (one implicit instance).
    pub fn from_triangles(triangles: Vec<[Vec3; 3]>) -> Self {
        Self::from_triangles_with(triangles, &RayBuild::default())
    }

    /// As [`RayScene::from_triangles`] with at most `chunk` triangles per chunk.
    pub fn from_triangles_chunked(triangles: Vec<[Vec3; 3]>, chunk: usize) -> Self {
        let build = RayBuild {
            chunk_triangles: chunk,
            ..RayBuild::default()
        };
        Self::from_triangles_with(triangles, &build)
    }

    /// As [`RayScene::from_triangles`], built as `build` says.
    pub fn from_triangles_with(triangles: Vec<[Vec3; 3]>, build: &RayBuild) -> Self {
        let n = triangles.len() as u32;
        Self::from_world_triangles(triangles, vec![0, n], build)
    }

    fn from_world_triangles(world: Vec<[Vec3; 3]>, instance_start: Vec<u32>, build: &RayBuild) -> Self {
        let chunk = build.chunk_triangles.max(1);
        let n = world.len();
        // Boxes are padded so that rounding in the slab test, and triangles
        // lying on a box's faces (a room's walls), never lose a hit.
        let pad = padding(&world);
        // Spatial chunks: recursive median splits of the centroids, kept as
        // a binary tree (obvhs's layout: children adjacent, root first)
        // whose leaves name the chunks.
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut ranges: Vec<(usize, usize)> = Vec::new();
        let mut top: Vec<Bvh2Node> = vec![Bvh2Node::default()];
        let mut work = vec![(0usize, n, 0usize)];
        while let Some((lo, hi, slot)) = work.pop() {
            if hi - lo <= chunk {
                top[slot] = Bvh2Node::new(obvhs::aabb::Aabb::empty(), 1, ranges.len() as u32);
                ranges.push((lo, hi));
                continue;
            }
            let centroid = |i: u32| {
                let t = &world[i as usize];
                (t[0] + t[1] + t[2]) / 3.0
            };
            let (mut cmin, mut cmax) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            for &i in &order[lo..hi] {
                let c = centroid(i);
                cmin = cmin.min(c);
                cmax = cmax.max(c);
            }
            let ext = cmax - cmin;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = lo + (hi - lo) / 2;
            order[lo..hi].select_nth_unstable_by(mid - lo, |&a, &b| {
                centroid(a)[axis].total_cmp(&centroid(b)[axis]).then(a.cmp(&b))
            });
            let first = top.len();
            top.push(Bvh2Node::default());
            top.push(Bvh2Node::default());
            top[slot] = Bvh2Node::new(obvhs::aabb::Aabb::empty(), 0, first as u32);
            work.push((mid, hi, first + 1));
            work.push((lo, mid, first));
        }

        // One binary BVH per chunk, collapsed into the shared four-wide tree;
        // its leaves' triangles are listed four to a pack (`u32::MAX` for an
        // empty lane), and the packs are filled afterwards in parallel: the
        // fill reads the world triangles in the leaves' order, and is bound
        // by the latency of those scattered reads.
        let mut tree = Bvh4::empty();
        let mut global: Vec<u32> = Vec::new();
        let mut chunk_roots = Vec::with_capacity(ranges.len());
        let mut chunk_boxes = Vec::with_capacity(ranges.len());
        let mut split_boxes = 0;
        for &(lo, hi) in &ranges {
            let ids = &order[lo..hi];
            let (bvh2, added) = build_chunk(&world, ids, pad, build.split_density);
            split_boxes += added;
            // At most this many packs (fewer where a leaf held one triangle
            // twice). The first chunk's count, scaled to every triangle,
            // reserves the whole output at once: no growth by doubling.
            let most: usize = bvh2
                .nodes
                .iter()
                .filter(|n| n.is_leaf())
                .map(|n| n.prim_count.div_ceil(4) as usize)
                .sum();
            let want = if global.capacity() == 0 {
                (most as f64 * n as f64 / ids.len().max(1) as f64 * 1.0625) as usize
            } else {
                most
            };
            global.reserve(4 * want);
            let root = tree.collapse(
                &bvh2.nodes,
                |i| bvh2.nodes[i].is_leaf(),
                |i| {
                    // The leaf's triangles, each once (spatial splits may have
                    // put two boxes of one triangle in it).
                    let leaf = &bvh2.nodes[i];
                    let range = leaf.first_index as usize..(leaf.first_index + leaf.prim_count) as usize;
                    let mut tris = [0u32; bvh4::MAX_LEAF as usize];
                    let mut len = 0;
                    for &p in &bvh2.primitive_indices[range] {
                        let g = ids[p as usize];
                        if !tris[..len].contains(&g) {
                            tris[len] = g;
                            len += 1;
                        }
                    }
                    let first = (global.len() / 4) as u32;
                    for group in tris[..len].chunks(4) {
                        global.extend_from_slice(group);
                        global.extend(std::iter::repeat_n(u32::MAX, 4 - group.len()));
                    }
                    bvh4::leaf(first, len as u32)
                },
            );
            chunk_roots.push(root);
            chunk_boxes.push(bvh2.nodes.first().map_or(obvhs::aabb::Aabb::empty(), |n| *n.aabb()));
        }
        global.shrink_to_fit();
        let packs: Vec<Pack> = global
            .par_chunks_exact(4)
            .with_min_len(4096)
            .map(|g| Pack::new([0, 1, 2, 3].map(|l| (g[l] != u32::MAX).then(|| world[g[l] as usize]))))
            .collect();
        assert!(
            packs.len() < bvh4::MAX_REFS,
            "too many triangle references for one ray BVH"
        );
        drop(world);
        // The chunk tree's boxes, children before parents (they come later
        // in `top`, so a reverse sweep sees them first).
        for i in (0..top.len()).rev() {
            let node = top[i];
            let bb = if node.is_leaf() {
                chunk_boxes[node.first_index as usize]
            } else {
                let c = node.first_index as usize;
                top[c].aabb().union(top[c + 1].aabb())
            };
            top[i] = Bvh2Node::new(bb, node.prim_count, node.first_index);
        }
        tree.root = if ranges.is_empty() {
            tree.root
        } else {
            tree.collapse(&top, |i| top[i].is_leaf(), |i| chunk_roots[top[i].first_index as usize])
        };
        RayScene {
            tree,
            packs,
            global,
            instance_start,
            chunks: ranges.len(),
            split_boxes,
        }
    }

    /// Every triangle, world space, in the input's order (global index).
    pub fn world_triangles(&self) -> Vec<[Vec3; 3]> {
        let mut out = vec![[Vec3::ZERO; 3]; self.triangle_count()];
        for (g, t) in self.lanes() {
            out[g as usize] = t;
        }
        out
    }

    /// Every used pack lane: its global triangle index and triangle.
    fn lanes(&self) -> impl Iterator<Item = (u32, [Vec3; 3])> + '_ {
        self.global
            .iter()
            .enumerate()
            .filter(|(_, &g)| g != u32::MAX)
            .map(|(i, &g)| (g, self.packs[i / 4].triangle(i % 4)))
    }

    /// Number of scene triangles.
    pub fn triangle_count(&self) -> usize {
        *self.instance_start.last().unwrap_or(&0) as usize
    }

    /// Approximate heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.tree.nodes.capacity() * std::mem::size_of::<bvh4::Node>()
            + self.packs.capacity() * std::mem::size_of::<Pack>()
            + self.global.capacity() * 4
            + self.instance_start.capacity() * 4
    }

    /// Number of BVH nodes (4-wide).
    pub fn bvh_node_count(&self) -> usize {
        self.tree.nodes.len()
    }

    /// Number of bottom-level chunks.
    pub fn chunk_count(&self) -> usize {
        self.chunks
    }

    /// Boxes the density splits added before the build (see
    /// [`RayBuild::split_density`]; 0 where no chunk was dense).
    pub fn split_boxes(&self) -> usize {
        self.split_boxes
    }

    fn resolve(&self, prim: usize, t: f32, uv: [f32; 2]) -> Hit {
        let g = self.global[prim];
        let inst = self.instance_start.partition_point(|&s| s <= g) - 1;
        let [a, b, c] = self.packs[prim / 4].triangle(prim % 4);
        Hit {
            t,
            instance: inst as u32,
            triangle: g - self.instance_start[inst],
            uv,
            normal: (b - a).cross(c - a),
        }
    }

    /// Closest hit along `ray`, or `None`.
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        self.intersect_counted(ray).0
    }

    /// Closest hit plus the number of triangle tests it took. Of hits at
    /// the same distance (a ray through a shared edge), the one of the
    /// lowest global triangle index is returned, so the answer does not
    /// depend on the tree's layout.
    pub fn intersect_counted(&self, ray: &Ray) -> (Option<Hit>, TraversalStats) {
        let mut stats = TraversalStats::default();
        if self.packs.is_empty() || !valid(ray) {
            return (None, stats);
        }
        let w = Watertight4::new(ray);
        let boxes = RayBoxes::new(ray.origin, ray.direction);
        // The closest hit so far: (lane, t, uv).
        let mut best: Option<(usize, f32, [f32; 2])> = None;
        let mut visits = 0;
        self.tree
            .traverse(&boxes, ray.t_min, ray.t_max, &mut visits, |first, count, t_far| {
                stats.triangle_tests += count as u64;
                let mut left = count as usize;
                for p in first as usize.. {
                    let lanes = left.min(4);
                    left -= lanes;
                    // Ties with the best count too (they are decided by index).
                    let limit = best.map_or(ray.t_max, |b| next_up(b.1));
                    let (mut mask, t, uv) = w.intersect(&self.packs[p], (1 << lanes) - 1, ray.t_min, limit);
                    while mask != 0 {
                        let l = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        let i = p * 4 + l;
                        let closer = match best {
                            Some((b, bt, _)) => t[l] < bt || (t[l] == bt && self.global[i] < self.global[b]),
                            None => true,
                        };
                        if closer {
                            best = Some((i, t[l], uv[l]));
                        }
                    }
                    if left == 0 {
                        break;
                    }
                }
                Some(best.map_or(t_far, |b| b.1))
            });
        stats.node_visits = visits;
        (best.map(|(prim, t, uv)| self.resolve(prim, t, uv)), stats)
    }

    /// True when anything blocks the ray within `[t_min, t_max]`; stops at
    /// the first hit found.
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.occluded_counted(ray).0
    }

    /// [`RayScene::occluded`] plus the triangle tests and node visits it took.
    pub fn occluded_counted(&self, ray: &Ray) -> (bool, TraversalStats) {
        let mut stats = TraversalStats::default();
        if self.packs.is_empty() || !valid(ray) {
            return (false, stats);
        }
        let w = Watertight4::new(ray);
        let boxes = RayBoxes::new(ray.origin, ray.direction);
        let mut hit = false;
        self.tree.traverse(
            &boxes,
            ray.t_min,
            ray.t_max,
            &mut stats.node_visits,
            |first, count, t_far| {
                stats.triangle_tests += count as u64;
                let mut left = count as usize;
                for p in first as usize.. {
                    let lanes = left.min(4);
                    left -= lanes;
                    if w.intersect(&self.packs[p], (1 << lanes) - 1, ray.t_min, ray.t_max).0 != 0 {
                        hit = true;
                        return None;
                    }
                    if left == 0 {
                        break;
                    }
                }
                Some(t_far)
            },
        );
        (hit, stats)
    }

    /// Closest hits for many rays, in parallel; the result is in ray order.
    pub fn intersect_batch(&self, rays: &[Ray]) -> Vec<Option<Hit>> {
        rays.par_iter().with_min_len(256).map(|r| self.intersect(r)).collect()
    }

    /// Occlusion for many rays, in parallel; the result is in ray order.
    pub fn occluded_batch(&self, rays: &[Ray]) -> Vec<bool> {
        rays.par_iter().with_min_len(256).map(|r| self.occluded(r)).collect()
    }
}

/// The next float above a non-negative finite `t` (ties at `t` then pass
/// the strict `t < t_max` of the triangle test).
fn next_up(t: f32) -> f32 {
    if t.is_finite() {
        t.next_up()
    } else {
        t
    }
}

fn valid(ray: &Ray) -> bool {
    ray.origin.is_finite() && ray.direction.is_finite() && ray.direction != Vec3::ZERO && ray.t_min <= ray.t_max
}

/// obvhs's binary BVH over one chunk's triangles (`ids`), built as its
/// `medium_build` does: spatial splits of large boxes, PLOC, reinsertion;
/// then leaves merged up to [`LEAF_TRIANGLES`] by the surface-area cost.
/// Before the build, a chunk whose boxes are denser than `split_density`
/// has its worst-fitting boxes split ([`crate::splits`]); the count of
/// boxes added comes back with the tree.
/// Every box is padded (see [`padding`]).
fn build_chunk(world: &[[Vec3; 3]], ids: &[u32], pad: f32, split_density: f32) -> (obvhs::bvh2::Bvh2, usize) {
    use obvhs::aabb::Aabb;
    let tris: Vec<obvhs::triangle::Triangle> = ids
        .iter()
        .map(|&i| {
            let t = &world[i as usize];
            obvhs::triangle::Triangle {
                v0: t[0].into(),
                v1: t[1].into(),
                v2: t[2].into(),
            }
        })
        .collect();
    let mut aabbs: Vec<Aabb> = tris.iter().map(|t| t.aabb()).collect();
    let mut indices: Vec<u32> = (0..tris.len() as u32).collect();
    let (mut avg, mut largest) = (0.0f32, 0.0f32);
    for a in &aabbs {
        let h = a.half_area();
        avg += h;
        largest = largest.max(h);
    }
    avg /= aabbs.len().max(1) as f32;
    obvhs::splits::split_aabbs_preset(&mut aabbs, &mut indices, &tris, avg, largest);
    let added = if split_density > 0.0 {
        let budget = (SPLIT_BUDGET * ids.len() as f32) as usize;
        crate::splits::split_dense(&mut aabbs, &mut indices, &tris, split_density as f64, budget).added
    } else {
        0
    };
    drop(tris);
    for a in &mut aabbs {
        *a = pad_aabb(*a, pad);
    }
    let params = obvhs::BvhBuildParams::medium_build();
    let mut bvh2 = obvhs::ploc::PlocBuilder::with_capacity(aabbs.len()).build(
        params.ploc_search_distance,
        &aabbs,
        indices,
        params.sort_precision,
        params.search_depth_threshold,
    );
    bvh2.uses_spatial_splits = aabbs.len() > ids.len();
    obvhs::bvh2::reinsertion::ReinsertionOptimizer::default().run(&mut bvh2, params.reinsertion_batch_ratio, None);
    obvhs::bvh2::leaf_collapser::collapse(&mut bvh2, LEAF_TRIANGLES, LEAF_NODE_COST);
    (bvh2, added)
}

fn pad_aabb(b: obvhs::aabb::Aabb, pad: f32) -> obvhs::aabb::Aabb {
    // Relative part for large coordinates, absolute part for the scene scale.
    let rel = |v: Vec3A| v.abs() * (8.0 * f32::EPSILON) + Vec3A::splat(pad);
    obvhs::aabb::Aabb {
        min: b.min - rel(b.min),
        max: b.max + rel(b.max),
    }
}

/// Padding of 1e-6 of the scene's extent.
fn padding(world: &[[Vec3; 3]]) -> f32 {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for t in world {
        for v in t {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    if lo.x <= hi.x {
        (hi - lo).max_element() * 1e-6
    } else {
        0.0
    }
}

/// Four triangles, structure of arrays: `v[vertex][axis]` holds that
/// coordinate of each lane's triangle (unused lanes hold zeros and are
/// masked off).
#[derive(Clone, Copy, Debug)]
struct Pack {
    v: [[Vec4; 3]; 3],
}

impl Pack {
    fn new(tris: [Option<[Vec3; 3]>; 4]) -> Self {
        let mut v = [[Vec4::ZERO; 3]; 3];
        for (lane, t) in tris.iter().enumerate() {
            if let Some(t) = t {
                for (k, p) in t.iter().enumerate() {
                    for a in 0..3 {
                        v[k][a][lane] = p[a];
                    }
                }
            }
        }
        Pack { v }
    }

    fn triangle(&self, lane: usize) -> [Vec3; 3] {
        self.v.map(|p| Vec3::new(p[0][lane], p[1][lane], p[2][lane]))
    }
}

/// Per-ray precomputation of the watertight test (Woop, Benthin and Wald
/// 2013), run on four triangles at once. Each lane does the same f32
/// operations in the same order as the scalar test would, so its results
/// are the same bits.
struct Watertight4 {
    org: [Vec4; 3],
    kx: usize,
    ky: usize,
    kz: usize,
    sx: Vec4,
    sy: Vec4,
    sz: Vec4,
}

impl Watertight4 {
    fn new(ray: &Ray) -> Self {
        let d = ray.direction;
        let a = d.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        Watertight4 {
            org: [0, 1, 2].map(|i| Vec4::splat(ray.origin[i])),
            kx,
            ky,
            kz,
            sx: Vec4::splat(d[kx] / d[kz]),
            sy: Vec4::splat(d[ky] / d[kz]),
            sz: Vec4::splat(1.0 / d[kz]),
        }
    }

    /// The lanes of `active` whose triangle the ray hits within
    /// `(t_min, t_max)` (both faces count), as a bit mask, with every
    /// lane's `t` and `[u, v]` (meaningful where the mask is set).
    #[inline(always)]
    fn intersect(&self, pack: &Pack, active: u32, t_min: f32, t_max: f32) -> (u32, [f32; 4], [[f32; 2]; 4]) {
        let (kx, ky, kz) = (self.kx, self.ky, self.kz);
        let rel = |k: usize, axis: usize| pack.v[k][axis] - self.org[axis];
        let (a_kz, b_kz, c_kz) = (rel(0, kz), rel(1, kz), rel(2, kz));
        let ax = rel(0, kx) - self.sx * a_kz;
        let ay = rel(0, ky) - self.sy * a_kz;
        let bx = rel(1, kx) - self.sx * b_kz;
        let by = rel(1, ky) - self.sy * b_kz;
        let cx = rel(2, kx) - self.sx * c_kz;
        let cy = rel(2, ky) - self.sy * c_kz;
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        let zero = Vec4::ZERO;
        let on_edge = (u.cmpeq(zero) | v.cmpeq(zero) | w.cmpeq(zero)).bitmask() & active;
        if on_edge != 0 {
            // Double precision on the edge itself, as the paper does.
            let (mut ua, mut va, mut wa) = (u.to_array(), v.to_array(), w.to_array());
            let f = |x: Vec4| x.to_array().map(f64::from);
            let (ax, ay, bx, by, cx, cy) = (f(ax), f(ay), f(bx), f(by), f(cx), f(cy));
            for l in 0..4 {
                if on_edge & (1 << l) != 0 {
                    ua[l] = (cx[l] * by[l] - cy[l] * bx[l]) as f32;
                    va[l] = (ax[l] * cy[l] - ay[l] * cx[l]) as f32;
                    wa[l] = (bx[l] * ay[l] - by[l] * ax[l]) as f32;
                }
            }
            (u, v, w) = (Vec4::from_array(ua), Vec4::from_array(va), Vec4::from_array(wa));
        }
        let neg = (u.cmplt(zero) | v.cmplt(zero) | w.cmplt(zero)).bitmask();
        let pos = (u.cmpgt(zero) | v.cmpgt(zero) | w.cmpgt(zero)).bitmask();
        let det = u + v + w;
        let mut mask = active & !(neg & pos) & !det.cmpeq(zero).bitmask();
        if mask == 0 {
            return (0, [0.0; 4], [[0.0; 2]; 4]);
        }
        let az = self.sz * a_kz;
        let bz = self.sz * b_kz;
        let cz = self.sz * c_kz;
        let t_scaled = u * az + v * bz + w * cz;
        let t = t_scaled / det;
        mask &= (t.cmpgt(Vec4::splat(t_min)) & t.cmplt(Vec4::splat(t_max))).bitmask();
        if mask == 0 {
            return (0, [0.0; 4], [[0.0; 2]; 4]);
        }
        let inv = Vec4::ONE / det;
        let (uu, vv) = ((v * inv).to_array(), (w * inv).to_array());
        (mask, t.to_array(), [0, 1, 2, 3].map(|l| [uu[l], vv[l]]))
    }
}
