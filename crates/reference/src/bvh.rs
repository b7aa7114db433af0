//! A plain f64 bounding-volume hierarchy over triangles: binned SAH build,
//! closest-hit and any-hit traversal with Möller–Trumbore tests in f64.
//!
//! Written for this crate alone (the solver's ray casting is `volbvh` on
//! obvhs in f32): a reference that shared the solver's ray BVH would share
//! its bugs. Speed matters less than being simple enough to trust.

use glam::DVec3;

/// One triangle, world space.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Tri {
    pub a: DVec3,
    pub e1: DVec3,
    pub e2: DVec3,
}

impl Tri {
    pub(crate) fn new(a: DVec3, b: DVec3, c: DVec3) -> Self {
        Tri {
            a,
            e1: b - a,
            e2: c - a,
        }
    }

    fn bounds(&self) -> (DVec3, DVec3) {
        let (b, c) = (self.a + self.e1, self.a + self.e2);
        (self.a.min(b).min(c), self.a.max(b).max(c))
    }

    /// Möller–Trumbore: the distance along `dir` where the ray meets the
    /// triangle (either side), if within `(t_min, t_max)`.
    fn hit(&self, origin: DVec3, dir: DVec3, t_min: f64, t_max: f64) -> Option<f64> {
        let p = dir.cross(self.e2);
        let det = self.e1.dot(p);
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let inv = 1.0 / det;
        let s = origin - self.a;
        let u = s.dot(p) * inv;
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        let q = s.cross(self.e1);
        let v = dir.dot(q) * inv;
        if v < 0.0 || u + v > 1.0 {
            return None;
        }
        let t = self.e2.dot(q) * inv;
        (t > t_min && t < t_max).then_some(t)
    }
}

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: DVec3,
    hi: DVec3,
    /// Inner: index of the first child (the second follows it). Leaf:
    /// first index into `order`.
    start: u32,
    /// 0 for an inner node, else the number of triangles in the leaf.
    count: u32,
}

/// The hierarchy: nodes, and triangle indices in leaf order.
pub(crate) struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
}

const LEAF: usize = 4;
const BINS: usize = 12;

fn area(lo: DVec3, hi: DVec3) -> f64 {
    let d = (hi - lo).max(DVec3::ZERO);
    d.x * d.y + d.y * d.z + d.z * d.x
}

