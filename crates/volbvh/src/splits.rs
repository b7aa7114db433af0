//! Spatial splits of triangle boxes before the build, where a chunk's
//! boxes overlap so much that rays pay for them.
//!
//! A long thin triangle lying diagonally (a CAD fan's needle, a cylinder's
//! side strip turned off the axes) has a box many times its own area, and a
//! ray that crosses the box but not the triangle still pays for a test. A
//! fan's needles all meet at its apex, so their boxes pile up there: on
//! `cad:1M:1:40` a ray met 252 triangles' boxes. Cutting such a box at the
//! middle of its longest axis and fitting each half to its part of the
//! triangle shrinks what rays meet; the triangle then sits in two leaves. A
//! box that fits its triangle well (an axis-aligned floor quad) gains
//! nothing from a cut and is left whole.
//!
//! When to split: the chunk's box density, the summed half areas of its
//! boxes over the half area of their bounds, is about how many boxes a ray
//! through the chunk meets. Only a chunk denser than the target is split,
//! and only until it is down to it. Scenes of well-shaped triangles
//! (Sponza, 17.7) stay as they were: there, more splits measured slower
//! occlusion rays (docs/benchmarks.md, *Slivers*).
//!
//! Which boxes: greedily, the cut that removes the most half area first
//! (the half area a box loses is what a random ray's chance of meeting it
//! loses, by the surface-area heuristic); its two halves are ranked in
//! turn. A cut must remove at least [`MIN_GAIN`] of its box. The order is
//! total (gain, then box index), so the splits, and the tree built over
//! them, do not depend on the thread count.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use obvhs::aabb::Aabb;
use obvhs::triangle::Triangle;
use rayon::prelude::*;

/// A cut must remove at least this share of its box's half area.
pub(crate) const MIN_GAIN: f32 = 0.4;

/// `aabb` (a box around part of `tri`) cut in two at the middle of its
/// longest axis, each half fitted to its part of `tri` (Embree's triangle
/// clipping, as obvhs exposes it), with the half area the cut removes.
/// Eleven planes across the axis were tried on `cad:1M:1:40`: the middle
/// one won every time.
fn cut(aabb: &Aabb, tri: &Triangle) -> Option<(f32, Aabb, Aabb)> {
    let axis = aabb.largest_axis();
    let pos = 0.5 * (aabb.min[axis] + aabb.max[axis]);
    let mut l = *aabb;
    let mut r = *aabb;
    l.max[axis] = pos;
    r.min[axis] = pos;
    let (tl, tr) = obvhs::splits::split_triangle(axis as u32, pos, [tri.v0, tri.v1, tri.v2, tri.v0]);
    let (l, r) = (tl.intersection(&l), tr.intersection(&r));
    (l.valid() && r.valid()).then(|| (aabb.half_area() - (l.half_area() + r.half_area()), l, r))
}

/// The heap's key for `aabb`'s cut: none when the cut is not worth making.
fn key(aabb: &Aabb, tri: &Triangle) -> Option<u32> {
    let (gain, _, _) = cut(aabb, tri)?;
    (gain.is_finite() && gain > MIN_GAIN * aabb.half_area()).then(|| gain.to_bits())
}

/// What [`split_dense`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct SplitStats {
    /// Boxes added.
    pub added: usize,
    /// The summed half areas of the boxes over their bounds' half area,
    /// before and after: how many boxes a random ray through the bounds meets.
    pub density: (f64, f64),
}

