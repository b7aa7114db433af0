//! Ray casting over every scene triangle: an obvhs CWBVH with a watertight
//! ray/triangle test (Woop, Benthin and Wald 2013) in place of obvhs's
//! Möller–Trumbore, which lets rays slip through shared edges.
//!
//! Two obvhs problems are handled here (see `../shared/STACK-NOTES.md`):
//! - Leaks: the watertight test never misses a ray through a shared edge or
//!   vertex of a closed mesh; a ray that hits an edge exactly hits both
//!   triangles, never neither.
//! - Morton collapse: a triangle centre on the scene's maximum bounding
//!   face wraps to Morton code 0 and ruins the tree for closed axis-aligned
//!   rooms. Every primitive box is padded outwards (which the slab tests
//!   need anyway), so no box centre lies on the bounding box's faces.
//!
//! Memory: obvhs's builder needs about 240 bytes per primitive while it
//! runs. The triangles are therefore split into spatially coherent chunks
//! of at most [`CHUNK_TRIANGLES`] (recursive median splits on the longest
//! axis), each with its own CWBVH, under a small top-level CWBVH over the
//! chunk boxes. The build's transient memory is bounded by one chunk.
//!
//! Slivers: large triangle boxes are split spatially before the build
//! (obvhs's `split_aabbs_preset`), so leaves may name a triangle more than
//! once; the traversal maps leaf ids through each chunk's
//! `primitive_indices`. This halves the triangle tests per ray on
//! sliver-heavy CAD meshes.

use std::time::Duration;

use glam::{Mat4, Vec3, Vec3A};
use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray as ObRay, RayHit};
use obvhs::BvhBuildParams;
use rayon::prelude::*;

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
    /// Ray/triangle tests performed.
    pub triangle_tests: u64,
}

/// Most triangles per bottom-level BVH: bounds the builder's transient memory.
pub const CHUNK_TRIANGLES: usize = 1 << 18;

/// Every triangle of the scene in world space, ready for ray queries.
pub struct RayScene {
    /// Top level: one primitive per chunk.
    top: CwBvh,
    /// Bottom levels, with the offset of their triangles in `tris`.
    chunks: Vec<(CwBvh, u32)>,
    /// Triangles, world space, chunk after chunk, each chunk in BVH order.
    tris: Vec<[Vec3; 3]>,
    /// Original global triangle index for each entry of `tris`.
    global: Vec<u32>,
    /// First global triangle index of each instance (prefix sums).
    instance_start: Vec<u32>,
}

impl RayScene {
    /// Flattens `instances` (mesh index and world-from-object transform) of
    /// `meshes` into world-space triangles and builds the BVH.
    pub fn build(meshes: &[MeshRef], instances: &[(u32, Mat4)]) -> Self {
        Self::build_chunked(meshes, instances, CHUNK_TRIANGLES)
    }

    /// As [`RayScene::build`], with at most `chunk` triangles per bottom-level
    /// BVH (smaller chunks: less build memory, slightly slower rays).
    pub fn build_chunked(meshes: &[MeshRef], instances: &[(u32, Mat4)], chunk: usize) -> Self {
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
        Self::from_world_triangles(world, instance_start, chunk)
    }

    /// The box around every triangle (empty for an empty scene).
    pub fn bounds(&self) -> crate::Aabb {
        crate::Aabb::from_points(self.tris.iter().flatten().copied())
    }

    /// Builds over world-space triangles directly (one implicit instance).
    pub fn from_triangles(triangles: Vec<[Vec3; 3]>) -> Self {
        let n = triangles.len() as u32;
        Self::from_world_triangles(triangles, vec![0, n], CHUNK_TRIANGLES)
    }

    /// As [`RayScene::from_triangles`] with at most `chunk` triangles per chunk.
    pub fn from_triangles_chunked(triangles: Vec<[Vec3; 3]>, chunk: usize) -> Self {
        let n = triangles.len() as u32;
        Self::from_world_triangles(triangles, vec![0, n], chunk)
    }

