//! The variation bound (`SolverSettings::variation_refinement`) against an
//! exact answer. A small emitting plate hangs close over a large grey
//! floor, so the floor's radiosity peaks under the plate and falls off
//! fast: a source whose parts differ. A nearly black panel beside the plate,
//! at its height and facing the floor, takes its light from the floor
//! alone. Its exact irradiance is the floor's exact radiosity (ρ E times
//! the view factor to the plate, in closed form) carried by the point-to-
//! point kernel, integrated over the floor and the panel; no code of the
//! solver's is shared. A link that hands the panel the mean of a large
//! part of the floor gets the light of its peak wrong.

mod common;

use facecluster::{ClusterParams, FaceClusters};
use glam::{DVec3, Vec3};
use hrsolver::hierarchical::{MeshInput, Solver, SolverSettings};
use hrsolver::transfer::NoOcclusion;

/// The floor is the square |x|, |y| ≤ FLOOR in z = 0, facing +z.
const FLOOR: f64 = 2.0;
const GRID: usize = 16;
/// Half the plate's side, and its height over the floor (facing −z).
const PLATE: f64 = 0.2;
const HEIGHT: f64 = 0.3;
/// The panel: x in [PANEL_X0, PANEL_X0 + 2 PANEL_HALF], |y| ≤ PANEL_HALF,
/// at the plate's height, facing −z.
const PANEL_X0: f64 = 0.3;
const PANEL_HALF: f64 = 0.5;
const PANEL_GRID: usize = 4;
const RHO: f64 = 0.5;
/// Dark enough that the light it sends back to the floor is negligible
/// (about 1e-4 of the panel's), and the lowest reflectance the error
/// bounds count (0.05).
const PANEL_RHO: f64 = 0.05;

/// View factor from the floor's point (x, y) to the plate.
fn plate_factor(x: f64, y: f64) -> f64 {
    common::square_factor(x, y, PLATE, HEIGHT)
}

/// The exact irradiance at the panel's point `y` (facing −z): the floor's
/// exact radiosity through the kernel cos cos / (π r²), by the midpoint
/// rule on a 400 × 400 grid of the floor.
fn panel_irradiance(y: DVec3) -> f64 {
    let n = 400;
    let cell = 2.0 * FLOOR / n as f64;
    let mut sum = 0.0;
    for i in 0..n {
        for j in 0..n {
            let x = DVec3::new(-FLOOR + (i as f64 + 0.5) * cell, -FLOOR + (j as f64 + 0.5) * cell, 0.0);
            let b = RHO * plate_factor(x.x, x.y);
            let d = y - x;
            let r2 = d.length_squared();
            // Both faces are horizontal: cos at each end is h / r.
            sum += b * (d.z * d.z) / (std::f64::consts::PI * r2 * r2);
        }
    }
    sum * cell * cell
}

/// The panel's mean abs. error against the exact irradiance (over the
/// exact mean, by area) and the links, at `epsilon` and
/// `variation_refinement` = `w`.
fn panel_error(epsilon: f64, w: f64, exact: &[f64]) -> (f64, usize) {
    let (floor_p, floor_t) = common::rect_grid([-FLOOR, FLOOR], [-FLOOR, FLOOR], 0.0, GRID, true);
    let (plate_p, plate_t) = common::rect_grid([-PLATE, PLATE], [-PLATE, PLATE], HEIGHT, 1, false);
    let x1 = PANEL_X0 + 2.0 * PANEL_HALF;
    let (panel_p, panel_t) = common::rect_grid([PANEL_X0, x1], [-PANEL_HALF, PANEL_HALF], HEIGHT, PANEL_GRID, false);
    let params = ClusterParams::default();
    let fc = |p: &[Vec3], t: &[[u32; 3]]| FaceClusters::build(p, t, None, &params).unwrap();
    let (floor_fc, plate_fc, panel_fc) = (fc(&floor_p, &floor_t), fc(&plate_p, &plate_t), fc(&panel_p, &panel_t));
    let meshes = vec![
        MeshInput {
            positions: &floor_p,
            triangles: &floor_t,
            clusters: &floor_fc,
        },
        MeshInput {
            positions: &plate_p,
            triangles: &plate_t,
            clusters: &plate_fc,
        },
        MeshInput {
            positions: &panel_p,
            triangles: &panel_t,
            clusters: &panel_fc,
        },
    ];
    let surfaces = vec![
        common::surface(0, RHO, 0.0),
        common::surface(1, 0.0, 1.0),
        common::surface(2, PANEL_RHO, 0.0),
    ];
    let settings = SolverSettings {
        epsilon,
        patches: None,
        variation_refinement: w,
        ..Default::default()
    };
    let mut solver = Solver::new(meshes, surfaces, vec![], 3.0, settings, &NoOcclusion);
    solver.solve(&NoOcclusion, |_| true);
    let (mut err, mut sum) = (0.0, 0.0);
    for (f, sn, b) in solver.face_radiosity(2) {
        let got = b.x / PANEL_RHO;
        let want = exact[f as usize];
        err += (got - want).abs() * sn.length();
        sum += want * sn.length();
    }
    (err / sum, solver.link_count())
}

/// Measured (patches off, so that the floor's faces are the leaves): at
/// ε 1e-6 the panel is 8.9% off (what the leaves leave); at ε 3e-4 the
/// bound off leaves it 22.1% off with 623 links, 8 15.0% with 798, and
/// off at ε 1e-4 16.2% with 1,044: the bound buys more per link than a
/// smaller ε.
#[test]
fn the_variation_bound_resolves_a_peaked_source() {
    // The exact mean irradiance of each panel face: the mean at the
    // centroids of its four sub-triangles.
    let x1 = PANEL_X0 + 2.0 * PANEL_HALF;
    let (panel_p, panel_t) = common::rect_grid([PANEL_X0, x1], [-PANEL_HALF, PANEL_HALF], HEIGHT, PANEL_GRID, false);
    let exact: Vec<f64> = panel_t
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| panel_p[v as usize].as_dvec3());
            let (ab, bc, ca) = ((a + b) / 2.0, (b + c) / 2.0, (c + a) / 2.0);
            let subs = [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]];
            subs.iter()
                .map(|s| panel_irradiance((s[0] + s[1] + s[2]) / 3.0))
                .sum::<f64>()
                / 4.0
        })
        .collect();
    let (floor, _) = panel_error(1e-6, 0.0, &exact);
    let (off, off_links) = panel_error(3e-4, 0.0, &exact);
    let (on, on_links) = panel_error(3e-4, 8.0, &exact);
    let (finer, finer_links) = panel_error(1e-4, 0.0, &exact);
    eprintln!(
        "panel: leaves {floor:.4}; ε 3e-4 off {off:.4} ({off_links} links), 8: {on:.4} ({on_links} links); ε 1e-4 off {finer:.4} ({finer_links} links)"
    );
    assert!(on_links > off_links, "the bound opens links");
    assert!(
        on - floor < 0.6 * (off - floor),
        "8 leaves the panel {on} off against {off} with the bound off, over the leaves' {floor}"
    );
    assert!(
        finer_links > on_links && finer > on,
        "a smaller ε ({finer}, {finer_links} links) against the bound ({on}, {on_links} links)"
    );
}