/// Splits boxes of `aabbs` (one per entry of `indices`, which names the
/// triangle of `triangles` each bounds) until their density is down to
/// `target`, `budget` boxes have been added or no cut is worth making. New
/// boxes are appended, each with its triangle's index.
pub(crate) fn split_dense(
    aabbs: &mut Vec<Aabb>,
    indices: &mut Vec<u32>,
    triangles: &[Triangle],
    target: f64,
    budget: usize,
) -> SplitStats {
    let root = aabbs.iter().fold(Aabb::empty(), |a, b| a.union(b)).half_area() as f64;
    let mut sum: f64 = aabbs.iter().map(|b| b.half_area() as f64).sum();
    let density = |sum: f64| if root > 0.0 { sum / root } else { 0.0 };
    let mut stats = SplitStats {
        added: 0,
        density: (density(sum), density(sum)),
    };
    if budget == 0 || !(root > 0.0) || sum <= target * root {
        return stats;
    }
    // Positive floats order as their bits; ties go to the lower index.
    let mut heap: BinaryHeap<(u32, Reverse<u32>)> = aabbs
        .par_iter()
        .zip(indices.par_iter())
        .enumerate()
        .with_min_len(4096)
        .filter_map(|(i, (b, &t))| key(b, &triangles[t as usize]).map(|k| (k, Reverse(i as u32))))
        .collect::<Vec<_>>()
        .into();
    while stats.added < budget && sum > target * root {
        let Some((_, Reverse(i))) = heap.pop() else { break };
        let i = i as usize;
        let t = indices[i];
        let tri = &triangles[t as usize];
        let Some((gain, l, r)) = cut(&aabbs[i], tri) else {
            continue;
        };
        sum -= gain as f64;
        aabbs[i] = l;
        let j = aabbs.len();
        aabbs.push(r);
        indices.push(t);
        stats.added += 1;
        for k in [i, j] {
            if let Some(key) = key(&aabbs[k], tri) {
                heap.push((key, Reverse(k as u32)));
            }
        }
    }
    stats.density.1 = density(sum);
    stats
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;

    fn tri(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> Triangle {
        Triangle {
            v0: Vec3A::from(a),
            v1: Vec3A::from(b),
            v2: Vec3A::from(c),
        }
    }

    #[test]
    fn a_diagonal_sliver_is_cut_and_an_axis_aligned_one_is_not() {
        let tris = [
            // A needle along the xy diagonal: its box is about 40 times its area.
            tri([0.0, 0.0, 0.0], [10.0, 10.0, 0.0], [10.0, 10.25, 0.0]),
            // A quad's half along x: its box fits it, no cut helps.
            tri([20.0, 0.0, 0.0], [30.0, 0.0, 0.0], [30.0, 1.0, 0.0]),
        ];
        let mut aabbs: Vec<Aabb> = tris.iter().map(|t| t.aabb()).collect();
        let mut indices = vec![0u32, 1];
        let before: f32 = aabbs[0].half_area();
        let stats = split_dense(&mut aabbs, &mut indices, &tris, 0.0, 8);
        assert!(stats.density.1 < stats.density.0);
        assert_eq!(aabbs.len(), 10, "the whole budget goes to the needle");
        assert!(indices[2..].iter().all(|&t| t == 0));
        let after: f32 = aabbs
            .iter()
            .zip(&indices)
            .filter(|(_, &t)| t == 0)
            .map(|(b, _)| b.half_area())
            .sum();
        assert!(after < 0.25 * before, "{after} against {before}");
        // Every box still holds its part of the needle: together they cover it.
        for s in 0..=100 {
            let on = tris[0].v0 + (tris[0].v1 - tris[0].v0) * (s as f32 / 100.0);
            assert!(
                aabbs.iter().zip(&indices).any(|(b, &t)| t == 0 && b.contains_point(on)),
                "{on} left out"
            );
        }
        assert_eq!(aabbs[1], tris[1].aabb(), "the well-fitting box is left whole");
    }

    #[test]
    fn no_budget_no_splits() {
        let tris = [tri([0.0, 0.0, 0.0], [10.0, 10.0, 0.0], [10.0, 10.25, 0.0])];
        let mut aabbs: Vec<Aabb> = tris.iter().map(|t| t.aabb()).collect();
        let mut indices = vec![0u32];
        split_dense(&mut aabbs, &mut indices, &tris, 0.0, 0);
        assert_eq!(aabbs.len(), 1);
    }
}
