//! Point lights: as a tree of clusters, the same light as one link per
//! light at a fraction of the links where the lights are dim, and no light
//! lost where a cluster's centre hides what some of its lights see; and
//! many lights just above a surface deliver all their light (each link's
//! unoccluded power exact by its solid angle).

use facecluster::{ClusterParams, FaceClusters};
use glam::{DMat4, DVec3};
use hrsolver::hierarchical::{LightInput, MeshInput, Solver, SolverSettings, SurfaceInput, VolumeChild, VolumeTree};
use hrsolver::transfer::NoOcclusion;

mod common;

use common::floor;

const RHO: f64 = 0.5;

/// Per face: (centroid, radiosity) of the solved floor, and the link count.
fn solve(lights: &[LightInput], clusters: bool, tree: Option<VolumeTree>, epsilon: f64) -> (Vec<(DVec3, f64)>, usize) {
    let (p, t) = floor(16);
    let fc = FaceClusters::build(&p, &t, None, &ClusterParams::default()).unwrap();
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let surfs = vec![SurfaceInput {
        mesh: 0,
        surface: 0,
        world_from_object: DMat4::IDENTITY,
        reflectance: DVec3::splat(RHO),
        emission: DVec3::ZERO,
    }];
    let settings = SolverSettings {
        samples: 16,
        epsilon,
        light_clusters: clusters,
        ..Default::default()
    };
    let mut solver = Solver::with_trees(
        vec![mesh],
        surfs,
        None,
        lights.to_vec(),
        tree,
        10.0,
        settings,
        &NoOcclusion,
    )
    .unwrap();
    solver.solve(&NoOcclusion, |_| true);
    let faces = solver
        .face_radiosity(0)
        .into_iter()
        .map(|(f, _, b)| {
            let c = t[f as usize].map(|v| p[v as usize].as_dvec3());
            ((c[0] + c[1] + c[2]) / 3.0, b.x)
        })
        .collect();
    (faces, solver.link_count())
}

/// ρ Σ I cos θ / d² at `y` on the upward floor.
fn exact(lights: &[LightInput], y: DVec3) -> f64 {
    RHO * lights
        .iter()
        .map(|l| match *l {
            LightInput::Point { position, intensity } => {
                let d = position - y;
                (d.z / d.length()).max(0.0) * intensity.x / d.length_squared()
            }
            _ => 0.0,
        })
        .sum::<f64>()
}

/// Mean |solved − exact| over the mean exact radiosity.
fn error(lights: &[LightInput], faces: &[(DVec3, f64)]) -> f64 {
    let (mut diff, mut sum) = (0.0, 0.0);
    for &(c, b) in faces {
        let e = exact(lights, c);
        diff += (b - e).abs();
        sum += e;
    }
    diff / sum
}

fn point(x: f64, y: f64, z: f64, i: f64) -> LightInput {
    LightInput::Point {
        position: DVec3::new(x, y, z),
        intensity: DVec3::splat(i),
    }
}

#[test]
fn dim_far_lights_share_links_and_give_the_same_light() {
    // 256 dim lights in a 2 × 2 patch 6 above the floor, each too dim to
    // refine anything, and four bright close ones.
    let mut lights: Vec<LightInput> = (0..256)
        .map(|k| point(-0.5 + (k % 16) as f64 / 8.0, -0.5 + (k / 16) as f64 / 8.0, 6.0, 0.1))
        .collect();
    lights.extend([(0.2, 0.2), (0.8, 0.3), (0.4, 0.8), (0.7, 0.7)].map(|(x, y)| point(x, y, 0.6, 2.0)));
    let (tree, tree_links) = solve(&lights, true, None, 1e-3);
    let (flat, flat_links) = solve(&lights, false, None, 1e-3);
    let (e_tree, e_flat) = (error(&lights, &tree), error(&lights, &flat));
    assert!(
        e_flat < 0.02,
        "one link per light: {:.2}% off the exact irradiance",
        100.0 * e_flat
    );
    assert!(
        e_tree < e_flat + 0.01,
        "the tree: {:.2}% off, one link per light {:.2}%",
        100.0 * e_tree,
        100.0 * e_flat
    );
    eprintln!(
        "tree {tree_links} links, {:.3}% off; one link per light {flat_links} links, {:.3}% off",
        100.0 * e_tree,
        100.0 * e_flat
    );
    // One link per light per surface at least: 256 for the dim lights.
    assert!(
        tree_links + 200 < flat_links,
        "the tree made {tree_links} links, one link per light {flat_links}"
    );
}