    fn from_world_triangles(mut world: Vec<[Vec3; 3]>, instance_start: Vec<u32>, chunk: usize) -> Self {
        let chunk = chunk.max(1);
        let n = world.len();
        // Boxes are padded so that the node slab tests, which are not
        // conservative at a box's faces, never cull a ray that grazes a
        // triangle lying on them (for example a room's corner edges).
        let pad = padding(&world);
        let tri_box = |t: &[Vec3; 3]| {
            pad_aabb(
                obvhs::aabb::Aabb::from_points(&[t[0].into(), t[1].into(), t[2].into()]),
                pad,
            )
        };

        // Spatial chunks: recursive median splits of the centroids.
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut ranges = Vec::new();
        let mut work = vec![(0usize, n)];
        while let Some((lo, hi)) = work.pop() {
            if hi - lo <= chunk {
                if hi > lo {
                    ranges.push((lo, hi));
                }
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
            work.push((mid, hi));
            work.push((lo, mid));
        }
        ranges.sort_unstable();

        // One CWBVH per chunk; `order` becomes the final triangle order.
        let mut chunks = Vec::with_capacity(ranges.len());
        let mut chunk_boxes = Vec::with_capacity(ranges.len());
        for &(lo, hi) in &ranges {
            let bvh = build_chunk(&world, &order[lo..hi], pad);
            let bounds = order[lo..hi].iter().fold(obvhs::aabb::Aabb::empty(), |b, &i| {
                b.union(&tri_box(&world[i as usize]))
            });
            chunk_boxes.push(PaddedTri(bounds));
            chunks.push((bvh, lo as u32));
        }
        let top = if chunk_boxes.is_empty() {
            CwBvh::default()
        } else {
            obvhs::cwbvh::builder::build_cwbvh(&chunk_boxes, BvhBuildParams::medium_build(), &mut Duration::default())
        };
        // Chunk `top.primitive_indices[k]` is the k-th primitive the top level reports.
        let chunks: Vec<(CwBvh, u32)> = {
            let mut slots: Vec<Option<(CwBvh, u32)>> = chunks.into_iter().map(Some).collect();
            top.primitive_indices
                .iter()
                .map(|&c| slots[c as usize].take().expect("each chunk once"))
                .collect()
        };

        // Permute the triangles in place, following the cycles of `order`:
        // position i receives world[order[i]].
        let mut done = vec![false; n];
        for start in 0..n {
            if done[start] {
                continue;
            }
            let first = world[start];
            let mut i = start;
            loop {
                done[i] = true;
                let src = order[i] as usize;
                if src == start {
                    world[i] = first;
                    break;
                }
                world[i] = world[src];
                i = src;
            }
        }
        RayScene {
            top,
            chunks,
            tris: world,
            global: order,
            instance_start,
        }
    }

    /// Number of scene triangles.
    pub fn triangle_count(&self) -> usize {
        *self.instance_start.last().unwrap_or(&0) as usize
    }

    /// Approximate heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        let node = std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>();
        std::iter::once(&self.top)
            .chain(self.chunks.iter().map(|c| &c.0))
            .map(|b| b.nodes.capacity() * node + b.primitive_indices.capacity() * 4)
            .sum::<usize>()
            + self.tris.capacity() * 36
            + self.global.capacity() * 4
            + self.instance_start.capacity() * 4
    }

    /// Number of BVH nodes (8-wide), both levels.
    pub fn bvh_node_count(&self) -> usize {
        self.top.nodes.len() + self.chunks.iter().map(|c| c.0.nodes.len()).sum::<usize>()
    }

    /// Number of bottom-level chunks.
    pub fn chunk_count(&self) -> usize {
        self.chunks.len()
    }

