//! The links carry all the light: with every surface at radiosity 1, each
//! leaf of a sealed scene should receive 1 (`Solver::uniform_transport`).

use facecluster::{ClusterParams, FaceClusters};
use hrsolver::hierarchical::{LeafTransport, MeshInput, Solver, SolverSettings};
use hrsolver::transfer::NoOcclusion;

mod common;

/// The closed unit box, each wall a k×k grid, one wall emitting, ρ 0.5,
/// solved to `epsilon`: each leaf's carried share.
fn carried(k: usize, epsilon: f64) -> Vec<LeafTransport> {
    carried_with(k, epsilon, 0)
}

/// [`carried`] with `passes` transport passes.
fn carried_with(k: usize, epsilon: f64, passes: usize) -> Vec<LeafTransport> {
    let (p, t, m) = common::box_mesh(glam::Vec3::ONE, k);
    let fc = FaceClusters::build(&p, &t, Some(&m), &ClusterParams::default()).unwrap();
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let surfs = common::grey_surfaces(&fc, 0.5, 1);
    let settings = SolverSettings {
        epsilon,
        transport_passes: passes,
        ..Default::default()
    };
    let mut solver = Solver::new(vec![mesh], surfs, Vec::new(), 2.0, settings, &NoOcclusion);
    solver.solve(&NoOcclusion, |_| true);
    let before: Vec<_> = (0..6).map(|s| solver.face_radiosity(s)).collect();
    let t = solver.uniform_transport();
    let after: Vec<_> = (0..6).map(|s| solver.face_radiosity(s)).collect();
    assert_eq!(before, after, "the check puts the solution back");
    t
}

/// Measured: 4×4 walls at ε 1e-4, mean 1.0054 and the worst leaf +10.6%;
/// 8×8 walls, mean 1.0079 and +24.8% (a corner's triangle) at 1e-4, 1.0013
/// and +8.2% at 1e-5. The excess at the corners is the ancestors' links:
/// at the 4×4 box's worst leaf its own links carry 0.660 against an exact
/// 0.666, and the links of its parent and grandparent, pushed down, 0.465
/// against 0.334 (the leaf by the corner sees less of the far walls than
/// its parents' mean: the near walls fill its view).
#[test]
fn a_sealed_box_carries_uniform_radiosity_whole() {
    let mut worst_of = Vec::new();
    for (k, eps) in [(4, 1e-4), (8, 1e-4), (8, 1e-5)] {
        let t = carried(k, eps);
        let area: f64 = t.iter().map(|l| l.area).sum();
        let mean = t.iter().map(|l| l.area * l.carried).sum::<f64>() / area;
        let worst = t.iter().map(|l| (l.carried - 1.0).abs()).fold(0.0, f64::max);
        println!(
            "{k}x{k} walls, eps {eps:e}: {} leaves, mean {mean:.5}, worst leaf off by {worst:.4}",
            t.len()
        );
        assert!((mean - 1.0).abs() < 0.012, "mean carried {mean}");
        worst_of.push(worst);
    }
    assert!(worst_of[0] < 0.15 && worst_of[1] < 0.3, "{worst_of:?}");
    // Refinement takes the excess down.
    assert!(worst_of[2] < 0.12 && worst_of[2] < 0.5 * worst_of[1], "{worst_of:?}");
}

/// Transport passes push the ancestors' links down where a leaf receives
/// more than 1: measured on the 8×8 box at ε 1e-4, the worst leaf +24.8%
/// → +2.0% and the mean 1.0079 → 0.9989 with four passes.
#[test]
fn transport_passes_take_the_corners_excess_away() {
    let stats = |t: &[LeafTransport]| {
        let area: f64 = t.iter().map(|l| l.area).sum();
        let mean = t.iter().map(|l| l.area * l.carried).sum::<f64>() / area;
        let worst = t.iter().map(|l| l.carried - 1.0).fold(f64::MIN, f64::max);
        (mean, worst)
    };
    let (mean0, worst0) = stats(&carried_with(8, 1e-4, 0));
    let (mean4, worst4) = stats(&carried_with(8, 1e-4, 4));
    println!("8x8 walls, eps 1e-4: mean {mean0:.5} -> {mean4:.5}, worst excess {worst0:.4} -> {worst4:.4}");
    assert!(worst0 > 0.2, "the excess to take away: {worst0}");
    assert!(worst4 < 0.04, "excess left {worst4}");
    assert!((mean4 - 1.0).abs() < 0.003, "mean {mean4}");
}
