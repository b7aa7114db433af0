//! `Reference::hidden`: the points no viewer can see.

use glam::{DVec3, Vec3};
use reference::{Point, Reference};

/// A scene of quads, each `(corner, u, v)` with its front along v × u.
fn scene(quads: &[(Vec3, Vec3, Vec3)]) -> scene::Scene {
    let mut s = scene::Scene::default();
    let (mut positions, mut triangles) = (Vec::new(), Vec::new());
    for &(o, u, v) in quads {
        let k = positions.len() as u32;
        positions.extend([o, o + u, o + u + v, o + v]);
        triangles.extend([[k, k + 2, k + 1], [k, k + 3, k + 2]]);
    }
    let n = triangles.len();
    s.meshes.push(scene::Mesh {
        name: "quads".into(),
        positions,
        normals: None,
        uvs: None,
        colors: None,
        triangles,
        material_ids: vec![0; n],
    });
    s.materials.push(scene::Material::default_grey("grey"));
    s.instances.push(scene::Instance {
        name: "quads".into(),
        mesh: 0,
        world_from_object: glam::Mat4::IDENTITY,
        overrides: Default::default(),
    });
    s
}

/// A closed cube of outward quads at `lo` with side `a`.
fn cube(lo: Vec3, a: f32) -> Vec<(Vec3, Vec3, Vec3)> {
    let (x, y, z) = (Vec3::X * a, Vec3::Y * a, Vec3::Z * a);
    vec![
        (lo, z, x),     // bottom, front −y (x × z = −y)
        (lo + y, x, z), // top, +y
        (lo, y, z),     // x = lo, front −x (z × y)
        (lo + x, z, y), // +x
        (lo, x, y),     // z = lo, front −z (y × x)
        (lo + z, y, x), // +z
    ]
}

fn hidden(r: &Reference, p: DVec3) -> bool {
    let t = r
        .locate(&Point {
            position: p,
            normal: DVec3::Y,
        })
        .expect("a surface under the point");
    r.hidden(t, p, 64, 2e-3 * r.scale())
}

#[test]
fn covered_and_enclosed_points_are_hidden_and_open_ones_are_not() {
    // Fronts along v × u: Z × X = +Y, up.
    let mut quads = vec![
        // A 10 × 10 floor, front up.
        (Vec3::new(-5.0, 0.0, -5.0), Vec3::X * 10.0, Vec3::Z * 10.0),
        // A tile lying 0.01 above it (0.07% of the scene), front up: the
        // floor under it is covered.
        (Vec3::new(-4.0, 0.01, -4.0), Vec3::X, Vec3::Z),
        // A small quad, front up, inside a closed cube.
        (Vec3::new(2.25, 0.5, 2.25), Vec3::X * 0.5, Vec3::Z * 0.5),
    ];
    quads.extend(cube(Vec3::new(2.0, 0.25, 2.0), 1.0));
    let s = scene(&quads);
    let r = Reference::new(&s);
    assert!(!hidden(&r, DVec3::new(0.0, 0.0, 0.0)), "open floor");
    assert!(hidden(&r, DVec3::new(-3.5, 0.0, -3.5)), "floor under the tile");
    assert!(!hidden(&r, DVec3::new(-3.5, 0.01, -3.5)), "the tile itself");
    assert!(!hidden(&r, DVec3::new(-2.5, 0.0, -3.5)), "floor beside the tile");
    assert!(hidden(&r, DVec3::new(2.5, 0.5, 2.5)), "inside the closed cube");
    assert!(!hidden(&r, DVec3::new(1.5, 0.0, 2.5)), "floor beside the cube");
}
