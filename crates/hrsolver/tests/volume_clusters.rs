//! Volume clusters as link end points: the same answer as linking every
//! pair of surfaces, from far fewer links.

use facecluster::{ClusterParams, FaceClusters};
use glam::{DMat4, DVec3, Vec3};
use hrsolver::hierarchical::{MeshInput, Solver, SolverError, SolverSettings, SurfaceInput, VolumeChild, VolumeTree};
use hrsolver::transfer::NoOcclusion;

mod common;

/// A k×k grid quad in the plane z = 0 facing `up` (+z or −z), side `size`.
fn quad(size: f32, k: usize, up: bool) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    let mut t = Vec::new();
    for j in 0..=k {
        for i in 0..=k {
            p.push(Vec3::new(i as f32 / k as f32 - 0.5, j as f32 / k as f32 - 0.5, 0.0) * size);
        }
    }
    let id = |i: usize, j: usize| (j * (k + 1) + i) as u32;
    for j in 0..k {
        for i in 0..k {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if up {
                t.extend([[a, b, c], [a, c, d]]);
            } else {
                t.extend([[a, c, b], [a, d, c]]);
            }
        }
    }
    (p, t)
}

struct Scene {
    meshes: Vec<(Vec<Vec3>, Vec<[u32; 3]>, FaceClusters)>,
    surfaces: Vec<SurfaceInput>,
}

/// A floor, an emitting ceiling and an 8 × 8 grid of small boxes between
/// them: 2 + 64 × 6 = 386 surfaces.
fn scene() -> Scene {
    let build = |(p, t): (Vec<Vec3>, Vec<[u32; 3]>), m: Option<Vec<u32>>| {
        let fc = FaceClusters::build(&p, &t, m.as_deref(), &ClusterParams::default()).unwrap();
        (p, t, fc)
    };
    let (bp, bt, bm) = common::box_mesh(Vec3::splat(0.2), 1);
    let meshes = vec![
        build(quad(4.0, 4, true), None),
        build(quad(4.0, 2, false), None),
        build((bp, bt), Some(bm)),
    ];
    let mut surfaces = vec![
        SurfaceInput {
            mesh: 0,
            surface: 0,
            world_from_object: DMat4::IDENTITY,
            reflectance: DVec3::splat(0.6),
            emission: DVec3::ZERO,
        },
        SurfaceInput {
            mesh: 1,
            surface: 0,
            world_from_object: DMat4::from_translation(DVec3::new(0.0, 0.0, 2.0)),
            reflectance: DVec3::splat(0.5),
            emission: DVec3::ONE,
        },
    ];
    // The unit box's walls face inwards: mirror it so they face out.
    let outward = DMat4::from_scale(DVec3::new(-1.0, 1.0, 1.0));
    for j in 0..8 {
        for i in 0..8 {
            let at = DVec3::new(
                i as f64 * 0.45 - 1.6,
                j as f64 * 0.45 - 1.6,
                0.5 + 0.1 * ((i + j) % 3) as f64,
            );
            for s in 0..meshes[2].2.surfaces.len() {
                surfaces.push(SurfaceInput {
                    mesh: 2,
                    surface: s as u32,
                    world_from_object: DMat4::from_translation(at) * outward,
                    reflectance: DVec3::new(0.7, 0.4, 0.2),
                    emission: DVec3::ZERO,
                });
            }
        }
    }
    Scene { meshes, surfaces }
}

fn inputs(s: &Scene) -> Vec<MeshInput<'_>> {
    s.meshes
        .iter()
        .map(|(p, t, fc)| MeshInput {
            positions: p,
            triangles: t,
            clusters: fc,
        })
        .collect()
}

/// (initial links, final links, area-weighted face radiosity per surface)
fn solve(s: &Scene, volume_clusters: bool) -> (usize, usize, Vec<Vec<f64>>) {
    let settings = SolverSettings {
        volume_clusters,
        epsilon: 1e-4,
        ..Default::default()
    };
    let mut solver = Solver::new(inputs(s), s.surfaces.clone(), Vec::new(), 3.0, settings, &NoOcclusion);
    let initial = solver.link_count();
    solver.solve(&NoOcclusion, |_| true);
    let b = (0..s.surfaces.len())
        .map(|i| {
            solver
                .face_radiosity(i)
                .iter()
                .map(|f| f.2.element_sum() / 3.0)
                .collect()
        })
        .collect();
    (initial, solver.link_count(), b)
}

#[test]
fn volume_clusters_agree_with_all_pairs_from_far_fewer_links() {
    let s = scene();
    assert_eq!(s.surfaces.len(), 2 + 64 * 6);
    let (init_v, links_v, bv) = solve(&s, true);
    let (init_p, links_p, bp) = solve(&s, false);
    // One self-link against one link per facing pair of surfaces.
    assert_eq!(init_v, 1);
    assert!(init_p > 50_000, "{init_p}");
    // Here every box sees every other (no occlusion), so most links carry
    // light and the saving is modest (Sponza: 4× fewer).
    assert!(links_v < links_p, "volume {links_v} links, all pairs {links_p}");
    // The boxes' radiosity (mostly light bounced off the floor and the
    // ceiling) agrees face by face.
    let (mut sq, mut sum, mut n) = (0.0, 0.0, 0.0);
    for (a, b) in bv.iter().flatten().zip(bp.iter().flatten()) {
        assert!(a.is_finite());
        sq += (a - b) * (a - b);
        sum += b;
        n += 1.0;
    }
    let rel = (sq / n).sqrt() / (sum / n);
    assert!(rel < 0.02, "relative RMS {rel}");
}

#[test]
fn a_given_volume_tree_must_hold_every_surface_once() {
    let s = scene();
    let n = s.surfaces.len() as u32;
    // A caterpillar tree: ((((0, 1), 2), 3) ...).
    let mut nodes = vec![[VolumeChild::Surface(0), VolumeChild::Surface(1)]];
    for i in 2..n {
        nodes.push([VolumeChild::Volume(nodes.len() as u32 - 1), VolumeChild::Surface(i)]);
    }
    let good = VolumeTree {
        root: Some(VolumeChild::Volume(nodes.len() as u32 - 1)),
        nodes: nodes.clone(),
    };
    let settings = SolverSettings::default();
    let mut solver = Solver::with_volumes(
        inputs(&s),
        s.surfaces.clone(),
        good,
        Vec::new(),
        3.0,
        settings,
        &NoOcclusion,
    )
    .unwrap();
    solver.solve(&NoOcclusion, |_| true);
    assert!(solver.surface_radiosity(0).x > 0.0);

    let mut twice = nodes.clone();
    twice[0][1] = VolumeChild::Surface(0);
    let missing_root = VolumeTree {
        nodes: nodes.clone(),
        root: None,
    };
    let out_of_range = {
        let mut v = nodes.clone();
        v[3][1] = VolumeChild::Surface(n + 5);
        v
    };
    for (tree, what) in [
        (
            VolumeTree {
                nodes: twice,
                root: Some(VolumeChild::Volume(nodes.len() as u32 - 1)),
            },
            "twice",
        ),
        (missing_root, "no root"),
        (
            VolumeTree {
                nodes: out_of_range,
                root: Some(VolumeChild::Volume(nodes.len() as u32 - 1)),
            },
            "out of range",
        ),
    ] {
        let r = Solver::with_volumes(
            inputs(&s),
            s.surfaces.clone(),
            tree,
            Vec::new(),
            3.0,
            settings,
            &NoOcclusion,
        );
        assert!(matches!(r, Err(SolverError::InvalidVolumeTree(_))), "{what}");
    }
}