#[test]
fn a_cluster_whose_centre_is_below_the_floor_still_lights_it() {
    // 63 lights under the floor (they light nothing) and one above it: the
    // cluster's centre is under the floor, where its own link sees nothing.
    let mut lights: Vec<LightInput> = (0..63)
        .map(|k| point((k % 8) as f64 / 7.0, (k / 8) as f64 / 7.0, -1.0, 1.0))
        .collect();
    lights.push(point(0.5, 0.5, 0.8, 1.0));
    let (faces, _) = solve(&lights, true, None, 1e-4);
    let e = error(&lights, &faces);
    assert!(e < 0.02, "{:.2}% off the exact irradiance", 100.0 * e);
}

#[test]
fn a_given_light_tree_lights_the_floor_and_a_wrong_one_is_refused() {
    let lights = vec![
        point(0.0, 0.0, 3.0, 1.0),
        LightInput::Directional {
            direction: DVec3::NEG_Z,
            irradiance: DVec3::splat(0.1),
        },
        point(1.0, 0.0, 3.0, 1.0),
        point(1.0, 1.0, 3.0, 1.0),
    ];
    let good = VolumeTree {
        nodes: vec![
            [VolumeChild::Surface(0), VolumeChild::Volume(1)],
            [VolumeChild::Surface(2), VolumeChild::Surface(3)],
        ],
        root: Some(VolumeChild::Volume(0)),
    };
    let (faces, _) = solve(&lights, true, Some(good.clone()), 1e-4);
    let with_sun = |y: DVec3| exact(&lights, y) + RHO * 0.1;
    let err: f64 = faces.iter().map(|&(c, b)| (b - with_sun(c)).abs()).sum::<f64>()
        / faces.iter().map(|&(c, _)| with_sun(c)).sum::<f64>();
    assert!(err < 0.02, "{:.2}% off", 100.0 * err);
    // The directional light is not a point light; light 3 is missing.
    let (p, t) = floor(2);
    let fc = FaceClusters::build(&p, &t, None, &ClusterParams::default()).unwrap();
    let mesh = || MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let surfs = || {
        vec![SurfaceInput {
            mesh: 0,
            surface: 0,
            world_from_object: DMat4::IDENTITY,
            reflectance: DVec3::splat(RHO),
            emission: DVec3::ZERO,
        }]
    };
    for (bad, why) in [
        (
            VolumeTree {
                nodes: vec![[VolumeChild::Surface(0), VolumeChild::Surface(1)]],
                root: Some(VolumeChild::Volume(0)),
            },
            "not a point light",
        ),
        (
            VolumeTree {
                nodes: vec![[VolumeChild::Surface(0), VolumeChild::Surface(2)]],
                root: Some(VolumeChild::Volume(0)),
            },
            "not in the tree",
        ),
    ] {
        let r = Solver::with_trees(
            vec![mesh()],
            surfs(),
            None,
            lights.clone(),
            Some(bad),
            10.0,
            SolverSettings::default(),
            &NoOcclusion,
        );
        let msg = r.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(msg.contains(why), "expected '{why}', got '{msg}'");
    }
}

/// Mean radiosity over the floor of 1,024 point lights just above it,
/// against ρ Σ I Ω / A with Ω each light's solid angle of the unit square
/// (the closed form of `point_light_over_a_square_gives_intensity_times_solid_angle`).
fn lights_just_above(clusters: bool) -> (f64, f64) {
    let h = 0.02;
    let lights: Vec<LightInput> = (0..1024)
        .map(|k| point((k % 32) as f64 / 31.0, (k / 32) as f64 / 31.0, h, 1.0))
        .collect();
    let omega = |x: f64, y: f64| {
        // The square [0,1]² from (x, y, h): four rectangles with a corner
        // under the light, each atan(ab / (h √(a² + b² + h²))).
        let f = |a: f64, b: f64| {
            if a > 0.0 && b > 0.0 {
                (a * b / (h * (a * a + b * b + h * h).sqrt())).atan()
            } else {
                0.0
            }
        };
        f(x, y) + f(1.0 - x, y) + f(x, 1.0 - y) + f(1.0 - x, 1.0 - y)
    };
    let want: f64 = RHO
        * lights
            .iter()
            .map(|l| match *l {
                LightInput::Point { position, intensity } => intensity.x * omega(position.x, position.y),
                _ => 0.0,
            })
            .sum::<f64>();
    let (faces, _) = solve(&lights, clusters, None, 1e-3);
    let got = faces.iter().map(|f| f.1).sum::<f64>() / faces.len() as f64;
    (got, want)
}

#[test]
fn lights_just_above_a_surface_deliver_all_their_light() {
    // Each light brings 1/1024 of the light, so its links stay coarse; the
    // peak under each (1/d³ at 0.02) is what their samples miss.
    for clusters in [false, true] {
        let (got, want) = lights_just_above(clusters);
        assert!(
            (got - want).abs() / want < 0.01,
            "light tree {clusters}: mean radiosity {got}, exact {want} ({:+.2}%)",
            100.0 * (got / want - 1.0)
        );
    }
}
