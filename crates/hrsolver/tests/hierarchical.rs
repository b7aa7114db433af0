//! The hierarchical solver against closed forms and the matrix reference.

use facecluster::{ClusterParams, FaceClusters};
use glam::{DMat4, DVec3, Vec3};
use hrsolver::hierarchical::{MeshInput, Solver, SolverSettings, SurfaceInput};
use hrsolver::matrix::{form_factors, solve_gauss_seidel, Patch};
use hrsolver::sampling::Polygon;
use hrsolver::transfer::NoOcclusion;

/// A closed unit box, each wall a k×k grid of quads split into triangles,
/// wound to face inwards; material id = wall.
fn box_mesh(k: usize) -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<u32>) {
    let faces = [
        (Vec3::ZERO, Vec3::X, Vec3::Y),
        (Vec3::Z, Vec3::X, Vec3::Y),
        (Vec3::ZERO, Vec3::X, Vec3::Z),
        (Vec3::Y, Vec3::X, Vec3::Z),
        (Vec3::ZERO, Vec3::Y, Vec3::Z),
        (Vec3::X, Vec3::Y, Vec3::Z),
    ];
    let (mut p, mut t, mut m) = (Vec::new(), Vec::new(), Vec::new());
    for (w, (o, u, v)) in faces.into_iter().enumerate() {
        let inward = u.cross(v).dot(Vec3::splat(0.5) - o) > 0.0;
        let base = p.len() as u32;
        for j in 0..=k {
            for i in 0..=k {
                p.push(o + u * (i as f32 / k as f32) + v * (j as f32 / k as f32));
            }
        }
        let id = |i: usize, j: usize| base + (j * (k + 1) + i) as u32;
        for j in 0..k {
            for i in 0..k {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                if inward {
                    t.push([a, b, c]);
                    t.push([a, c, d]);
                } else {
                    t.push([a, c, b]);
                    t.push([a, d, c]);
                }
                m.push(w as u32);
                m.push(w as u32);
            }
        }
    }
    (p, t, m)
}

fn surfaces(fc: &FaceClusters, material: impl Fn(u32) -> (DVec3, DVec3)) -> Vec<SurfaceInput> {
    fc.surfaces
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let (rho, e) = material(s.material);
            SurfaceInput {
                mesh: 0,
                surface: i as u32,
                world_from_object: DMat4::IDENTITY,
                reflectance: rho,
                emission: e,
            }
        })
        .collect()
}

#[test]
fn furnace_closed_box_gives_e_over_one_minus_rho() {
    let (p, t, m) = box_mesh(4);
    let fc = FaceClusters::build(&p, &t, Some(&m), &ClusterParams::default()).unwrap();
    assert_eq!(fc.surfaces.len(), 6);
    for rho in [0.5, 0.9] {
        let mesh = MeshInput {
            positions: &p,
            triangles: &t,
            clusters: &fc,
        };
        let surfs = surfaces(&fc, |_| (DVec3::splat(rho), DVec3::ONE));
        let settings = SolverSettings {
            epsilon: 1e-5,
            ..Default::default()
        };
        let mut solver = Solver::new(vec![mesh], surfs, settings, &NoOcclusion);
        solver.solve(&NoOcclusion, |_| true);
        let want = 1.0 / (1.0 - rho);
        for s in 0..6 {
            for (f, _, b) in solver.face_radiosity(s) {
                let err = (b.x - want).abs() / want;
                assert!(
                    err < 0.01,
                    "rho {rho}: face {f} has B {} (want {want}), {} iterations",
                    b.x,
                    solver.stats.iterations.len()
                );
            }
        }
    }
}

#[test]
fn cornell_like_box_matches_the_matrix_reference() {
    // One emitting ceiling patch, coloured side walls.
    let (p, t, m) = box_mesh(6);
    let fc = FaceClusters::build(&p, &t, Some(&m), &ClusterParams::default()).unwrap();
    let material = |w: u32| match w {
        1 => (DVec3::splat(0.7), DVec3::new(8.0, 7.0, 6.0)),
        4 => (DVec3::new(0.6, 0.1, 0.1), DVec3::ZERO),
        5 => (DVec3::new(0.1, 0.6, 0.1), DVec3::ZERO),
        _ => (DVec3::splat(0.7), DVec3::ZERO),
    };
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let settings = SolverSettings {
        epsilon: 1e-5,
        samples: 16,
        ..Default::default()
    };
    let mut solver = Solver::new(vec![mesh], surfaces(&fc, material), settings, &NoOcclusion);
    solver.solve(&NoOcclusion, |_| true);
    // Reference: every triangle a patch.
    let patches: Vec<Patch> = t
        .iter()
        .zip(&m)
        .map(|(tri, &w)| {
            let (rho, e) = material(w);
            Patch {
                polygon: Polygon::new(tri.map(|v| p[v as usize].as_dvec3()).to_vec()).unwrap(),
                reflectance: rho,
                emission: e,
            }
        })
        .collect();
    let ff = form_factors(&patches, 64, &NoOcclusion);
    let reference = solve_gauss_seidel(&patches, &ff, 1e-10, 10_000);
    let (mut num, mut den) = (0.0, 0.0);
    for s in 0..fc.surfaces.len() {
        for (f, sn, b) in solver.face_radiosity(s) {
            let r = reference.radiosity[f as usize];
            let a = sn.length();
            num += a * (b - r).length_squared();
            den += a * r.length_squared();
        }
    }
    let rms = (num / den).sqrt();
    println!(
        "relative RMS {rms:.4}, {} links, {} elements, {} iterations",
        solver.link_count(),
        solver.element_count(),
        solver.stats.iterations.len()
    );
    assert!(rms < 0.02, "area-weighted relative RMS {rms}");
}
