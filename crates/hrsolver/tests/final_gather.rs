//! The final gather at points (`Solver::final_gather`) against what the
//! solution itself implies there: the light of every face, at the face's
//! own radiosity, integrated exactly (`clipped_irradiance_vector`), in
//! scenes where nothing is occluded.

use facecluster::{ClusterParams, FaceClusters};
use glam::{DVec3, Vec3};
use hrsolver::hierarchical::{GatherPoint, MeshInput, Solver, SolverSettings};
use hrsolver::sampling::Polygon;
use hrsolver::transfer::{clipped_irradiance_vector, NoOcclusion};

mod common;

/// Solves `mesh` (material 0 emits 1, every surface reflects `rho`) and
/// returns, over points at the centroids of the faces that do not emit
/// and that `keep(index on its surface, centroid)` keeps: the mean final-gathered radiosity, the mean of the
/// exact gather of the solution's own face radiosities, and the mean
/// absolute difference of the two over the latter's mean.
fn gather_against_own_solution(
    (p, t, m): (Vec<Vec3>, Vec<[u32; 3]>, Vec<u32>),
    rho: f64,
    settings: SolverSettings,
    keep: impl Fn(usize, DVec3) -> bool,
) -> (f64, f64, f64) {
    let fc = FaceClusters::build(&p, &t, Some(&m), &ClusterParams::default()).unwrap();
    let surfs = common::grey_surfaces(&fc, rho, 0);
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let mut solver = Solver::new(vec![mesh], surfs.clone(), Vec::new(), 2.0, settings, &NoOcclusion);
    solver.solve(&NoOcclusion, |_| true);
    let poly = |f: u32| Polygon::new(t[f as usize].map(|v| p[v as usize].as_dvec3()).to_vec()).unwrap();
    let mut faces: Vec<(Polygon, f64)> = Vec::new();
    let mut points = Vec::new();
    for (s, surf) in surfs.iter().enumerate() {
        for (k, (f, _, b)) in solver.face_radiosity(s).into_iter().enumerate() {
            let q = poly(f);
            let centre = q.vertices.iter().sum::<DVec3>() / 3.0;
            if surf.emission.x == 0.0 && keep(k, centre) {
                points.push(GatherPoint {
                    surface: s as u32,
                    face: f,
                    position: centre,
                    normal: q.normal,
                });
            }
            faces.push((q, b.x));
        }
    }
    let (gathered, _) = solver.final_gather(&points, 16, &NoOcclusion);
    let own = points.iter().map(|g| {
        rho * faces
            .iter()
            .map(|(q, b)| g.normal.dot(clipped_irradiance_vector(g.position, g.normal, q)) * b)
            .sum::<f64>()
    });
    let pairs: Vec<(f64, f64)> = gathered.iter().map(|b| b.x).zip(own).collect();
    let n = pairs.len() as f64;
    let mean = pairs.iter().map(|p| p.0).sum::<f64>() / n;
    let mean_own = pairs.iter().map(|p| p.1).sum::<f64>() / n;
    let mae = pairs.iter().map(|p| (p.0 - p.1).abs()).sum::<f64>() / n / mean_own;
    (mean, mean_own, mae)
}

/// Inside a sphere every face is seen with the form factor dA/(4πR²), so a
/// point's light is the wall's mean radiosity whatever its position: the
/// gather must not lose what its near sources hold. It once gathered each
/// near source's pieces from the source's own links alone, not from those
/// into the source's descendants, and missed their light to themselves:
/// at ρ 0.9 the gathered wall was 0.86% below the solution's own light
/// (the vertex-lit bake 2.5% below the exact solution, 0.8% without a
/// gather). Measured now: +0.02% (ρ 0.5) and +0.03% (ρ 0.9) against the
/// solution's own light, −0.00% and −0.67% against the exact solution
/// (the solution's own imbalance).
#[test]
fn a_gather_inside_a_sphere_keeps_the_light_of_its_near_sources() {
    for (rho, bound_exact) in [(0.5, 0.001), (0.9, 0.01)] {
        let mesh = common::sphere_interior(3, 0.8);
        let (area, cap) = mesh.1.iter().zip(&mesh.2).fold((0.0, 0.0), |(a, c), (tr, &mat)| {
            let [x, y, z] = tr.map(|v| mesh.0[v as usize].as_dvec3());
            let ar = (y - x).cross(z - x).length() / 2.0;
            (a + ar, c + if mat == 0 { ar } else { 0.0 })
        });
        // b = ρ (mean b); mean b = (cap share) / (1 − ρ).
        let exact = rho * cap / area / (1.0 - rho);
        let (gathered, own, _) = gather_against_own_solution(mesh, rho, SolverSettings::default(), |k, _| k % 7 == 0);
        println!(
            "rho {rho}: gathered {gathered:.5}, own {own:.5} ({:+.3}%), exact {exact:.5} ({:+.3}%)",
            100.0 * (gathered / own - 1.0),
            100.0 * (gathered / exact - 1.0)
        );
        assert!(
            (gathered / own - 1.0).abs() < 0.002,
            "rho {rho}: {gathered} against {own}"
        );
        assert!(
            (gathered / exact - 1.0).abs() < bound_exact,
            "rho {rho}: {gathered} against {exact}"
        );
    }
}

/// In a closed box with one wall emitting, the walls beside it are bright
/// at that edge and dark at the far one: a near source taken at its mean
/// radiosity gives a point the wrong light wherever its nearest part is
/// brighter or darker than the whole. Each near source's faces now bring
/// their own radiosity. At the walls' centres (8 × 8 grids, ρ 0.5, patches
/// off) the gather was 0.13% off the solution's own light at each point
/// with the sources' means, and is 0.003% off now; on the 144-fold split
/// Cornell box, against Mitsuba at 2,900 uniform points (8,192 paths
/// each), the gather's bias went from −0.53% to −0.14%.
#[test]
fn a_gather_in_a_box_weighs_each_near_face_by_its_own_radiosity() {
    let settings = SolverSettings {
        patches: None,
        ..SolverSettings::default()
    };
    // Wall centres, 0.375 or more from the other walls: no source there is
    // near enough for the gather's local treatment (which resolves light
    // within a face, finer than the faces' radiosities).
    let centre = |_, c: DVec3| {
        (c - DVec3::splat(0.5)).abs().max_element() <= 0.5 && {
            let mut d = (c - DVec3::splat(0.5)).abs().to_array();
            d.sort_by(f64::total_cmp);
            d[1] <= 0.125
        }
    };
    let (gathered, own, mae) = gather_against_own_solution(common::box_mesh(Vec3::ONE, 8), 0.5, settings, centre);
    println!(
        "gathered {gathered:.5}, own {own:.5} ({:+.3}%), mean abs. difference {:.3}%",
        100.0 * (gathered / own - 1.0),
        100.0 * mae
    );
    assert!(mae < 3e-4, "{gathered} against {own}: mean abs. difference {mae}");
}