impl Bvh {
    pub(crate) fn build(tris: &[Tri]) -> Bvh {
        let boxes: Vec<(DVec3, DVec3)> = tris.iter().map(Tri::bounds).collect();
        let centres: Vec<DVec3> = boxes.iter().map(|(l, h)| (*l + *h) * 0.5).collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let mut nodes = vec![Node {
            lo: DVec3::ZERO,
            hi: DVec3::ZERO,
            start: 0,
            count: 0,
        }];
        // (node, range of `order`)
        let mut work = vec![(0usize, 0usize, order.len())];
        while let Some((n, lo_i, hi_i)) = work.pop() {
            let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
            let (mut clo, mut chi) = (lo, hi);
            for &t in &order[lo_i..hi_i] {
                lo = lo.min(boxes[t as usize].0);
                hi = hi.max(boxes[t as usize].1);
                clo = clo.min(centres[t as usize]);
                chi = chi.max(centres[t as usize]);
            }
            nodes[n].lo = lo;
            nodes[n].hi = hi;
            let count = hi_i - lo_i;
            let extent = chi - clo;
            let axis = if extent.x >= extent.y && extent.x >= extent.z {
                0
            } else if extent.y >= extent.z {
                1
            } else {
                2
            };
            if count <= LEAF || !(extent[axis] > 0.0) {
                nodes[n].start = lo_i as u32;
                nodes[n].count = count as u32;
                continue;
            }
            // Binned SAH along the widest centroid axis.
            let bin_of = |t: u32| {
                let x = (centres[t as usize][axis] - clo[axis]) / extent[axis];
                ((x * BINS as f64) as usize).min(BINS - 1)
            };
            let mut bins = [(0usize, DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)); BINS];
            for &t in &order[lo_i..hi_i] {
                let b = &mut bins[bin_of(t)];
                b.0 += 1;
                b.1 = b.1.min(boxes[t as usize].0);
                b.2 = b.2.max(boxes[t as usize].1);
            }
            let mut best = (f64::INFINITY, BINS / 2);
            for split in 1..BINS {
                let side = |r: std::ops::Range<usize>| {
                    r.fold(
                        (0usize, DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
                        |a, i| (a.0 + bins[i].0, a.1.min(bins[i].1), a.2.max(bins[i].2)),
                    )
                };
                let (l, r) = (side(0..split), side(split..BINS));
                if l.0 == 0 || r.0 == 0 {
                    continue;
                }
                let cost = l.0 as f64 * area(l.1, l.2) + r.0 as f64 * area(r.1, r.2);
                if cost < best.0 {
                    best = (cost, split);
                }
            }
            let mut mid = lo_i;
            for i in lo_i..hi_i {
                if bin_of(order[i]) < best.1 {
                    order.swap(i, mid);
                    mid += 1;
                }
            }
            if mid == lo_i || mid == hi_i {
                mid = lo_i + count / 2;
                order[lo_i..hi_i].sort_by(|&a, &b| {
                    centres[a as usize][axis]
                        .total_cmp(&centres[b as usize][axis])
                        .then(a.cmp(&b))
                });
            }
            let first = nodes.len();
            nodes.push(nodes[n]);
            nodes.push(nodes[n]);
            nodes[n].start = first as u32;
            nodes[n].count = 0;
            work.push((first, lo_i, mid));
            work.push((first + 1, mid, hi_i));
        }
        Bvh { nodes, order }
    }

    fn slab(node: &Node, origin: DVec3, inv: DVec3, t_max: f64) -> Option<f64> {
        let t0 = (node.lo - origin) * inv;
        let t1 = (node.hi - origin) * inv;
        let near = t0.min(t1);
        let far = t0.max(t1);
        // NaN (a zero direction component on a face of the box) counts as a hit.
        let enter = near.x.max(near.y).max(near.z).max(0.0);
        let exit = far.x.min(far.y).min(far.z).min(t_max);
        (enter <= exit || enter.is_nan() || exit.is_nan()).then_some(enter)
    }

