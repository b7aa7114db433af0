//! Vertex colours from per-triangle corner values: each corner's radiosity,
//! weighted by its triangle's lit area, is summed into its vertex's
//! *smoothing group* — the faces of that vertex whose normals lie within a
//! crease angle of the group's first — so that a vertex on a smooth
//! surface gets the area-weighted mean of its faces, and one on a crease
//! splits into one output vertex per side, each with its own side's light.
//!
//! Plain data in, plain data out: keys name the input vertices (any
//! `Copy + Eq + Hash` type), and each group keeps an `origin` the caller
//! chooses (where its attributes come from).
//!
//! ```
//! use glam::DVec3;
//! use lightbake::vertices::VertexGroups;
//! // Two faces meeting at vertex 7 at a right angle: two groups.
//! let mut g: VertexGroups<u32, ()> = VertexGroups::new(0.7);
//! let (floor, wall) = (DVec3::Z, DVec3::X);
//! let a = g.group_of(7, floor, || ());
//! g.add(a, DVec3::splat(1.0), 2.0, floor * 2.0);
//! let b = g.group_of(7, wall, || ());
//! g.add(b, DVec3::splat(3.0), 1.0, wall);
//! assert_ne!(a, b);
//! assert_eq!(g.mean(a), Some(DVec3::splat(1.0)));
//! assert_eq!(g.group_of(7, (floor + 0.1 * wall).normalize(), || ()), a);
//! ```

use std::collections::HashMap;
use std::hash::Hash;

use glam::DVec3;

/// One smoothing group of an input vertex: an output vertex.
#[derive(Clone, Debug)]
pub struct Group<T> {
    /// Σ value · area over the corners added.
    pub sum: DVec3,
    /// Σ area.
    pub area: f64,
    /// Σ of the faces' area-weighted normals.
    pub normal: DVec3,
    /// What the caller recorded when the group was made.
    pub origin: T,
    /// The unit normal of the group's first face.
    rep: DVec3,
    /// The next group of the same key (`u32::MAX`: none).
    next: u32,
}

/// The smoothing groups of a set of input vertices, in creation order.
#[derive(Clone, Debug)]
pub struct VertexGroups<K, T> {
    keys: Vec<K>,
    lookup: HashMap<K, u32>,
    groups: Vec<Group<T>>,
    smooth_cos: f64,
}

impl<K: Copy + Eq + Hash, T> VertexGroups<K, T> {
    /// Groups joining faces whose unit normals have a dot product of at
    /// least `smooth_cos` with a group's first face.
    pub fn new(smooth_cos: f64) -> Self {
        VertexGroups {
            keys: Vec::new(),
            lookup: HashMap::new(),
            groups: Vec::new(),
            smooth_cos,
        }
    }

    /// Output vertices so far.
    pub fn len(&self) -> usize {
        self.groups.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.groups.is_empty()
    }

    /// The input vertex of group `id`.
    pub fn key(&self, id: u32) -> K {
        self.keys[id as usize]
    }

    /// Group `id`.
    pub fn group(&self, id: u32) -> &Group<T> {
        &self.groups[id as usize]
    }

    /// Every group with its key, in creation order.
    pub fn iter(&self) -> impl Iterator<Item = (K, &Group<T>)> {
        self.keys.iter().copied().zip(&self.groups)
    }

    /// The group of `key` that a face of unit normal `n` joins, if any.
    pub fn find(&self, key: K, n: DVec3) -> Option<u32> {
        let mut id = *self.lookup.get(&key)?;
        loop {
            let g = &self.groups[id as usize];
            if g.rep.dot(n) >= self.smooth_cos {
                return Some(id);
            }
            if g.next == u32::MAX {
                return None;
            }
            id = g.next;
        }
    }

    /// The newest group of `key`, whatever its normal.
    pub fn newest(&self, key: K) -> Option<u32> {
        self.lookup.get(&key).copied()
    }

    /// Whether `id` is its key's only group (the vertex is not split).
    pub fn is_single(&self, id: u32) -> bool {
        self.groups[id as usize].next == u32::MAX && self.lookup.get(&self.keys[id as usize]) == Some(&id)
    }

    /// The group of `key` that a face of unit normal `n` joins: an
    /// existing one, or a new one (its origin from `origin`) across a
    /// crease from those before.
    pub fn group_of(&mut self, key: K, n: DVec3, origin: impl FnOnce() -> T) -> u32 {
        if let Some(id) = self.find(key, n) {
            return id;
        }
        let id = self.groups.len() as u32;
        self.keys.push(key);
        // The newest group heads the key's list.
        let next = self.lookup.insert(key, id).unwrap_or(u32::MAX);
        self.groups.push(Group {
            sum: DVec3::ZERO,
            area: 0.0,
            normal: DVec3::ZERO,
            origin: origin(),
            rep: n,
            next,
        });
        id
    }

    /// Adds a corner of `value`, weighted by `area`, from a face of
    /// area-weighted normal `sum_normal`.
    pub fn add(&mut self, id: u32, value: DVec3, area: f64, sum_normal: DVec3) {
        let g = &mut self.groups[id as usize];
        g.sum += value * area;
        g.area += area;
        g.normal += sum_normal;
    }

    /// The area-weighted mean value of group `id` (`None` when no lit
    /// area reached it).
    pub fn mean(&self, id: u32) -> Option<DVec3> {
        let g = &self.groups[id as usize];
        (g.area > 0.0).then(|| g.sum / g.area)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_crease_splits_and_a_smooth_bend_does_not() {
        let mut g: VertexGroups<u32, u8> = VertexGroups::new(0.7);
        let a = g.group_of(0, DVec3::Z, || 1);
        // 30° from the first face: the same group.
        let n30 = DVec3::new(0.5, 0.0, 0.75f64.sqrt());
        assert_eq!(g.group_of(0, n30, || 2), a);
        // 90°: a new group, which then heads the list; the first is no
        // longer single.
        let b = g.group_of(0, DVec3::X, || 3);
        assert_ne!(a, b);
        assert_eq!((g.group(a).origin, g.group(b).origin), (1, 3));
        assert_eq!(g.newest(0), Some(b));
        assert!(!g.is_single(a) && !g.is_single(b));
        // Both groups are still found by their own side's normal.
        assert_eq!(g.find(0, DVec3::Z), Some(a));
        assert_eq!(g.find(0, DVec3::X), Some(b));
        assert_eq!(g.find(0, -DVec3::Z), None);
        // Another key is independent.
        let c = g.group_of(1, DVec3::X, || 4);
        assert!(g.is_single(c));
        assert_eq!(g.len(), 3);
    }

    #[test]
    fn the_mean_is_weighted_by_area_and_unlit_groups_have_none() {
        let mut g: VertexGroups<(usize, u32), ()> = VertexGroups::new(0.7);
        let a = g.group_of((0, 5), DVec3::Z, || ());
        assert_eq!(g.mean(a), None);
        g.add(a, DVec3::new(1.0, 2.0, 3.0), 3.0, DVec3::Z * 3.0);
        g.add(a, DVec3::new(5.0, 6.0, 7.0), 1.0, DVec3::Z);
        assert_eq!(g.mean(a), Some(DVec3::new(2.0, 3.0, 4.0)));
        assert_eq!(g.group(a).normal, DVec3::Z * 4.0);
        // A covered corner (no lit area) leaves the mean alone.
        g.add(a, DVec3::splat(100.0), 0.0, DVec3::Z);
        assert_eq!(g.mean(a), Some(DVec3::new(2.0, 3.0, 4.0)));
    }
}
