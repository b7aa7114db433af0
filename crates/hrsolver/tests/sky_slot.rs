//! The sky seen down a narrow slot, against the exact view factor. Two
//! parallel square plates, 10 wide and 1 apart, face each other under a
//! uniform sky of radiance 1. A point on one plate sees the sky wherever it
//! does not see the other plate, so its irradiance is exactly π (1 − F),
//! with F the differential view factor to the facing square (four corner
//! rectangles, each in closed form). Deep in the slot the sky lies within
//! a few degrees of the plate's plane: every point cast directions none of
//! which lay that low, and took more only where its first ones disagreed,
//! so such points read 25–35% dark. The
//! reflectance is tiny, so the final gather's radiosity over the
//! reflectance is the sky's irradiance alone.

mod common;

use facecluster::{ClusterParams, FaceClusters};
use glam::{DVec3, Vec3};
use hrsolver::hierarchical::{GatherPoint, LightInput, MeshInput, Solver, SolverSettings, SurfaceInput};
use hrsolver::transfer::Visibility;

const WIDTH: f64 = 10.0;
const GAP: f64 = 1.0;
const RHO: f64 = 1e-3;

/// The two plates (x = 0 and x = GAP, y and z in [0, WIDTH]) as occluders.
struct Plates;

impl Visibility for Plates {
    fn visible(&self, a: DVec3, b: DVec3) -> bool {
        for plane in [0.0, GAP] {
            let (da, db) = (a.x - plane, b.x - plane);
            if da * db < 0.0 {
                let t = da / (da - db);
                let p = a + (b - a) * t;
                if (0.0..=WIDTH).contains(&p.y) && (0.0..=WIDTH).contains(&p.z) {
                    return false;
                }
            }
        }
        true
    }
}

/// A plate at `x` split into `k`×`k` squares, each two triangles, facing
/// +x (`facing_plus`) or −x.
fn plate(x: f32, k: usize, facing_plus: bool) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let w = WIDTH as f32;
    let mut p = Vec::new();
    for i in 0..=k {
        for j in 0..=k {
            p.push(Vec3::new(x, w * i as f32 / k as f32, w * j as f32 / k as f32));
        }
    }
    let mut t = Vec::new();
    for i in 0..k {
        for j in 0..k {
            let a = (i * (k + 1) + j) as u32;
            let (b, c) = (a + 1, a + (k + 1) as u32);
            let d = c + 1;
            if facing_plus {
                t.extend([[a, c, b], [b, c, d]]);
            } else {
                t.extend([[a, b, c], [b, d, c]]);
            }
        }
    }
    (p, t)
}

/// The exact sky irradiance at (0, y, z) on the plate facing +x.
fn exact(y: f64, z: f64) -> f64 {
    let f: f64 = [(y, z), (WIDTH - y, z), (y, WIDTH - z), (WIDTH - y, WIDTH - z)]
        .iter()
        .map(|&(a, b)| common::corner_factor(a, b, GAP))
        .sum();
    std::f64::consts::PI * (1.0 - f)
}

#[test]
fn the_sky_down_a_narrow_slot_matches_the_exact_view_factor() {
    let k = 10;
    let (pa, ta) = plate(0.0, k, true);
    let (pb, tb) = plate(GAP as f32, k, false);
    let params = ClusterParams::default();
    let fa = FaceClusters::build(&pa, &ta, None, &params).unwrap();
    let fb = FaceClusters::build(&pb, &tb, None, &params).unwrap();
    let meshes = vec![
        MeshInput {
            positions: &pa,
            triangles: &ta,
            clusters: &fa,
        },
        MeshInput {
            positions: &pb,
            triangles: &tb,
            clusters: &fb,
        },
    ];
    let surface = |mesh| SurfaceInput {
        mesh,
        surface: 0,
        world_from_object: glam::DMat4::IDENTITY,
        reflectance: DVec3::splat(RHO),
        emission: DVec3::ZERO,
    };
    let sky = LightInput::Sky {
        zenith: DVec3::ONE,
        horizon: DVec3::ONE,
        up: DVec3::Z,
    };
    let settings = SolverSettings {
        epsilon: 1e-3,
        patches: None,
        ..Default::default()
    };
    let mut solver = Solver::new(meshes, vec![surface(0), surface(1)], vec![sky], 10.0, settings, &Plates);
    solver.solve(&Plates, |_| true);
    // Points 2.5 to 5 in from every edge, on a grid offset from the
    // triangles' edges, each with the face it lies in.
    let cell = WIDTH / k as f64;
    let mut points = Vec::new();
    let mut depth = Vec::new();
    for i in 0..24 {
        for j in 0..24 {
            let (y, z) = (2.55 + 4.9 * i as f64 / 23.0, 2.55 + 4.9 * j as f64 / 23.0);
            let (ci, cj) = ((y / cell) as usize, (z / cell) as usize);
            let (u, v) = (y / cell - ci as f64, z / cell - cj as f64);
            // Squares split along the diagonal from (i, j+1) to (i+1, j):
            // the first triangle holds u + v < 1.
            let face = 2 * (ci * k + cj) + usize::from(u + v >= 1.0);
            points.push(GatherPoint {
                surface: 0,
                face: face as u32,
                position: DVec3::new(0.0, y, z),
                normal: DVec3::X,
            });
            depth.push(y.min(z).min(WIDTH - y).min(WIDTH - z));
        }
    }
    let (b, rays) = solver.final_gather(&points, 32, &Plates);
    assert!(rays > 0);
    // Deep points (3.5 and more in) and the rest, each as one mean ratio.
    let (mut deep, mut shallow) = ((0.0, 0.0), (0.0, 0.0));
    for ((p, b), d) in points.iter().zip(&b).zip(&depth) {
        let got = b.x / RHO;
        let want = exact(p.position.y, p.position.z);
        let acc = if *d >= 3.5 { &mut deep } else { &mut shallow };
        acc.0 += got;
        acc.1 += want;
    }
    for (name, (got, want)) in [("3.5 in and deeper", deep), ("2.5 to 3.5 in", shallow)] {
        let ratio = got / want;
        eprintln!("{name}: {ratio:.4} of the exact sky");
        // Measured at 32 directions (the bake's `lightmap_shadow_samples`):
        // 0.992 deep and 1.012 nearer the edge. Before: 0.712 deep.
        assert!(
            (ratio - 1.0).abs() < 0.06,
            "{name}: the sky's irradiance is {ratio:.3} of the exact value"
        );
    }
}
