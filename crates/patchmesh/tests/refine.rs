//! Patch refinement: exact tiling, watertight t-vertex-free output, shapes,
//! snapping and the extremes (aspect 1e6, nearly collinear points, snap
//! tolerances 0 and beyond 0.5).

use glam::{DVec2, DVec3, Vec3};
use patchmesh::{PatchError, PatchMesh, SplitRule};
use proptest::prelude::*;

/// A strip of `n` long, thin triangles: two rows of points `len` apart in x,
/// `width` apart in y, joined in a zigzag (aspect ratio about len / width).
fn sliver_strip(n: usize, len: f32, width: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    let mut t = Vec::new();
    for i in 0..=n {
        p.push(Vec3::new(0.0, i as f32 * width, 0.0));
        p.push(Vec3::new(len, i as f32 * width + width * 0.5, 0.0));
    }
    for i in 0..n as u32 {
        let (a, b, c, d) = (2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3);
        t.push([a, b, c]);
        t.push([c, b, d]);
    }
    (p, t)
}

/// A jittered grid of `n × n` quads split into triangles.
fn grid(n: u32, seed: u64) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut s = seed | 1;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f32 / (1u64 << 53) as f32
    };
    let mut p = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let inner = i > 0 && j > 0 && i < n && j < n;
            let (dx, dy) = if inner { (rnd() - 0.5, rnd() - 0.5) } else { (0.0, 0.0) };
            p.push(Vec3::new(i as f32 + 0.4 * dx, j as f32 + 0.4 * dy, 0.0));
        }
    }
    let mut t = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let a = j * (n + 1) + i;
            let (b, c, d) = (a + 1, a + n + 1, a + n + 2);
            t.push([a, b, d]);
            t.push([a, d, c]);
        }
    }
    (p, t)
}

fn check(mesh: &PatchMesh) {
    mesh.check().unwrap();
    let out = mesh.triangulate();
    out.check_watertight(mesh).unwrap();
    assert_eq!(out.fallbacks, 0, "spade triangulated every leaf");
}

/// Splits the largest leaf `steps` times.
fn refine_largest(mesh: &mut PatchMesh, rule: SplitRule, steps: usize) {
    for _ in 0..steps {
        let p = (0..mesh.patches().len() as u32)
            .filter(|&p| mesh.patches()[p as usize].is_leaf())
            .max_by(|&a, &b| {
                mesh.patches()[a as usize]
                    .area
                    .total_cmp(&mesh.patches()[b as usize].area)
            })
            .unwrap();
        mesh.split(p, rule).unwrap();
    }
}

/// Long side over short side of a leaf's minimum-area rectangle.
fn aspect(mesh: &PatchMesh, p: u32) -> f64 {
    let c = mesh.corner_positions(p);
    let n = mesh.normal(mesh.patches()[p as usize].triangle);
    let e1 = (c[1] - c[0]).normalize();
    let e2 = n.cross(e1);
    let q: Vec<DVec2> = c
        .iter()
        .map(|x| DVec2::new((*x - c[0]).dot(e1), (*x - c[0]).dot(e2)))
        .collect();
    let d = facecluster::min_area_rect_direction(&q);
    let span = |u: DVec2| {
        let (lo, hi) = q.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.dot(u)), hi.max(p.dot(u)))
        });
        hi - lo
    };
    let (a, b) = (span(d), span(d.perp()));
    a.max(b) / a.min(b)
}

#[test]
fn leaves_tile_and_output_is_watertight_for_every_rule() {
    for rule in [
        SplitRule::Bsp { snap: 0.0 },
        SplitRule::Bsp { snap: 0.2 },
        SplitRule::Bsp { snap: 0.5 },
        SplitRule::Regular,
    ] {
        let (p, t) = grid(6, 7);
        let mut mesh = PatchMesh::new(&p, &t).unwrap();
        refine_largest(&mut mesh, rule, 400);
        check(&mesh);
        assert_eq!(mesh.leaf_count(), t.len() + 400);
    }
}

