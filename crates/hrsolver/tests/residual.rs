//! The solver's error estimate from its residual
//! (`Solver::residual_estimate`): it sees the light still to come, and what
//! the elements cannot hold once none is.

use facecluster::{ClusterParams, FaceClusters};
use glam::Vec3;
use hrsolver::hierarchical::{MeshInput, Solver, SolverSettings};
use hrsolver::transfer::NoOcclusion;

mod common;
use common::box_mesh;

/// Area-weighted face radiosity (grey: the x channel) over the faces that
/// do not emit, per surface in order.
fn faces(solver: &Solver, fc: &FaceClusters, p: &[Vec3], t: &[[u32; 3]]) -> Vec<(f64, f64)> {
    (0..fc.surfaces.len())
        .filter(|&s| fc.surfaces[s].material != 0)
        .flat_map(|s| solver.face_radiosity(s))
        .map(|(f, _, b)| {
            let [a, b2, c] = t[f as usize].map(|v| p[v as usize].as_dvec3());
            (0.5 * (b2 - a).cross(c - a).length(), b.x)
        })
        .collect()
}

/// A closed unit box of 4 × 4 grids, ρ 0.5, one wall emitting. After the
/// first iteration the walls hold their direct light and one bounce: what
/// is missing is all of one sign, where the estimate (the residual and one
/// bounce more) under-reads the whole series. Measured: estimate 0.370
/// against an error of 0.446 (0.83 times, face by face against the
/// converged solution). Converged, 0.088 remains, and it is real: the
/// worst points lie within 0.2 of the emitting wall, where the light
/// varies across the 0.25-wide triangles faster than their linear fields
/// follow (at its edge gathered 0.336 against 0.285 held; in the corners
/// 0.198 against 0.274). Linear fields off, it is 0.095; at 1 × 1 grids
/// 0.146 (0.257 without them).
#[test]
fn the_residual_sees_the_light_still_to_come_and_vanishes_at_convergence() {
    let (p, t, m) = box_mesh(Vec3::ONE, 4);
    let fc = FaceClusters::build(&p, &t, Some(&m), &ClusterParams::default()).unwrap();
    let surfs = common::grey_surfaces(&fc, 0.5, 0);
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let settings = SolverSettings {
        epsilon: 1e-4,
        epsilon_start: 1e-4,
        ..Default::default()
    };
    let mut solver = Solver::new(vec![mesh], surfs, Vec::new(), 1.7, settings, &NoOcclusion);
    solver.step(&NoOcclusion).unwrap();
    let early = solver.residual_estimate(512, 4, &NoOcclusion);
    let first = faces(&solver, &fc, &p, &t);
    solver.solve(&NoOcclusion, |_| true);
    let done = solver.residual_estimate(512, 4, &NoOcclusion);
    let last = faces(&solver, &fc, &p, &t);
    let (mut diff, mut sum) = (0.0, 0.0);
    for ((a, b0), (_, b1)) in first.iter().zip(&last) {
        diff += a * (b0 - b1).abs();
        sum += a * b1;
    }
    let error = diff / sum;
    println!("early {early:?}\nerror {error:.4}\ndone {done:?}");
    assert!(early.points > 500 && done.points == early.points, "{early:?}");
    assert!(
        (0.7..=1.0).contains(&(early.estimate / error)),
        "estimate {:.4} against an error of {error:.4}",
        early.estimate
    );
    assert!(done.estimate > 0.06 && done.estimate < 0.12, "converged: {done:?}");
    assert!((done.reflectance - 0.5).abs() < 1e-9, "{done:?}");
}
