//! Links whose samples saw no exchange at all. A long rod's end cap faces
//! a small emitting plate; the rod is one closed surface, so the first
//! link from the plate reaches the rod's whole cluster, whose 16 receiver
//! samples all fall on its long faces, turned away from the plate. That
//! link's transfer, and its error bound from the same samples, are zero;
//! trusted, it would leave the cap dark. The exact answer comes from the
//! closed form for a point facing a parallel rectangle (Howell's catalogue,
//! B-3), integrated over the cap: no code of the solver's is shared.

mod common;

use facecluster::{ClusterParams, FaceClusters};
use glam::Vec3;
use hrsolver::hierarchical::{Solver, SolverSettings};
use hrsolver::transfer::NoOcclusion;

/// Rod length along +x; its cross-section is the unit square about the x axis.
const LENGTH: f32 = 20.0;
/// Half the plate's side: the plate lies in x = −1 facing +x, smaller than
/// the cap so that no point of the long faces sees it.
const PLATE: f32 = 0.4;
const RHO: f64 = 0.5;
const EMISSION: f64 = 1.0;

/// A closed box from `lo` to `hi`, faces turned outwards (two triangles each).
fn box_mesh(lo: Vec3, hi: Vec3) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let p: Vec<Vec3> = (0..8)
        .map(|i| {
            Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    // Each face's corners counter-clockwise seen from outside.
    let quads = [
        [0, 4, 6, 2], // x = lo (the cap)
        [1, 3, 7, 5], // x = hi
        [0, 1, 5, 4], // y = lo
        [2, 6, 7, 3], // y = hi
        [0, 2, 3, 1], // z = lo
        [4, 5, 7, 6], // z = hi
    ];
    let t = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    (p, t)
}

/// View factor from the cap's point (y, z) to the plate, by the corner
/// rule (signed sums of the four rectangles with a corner opposite it).
fn plate_factor(y: f64, z: f64) -> f64 {
    let h = PLATE as f64;
    let f = |u: f64, v: f64| common::corner_factor(u.abs(), v.abs(), 1.0) * u.signum() * v.signum();
    f(h - y, h - z) - f(-h - y, h - z) - f(h - y, -h - z) + f(-h - y, -h - z)
}

#[test]
fn a_link_whose_samples_saw_nothing_is_refined_until_they_see() {
    let (rod_p, rod_t) = box_mesh(Vec3::new(0.0, -0.5, -0.5), Vec3::new(LENGTH, 0.5, 0.5));
    let plate_p = vec![
        Vec3::new(-1.0, -PLATE, -PLATE),
        Vec3::new(-1.0, PLATE, -PLATE),
        Vec3::new(-1.0, PLATE, PLATE),
        Vec3::new(-1.0, -PLATE, PLATE),
    ];
    // Facing +x, towards the cap.
    let plate_t = vec![[0, 1, 2], [0, 2, 3]];
    let params = ClusterParams::default();
    let rod_fc = FaceClusters::build(&rod_p, &rod_t, None, &params).unwrap();
    let plate_fc = FaceClusters::build(&plate_p, &plate_t, None, &params).unwrap();
    let (meshes, surfaces) = common::receiver_and_emitter(
        (&rod_p, &rod_t, &rod_fc),
        (&plate_p, &plate_t, &plate_fc),
        RHO,
        EMISSION,
    );
    let mut solver = Solver::new(meshes, surfaces, vec![], 12.0, SolverSettings::default(), &NoOcclusion);
    solver.solve(&NoOcclusion, |_| true);
    // The cap's faces (the first two of the rod's mesh): mean radiosity by area.
    let faces = solver.face_radiosity(0);
    let (mut sum, mut area) = (0.0, 0.0);
    for (f, sn, b) in &faces {
        if *f < 2 {
            sum += b.x * sn.length();
            area += sn.length();
        }
    }
    let cap = sum / area;
    // ρ e times the cap's mean view factor to the plate (the cap's light
    // leaves through x < 0, where nothing but the black plate is).
    let n = 200;
    let mut f_mean = 0.0;
    for i in 0..n {
        for j in 0..n {
            let (y, z) = ((i as f64 + 0.5) / n as f64 - 0.5, (j as f64 + 0.5) / n as f64 - 0.5);
            f_mean += plate_factor(y, z);
        }
    }
    let exact = RHO * EMISSION * f_mean / (n * n) as f64;
    eprintln!("cap {cap:.5} against {exact:.5}");
    assert!(
        (cap - exact).abs() < 0.03 * exact,
        "the cap's radiosity {cap} against the exact {exact}"
    );
}
