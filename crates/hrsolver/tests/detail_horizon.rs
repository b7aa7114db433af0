//! The shadow detail where a source runs across the receiver's horizon. A
//! wall (facing +x) is the side of a box standing on an emitting floor that
//! runs on both sides of the wall's plane: the wall takes light from the
//! floor's front half alone, all of which it sees, so the detail evaluated
//! with the box in the way must equal the detail evaluated with nothing in
//! the way. Rays aimed anywhere on the floor met the box for its back half
//! and read the floor as half hidden.

mod common;

use facecluster::{ClusterParams, FaceClusters};
use glam::{DVec3, Vec3};
use hrsolver::hierarchical::{GatherPoint, MeshInput, Solver, SolverSettings, SurfaceInput};
use hrsolver::transfer::NoOcclusion;

#[test]
fn a_source_across_the_horizon_is_not_read_as_hidden() {
    // The wall: the unit floor turned to x = 0 (its x, y become y, z; its
    // normal +z becomes +x), from z = 0.05 up.
    let (unit_p, wall_t) = common::floor(4);
    let wall_p: Vec<Vec3> = unit_p.iter().map(|p| Vec3::new(0.0, p.x - 0.5, p.y + 0.05)).collect();
    // The emitting floor, facing +z, across the wall's plane.
    let floor_p = vec![
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(-1.0, 1.0, 0.0),
    ];
    let floor_t = vec![[0, 1, 2], [0, 2, 3]];
    let params = ClusterParams::default();
    let wall_fc = FaceClusters::build(&wall_p, &wall_t, None, &params).unwrap();
    let floor_fc = FaceClusters::build(&floor_p, &floor_t, None, &params).unwrap();
    // A plate behind the wall, inside the box: geometry in the links'
    // shafts, so that no shaft proves them open and the detail takes them.
    let plate_p: Vec<Vec3> = unit_p
        .iter()
        .map(|p| Vec3::new(-0.5, p.x - 0.5, p.y * 0.5 + 0.3))
        .collect();
    let plate_fc = FaceClusters::build(&plate_p, &wall_t, None, &params).unwrap();
    let (mut meshes, mut surfaces) =
        common::receiver_and_emitter((&wall_p, &wall_t, &wall_fc), (&floor_p, &floor_t, &floor_fc), 0.5, 1.0);
    meshes.push(MeshInput {
        positions: &plate_p,
        triangles: &wall_t,
        clusters: &plate_fc,
    });
    surfaces.push(SurfaceInput {
        mesh: 2,
        emission: DVec3::ZERO,
        ..surfaces[0]
    });
    let settings = SolverSettings {
        epsilon: 1e-2,
        patches: None,
        ..Default::default()
    };
    let mut solver = Solver::new(meshes, surfaces, vec![], 3.0, settings, &NoOcclusion);
    solver.solve(&NoOcclusion, |_| true);
    let points: Vec<GatherPoint> = wall_t
        .iter()
        .enumerate()
        .map(|(f, t)| GatherPoint {
            surface: 0,
            face: f as u32,
            position: t.iter().map(|&v| wall_p[v as usize].as_dvec3()).sum::<DVec3>() / 3.0,
            normal: DVec3::X,
        })
        .collect();
    let (open, _) = solver.shadow_detail(&points, &[], &[], 32, &NoOcclusion);
    let (boxed, rays) = solver.shadow_detail(&points, &[], &[], 32, &common::BoxBehindWall);
    let scale = open.iter().map(|d| d.length()).fold(0.0, f64::max);
    assert!(
        scale > 0.0 && rays > 0,
        "the detail evaluates the wall: {scale}, {rays} rays"
    );
    for (i, (a, b)) in open.iter().zip(&boxed).enumerate() {
        assert!(
            (*a - *b).length() <= 1e-9 * scale,
            "point {i}: {b:?} with the box, {a:?} without"
        );
    }
}
