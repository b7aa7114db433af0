//! An indexed binary min-heap: O(log n) push, pop, key update and removal
//! of any element by its id. Ties break on the smaller id, so the order is
//! deterministic.

/// Marks an id that is not in the heap.
const ABSENT: u32 = u32::MAX;

/// Min-heap over ids `0..capacity` with `f64` keys.
#[derive(Debug, Default)]
pub struct IndexedHeap {
    heap: Vec<u32>,
    pos: Vec<u32>,
    key: Vec<f64>,
}

impl IndexedHeap {
    /// An empty heap for ids below `capacity`.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            heap: Vec::with_capacity(capacity),
            pos: vec![ABSENT; capacity],
            key: vec![0.0; capacity],
        }
    }

    /// Number of ids in the heap.
    pub fn len(&self) -> usize {
        self.heap.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// True when `id` is in the heap.
    pub fn contains(&self, id: u32) -> bool {
        self.pos[id as usize] != ABSENT
    }

    fn less(&self, a: u32, b: u32) -> bool {
        let (ka, kb) = (self.key[a as usize], self.key[b as usize]);
        ka < kb || (ka == kb && a < b)
    }

    /// Inserts `id` or changes its key.
    pub fn set(&mut self, id: u32, key: f64) {
        let key = if key.is_nan() { f64::INFINITY } else { key };
        if self.contains(id) {
            let old = self.key[id as usize];
            self.key[id as usize] = key;
            let i = self.pos[id as usize] as usize;
            if key < old {
                self.sift_up(i);
            } else {
                self.sift_down(i);
            }
        } else {
            self.key[id as usize] = key;
            self.heap.push(id);
            let i = self.heap.len() - 1;
            self.pos[id as usize] = i as u32;
            self.sift_up(i);
        }
    }

    /// Removes and returns the id with the smallest key.
    pub fn pop(&mut self) -> Option<(u32, f64)> {
        let top = *self.heap.first()?;
        self.remove(top);
        Some((top, self.key[top as usize]))
    }

    /// Removes `id` if present.
    pub fn remove(&mut self, id: u32) {
        let i = self.pos[id as usize];
        if i == ABSENT {
            return;
        }
        let i = i as usize;
        let last = self.heap.len() - 1;
        self.swap(i, last);
        self.heap.pop();
        self.pos[id as usize] = ABSENT;
        if i < self.heap.len() {
            self.sift_down(i);
            self.sift_up(i);
        }
    }

    fn swap(&mut self, i: usize, j: usize) {
        self.heap.swap(i, j);
        self.pos[self.heap[i] as usize] = i as u32;
        self.pos[self.heap[j] as usize] = j as u32;
    }

    fn sift_up(&mut self, mut i: usize) {
        while i > 0 {
            let p = (i - 1) / 2;
            if self.less(self.heap[i], self.heap[p]) {
                self.swap(i, p);
                i = p;
            } else {
                break;
            }
        }
    }

    fn sift_down(&mut self, mut i: usize) {
        loop {
            let l = 2 * i + 1;
            if l >= self.heap.len() {
                break;
            }
            let r = l + 1;
            let m = if r < self.heap.len() && self.less(self.heap[r], self.heap[l]) {
                r
            } else {
                l
            };
            if self.less(self.heap[m], self.heap[i]) {
                self.swap(i, m);
                i = m;
            } else {
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn pops_in_key_order_after_random_updates_and_removals(
            ops in proptest::collection::vec((0u32..64, -1e3f64..1e3, 0u8..3), 1..400)
        ) {
            let mut h = IndexedHeap::with_capacity(64);
            let mut model: std::collections::BTreeMap<u32, f64> = Default::default();
            for (id, key, op) in ops {
                if op == 2 {
                    h.remove(id);
                    model.remove(&id);
                } else {
                    h.set(id, key);
                    model.insert(id, key);
                }
            }
            let mut expected: Vec<(f64, u32)> = model.iter().map(|(&i, &k)| (k, i)).collect();
            expected.sort_by(|a, b| a.partial_cmp(b).unwrap());
            let mut got = Vec::new();
            while let Some((id, k)) = h.pop() {
                got.push((k, id));
            }
            prop_assert_eq!(got, expected);
        }
    }
}
