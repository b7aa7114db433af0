//! The volume-cluster hierarchy: a top-down binary tree over surface boxes,
//! split on sorted centroids with the cost of Müller et al. (thesis eq. 4.22)
//! `C = |L| S(L) / S(H) + |R| S(R) / S(H)`.

use crate::Aabb;

/// A child of a volume cluster: another cluster, or an item (a surface root).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum VolumeRef {
    /// An inner cluster: index into [`VolumeHierarchy::nodes`].
    Cluster(u32),
    /// An input item: index into the slice given to [`VolumeHierarchy::build`].
    Item(u32),
}

/// An inner cluster.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct VolumeNode {
    /// Box around both children.
    pub aabb: Aabb,
    /// Left and right children.
    pub children: [VolumeRef; 2],
    /// Number of items below.
    pub item_count: u32,
}

/// A single-rooted binary hierarchy over a set of boxes.
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct VolumeHierarchy {
    /// Inner clusters; parents precede children, `nodes[0]` is the root when
    /// there are two or more items.
    pub nodes: Vec<VolumeNode>,
    /// The root: `None` without items, an item when there is only one.
    pub root: Option<VolumeRef>,
    /// The item boxes the hierarchy was built over.
    pub items: Vec<Aabb>,
}

impl VolumeHierarchy {
    /// Builds the hierarchy over `items` in O(n log n): the centroids are
    /// sorted once per axis and the sorted lists are partitioned stably at
    /// each split. Ties resolve to the lowest axis and position, so the tree
    /// is deterministic. Empty boxes are treated as points at the origin.
    pub fn build(items: &[Aabb]) -> Self {
        let n = items.len();
        let mut h = VolumeHierarchy {
            nodes: Vec::with_capacity(n.saturating_sub(1)),
            root: None,
            items: items.to_vec(),
        };
        if n == 0 {
            return h;
        }
        if n == 1 {
            h.root = Some(VolumeRef::Item(0));
            return h;
        }
        let boxes: Vec<Aabb> = items
            .iter()
            .map(|b| {
                if b.is_empty() {
                    Aabb::from_points([glam::Vec3::ZERO])
                } else {
                    *b
                }
            })
            .collect();
        let centers: Vec<glam::Vec3> = boxes.iter().map(Aabb::center).collect();
        let mut sorted: [Vec<u32>; 3] = std::array::from_fn(|axis| {
            let mut v: Vec<u32> = (0..n as u32).collect();
            v.sort_by(|&a, &b| {
                centers[a as usize][axis]
                    .total_cmp(&centers[b as usize][axis])
                    .then(a.cmp(&b))
            });
            v
        });
        let mut side = vec![false; n];
        let mut scratch = vec![0f32; n];
        h.root = Some(split(&mut h.nodes, &boxes, &mut sorted, 0, n, &mut side, &mut scratch));
        h
    }

    /// The box of any node or item.
    pub fn aabb(&self, r: VolumeRef) -> Aabb {
        match r {
            VolumeRef::Cluster(i) => self.nodes[i as usize].aabb,
            VolumeRef::Item(i) => self.items[i as usize],
        }
    }

    /// Depth of the deepest item (a lone item has depth 0).
    pub fn depth(&self) -> usize {
        let Some(root) = self.root else { return 0 };
        let mut best = 0;
        let mut stack = vec![(root, 0usize)];
        while let Some((r, d)) = stack.pop() {
            best = best.max(d);
            if let VolumeRef::Cluster(i) = r {
                for c in self.nodes[i as usize].children {
                    stack.push((c, d + 1));
                }
            }
        }
        best
    }

    /// Checks: one root, every item reached exactly once, no empty cluster,
    /// every cluster's box contains its children's, counts add up.
    pub fn check_well_formed(&self) -> Result<(), String> {
        let n = self.items.len();
        let Some(root) = self.root else {
            return if n == 0 {
                Ok(())
            } else {
                Err(format!("no root for {n} items"))
            };
        };
        if n >= 2 && (root != VolumeRef::Cluster(0) || self.nodes.len() != n - 1) {
            return Err(format!("{} clusters for {n} items, root {root:?}", self.nodes.len()));
        }
        let mut seen_item = vec![false; n];
        let mut seen_node = vec![false; self.nodes.len()];
        let mut stack = vec![root];
        while let Some(r) = stack.pop() {
            match r {
                VolumeRef::Item(i) => {
                    if std::mem::replace(&mut seen_item[i as usize], true) {
                        return Err(format!("item {i} reached twice"));
                    }
                }
                VolumeRef::Cluster(i) => {
                    if std::mem::replace(&mut seen_node[i as usize], true) {
                        return Err(format!("cluster {i} reached twice"));
                    }
                    let node = &self.nodes[i as usize];
                    let mut count = 0;
                    for c in node.children {
                        if let VolumeRef::Cluster(j) = c {
                            if j <= i {
                                return Err(format!("cluster {i} has child {j} that does not follow it"));
                            }
                        }
                        if !node.aabb.contains_box(&self.aabb(c)) {
                            return Err(format!("cluster {i} does not contain child {c:?}"));
                        }
                        count += match c {
                            VolumeRef::Item(_) => 1,
                            VolumeRef::Cluster(j) => self.nodes[j as usize].item_count,
                        };
                        stack.push(c);
                    }
                    if count != node.item_count || count < 2 {
                        return Err(format!(
                            "cluster {i} counts {} items, children hold {count}",
                            node.item_count
                        ));
                    }
                }
            }
        }
        if let Some(i) = seen_item.iter().position(|s| !s) {
            return Err(format!("item {i} is not in the hierarchy"));
        }
        if let Some(i) = seen_node.iter().position(|s| !s) {
            return Err(format!("cluster {i} is unreachable"));
        }
        Ok(())
    }

