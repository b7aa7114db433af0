//! The misfit bound (`SolverSettings::misfit_weight`) against an exact
//! answer. A small emitting plate hangs close over a large grey floor, so
//! the light on the floor peaks under the plate: one irradiance vector per
//! element, even with its gradient, fits that peak poorly, and the link's
//! own strength does not say so. The exact radiosity of each floor face is
//! ρ E times its mean view factor to the plate, from the closed form for a
//! point facing a parallel rectangle (Howell's catalogue, B-3), integrated
//! over the face: no code of the solver's is shared.

mod common;

use facecluster::{ClusterParams, FaceClusters};
use glam::{DVec3, Vec3};
use hrsolver::hierarchical::{Solver, SolverSettings};
use hrsolver::transfer::NoOcclusion;

/// The floor is the square |x|, |y| ≤ FLOOR in z = 0, facing +z.
const FLOOR: f32 = 2.0;
/// Quads per side of the floor's grid.
const GRID: usize = 16;
/// Half the plate's side, and its height over the floor (facing −z).
const PLATE: f64 = 0.2;
const HEIGHT: f64 = 0.3;
const RHO: f64 = 0.5;
const EMISSION: f64 = 1.0;

/// View factor from the floor's point (x, y) to the plate.
fn plate_factor(x: f64, y: f64) -> f64 {
    common::square_factor(x, y, PLATE, HEIGHT)
}

/// The mean of `plate_factor` over a triangle: the centroids of its 64
/// sub-triangles (8 cuts per side).
fn mean_factor(t: [DVec3; 3]) -> f64 {
    let n = 8;
    let (mut sum, mut count) = (0.0, 0);
    for i in 0..n {
        for j in 0..n - i {
            // Upward sub-triangle (i, j), and the downward one beside it.
            let mut add = |a: f64, b: f64| {
                let p = t[0] + (t[1] - t[0]) * (a / n as f64) + (t[2] - t[0]) * (b / n as f64);
                sum += plate_factor(p.x, p.y);
                count += 1;
            };
            add(i as f64 + 1.0 / 3.0, j as f64 + 1.0 / 3.0);
            if i + j + 1 < n {
                add(i as f64 + 2.0 / 3.0, j as f64 + 2.0 / 3.0);
            }
        }
    }
    sum / count as f64
}

/// The floor's mean abs. error against the exact radiosity, over the
/// exact mean (both by area), and the links, at `epsilon` and
/// `misfit_weight`.
fn floor_error(epsilon: f64, misfit_weight: f64) -> (f64, usize) {
    let (floor_p, floor_t) = common::floor(GRID);
    // The unit square, moved to |x|, |y| ≤ FLOOR.
    let floor_p: Vec<Vec3> = floor_p
        .iter()
        .map(|p| (*p - Vec3::new(0.5, 0.5, 0.0)) * Vec3::new(2.0 * FLOOR, 2.0 * FLOOR, 1.0))
        .collect();
    let h = PLATE as f32;
    let z = HEIGHT as f32;
    let plate_p = vec![
        Vec3::new(-h, -h, z),
        Vec3::new(-h, h, z),
        Vec3::new(h, h, z),
        Vec3::new(h, -h, z),
    ];
    // Facing −z, towards the floor.
    let plate_t = vec![[0, 1, 2], [0, 2, 3]];
    let params = ClusterParams::default();
    let floor_fc = FaceClusters::build(&floor_p, &floor_t, None, &params).unwrap();
    let plate_fc = FaceClusters::build(&plate_p, &plate_t, None, &params).unwrap();
    let (meshes, surfaces) = common::receiver_and_emitter(
        (&floor_p, &floor_t, &floor_fc),
        (&plate_p, &plate_t, &plate_fc),
        RHO,
        EMISSION,
    );
    let settings = SolverSettings {
        epsilon,
        patches: None,
        misfit_weight,
        ..Default::default()
    };
    let mut solver = Solver::new(meshes, surfaces, vec![], 3.0, settings, &NoOcclusion);
    solver.solve(&NoOcclusion, |_| true);
    let faces = solver.face_radiosity(0);
    let (mut err, mut sum) = (0.0, 0.0);
    for (f, sn, b) in &faces {
        let t = floor_t[*f as usize].map(|v| floor_p[v as usize].as_dvec3());
        let exact = RHO * EMISSION * mean_factor(t);
        err += (b.x - exact).abs() * sn.length();
        sum += exact * sn.length();
    }
    (err / sum, solver.link_count())
}

/// What is left at the input triangles: without patches the faces are the
/// leaves, and their 16 samples per link integrate the peak to a few per
/// cent under the plate. At ε = 1e-3 the plain bound leaves 1.32% above
/// that floor (5.13% against 3.81%, 321 links) and the weighted one 0.57%
/// (4.38%, 479 links); at 3e-3 the plain bound 8.60% against 5.60%. (304
/// and 459 links before the variation bound, at the same errors.)
#[test]
fn the_misfit_bound_resolves_a_near_sources_peak() {
    let (floor, _) = floor_error(3e-5, 0.0);
    let (plain, plain_links) = floor_error(1e-3, 0.0);
    let (weighted, weighted_links) = floor_error(1e-3, 4.0);
    eprintln!(
        "floor {floor:.4}; w = 0: {plain:.4} ({plain_links} links); w = 4: {weighted:.4} ({weighted_links} links)"
    );
    assert!(weighted_links > plain_links, "the weight opens links");
    assert!(
        weighted - floor < 0.6 * (plain - floor),
        "w = 4 leaves {weighted} against w = 0's {plain} over the leaves' {floor} (mean abs. error over the mean)"
    );
    // A finer ε reaches the same floor with the weight: it changes where
    // the solver refines, not what it converges to.
    let (floor_weighted, _) = floor_error(3e-5, 4.0);
    assert!(
        (floor_weighted - floor).abs() < 1e-3,
        "{floor_weighted} against {floor}"
    );
}