    /// Visits the triangles of every leaf whose box the ray meets before
    /// `t_max`; `visit(triangle, t_max)` returns the new `t_max` (a closer
    /// hit shrinks it) or `None` to stop.
    fn walk(&self, origin: DVec3, dir: DVec3, mut t_max: f64, mut visit: impl FnMut(u32, f64) -> Option<f64>) {
        if self.nodes.is_empty() || self.order.is_empty() {
            return;
        }
        let inv = DVec3::ONE / dir;
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if Self::slab(node, origin, inv, t_max).is_none() {
                continue;
            }
            if node.count == 0 {
                stack.push(node.start);
                stack.push(node.start + 1);
                continue;
            }
            for &t in &self.order[node.start as usize..(node.start + node.count) as usize] {
                match visit(t, t_max) {
                    Some(m) => t_max = m,
                    None => return,
                }
            }
        }
    }

    /// The closest triangle along the ray in `(t_min, t_max)`, skipping
    /// `skip`: (triangle, distance).
    pub(crate) fn closest(
        &self,
        tris: &[Tri],
        origin: DVec3,
        dir: DVec3,
        t_min: f64,
        t_max: f64,
        skip: u32,
    ) -> Option<(u32, f64)> {
        let mut best = None;
        self.walk(origin, dir, t_max, |t, t_max| {
            if t != skip {
                if let Some(d) = tris[t as usize].hit(origin, dir, t_min, t_max) {
                    best = Some((t, d));
                    return Some(d);
                }
            }
            Some(t_max)
        });
        best
    }

    /// Whether any triangle but `skip_a` and `skip_b` meets the ray in
    /// `(t_min, t_max)`.
    pub(crate) fn any(&self, tris: &[Tri], origin: DVec3, dir: DVec3, t_min: f64, t_max: f64, skip: [u32; 2]) -> bool {
        self.any_where(tris, origin, dir, t_min, t_max, |t| !skip.contains(&t))
    }

    /// Whether any triangle that `counts` meets the ray in `(t_min, t_max)`.
    pub(crate) fn any_where(
        &self,
        tris: &[Tri],
        origin: DVec3,
        dir: DVec3,
        t_min: f64,
        t_max: f64,
        counts: impl Fn(u32) -> bool,
    ) -> bool {
        let mut found = false;
        self.walk(origin, dir, t_max, |t, t_max| {
            if counts(t) && tris[t as usize].hit(origin, dir, t_min, t_max).is_some() {
                found = true;
                return None;
            }
            Some(t_max)
        });
        found
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_and_any_hit_agree_with_brute_force() {
        // A random soup, deterministic.
        let mut r = crate::sampling::Rng::new(7, 0);
        let p = |r: &mut crate::sampling::Rng| DVec3::new(r.f64(), r.f64(), r.f64()) * 10.0;
        let tris: Vec<Tri> = (0..500)
            .map(|_| {
                let a = p(&mut r);
                Tri::new(a, a + p(&mut r) * 0.1, a + p(&mut r) * 0.1)
            })
            .collect();
        let bvh = Bvh::build(&tris);
        for _ in 0..2000 {
            let o = p(&mut r);
            let d = (p(&mut r) - DVec3::splat(5.0)).normalize();
            let brute = tris
                .iter()
                .enumerate()
                .filter_map(|(i, t)| t.hit(o, d, 0.0, f64::INFINITY).map(|x| (i as u32, x)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let got = bvh.closest(&tris, o, d, 0.0, f64::INFINITY, u32::MAX);
            assert_eq!(got.map(|g| g.0), brute.map(|b| b.0));
            assert_eq!(bvh.any(&tris, o, d, 0.0, f64::INFINITY, [u32::MAX; 2]), brute.is_some());
        }
    }

    #[test]
    fn axis_aligned_rays_inside_a_closed_box_never_escape() {
        // A unit cube of 12 triangles; rays along the axes and diagonals
        // from inside, through edges and corners too.
        let c = |x: f64, y: f64, z: f64| DVec3::new(x, y, z);
        let v = [
            c(0., 0., 0.),
            c(1., 0., 0.),
            c(1., 1., 0.),
            c(0., 1., 0.),
            c(0., 0., 1.),
            c(1., 0., 1.),
            c(1., 1., 1.),
            c(0., 1., 1.),
        ];
        let faces = [
            [0, 1, 2, 3],
            [4, 7, 6, 5],
            [0, 4, 5, 1],
            [3, 2, 6, 7],
            [0, 3, 7, 4],
            [1, 5, 6, 2],
        ];
        let tris: Vec<Tri> = faces
            .iter()
            .flat_map(|f| [Tri::new(v[f[0]], v[f[1]], v[f[2]]), Tri::new(v[f[0]], v[f[2]], v[f[3]])])
            .collect();
        let bvh = Bvh::build(&tris);
        let mut r = crate::sampling::Rng::new(3, 0);
        for i in 0..20000 {
            let o = if i % 2 == 0 {
                DVec3::splat(0.5)
            } else {
                DVec3::new(r.f64(), r.f64(), r.f64()) * 0.98 + DVec3::splat(0.01)
            };
            let d = crate::sampling::uniform_sphere(r.f64(), r.f64());
            assert!(
                bvh.closest(&tris, o, d, 0.0, f64::INFINITY, u32::MAX).is_some(),
                "{o} {d}"
            );
        }
        // Exactly through an edge and a corner.
        for d in [c(1., 1., 0.), c(1., 1., 1.), c(-1., 0., 1.)] {
            let d = d.normalize();
            assert!(bvh
                .closest(&tris, DVec3::splat(0.5), d, 0.0, f64::INFINITY, u32::MAX)
                .is_some());
        }
    }
}
