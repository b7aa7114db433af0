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
//!   rooms. One degenerate sentinel triangle just outside the maximum corner
//!   moves that face away; it is never reported as a hit.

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

/// Every triangle of the scene in world space, ready for ray queries.
pub struct RayScene {
    bvh: CwBvh,
    /// Triangles in BVH order, world space.
    tris: Vec<[Vec3; 3]>,
    /// Original global triangle index for each BVH-order triangle
    /// (`u32::MAX` marks the sentinel).
    global: Vec<u32>,
    /// First global triangle index of each instance (prefix sums).
    instance_start: Vec<u32>,
}

const SENTINEL: u32 = u32::MAX;

impl RayScene {
    /// Flattens `instances` (mesh index and world-from-object transform) of
    /// `meshes` into world-space triangles and builds the BVH.
    pub fn build(meshes: &[MeshRef], instances: &[(u32, Mat4)]) -> Self {
        let mut instance_start = Vec::with_capacity(instances.len() + 1);
        let mut world: Vec<[Vec3; 3]> = Vec::new();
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
        Self::from_world_triangles(world, instance_start)
    }

    /// Builds over world-space triangles directly (one implicit instance).
    pub fn from_triangles(triangles: Vec<[Vec3; 3]>) -> Self {
        let n = triangles.len() as u32;
        Self::from_world_triangles(triangles, vec![0, n])
    }

    fn from_world_triangles(mut world: Vec<[Vec3; 3]>, instance_start: Vec<u32>) -> Self {
        let n = world.len();
        // Boxes are padded so that the node slab tests, which are not
        // conservative at a box's faces, never cull a ray that grazes a
        // triangle lying on them (for example a room's corner edges).
        let pad = padding(&world);
        let mut boxes: Vec<PaddedTri> = world
            .iter()
            .map(|t| {
                let b = obvhs::aabb::Aabb::from_points(&[t[0].into(), t[1].into(), t[2].into()]);
                PaddedTri(pad_aabb(b, pad))
            })
            .collect();
        if let Some(sentinel) = sentinel_triangle(&world) {
            boxes.push(PaddedTri(obvhs::aabb::Aabb::from_points(&[sentinel[0].into()])));
            world.push(sentinel);
        }
        let bvh = if boxes.is_empty() {
            CwBvh::default()
        } else {
            obvhs::cwbvh::builder::build_cwbvh(&boxes, BvhBuildParams::medium_build(), &mut Duration::default())
        };
        drop(boxes);
        // Reorder the triangles into BVH leaf order in place, following the
        // permutation's cycles (no second copy of the triangles).
        let order = &bvh.primitive_indices;
        let mut global: Vec<u32> = order
            .iter()
            .map(|&p| if (p as usize) < n { p } else { SENTINEL })
            .collect();
        if order.len() == world.len() {
            let mut done = vec![false; order.len()];
            for start in 0..order.len() {
                if done[start] {
                    continue;
                }
                // Position `i` must receive world[order[i]].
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
        } else {
            // A builder that duplicates primitives (spatial splits) gets a copy.
            world = order.iter().map(|&p| world[p as usize]).collect();
            global = order
                .iter()
                .map(|&p| if (p as usize) < n { p } else { SENTINEL })
                .collect();
        }
        RayScene {
            bvh,
            tris: world,
            global,
            instance_start,
        }
    }

    /// Number of scene triangles (the sentinel is not counted).
    pub fn triangle_count(&self) -> usize {
        *self.instance_start.last().unwrap_or(&0) as usize
    }

    /// Approximate heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.bvh.nodes.capacity() * std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>()
            + self.bvh.primitive_indices.capacity() * 4
            + self.tris.capacity() * 36
            + self.global.capacity() * 4
            + self.instance_start.capacity() * 4
    }

    /// Number of BVH nodes (8-wide).
    pub fn bvh_node_count(&self) -> usize {
        self.bvh.nodes.len()
    }

    fn resolve(&self, prim: usize, t: f32, uv: [f32; 2]) -> Hit {
        let g = self.global[prim];
        let inst = self.instance_start.partition_point(|&s| s <= g) - 1;
        Hit {
            t,
            instance: inst as u32,
            triangle: g - self.instance_start[inst],
            uv,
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
        let w = Watertight::new(ray);
        let mut hit = RayHit::none();
        let mut best_uv = [0.0f32; 2];
        let ob = ObRay::new(ray.origin.into(), ray.direction.into(), ray.t_min, ray.t_max);
        self.bvh.ray_traverse(ob, &mut hit, |r, id| {
            stats.triangle_tests += 1;
            if self.global[id] == SENTINEL {
                return f32::INFINITY;
            }
            match w.intersect(&self.tris[id], r.tmin, r.tmax) {
                Some((t, uv)) => {
                    best_uv = uv;
                    t
                }
                None => f32::INFINITY,
            }
        });
        if hit.t < ray.t_max && hit.primitive_id != u32::MAX {
            let prim = hit.primitive_id as usize;
            // Barycentrics of the winning triangle (recompute: the closure
            // may have seen later, farther candidates).
            let uv = w
                .intersect(&self.tris[prim], ray.t_min, ray.t_max)
                .map_or(best_uv, |h| h.1);
            (Some(self.resolve(prim, hit.t, uv)), stats)
        } else {
            (None, stats)
        }
    }

    /// True when anything blocks the ray within `[t_min, t_max]`; stops at
    /// the first hit found.
    pub fn occluded(&self, ray: &Ray) -> bool {
        if self.tris.is_empty() || !valid(ray) {
            return false;
        }
        let w = Watertight::new(ray);
        let ob = ObRay::new(ray.origin.into(), ray.direction.into(), ray.t_min, ray.t_max);
        !self.bvh.ray_traverse_miss(ob, |r, id| {
            if self.global[id] == SENTINEL {
                return f32::INFINITY;
            }
            w.intersect(&self.tris[id], r.tmin, r.tmax)
                .map_or(f32::INFINITY, |h| h.0)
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

fn valid(ray: &Ray) -> bool {
    ray.origin.is_finite() && ray.direction.is_finite() && ray.direction != Vec3::ZERO && ray.t_min <= ray.t_max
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

/// A degenerate triangle just beyond the maximum corner of the scene.
fn sentinel_triangle(world: &[[Vec3; 3]]) -> Option<[Vec3; 3]> {
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    let mut lo = Vec3::splat(f32::INFINITY);
    for t in world {
        for v in t {
            hi = hi.max(*v);
            lo = lo.min(*v);
        }
    }
    if !(lo.x <= hi.x) {
        return None;
    }
    let pad = (hi - lo).max_element().max(hi.abs().max_element() * 1e-6).max(1e-30) * 1e-3;
    let p = hi + Vec3::splat(pad);
    Some([p, p, p])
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
