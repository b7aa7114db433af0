//! Transfers and form factors against Howell's exact values, reciprocity,
//! visibility, and the furnace and energy balance of the reference solver.

mod common;

use glam::DVec3;
use hrsolver::matrix::{form_factors, power_balance, solve_gauss_seidel, solve_shooting, Patch};
use hrsolver::sampling::Polygon;
use hrsolver::transfer::{
    boundary_transfer, estimate_transfer, estimate_transfer_from_polygon, exact_transfer, form_factor,
    polygon_irradiance_vector, NoOcclusion, Visibility, VisibilityState,
};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

/// Unit square in z = 0 facing +z, and one at z = 1 facing down.
fn opposed_squares() -> (Polygon, Polygon) {
    (
        Polygon::rectangle(DVec3::ZERO, DVec3::X, DVec3::Y),
        Polygon::rectangle(DVec3::Z, DVec3::Y, DVec3::X),
    )
}

#[test]
fn parallel_opposed_unit_squares() {
    let (a, b) = opposed_squares();
    assert!(a.normal.z > 0.0 && b.normal.z < 0.0);
    for n in [4096, 16384] {
        let f = form_factor(b.normal, &estimate_transfer(&a, &b, n, &NoOcclusion, false));
        assert!(rel(f, 0.19982) < 0.01, "sampled, {n} pairs: {f}");
    }
    let f = form_factor(b.normal, &estimate_transfer_from_polygon(&a, &b, 1024, &NoOcclusion));
    assert!(rel(f, 0.19982) < 0.002, "exact source: {f}");
}

#[test]
fn perpendicular_unit_squares_with_a_common_edge() {
    // Floor [0,1]² facing +z, wall x = 0 facing +x; they share the y edge.
    let floor = Polygon::rectangle(DVec3::ZERO, DVec3::X, DVec3::Y);
    let wall = Polygon::rectangle(DVec3::ZERO, DVec3::Y, DVec3::Z);
    assert!(wall.normal.x > 0.0);
    let exact = form_factor(
        floor.normal,
        &estimate_transfer_from_polygon(&wall, &floor, 4096, &NoOcclusion),
    );
    assert!(rel(exact, 0.20004) < 0.01, "exact source: {exact}");
    // Point pairs are unreliable for touching elements: the kernel is
    // singular along the common edge. Measured here: 0.171, 0.208, 0.191,
    // 0.205 and 0.205 for 1k, 4k, 16k, 64k and 256k pairs. The solver uses
    // the exact-source estimator (or refines) for such links.
}

#[test]
fn coaxial_unit_disks_one_apart() {
    let n = 512;
    let bottom = Polygon::disk(DVec3::ZERO, DVec3::Z, 1.0, n);
    let top = Polygon::disk(DVec3::Z, -DVec3::Z, 1.0, n);
    let f = form_factor(
        top.normal,
        &estimate_transfer_from_polygon(&bottom, &top, 4096, &NoOcclusion),
    );
    assert!(rel(f, 0.38197) < 0.01, "exact source: {f}");
    let f = form_factor(
        top.normal,
        &estimate_transfer(&bottom, &top, 16384, &NoOcclusion, false),
    );
    assert!(rel(f, 0.38197) < 0.01, "sampled: {f}");
}

#[test]
fn differential_element_to_a_coaxial_disk() {
    for (r, h) in [(1.0, 1.0), (0.5, 2.0), (3.0, 0.25), (1e-3, 1e-3), (1e3, 7e2)] {
        let disk = Polygon::disk(DVec3::new(0.0, 0.0, h), -DVec3::Z, r, 4096);
        let f = DVec3::Z.dot(polygon_irradiance_vector(DVec3::ZERO, &disk));
        let exact = r * r / (r * r + h * h);
        assert!(rel(f, exact) < 1e-4, "R {r}, h {h}: {f} vs {exact}");
    }
    // Behind the disk there is no light.
    let disk = Polygon::disk(DVec3::ZERO, DVec3::Z, 1.0, 64);
    assert_eq!(
        polygon_irradiance_vector(DVec3::new(0.0, 0.0, -1.0), &disk),
        DVec3::ZERO
    );
}

#[test]
fn reciprocity_holds_for_unequal_tilted_patches() {
    let a = Polygon::rectangle(DVec3::ZERO, DVec3::X * 2.0, DVec3::Y * 0.5);
    let b = Polygon::new(vec![
        DVec3::new(0.3, 0.0, 1.2),
        DVec3::new(0.0, 1.0, 2.0),
        DVec3::new(1.5, 0.2, 1.0),
    ])
    .unwrap();
    let b = if b.normal.z > 0.0 {
        Polygon::new(b.vertices.iter().rev().copied().collect()).unwrap()
    } else {
        b
    };
    let f_ab = form_factor(a.normal, &estimate_transfer(&b, &a, 16384, &NoOcclusion, false));
    let f_ba = form_factor(b.normal, &estimate_transfer(&a, &b, 16384, &NoOcclusion, false));
    assert!(f_ab > 0.0 && f_ba > 0.0);
    // The two estimates use different sample pairs, so reciprocity holds
    // statistically: 3e-4 apart was measured.
    assert!(
        rel(a.area * f_ab, b.area * f_ba) < 0.005,
        "{} vs {}",
        a.area * f_ab,
        b.area * f_ba
    );
}