#[test]
fn bsp_makes_well_shaped_patches_from_slivers_where_regular_keeps_them_thin() {
    // Aspect 1000: 1000 × 1 triangles.
    let (p, t) = sliver_strip(4, 1000.0, 1.0);
    let mut bsp = PatchMesh::new(&p, &t).unwrap();
    let mut reg = PatchMesh::new(&p, &t).unwrap();
    refine_largest(&mut bsp, SplitRule::default(), 2000);
    refine_largest(&mut reg, SplitRule::Regular, 2000);
    check(&bsp);
    check(&reg);
    // Area-weighted mean aspect (the leaf at a sliver's tip keeps its tiny
    // angle whatever the cuts, but it holds almost no area).
    let mean = |m: &PatchMesh| {
        let (mut sum, mut area) = (0.0, 0.0);
        for q in 0..m.patches().len() as u32 {
            let pa = &m.patches()[q as usize];
            if pa.is_leaf() {
                sum += aspect(m, q) * pa.area;
                area += pa.area;
            }
        }
        sum / area
    };
    let (mb, mr) = (mean(&bsp), mean(&reg));
    eprintln!("mean aspect: BSP {mb}, regular {mr}");
    assert!(
        mb * 20.0 < mr,
        "BSP leaves are compact: mean aspect {mb} against {mr} for regular refinement"
    );
    assert!(mr > 100.0, "regular leaves keep the sliver's shape: mean aspect {mr}");
}

#[test]
fn snapping_cuts_t_vertices() {
    let (p, t) = sliver_strip(8, 200.0, 1.0);
    let count = |snap: f64| {
        let mut m = PatchMesh::new(&p, &t).unwrap();
        refine_largest(&mut m, SplitRule::Bsp { snap }, 1500);
        check(&m);
        (m.t_vertex_count(), m.triangulate().triangles.len())
    };
    let (none, none_tris) = count(0.0);
    let (snapped, snapped_tris) = count(0.2);
    assert!(
        snapped * 2 < none,
        "t-vertices: {snapped} with snapping, {none} without"
    );
    assert!(
        snapped_tris < none_tris,
        "triangles: {snapped_tris} with snapping, {none_tris} without"
    );
}

#[test]
fn aspect_one_million() {
    let p = [
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0e3, 0.0, 0.0),
        Vec3::new(5.0e2, 1.0e-3, 0.0),
        Vec3::new(1.0e3, 1.0e-3, 0.0),
    ];
    let t = [[0, 1, 2], [2, 1, 3]];
    for rule in [SplitRule::default(), SplitRule::Bsp { snap: 0.0 }, SplitRule::Regular] {
        let mut m = PatchMesh::new(&p, &t).unwrap();
        refine_largest(&mut m, rule, 300);
        check(&m);
    }
}

#[test]
fn nearly_collinear_points() {
    // A triangle whose apex is 1e-7 of its length off the base (f32 input),
    // beside a regular one: the cuts of each leave t-vertices on the
    // other's side that are collinear only up to rounding.
    let p = [
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.3, 1.0e-7, 0.0),
        Vec3::new(0.5, -0.5, 0.0),
    ];
    let t = [[0, 1, 2], [0, 3, 1]];
    for rule in [SplitRule::default(), SplitRule::Bsp { snap: 0.0 }, SplitRule::Regular] {
        let mut m = PatchMesh::new(&p, &t).unwrap();
        refine_largest(&mut m, rule, 200);
        // And the thin one many times on its own.
        for _ in 0..60 {
            let leaf = (0..m.patches().len() as u32)
                .filter(|&q| m.patches()[q as usize].is_leaf() && m.patches()[q as usize].triangle == 0)
                .max_by(|&a, &b| m.patches()[a as usize].area.total_cmp(&m.patches()[b as usize].area))
                .unwrap();
            let _ = m.split(leaf, rule);
        }
        check(&m);
    }
}

