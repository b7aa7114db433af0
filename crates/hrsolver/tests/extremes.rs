//! Numerical extremes: none may give NaN or Inf, and each has a tested bound.

use facecluster::{ClusterParams, FaceClusters};
use glam::{DMat4, DVec3, Vec3};
use hrsolver::hierarchical::{MeshInput, Solver, SolverSettings, SurfaceInput};
use hrsolver::transfer::NoOcclusion;

mod common;
use common::box_mesh;

fn furnace(size: Vec3, k: usize, rho: f64, e: f64) -> Vec<f64> {
    furnace_with(size, k, rho, e, SolverSettings::default().patches)
}

fn furnace_with(size: Vec3, k: usize, rho: f64, e: f64, patches: Option<patchmesh::SplitRule>) -> Vec<f64> {
    let (p, t, m) = box_mesh(size, k);
    let fc = FaceClusters::build(&p, &t, Some(&m), &ClusterParams::default()).unwrap();
    let surfs: Vec<SurfaceInput> = (0..fc.surfaces.len())
        .map(|i| SurfaceInput {
            mesh: 0,
            surface: i as u32,
            world_from_object: DMat4::IDENTITY,
            reflectance: DVec3::splat(rho),
            emission: DVec3::splat(e),
        })
        .collect();
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let settings = SolverSettings {
        epsilon: 1e-5,
        patches,
        ..Default::default()
    };
    let mut solver = Solver::new(
        vec![mesh],
        surfs,
        Vec::new(),
        size.length() as f64,
        settings,
        &NoOcclusion,
    );
    solver.solve(&NoOcclusion, |_| true);
    (0..fc.surfaces.len())
        .flat_map(|s| solver.face_radiosity(s))
        .map(|(_, _, b)| b.x)
        .collect()
}

fn assert_furnace(b: &[f64], want: f64, tol: f64, what: &str) {
    for &x in b {
        assert!(x.is_finite(), "{what}: non-finite radiosity");
        assert!(
            (x - want).abs() <= tol * want.abs().max(f64::MIN_POSITIVE),
            "{what}: B = {x}, want {want}"
        );
    }
}

#[test]
fn reflectance_zero_and_nearly_one() {
    assert_furnace(&furnace(Vec3::ONE, 3, 0.0, 1.0), 1.0, 1e-12, "rho 0");
    // ρ = 0.99 needs hundreds of bounces; the stop test accounts for the
    // light still to come, so the error stays within 1%.
    assert_furnace(&furnace(Vec3::ONE, 3, 0.99, 1.0), 100.0, 0.01, "rho 0.99");
}

#[test]
fn tiny_and_huge_emission_scale_exactly() {
    assert_furnace(&furnace(Vec3::ONE, 3, 0.5, 1e-6), 2e-6, 0.01, "emission 1e-6");
    assert_furnace(&furnace(Vec3::ONE, 3, 0.5, 1e9), 2e9, 0.01, "emission 1e9");
}

#[test]
fn tiny_and_huge_scenes() {
    assert_furnace(&furnace(Vec3::splat(1e-4), 3, 0.5, 1.0), 2.0, 0.01, "scale 1e-4");
    assert_furnace(&furnace(Vec3::splat(1e5), 3, 0.5, 1.0), 2.0, 0.01, "scale 1e5");
}

#[test]
fn slivers_of_aspect_1e5() {
    // A box 1 × 1 × 1e-5: its side walls are triangles of aspect ratio 1e5.
    assert_furnace(
        &furnace(Vec3::new(1.0, 1.0, 1e-5), 1, 0.5, 1.0),
        2.0,
        0.01,
        "sliver box",
    );
}

#[test]
fn a_light_touching_a_wall() {
    // An emitting unit wall x = 0 standing on a unit floor: they share an edge.
    // The floor's mean irradiance is e × F(floor → wall) = e × 0.20004.
    let p = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(0.0, 1.0, 1.0),
    ];
    // Floor faces +z; the wall (x = 0) faces +x.
    let t = vec![[0, 1, 2], [0, 2, 3], [0, 3, 5], [0, 5, 4]];
    let m = vec![0, 0, 1, 1];
    let fc = FaceClusters::build(&p, &t, Some(&m), &ClusterParams::default()).unwrap();
    let surfs: Vec<SurfaceInput> = fc
        .surfaces
        .iter()
        .enumerate()
        .map(|(i, s)| SurfaceInput {
            mesh: 0,
            surface: i as u32,
            world_from_object: DMat4::IDENTITY,
            reflectance: DVec3::splat(if s.material == 0 { 0.5 } else { 0.0 }),
            emission: DVec3::splat(if s.material == 1 { 10.0 } else { 0.0 }),
        })
        .collect();
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let floor = fc.surfaces.iter().position(|s| s.material == 0).unwrap();
    let settings = SolverSettings {
        samples: 256,
        epsilon: 1e-6,
        ..Default::default()
    };
    let mut solver = Solver::new(vec![mesh], surfs, Vec::new(), 2.0, settings, &NoOcclusion);
    solver.solve(&NoOcclusion, |_| true);
    let b = solver.surface_radiosity(floor).x;
    let want = 0.5 * 10.0 * 0.20004;
    assert!(
        b.is_finite() && (b - want).abs() / want < 0.02,
        "floor B = {b}, want {want}"
    );
}