/// An infinite opaque plane z = 0.5, cut by a hole x < 0.5.
struct HalfBlocker;
impl Visibility for HalfBlocker {
    fn visible(&self, a: DVec3, b: DVec3) -> bool {
        if (a.z - 0.5) * (b.z - 0.5) >= 0.0 {
            return true;
        }
        let t = (0.5 - a.z) / (b.z - a.z);
        let x = a.x + (b.x - a.x) * t;
        x < 0.5
    }
}

#[test]
fn visibility_is_sampled_and_classified() {
    let (a, b) = opposed_squares();
    let open = estimate_transfer(&a, &b, 4096, &NoOcclusion, false);
    assert_eq!(open.state, VisibilityState::Full);
    let half = estimate_transfer(&a, &b, 4096, &HalfBlocker, false);
    assert_eq!(half.state, VisibilityState::Partial);
    assert!((half.visible_fraction - 0.5).abs() < 0.05, "{}", half.visible_fraction);
    struct Wall;
    impl Visibility for Wall {
        fn visible(&self, _: DVec3, _: DVec3) -> bool {
            false
        }
    }
    let hidden = estimate_transfer(&a, &b, 256, &Wall, false);
    assert_eq!(hidden.state, VisibilityState::Hidden);
    assert_eq!(hidden.m, DVec3::ZERO);
    // Below a fully visible link, no rays are cast.
    let skip = estimate_transfer(&a, &b, 256, &Wall, true);
    assert_eq!(skip.rays, 0);
    assert_eq!(skip.state, VisibilityState::Full);
}

/// A closed box [0,1]³ whose faces are split into k×k patches, facing inwards.
fn closed_box(k: usize, reflectance: f64, emission: f64) -> Vec<Patch> {
    let mut out = Vec::new();
    let s = 1.0 / k as f64;
    let faces = [
        (DVec3::ZERO, DVec3::Y, DVec3::X),
        (DVec3::Z, DVec3::X, DVec3::Y),
        (DVec3::ZERO, DVec3::X, DVec3::Z),
        (DVec3::Y, DVec3::Z, DVec3::X),
        (DVec3::ZERO, DVec3::Z, DVec3::Y),
        (DVec3::X, DVec3::Y, DVec3::Z),
    ];
    for (o, u, v) in faces {
        // Order the edges so that u × v points into the box.
        let (u, v) = if u.cross(v).dot(DVec3::splat(0.5) - o) > 0.0 {
            (u, v)
        } else {
            (v, u)
        };
        for i in 0..k {
            for j in 0..k {
                let origin = o + u * (i as f64 * s) + v * (j as f64 * s);
                out.push(Patch {
                    polygon: Polygon::rectangle(origin, u * s, v * s),
                    reflectance: DVec3::splat(reflectance),
                    emission: DVec3::splat(emission),
                });
            }
        }
    }
    for p in &out {
        assert!(
            p.polygon.normal.dot(DVec3::splat(0.5) - p.polygon.vertices[0]) > 0.0,
            "faces inwards"
        );
    }
    out
}

#[test]
fn furnace_gives_e_over_one_minus_rho() {
    for rho in [0.5, 0.9] {
        let patches = closed_box(3, rho, 1.0);
        let ff = form_factors(&patches, 64, &NoOcclusion);
        for i in 0..patches.len() {
            assert!((ff.row_sum(i) - 1.0).abs() < 1e-4, "row {i} sums to {}", ff.row_sum(i));
        }
        let sol = solve_gauss_seidel(&patches, &ff, 1e-9, 10_000);
        let want = 1.0 / (1.0 - rho);
        for b in &sol.radiosity {
            assert!(rel(b.x, want) < 0.01, "rho {rho}: B = {} instead of {want}", b.x);
        }
        assert!(sol.residual <= 1e-9);
    }
}

#[test]
fn emitted_power_equals_absorbed_power_in_a_closed_scene() {
    let mut patches = closed_box(3, 0.7, 0.0);
    // One emitting patch on the ceiling, coloured walls.
    patches[10].emission = DVec3::new(10.0, 8.0, 6.0);
    for (i, p) in patches.iter_mut().enumerate() {
        if i % 5 == 0 {
            p.reflectance = DVec3::new(0.8, 0.2, 0.1);
        }
    }
    let ff = form_factors(&patches, 64, &NoOcclusion);
    let sol = solve_gauss_seidel(&patches, &ff, 1e-10, 10_000);
    let (emitted, absorbed) = power_balance(&patches, &ff, &sol);
    for c in 0..3 {
        assert!(
            rel(absorbed[c], emitted[c]) < 0.005,
            "channel {c}: emitted {} absorbed {}",
            emitted[c],
            absorbed[c]
        );
    }
}