#[test]
fn extreme_snap_tolerances() {
    let (p, t) = grid(4, 3);
    for snap in [0.0, 1e-12, 0.49, 0.5, 2.0, -1.0, f64::NAN] {
        let mut m = PatchMesh::new(&p, &t).unwrap();
        refine_largest(&mut m, SplitRule::Bsp { snap }, 300);
        check(&m);
    }
}

#[test]
fn tiny_and_huge_scales() {
    for s in [1e-6f32, 1e6] {
        let (p, t) = grid(3, 5);
        let p: Vec<Vec3> = p.iter().map(|x| *x * s).collect();
        let mut m = PatchMesh::new(&p, &t).unwrap();
        refine_largest(&mut m, SplitRule::default(), 200);
        check(&m);
    }
}

#[test]
fn locate_finds_the_leaf_holding_a_point() {
    let (p, t) = grid(3, 9);
    let mut m = PatchMesh::new(&p, &t).unwrap();
    refine_largest(&mut m, SplitRule::default(), 200);
    for tri in 0..t.len() as u32 {
        for leaf in m.leaves(tri) {
            let c = m.centroid(leaf);
            assert_eq!(m.locate(tri, c), leaf);
            // Samples of a leaf lie in it.
            let x = m.sample(leaf, 0.37, 0.81);
            assert_eq!(m.locate(tri, x), leaf);
        }
    }
}

#[test]
fn bad_input_is_refused() {
    let p = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(f32::NAN, 0.0, 0.0)];
    assert_eq!(
        PatchMesh::new(&p, &[[0, 1, 9]]).unwrap_err(),
        PatchError::VertexOutOfRange {
            triangle: 0,
            vertex: 9,
            count: 4
        }
    );
    assert_eq!(PatchMesh::new(&p, &[[0, 1, 3]]).unwrap_err(), PatchError::NonFinite(0));
    assert_eq!(PatchMesh::new(&p, &[[0, 1, 1]]).unwrap_err(), PatchError::Degenerate(0));
    let collinear = [Vec3::ZERO, Vec3::X, Vec3::X * 2.0];
    assert_eq!(
        PatchMesh::new(&collinear, &[[0, 1, 2]]).unwrap_err(),
        PatchError::Degenerate(0)
    );
    let mut m = PatchMesh::new(&p, &[[0, 1, 2]]).unwrap();
    assert_eq!(
        m.split(5, SplitRule::default()).unwrap_err(),
        PatchError::NoSuchPatch(5)
    );
}

#[test]
fn refinement_is_deterministic() {
    let (p, t) = grid(5, 11);
    let run = || {
        let mut m = PatchMesh::new(&p, &t).unwrap();
        refine_largest(&mut m, SplitRule::default(), 300);
        let out = m.triangulate();
        let pos: Vec<DVec3> = (0..m.vertex_count() as u32).map(|v| m.position(v)).collect();
        (out, pos)
    };
    assert_eq!(run(), run());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
    /// Random leaves split in random order with random rules keep the tiling
    /// exact and the output conforming.
    #[test]
    fn random_refinement_stays_exact(seed in 1u64..u64::MAX, picks in prop::collection::vec((0u32..10_000, 0usize..4), 50..250)) {
        let (p, t) = grid(3, seed);
        let mut m = PatchMesh::new(&p, &t).unwrap();
        for (pick, r) in picks {
            let leaves: Vec<u32> = (0..m.patches().len() as u32).filter(|&q| m.patches()[q as usize].is_leaf()).collect();
            let leaf = leaves[pick as usize % leaves.len()];
            let rule = [SplitRule::Bsp { snap: 0.0 }, SplitRule::Bsp { snap: 0.2 }, SplitRule::Bsp { snap: 0.5 }, SplitRule::Regular][r];
            let _ = m.split(leaf, rule);
        }
        prop_assert!(m.check().is_ok(), "{:?}", m.check());
        let out = m.triangulate();
        prop_assert!(out.check_watertight(&m).is_ok(), "{:?}", out.check_watertight(&m));
    }
}