    fn resolve(&self, prim: usize, t: f32, uv: [f32; 2]) -> Hit {
        let g = self.global[prim];
        let inst = self.instance_start.partition_point(|&s| s <= g) - 1;
        let [a, b, c] = self.tris[prim];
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

    /// Closest hit plus the number of triangle tests it took.
    pub fn intersect_counted(&self, ray: &Ray) -> (Option<Hit>, TraversalStats) {
        let mut stats = TraversalStats::default();
        if self.tris.is_empty() || !valid(ray) {
            return (None, stats);
        }
        let ray = &positive_zeros(ray);
        let w = Watertight::new(ray);
        // The closest hit so far, in the ray's own units (the traversal's
        // are SHIFT more).
        let mut best: Option<(usize, f32)> = None;
        let mut top_hit = RayHit::none();
        self.top.ray_traverse(traversal_ray(ray), &mut top_hit, |r, c| {
            let (bvh, offset) = &self.chunks[c];
            let offset = *offset as usize;
            let mut hit = RayHit::none();
            let mut found: Option<(usize, f32)> = None;
            let inner = ObRay::new(r.origin, r.direction, r.tmin, r.tmax);
            bvh.ray_traverse(inner, &mut hit, |_, id| {
                stats.triangle_tests += 1;
                let tri = offset + bvh.primitive_indices[id] as usize;
                let t_max = best.map_or(ray.t_max, |b| b.1).min(found.map_or(ray.t_max, |f| f.1));
                match w.intersect(&self.tris[tri], ray.t_min, t_max) {
                    Some((t, _)) => {
                        found = Some((tri, t));
                        t + SHIFT
                    }
                    None => f32::INFINITY,
                }
            });
            match found {
                Some(f) if best.is_none_or(|b| f.1 < b.1) => {
                    best = Some(f);
                    f.1 + SHIFT
                }
                _ => f32::INFINITY,
            }
        });
        match best {
            Some((prim, t)) => {
                let uv = w
                    .intersect(&self.tris[prim], ray.t_min, ray.t_max)
                    .map_or([0.0; 2], |h| h.1);
                (Some(self.resolve(prim, t, uv)), stats)
            }
            None => (None, stats),
        }
    }

    /// True when anything blocks the ray within `[t_min, t_max]`; stops at
    /// the first hit found.
    pub fn occluded(&self, ray: &Ray) -> bool {
        if self.tris.is_empty() || !valid(ray) {
            return false;
        }
        let ray = &positive_zeros(ray);
        let w = Watertight::new(ray);
        !self.top.ray_traverse_miss(traversal_ray(ray), |r, c| {
            let (bvh, offset) = &self.chunks[c];
            let offset = *offset as usize;
            let inner = ObRay::new(r.origin, r.direction, r.tmin, r.tmax);
            let missed = bvh.ray_traverse_miss(inner, |_, id| {
                let tri = offset + bvh.primitive_indices[id] as usize;
                w.intersect(&self.tris[tri], ray.t_min, ray.t_max)
                    .map_or(f32::INFINITY, |h| h.0 + SHIFT)
            });
            if missed {
                f32::INFINITY
            } else {
                r.tmin
            }
        })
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

/// How far back (in units of the direction) traversal starts: obvhs's
/// node test ignores boxes that end within `t < 1e-4` of the origin (its
/// `cwbvh::node::EPSILON`), which lost every hit closer than 1e-4 scene
/// units to a unit-direction ray: all of them in a scene 1e-4 across.
/// Traversal runs from `origin − SHIFT·direction` with its interval moved
/// by SHIFT, so that band lies behind the real origin; the exact
/// triangle tests still run on the ray itself, with its own interval, so
/// their results are the same bits as without the shift.
const SHIFT: f32 = 1e-3;

/// `ray` with every −0.0 of its direction made +0.0: obvhs's reciprocal
/// turns −0.0 into a large negative number, so a ray along `-Vec3::Y`,
/// whose x and z are −0.0, missed every triangle below it.
fn positive_zeros(ray: &Ray) -> Ray {
    Ray {
        direction: ray.direction + Vec3::ZERO,
        ..*ray
    }
}

/// The obvhs ray that traverses for `ray`: started [`SHIFT`] back.
fn traversal_ray(ray: &Ray) -> ObRay {
    ObRay::new(
        (ray.origin - ray.direction * SHIFT).into(),
        ray.direction.into(),
        ray.t_min + SHIFT,
        ray.t_max + SHIFT,
    )
}

fn valid(ray: &Ray) -> bool {
    ray.origin.is_finite() && ray.direction.is_finite() && ray.direction != Vec3::ZERO && ray.t_min <= ray.t_max
}

fn build_chunk(world: &[[Vec3; 3]], ids: &[u32], pad: f32) -> CwBvh {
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
    for a in &mut aabbs {
        *a = pad_aabb(*a, pad);
    }
    let params = BvhBuildParams::medium_build();
    let mut bvh2 = obvhs::ploc::PlocBuilder::with_capacity(aabbs.len()).build(
        params.ploc_search_distance,
        &aabbs,
        indices,
        params.sort_precision,
        params.search_depth_threshold,
    );
    bvh2.uses_spatial_splits = aabbs.len() > tris.len();
    obvhs::bvh2::reinsertion::ReinsertionOptimizer::default().run(&mut bvh2, params.reinsertion_batch_ratio, None);
    obvhs::cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh(&bvh2, params.max_prims_per_leaf.clamp(1, 3), true, false)
}

/// A triangle's padded box, as obvhs sees it.
struct PaddedTri(obvhs::aabb::Aabb);

impl obvhs::Boundable for PaddedTri {
    fn aabb(&self) -> obvhs::aabb::Aabb {
        self.0
    }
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

/// Per-ray precomputation of the watertight test.
struct Watertight {
    org: Vec3,
    kx: usize,
    ky: usize,
    kz: usize,
    sx: f32,
    sy: f32,
    sz: f32,
}

impl Watertight {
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
        Watertight {
            org: ray.origin,
            kx,
            ky,
            kz,
            sx: d[kx] / d[kz],
            sy: d[ky] / d[kz],
            sz: 1.0 / d[kz],
        }
    }

    /// Returns `(t, [u, v])` for a hit within `(t_min, t_max)`; both faces count.
    #[inline]
    fn intersect(&self, tri: &[Vec3; 3], t_min: f32, t_max: f32) -> Option<(f32, [f32; 2])> {
        let (kx, ky, kz) = (self.kx, self.ky, self.kz);
        let a = tri[0] - self.org;
        let b = tri[1] - self.org;
        let c = tri[2] - self.org;
        let ax = a[kx] - self.sx * a[kz];
        let ay = a[ky] - self.sy * a[kz];
        let bx = b[kx] - self.sx * b[kz];
        let by = b[ky] - self.sy * b[kz];
        let cx = c[kx] - self.sx * c[kz];
        let cy = c[ky] - self.sy * c[kz];
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        if u == 0.0 || v == 0.0 || w == 0.0 {
            // Fall back to double precision on the edge itself, as the paper does.
            let (ax, ay, bx, by, cx, cy) = (ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64);
            u = (cx * by - cy * bx) as f32;
            v = (ax * cy - ay * cx) as f32;
            w = (bx * ay - by * ax) as f32;
        }
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        let az = self.sz * a[kz];
        let bz = self.sz * b[kz];
        let cz = self.sz * c[kz];
        let t_scaled = u * az + v * bz + w * cz;
        let t = t_scaled / det;
        if !(t > t_min && t < t_max) {
            return None;
        }
        let inv = 1.0 / det;
        Some((t, [v * inv, w * inv]))
    }
}