    /// Panics on the first violated invariant (see [`Self::check_well_formed`]).
    pub fn assert_well_formed(&self) {
        if let Err(e) = self.check_well_formed() {
            panic!("volume hierarchy is malformed: {e}");
        }
    }
}

/// Splits the items in `sorted[*][lo..hi]` (all three lists hold the same
/// set) with an explicit work stack, so degenerate inputs cannot overflow
/// the call stack.
fn split(
    nodes: &mut Vec<VolumeNode>,
    boxes: &[Aabb],
    sorted: &mut [Vec<u32>; 3],
    lo: usize,
    hi: usize,
    side: &mut [bool],
    scratch: &mut [f32],
) -> VolumeRef {
    // (lo, hi, parent node, which child)
    let mut work: Vec<(usize, usize, usize, usize)> = vec![(lo, hi, usize::MAX, 0)];
    let mut root = VolumeRef::Item(0);
    while let Some((lo, hi, parent, slot)) = work.pop() {
        let count = hi - lo;
        let me = if count == 1 {
            VolumeRef::Item(sorted[0][lo])
        } else {
            let (total, axis, k) = best_split(boxes, sorted, lo, hi, scratch);
            for (j, &i) in sorted[axis][lo..hi].iter().enumerate() {
                side[i as usize] = j < k;
            }
            for (a, list) in sorted.iter_mut().enumerate() {
                if a != axis {
                    stable_partition(&mut list[lo..hi], side);
                }
            }
            let id = nodes.len();
            nodes.push(VolumeNode {
                aabb: total,
                children: [VolumeRef::Item(0); 2],
                item_count: count as u32,
            });
            // Right first so the left subtree is numbered first.
            work.push((lo + k, hi, id, 1));
            work.push((lo, lo + k, id, 0));
            VolumeRef::Cluster(id as u32)
        };
        if parent == usize::MAX {
            root = me;
        } else {
            nodes[parent].children[slot] = me;
        }
    }
    root
}

fn best_split(
    boxes: &[Aabb],
    sorted: &[Vec<u32>; 3],
    lo: usize,
    hi: usize,
    scratch: &mut [f32],
) -> (Aabb, usize, usize) {
    let count = hi - lo;
    let total = sorted[0][lo..hi]
        .iter()
        .fold(Aabb::EMPTY, |b, &i| b.union(boxes[i as usize]));
    let s_total = total.surface_area();
    // Best (cost, axis, k): the left child takes the first k items.
    let mut best = (f32::INFINITY, 0usize, count / 2);
    if s_total > 0.0 && s_total.is_finite() {
        for (axis, list) in sorted.iter().enumerate() {
            let list = &list[lo..hi];
            let mut acc = Aabb::EMPTY;
            for k in (1..count).rev() {
                acc = acc.union(boxes[list[k] as usize]);
                scratch[k] = acc.surface_area();
            }
            let mut left = Aabb::EMPTY;
            for k in 1..count {
                left = left.union(boxes[list[k - 1] as usize]);
                let cost = (k as f32 * left.surface_area() + (count - k) as f32 * scratch[k]) / s_total;
                if cost < best.0 {
                    best = (cost, axis, k);
                }
            }
        }
    }
    (total, best.1, best.2)
}

fn stable_partition(part: &mut [u32], side: &[bool]) {
    let left: Vec<u32> = part.iter().copied().filter(|&i| side[i as usize]).collect();
    let mut right: Vec<u32> = part.iter().copied().filter(|&i| !side[i as usize]).collect();
    part[..left.len()].copy_from_slice(&left);
    let n = left.len();
    part[n..].swap_with_slice(&mut right);
}