#[test]
fn planar_receivers_take_no_light_from_behind_their_plane() {
    // Regression: a wall straddling the receiver's plane lit a block face
    // from inside the block (found on the Cornell box's short block).
    // Receiver: unit square z = 0 facing +z. Source: the wall y = 1.5,
    // facing -y, from z = -1 to 1; only its upper half can light the square.
    let rcv = Polygon::rectangle(DVec3::ZERO, DVec3::X, DVec3::Y);
    let full = Polygon::rectangle(DVec3::new(0.0, 1.5, -1.0), DVec3::X, DVec3::Z * 2.0);
    let upper = Polygon::rectangle(DVec3::new(0.0, 1.5, 0.0), DVec3::X, DVec3::Z);
    assert!(full.normal.y < 0.0 && upper.normal.y < 0.0);
    let exact_full = estimate_transfer_from_polygon(&full, &rcv, 4096, &NoOcclusion).m;
    let exact_upper = estimate_transfer_from_polygon(&upper, &rcv, 4096, &NoOcclusion).m;
    assert!(
        (exact_full - exact_upper).length() < 1e-12,
        "{exact_full} vs {exact_upper}"
    );
    let f_full = form_factor(rcv.normal, &estimate_transfer(&full, &rcv, 16384, &NoOcclusion, false));
    let f_upper = form_factor(rcv.normal, &estimate_transfer(&upper, &rcv, 16384, &NoOcclusion, false));
    assert!(rel(f_full, f_upper) < 0.02, "{f_full} vs {f_upper}");
    // And the irradiance vector has no component from below.
    assert!(exact_full.z > 0.0);
}

#[test]
fn shooting_converges_to_the_gauss_seidel_solution() {
    let mut patches = closed_box(3, 0.7, 0.0);
    patches[10].emission = DVec3::new(10.0, 8.0, 6.0);
    let ff = form_factors(&patches, 64, &NoOcclusion);
    let gs = solve_gauss_seidel(&patches, &ff, 1e-12, 10_000);
    let shot = solve_shooting(&patches, &ff, 1e-9, 100_000);
    assert!(shot.residual <= 1e-9, "{}", shot.residual);
    for (a, b) in shot.radiosity.iter().zip(&gs.radiosity) {
        assert!(
            (*a - *b).abs().max_element() <= 1e-6 * b.max_element().max(1.0),
            "{a} vs {b}"
        );
    }
    // A few shots already carry most of the light.
    let early = solve_shooting(&patches, &ff, 0.0, 20);
    let total = |s: &[DVec3]| s.iter().map(|x| x.element_sum()).sum::<f64>();
    assert!(total(&early.radiosity) > 0.6 * total(&gs.radiosity));
}

/// A wall of 2 × 16 × 16 triangles, facing +x, standing on a unit floor
/// facing +z along their common edge, given as the wall's boundary alone:
/// its transfer equals the exact transfer over all 512 triangles (Stokes),
/// and Howell's F = 0.20004 for the whole configuration. Triangles beyond
/// eight of their radii from a floor sample go by quadrature (within 0.19%
/// each): the two agree to 1.6e-6 (1e-16 with the loop formula everywhere).
#[test]
fn a_planar_source_by_its_boundary_equals_its_faces() {
    let floor = Polygon::rectangle(DVec3::ZERO, DVec3::X, DVec3::Y);
    let k = 16;
    let at = |i: usize, j: usize| DVec3::new(0.0, i as f64 / k as f64, j as f64 / k as f64);
    let mut faces = Vec::new();
    for i in 0..k {
        for j in 0..k {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            faces.extend(Polygon::new(vec![a, b, c]));
            faces.extend(Polygon::new(vec![a, c, d]));
        }
    }
    assert_eq!(faces.len(), 2 * k * k);
    assert!(faces.iter().all(|f| f.normal.x > 0.99));
    // The boundary, counter-clockwise seen from +x, as 4k edges.
    let mut edges = Vec::new();
    for i in 0..k {
        edges.push([at(i, 0), at(i + 1, 0)]);
        edges.push([at(k, i), at(k, i + 1)]);
        edges.push([at(k - i, k), at(k - i - 1, k)]);
        edges.push([at(0, k - i), at(0, k - i - 1)]);
    }
    let wall = Polygon::rectangle(DVec3::ZERO, DVec3::Y, DVec3::Z);
    let by_faces = exact_transfer(&faces, &floor, 256, &NoOcclusion, false);
    let by_boundary = boundary_transfer(&edges, DVec3::X, &wall, &floor, 256, &NoOcclusion, false)
        .expect("the floor's plane does not cut the wall");
    assert!(
        (by_faces.m - by_boundary.m).length() < 1e-5 * by_faces.m.length(),
        "{:?} vs {:?}",
        by_faces.m,
        by_boundary.m
    );
    assert!((by_faces.form_factor - by_boundary.form_factor).abs() < 1e-5);
    let f = form_factor(floor.normal, &by_boundary);
    assert!(rel(f, 0.20004) < 0.01, "{f}");
    // A receiver whose plane cuts the source (a floor at mid-height): the
    // boundary cannot be clipped, so no estimate.
    let mid = Polygon::rectangle(DVec3::new(0.0, 0.0, 0.5), DVec3::X, DVec3::Y);
    assert!(boundary_transfer(&edges, DVec3::X, &wall, &mid, 16, &NoOcclusion, false).is_none());
    // Behind the source: nothing.
    let behind = Polygon::rectangle(DVec3::new(-1.0, 0.0, 0.0), DVec3::Y, DVec3::Z);
    let t = boundary_transfer(&edges, DVec3::X, &wall, &behind, 16, &NoOcclusion, false).unwrap();
    assert_eq!(t.m, DVec3::ZERO);
}

