//! Hierarchy invariants on generated meshes, robustness at the extremes,
//! and the planarity behaviour the collapse cost must produce.

use facecluster::{ClusterParams, FaceClusters, NodeRef};
use glam::Vec3;
use proptest::prelude::*;

fn grid(nx: usize, ny: usize, f: impl Fn(f32, f32) -> Vec3) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            p.push(f(i as f32 / nx as f32, j as f32 / ny as f32));
        }
    }
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    let mut t = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    (p, t)
}

fn build_checked(p: &[Vec3], t: &[[u32; 3]], m: Option<&[u32]>) -> FaceClusters {
    let fc = FaceClusters::build(p, t, m, &ClusterParams::default()).unwrap();
    fc.assert_well_formed(p, t, m);
    fc
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn well_formed_on_random_subsets_of_bumpy_grids(
        nx in 1usize..10, ny in 1usize..10, keep in proptest::collection::vec(any::<bool>(), 200),
        bump in 0.0f32..2.0, mats in 1u32..4,
    ) {
        let (p, t) = grid(nx, ny, |u, v| Vec3::new(u, v, bump * (u * 7.0).sin() * (v * 5.0).cos()));
        let t: Vec<[u32; 3]> = t.into_iter().enumerate().filter(|(i, _)| keep[i % keep.len()]).map(|(_, x)| x).collect();
        prop_assume!(!t.is_empty());
        let m: Vec<u32> = (0..t.len() as u32).map(|i| (i / 3) % mats).collect();
        let fc = build_checked(&p, &t, Some(&m));
        // One fewer internal node than faces per surface.
        prop_assert_eq!(fc.nodes.len() + fc.surfaces.len(), t.len());
    }
}

#[test]
fn every_size_from_1_to_100_is_well_formed() {
    for n in 1..=100usize {
        let (p, t) = grid(n, 1, |u, v| Vec3::new(u * n as f32, v, (u * 9.0).sin()));
        let t = &t[..n];
        build_checked(&p, t, None);
    }
}

#[test]
fn cube_faces_merge_before_any_crease() {
    // 6 sides × 2 triangles, one material: the 6 coplanar pairs must be the
    // first 6 merges, and the roots' children never split a side.
    let c = [
        Vec3::new(0., 0., 0.),
        Vec3::new(1., 0., 0.),
        Vec3::new(1., 1., 0.),
        Vec3::new(0., 1., 0.),
        Vec3::new(0., 0., 1.),
        Vec3::new(1., 0., 1.),
        Vec3::new(1., 1., 1.),
        Vec3::new(0., 1., 1.),
    ];
    let quads = [
        [0, 3, 2, 1],
        [4, 5, 6, 7],
        [0, 1, 5, 4],
        [2, 3, 7, 6],
        [1, 2, 6, 5],
        [0, 4, 7, 3],
    ];
    let t: Vec<[u32; 3]> = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    let fc = build_checked(&c, &t, None);
    assert_eq!(fc.surfaces.len(), 1);
    for (i, node) in fc.nodes.iter().take(6).enumerate() {
        let [a, b] = node.children();
        match (a, b) {
            (NodeRef::Face(x), NodeRef::Face(y)) => {
                assert_eq!(x / 2, y / 2, "merge {i} joined faces {x} and {y} across a crease")
            }
            other => panic!("merge {i} was {other:?}, expected two faces of one side"),
        }
        assert!(node.fit_error < 1e-12);
        assert!((node.sum_normal.length() - node.area).abs() < 1e-6);
    }
    // A closed cube's root: normals cancel.
    let root = match fc.surfaces[0].root {
        NodeRef::Cluster(i) => &fc.nodes[i as usize],
        _ => unreachable!(),
    };
    assert!(root.sum_normal.length() < 1e-5);
    assert!((root.area - 6.0).abs() < 1e-5);
}

#[test]
fn flat_clusters_get_tight_boxes_from_the_min_area_rectangle() {
    // A rotated 4 × 1 strip in the plane z = 2: the box must be about 4 × 1 × 0.
    let a = 0.6f32;
    let (p, t) = grid(16, 4, |u, v| {
        let (x, y) = (u * 4.0, v);
        Vec3::new(x * a.cos() - y * a.sin(), x * a.sin() + y * a.cos(), 2.0)
    });
    let fc = build_checked(&p, &t, None);
    let NodeRef::Cluster(root) = fc.surfaces[0].root else {
        panic!()
    };
    let mut h = fc.nodes[root as usize].obb.half_extents.to_array();
    h.sort_by(f32::total_cmp);
    assert!(
        h[0] < 1e-5 && (h[1] - 0.5).abs() < 1e-4 && (h[2] - 2.0).abs() < 1e-4,
        "{h:?}"
    );
}

#[test]
fn hierarchy_is_balanced_on_a_fine_grid() {
    let (p, t) = grid(64, 64, |u, v| Vec3::new(u, v, 0.0));
    let fc = build_checked(&p, &t, None);
    let depth = fc.max_depth();
    let log2n = (t.len() as f64).log2();
    assert!((depth as f64) < 3.0 * log2n, "depth {depth} for {} faces", t.len());
}

