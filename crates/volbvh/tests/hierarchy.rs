//! Volume-cluster hierarchy invariants across sizes and degenerate inputs.

use glam::Vec3;
use volbvh::{Aabb, VolumeHierarchy, VolumeRef};

fn random_boxes(n: usize, seed: u64) -> Vec<Aabb> {
    let mut s = seed;
    let mut r = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    (0..n)
        .map(|_| {
            let c = Vec3::new(r(), r(), r()) * 100.0;
            let h = Vec3::new(r(), r(), r()) * 3.0;
            Aabb::from_points([c - h, c + h])
        })
        .collect()
}

#[test]
fn well_formed_for_every_size_from_0_to_100() {
    for n in 0..=100 {
        let vh = VolumeHierarchy::build(&random_boxes(n, n as u64));
        vh.assert_well_formed();
    }
}

#[test]
fn large_random_sets_are_shallow_and_deterministic() {
    let boxes = random_boxes(20_000, 1);
    let a = VolumeHierarchy::build(&boxes);
    a.assert_well_formed();
    assert!(a.depth() < 60, "depth {}", a.depth());
    assert_eq!(a, VolumeHierarchy::build(&boxes));
}

#[test]
fn degenerate_inputs_still_give_one_root_and_no_empty_clusters() {
    // Identical boxes, points, collinear points, and empty boxes.
    let same = vec![Aabb::from_points([Vec3::ZERO, Vec3::ONE]); 50];
    let points: Vec<Aabb> = (0..50).map(|_| Aabb::from_points([Vec3::splat(2.0)])).collect();
    let line: Vec<Aabb> = (0..5000).map(|i| Aabb::from_points([Vec3::X * i as f32])).collect();
    let empty = vec![Aabb::EMPTY; 10];
    for set in [same, points, line, empty] {
        let vh = VolumeHierarchy::build(&set);
        vh.assert_well_formed();
        assert_eq!(vh.root, Some(VolumeRef::Cluster(0)));
    }
}

#[test]
fn separated_groups_split_at_the_gap() {
    // Two tight groups far apart: the root must separate them.
    let mut boxes = Vec::new();
    for i in 0..10 {
        boxes.push(Aabb::from_points([
            Vec3::new(i as f32 * 0.1, 0.0, 0.0),
            Vec3::new(i as f32 * 0.1 + 0.05, 0.1, 0.1),
        ]));
        boxes.push(Aabb::from_points([
            Vec3::new(100.0 + i as f32 * 0.1, 0.0, 0.0),
            Vec3::new(100.05 + i as f32 * 0.1, 0.1, 0.1),
        ]));
    }
    let vh = VolumeHierarchy::build(&boxes);
    vh.assert_well_formed();
    let root = vh.nodes[0];
    for c in root.children {
        let b = vh.aabb(c);
        assert!(b.max.x < 50.0 || b.min.x > 50.0, "root child spans the gap: {b:?}");
    }
}