#[test]
fn solid_angles_of_a_square_and_of_a_square_with_a_hole() {
    use hrsolver::sampling::{polygon_solid_angle, region_solid_angle};
    // The unit square from (x, y, h): four rectangles with a corner under the
    // point, each atan(ab / (h √(a² + b² + h²))).
    let (x, y, h) = (0.3, 0.6, 0.4);
    let f = |a: f64, b: f64| (a * b / (h * (a * a + b * b + h * h).sqrt())).atan();
    let want = f(x, y) + f(1.0 - x, y) + f(x, 1.0 - y) + f(1.0 - x, 1.0 - y);
    let sq = |lo: f64, hi: f64| {
        Polygon::new(vec![
            DVec3::new(lo, lo, 0.0),
            DVec3::new(hi, lo, 0.0),
            DVec3::new(hi, hi, 0.0),
            DVec3::new(lo, hi, 0.0),
        ])
        .unwrap()
    };
    let p = DVec3::new(x, y, h);
    let got = polygon_solid_angle(p, &sq(0.0, 1.0));
    assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    // Behind the square the sign turns.
    let behind = polygon_solid_angle(DVec3::new(x, y, -h), &sq(0.0, 1.0));
    assert!((behind + want).abs() < 1e-12, "{behind}");
    // A region by its boundary: the outer square counter-clockwise, a
    // hole clockwise, gives the square's angle less the hole's.
    let edges = |poly: &Polygon, reverse: bool| -> Vec<[DVec3; 2]> {
        let v = &poly.vertices;
        (0..v.len())
            .map(|i| {
                let (a, b) = (v[i], v[(i + 1) % v.len()]);
                if reverse {
                    [b, a]
                } else {
                    [a, b]
                }
            })
            .collect()
    };
    let mut ring = edges(&sq(0.0, 1.0), false);
    ring.extend(edges(&sq(0.4, 0.7), true));
    let hole = polygon_solid_angle(p, &sq(0.4, 0.7));
    let got = region_solid_angle(p, &ring);
    assert!((got - (want - hole)).abs() < 1e-12, "{got} vs {}", want - hole);
}

/// The side of a box standing on an emitting floor that runs on both
/// sides of the side's plane: the light comes from the floor's front half
/// alone (the closed form clips the floor there), and every point of that
/// half is in view, so the transfer with the box equals the transfer
/// without it. Visibility rays aimed anywhere on the floor met the box
/// for the back half and read the floor as half hidden.
#[test]
fn a_source_across_the_receivers_plane_is_seen_from_its_front_part() {
    let floor = Polygon::rectangle(DVec3::new(-1.0, 0.0, 0.0), DVec3::X * 2.0, DVec3::Y);
    let side = Polygon::rectangle(DVec3::new(0.0, 0.0, 0.1), DVec3::Y, DVec3::Z);
    assert!(side.normal.x > 0.99 && floor.normal.z > 0.99);
    let open = exact_transfer(std::slice::from_ref(&floor), &side, 64, &NoOcclusion, false);
    let boxed = exact_transfer(std::slice::from_ref(&floor), &side, 64, &common::BoxBehindWall, false);
    assert!(open.m.length() > 0.0);
    assert!(
        (boxed.m - open.m).length() < 1e-12 * open.m.length(),
        "{:?} against {:?}",
        boxed.m,
        open.m
    );
    assert_eq!(boxed.state, VisibilityState::Full);
}