#[test]
fn non_manifold_edges_and_inconsistent_winding_are_handled() {
    // Three triangles on one edge (a fin), plus one triangle wound backwards.
    let p = vec![
        Vec3::new(0., 0., 0.),
        Vec3::new(1., 0., 0.),
        Vec3::new(0.5, 1., 0.),
        Vec3::new(0.5, -1., 0.),
        Vec3::new(0.5, 0., 1.),
        Vec3::new(1.5, 1., 0.),
    ];
    let t = vec![[0, 1, 2], [1, 0, 3], [0, 1, 4], [2, 1, 5], [1, 5, 2]];
    let fc = build_checked(&p, &t, None);
    assert_eq!(fc.surfaces.len(), 1);
}

#[test]
fn slivers_and_extreme_scales_stay_well_formed() {
    for scale in [1e-8f32, 1e-4, 1.0, 1e4, 1e8] {
        for aspect in [1.0f32, 1e3, 1e6] {
            let (p, t) = grid(20, 3, |u, v| {
                Vec3::new(u * scale * aspect, v * scale, (u * 3.0).sin() * scale)
            });
            let fc = build_checked(&p, &t, None);
            assert!(fc
                .nodes
                .iter()
                .all(|n| n.area.is_finite() && n.obb.half_extents.is_finite()));
        }
    }
    // Far from the origin: coordinates near 1e6 with unit-sized triangles.
    let (p, t) = grid(10, 10, |u, v| Vec3::new(1e6 + u * 10.0, -1e6 + v * 10.0, 5e5));
    build_checked(&p, &t, None);
}

#[test]
fn bad_input_is_a_typed_error() {
    let p = [Vec3::ZERO, Vec3::X, Vec3::new(f32::NAN, 0.0, 0.0)];
    assert!(matches!(
        FaceClusters::build(&p, &[[0, 1, 2]], None, &ClusterParams::default()),
        Err(facecluster::ClusterError::NonFinitePosition { vertex: 2 })
    ));
    let p = [Vec3::ZERO, Vec3::X, Vec3::Y];
    assert!(matches!(
        FaceClusters::build(&p, &[[0, 1, 7]], None, &ClusterParams::default()),
        Err(facecluster::ClusterError::IndexOutOfRange { index: 7, .. })
    ));
    assert!(matches!(
        FaceClusters::build(&p, &[[0, 1, 2]], Some(&[]), &ClusterParams::default()),
        Err(facecluster::ClusterError::MaterialCountMismatch { .. })
    ));
    // Zero-area faces are tolerated by the crate (the scene loader drops them).
    let fc = FaceClusters::build(
        &[Vec3::ZERO, Vec3::X, Vec3::X * 2.0, Vec3::Y],
        &[[0, 1, 2], [0, 1, 3]],
        None,
        &ClusterParams::default(),
    )
    .unwrap();
    fc.assert_well_formed(
        &[Vec3::ZERO, Vec3::X, Vec3::X * 2.0, Vec3::Y],
        &[[0, 1, 2], [0, 1, 3]],
        None,
    );
}

#[test]
fn output_is_identical_across_thread_counts() {
    let (p, mut t) = grid(40, 40, |u, v| Vec3::new(u, v, (u * 10.0).sin() * 0.1));
    // Several components so rayon actually splits work.
    let (p2, t2) = grid(30, 30, |u, v| Vec3::new(u + 3.0, v, (v * 8.0).cos() * 0.1));
    let off = p.len() as u32;
    let mut p = p;
    p.extend(p2);
    t.extend(t2.iter().map(|x| x.map(|i| i + off)));
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let a = one.install(|| FaceClusters::build(&p, &t, None, &ClusterParams::default()).unwrap());
    let four = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap();
    let b = four.install(|| FaceClusters::build(&p, &t, None, &ClusterParams::default()).unwrap());
    assert_eq!(a, b);
}

#[test]
fn sliver_fans_stay_shallow() {
    // A disc capped the way CAD tools do it: a fan of slivers from one rim
    // vertex. Shape alone cannot rank these merges, so without the balance
    // term the tree degenerates towards a chain. Measured depths for these
    // 510 faces: 75 with balance 0, 38 with 0.1, 29 with the default 0.3,
    // 24 with 1 and 21 with 3.
    let seg = 512u32;
    let p: Vec<Vec3> = (0..seg)
        .map(|i| {
            let a = std::f32::consts::TAU * i as f32 / seg as f32;
            Vec3::new(a.cos(), a.sin(), 0.0)
        })
        .collect();
    let t: Vec<[u32; 3]> = (1..seg - 1).map(|k| [0, k, k + 1]).collect();
    let fc = build_checked(&p, &t, None);
    let depth = fc.max_depth();
    let log2n = (t.len() as f64).log2();
    println!("fan of {} slivers: depth {depth}", t.len());
    assert!((depth as f64) <= 3.5 * log2n, "depth {depth} for {} faces", t.len());
}
