//! Ray-casting BVH quality on closed axis-aligned rooms, where obvhs's
//! Morton encoding used to collapse (see STACK-NOTES): triangle tests per
//! ray must stay near what a good tree needs.

mod common;

use glam::Vec3;
use volbvh::Ray;

fn tests_per_ray(rel_or_fixture: &std::path::Path) -> (f64, usize) {
    let s = scene::load(rel_or_fixture).unwrap();
    // The ray BVH exactly as the bake builds it.
    let (rs, _) = bake::pipeline::rays(&s, &bake::progress::Silent);
    let (lo, hi) = s.world_bounds().unwrap();
    let mut state = 9u64;
    let mut r = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let n = 50_000;
    let mut tests = 0u64;
    for _ in 0..n {
        let o = lo + (hi - lo) * Vec3::new(0.05 + 0.9 * r(), 0.05 + 0.9 * r(), 0.05 + 0.9 * r());
        let d = Vec3::new(r() - 0.5, r() - 0.5, r() - 0.5);
        tests += rs.intersect_counted(&Ray::new(o, d)).1.triangle_tests;
    }
    (tests as f64 / n as f64, rs.triangle_count())
}

#[test]
fn cornell_boxes_need_few_triangle_tests_per_ray() {
    let cases = [
        // Measured: 3.0, 2.8 and (Water) about 3; a collapsed tree needs several times more.
        (common::root().join("fixtures/cornell-box/scene.toml"), 5.0),
        (
            common::scenes_dir().join("cornell-box-mcguire/CornellBox-Sphere.obj"),
            5.0,
        ),
        (
            common::scenes_dir().join("cornell-box-mcguire/CornellBox-Water.obj"),
            6.0,
        ),
    ];
    for (path, limit) in cases {
        let (per_ray, tris) = tests_per_ray(&path);
        println!(
            "{}: {tris} triangles, {per_ray:.1} triangle tests per ray",
            path.display()
        );
        assert!(
            per_ray < limit,
            "{}: {per_ray:.1} tests per ray over {tris} triangles (limit {limit})",
            path.display()
        );
    }
}
