//! The hierarchical solver against closed forms and the matrix reference.

use facecluster::{ClusterParams, FaceClusters};
use glam::{DMat4, DVec3, Vec3};
use hrsolver::hierarchical::{GatherPoint, MeshInput, Schedule, Solver, SolverSettings, SurfaceInput};
use hrsolver::matrix::{form_factors, solve_gauss_seidel, Patch};
use hrsolver::sampling::Polygon;
use hrsolver::transfer::NoOcclusion;

mod common;

/// The closed unit box of `common::box_mesh`, each wall a k×k grid.
fn box_mesh(k: usize) -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<u32>) {
    common::box_mesh(Vec3::ONE, k)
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
        let mut solver = Solver::new(vec![mesh], surfs, Vec::new(), 2.0, settings, &NoOcclusion);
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

/// Relative RMS of the hierarchical solution against the matrix reference
/// on the coloured box, for one final ε.
fn box_error(epsilon: f64) -> (f64, usize) {
    box_error_with(epsilon, Schedule::Interleaved)
}

fn box_error_with(epsilon: f64, schedule: Schedule) -> (f64, usize) {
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
        epsilon,
        epsilon_start: epsilon.max(1e-2),
        schedule,
        ..Default::default()
    };
    let mut solver = Solver::new(
        vec![mesh],
        surfaces(&fc, material),
        Vec::new(),
        2.0,
        settings,
        &NoOcclusion,
    );
    solver.solve(&NoOcclusion, |_| true);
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
            num += sn.length() * (b - r).length_squared();
            den += sn.length() * r.length_squared();
        }
    }
    ((num / den).sqrt(), solver.link_count())
}

#[test]
fn error_does_not_grow_as_epsilon_falls() {
    let ladder = [1e-1, 1e-2, 1e-3, 1e-4, 1e-5];
    let runs: Vec<(f64, usize)> = ladder.iter().map(|&e| box_error(e)).collect();
    println!("epsilon ladder (rms, links): {runs:?}");
    for w in runs.windows(2) {
        assert!(
            w[1].0 <= w[0].0 * 1.05 + 1e-4,
            "error grew from {} to {} as epsilon fell",
            w[0].0,
            w[1].0
        );
        assert!(w[1].1 >= w[0].1, "a smaller epsilon must not have fewer links");
    }
    assert!(runs.last().unwrap().0 < 0.02);
    assert!(
        runs[0].0 > runs.last().unwrap().0,
        "the ladder must show an improvement"
    );
}

#[test]
fn cornell_like_box_matches_the_matrix_reference() {
    // One emitting ceiling, coloured side walls; every triangle a patch in the reference.
    let (rms, links) = box_error(1e-5);
    println!("relative RMS {rms:.4}, {links} links");
    assert!(rms < 0.02, "area-weighted relative RMS {rms}");
}

use hrsolver::hierarchical::LightInput;

use common::floor;

fn lit_floor_radiosity(light: LightInput, samples: usize) -> f64 {
    let (p, t) = floor(8);
    let fc = FaceClusters::build(&p, &t, None, &ClusterParams::default()).unwrap();
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let surfs = surfaces(&fc, |_| (DVec3::splat(0.5), DVec3::ZERO));
    let settings = SolverSettings {
        samples,
        epsilon: 1e-6,
        ..Default::default()
    };
    let mut solver = Solver::new(vec![mesh], surfs, vec![light], 2.0, settings, &NoOcclusion);
    solver.solve(&NoOcclusion, |_| true);
    solver.surface_radiosity(0).x
}

#[test]
fn point_light_over_a_square_gives_intensity_times_solid_angle() {
    // Mean irradiance = I Ω / A, Ω = 4 asin(ab / sqrt((a² + 4h²)(b² + 4h²))).
    let h = 1.0f64;
    let omega = 4.0 * (1.0 / ((1.0 + 4.0 * h * h) * (1.0 + 4.0 * h * h)).sqrt()).asin();
    let want = 0.5 * 3.0 * omega;
    let got = lit_floor_radiosity(
        LightInput::Point {
            position: DVec3::new(0.5, 0.5, h),
            intensity: DVec3::splat(3.0),
        },
        64,
    );
    assert!((got - want).abs() / want < 0.01, "{got} vs {want}");
}

#[test]
fn uniform_sky_gives_pi_l_on_an_open_plane_and_sun_gives_e_cos() {
    let l = 2.0;
    let got = lit_floor_radiosity(
        LightInput::Sky {
            zenith: DVec3::splat(l),
            horizon: DVec3::splat(l),
            up: DVec3::Z,
        },
        256,
    );
    let want = 0.5 * std::f64::consts::PI * l;
    assert!((got - want).abs() / want < 0.01, "sky: {got} vs {want}");
    let dir = DVec3::new(0.0, -(60f64.to_radians().sin()), -(60f64.to_radians().cos()));
    let got = lit_floor_radiosity(
        LightInput::Directional {
            direction: dir,
            irradiance: DVec3::splat(4.0),
        },
        16,
    );
    let want = 0.5 * 4.0 * 0.5;
    assert!((got - want).abs() / want < 1e-9, "sun: {got} vs {want}");
    // A sun below the horizon lights nothing.
    let got = lit_floor_radiosity(
        LightInput::Directional {
            direction: DVec3::Z,
            irradiance: DVec3::splat(4.0),
        },
        16,
    );
    assert_eq!(got, 0.0);
}

#[test]
fn spot_light_cone_limits_what_it_lights() {
    // Pointing straight down from 1 above the centre with a 10° outer cone:
    // only the middle of the floor is lit, far below the point light's value.
    let spot = LightInput::Spot {
        position: DVec3::new(0.5, 0.5, 1.0),
        direction: -DVec3::Z,
        intensity: DVec3::splat(3.0),
        inner_cone: 5f64.to_radians(),
        outer_cone: 10f64.to_radians(),
    };
    let point = LightInput::Point {
        position: DVec3::new(0.5, 0.5, 1.0),
        intensity: DVec3::splat(3.0),
    };
    let (s, p) = (lit_floor_radiosity(spot, 64), lit_floor_radiosity(point, 64));
    assert!(s > 0.0 && s < 0.2 * p, "spot {s}, point {p}");
}

#[test]
fn scheduled_variant_reaches_the_same_accuracy() {
    let (interleaved, li) = box_error_with(1e-4, Schedule::Interleaved);
    let (scheduled, ls) = box_error_with(1e-4, Schedule::Scheduled);
    println!("interleaved {interleaved:.4} ({li} links), scheduled {scheduled:.4} ({ls} links)");
    assert!(scheduled < 0.02 && (scheduled - interleaved).abs() < 0.01);
}

/// Two facing squares (the lower emits), optionally with a small blocker
/// quad between them; returns the number of shaft proofs.
fn facing_squares(blocker: bool) -> u64 {
    let (mut p, mut t) = floor(4);
    let mut m = vec![0u32; t.len()];
    // The upper square at z = 1, facing down.
    let base = p.len() as u32;
    let (q, tq) = floor(4);
    p.extend(q.iter().map(|v| Vec3::new(v.x, v.y, 1.0)));
    t.extend(tq.iter().map(|x| [x[0] + base, x[2] + base, x[1] + base]));
    m.extend(std::iter::repeat_n(1u32, tq.len()));
    if blocker {
        // A 0.2-wide square at z = 0.5, off to one side.
        let b = p.len() as u32;
        p.extend([
            Vec3::new(0.1, 0.1, 0.5),
            Vec3::new(0.3, 0.1, 0.5),
            Vec3::new(0.3, 0.3, 0.5),
            Vec3::new(0.1, 0.3, 0.5),
        ]);
        t.extend([[b, b + 1, b + 2], [b, b + 2, b + 3]]);
        m.extend([2, 2]);
    }
    let fc = FaceClusters::build(&p, &t, Some(&m), &ClusterParams::default()).unwrap();
    let material = |w: u32| {
        if w == 0 {
            (DVec3::splat(0.5), DVec3::ONE)
        } else {
            (DVec3::splat(0.5), DVec3::ZERO)
        }
    };
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let settings = SolverSettings {
        epsilon: 1e-6,
        ..Default::default()
    };
    let mut solver = Solver::new(
        vec![mesh],
        surfaces(&fc, material),
        Vec::new(),
        2.0,
        settings,
        &NoOcclusion,
    );
    solver.solve(&NoOcclusion, |_| true);
    solver.stats.shafts_proven
}

#[test]
fn shafts_prove_visibility_only_when_no_geometry_is_in_the_way() {
    let open = facing_squares(false);
    let blocked = facing_squares(true);
    println!("shaft proofs: {open} open, {blocked} with a blocker");
    assert!(open > 0, "an empty shaft between facing squares must be proven");
    assert!(blocked < open, "a blocker in the shaft must prevent some proofs");
}

#[test]
fn power_vectors_carry_a_folded_sources_uneven_light() {
    // An L of two unit squares as one surface: x = 0 facing +x, lit by a
    // sun from +x, and y = 0 facing +y, in the dark. A small receiver far
    // off along +x, facing the L, sees only the lit square: its irradiance
    // is b₁ A₁ / (π r²). With the L's mean radiosity and its S the link
    // would carry half of that; the power vector P = Σ b S keeps it.
    let p = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 1.0, 1.0),
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 1.0),
    ];
    // +x normals: (0,0,0),(0,1,0),(0,1,1); +y normals: (0,0,0),(0,0,1),(1,0,1).
    let t = vec![[0, 1, 2], [0, 2, 3], [0, 3, 5], [0, 5, 4]];
    let r = 10.0f32;
    let s = 0.05f32;
    let rp = vec![
        Vec3::new(r, 0.5 - s, 0.5 - s),
        Vec3::new(r, 0.5 - s, 0.5 + s),
        Vec3::new(r, 0.5 + s, 0.5 + s),
        Vec3::new(r, 0.5 + s, 0.5 - s),
    ];
    let rt = vec![[0, 1, 2], [0, 2, 3]]; // facing −x
    let fc = FaceClusters::build(&p, &t, None, &ClusterParams::default()).unwrap();
    let rfc = FaceClusters::build(&rp, &rt, None, &ClusterParams::default()).unwrap();
    assert_eq!(fc.surfaces.len(), 1);
    let meshes = vec![
        MeshInput {
            positions: &p,
            triangles: &t,
            clusters: &fc,
        },
        MeshInput {
            positions: &rp,
            triangles: &rt,
            clusters: &rfc,
        },
    ];
    let surf = |mesh: u32, rho: f64| SurfaceInput {
        mesh,
        surface: 0,
        world_from_object: DMat4::IDENTITY,
        reflectance: DVec3::splat(rho),
        emission: DVec3::ZERO,
    };
    let sun = LightInput::Directional {
        direction: DVec3::NEG_X,
        irradiance: DVec3::ONE,
    };
    let settings = SolverSettings {
        epsilon: 1e-3,
        ..Default::default()
    };
    let mut solver = Solver::new(
        meshes,
        vec![surf(0, 0.5), surf(1, 0.5)],
        vec![sun],
        12.0,
        settings,
        &NoOcclusion,
    );
    solver.solve(&NoOcclusion, |_| true);
    // The lit square: b₁ = ρ E₀ = 0.5; the dark one, facing it across the
    // L's inner corner, gets ρ × 0.2 × 0.5 ≈ 0.05 (perpendicular unit
    // squares sharing an edge have a form factor of 0.2) and the receiver's
    // faint light. The receiver's irradiance, exactly: each face's
    // radiosity times its point-to-polygon form factor at the receiver.
    let faces = solver.face_radiosity(0);
    let (lit, dark): (Vec<_>, Vec<_>) = faces.iter().partition(|f| f.1.x > 0.0);
    let mean = |v: &[&(u32, DVec3, DVec3)]| v.iter().map(|f| f.2.x).sum::<f64>() / v.len() as f64;
    let (b_lit, b_dark) = (mean(&lit), mean(&dark));
    assert!((b_lit - 0.5).abs() < 0.02, "lit square {b_lit}");
    assert!((b_dark - 0.05).abs() < 0.01, "dark square {b_dark}");
    let y = DVec3::new(r as f64, 0.5, 0.5);
    let square = |o: DVec3, u: DVec3, v: DVec3| hrsolver::sampling::Polygon::rectangle(o, u, v);
    let lit_sq = square(DVec3::ZERO, DVec3::Y, DVec3::Z);
    let dark_sq = square(DVec3::ZERO, DVec3::Z, DVec3::X);
    let f = |p: &hrsolver::sampling::Polygon| {
        (-DVec3::X)
            .dot(hrsolver::transfer::polygon_irradiance_vector(y, p))
            .max(0.0)
    };
    let want_e = b_lit * f(&lit_sq) + b_dark * f(&dark_sq);
    let got_e = solver.surface_radiosity(1).x / 0.5;
    assert!(
        (got_e - want_e).abs() < 0.03 * want_e,
        "receiver irradiance {got_e:.4e}, want {want_e:.4e}"
    );
}

/// Blocks segments that cross the square [0.35, 0.65]² at z = 0.5.
struct SquareBlocker;

impl hrsolver::transfer::Visibility for SquareBlocker {
    fn visible(&self, a: DVec3, b: DVec3) -> bool {
        if (a.z - 0.5) * (b.z - 0.5) >= 0.0 {
            return true;
        }
        let t = (0.5 - a.z) / (b.z - a.z);
        let p = a + (b - a) * t;
        !(0.35..=0.65).contains(&p.x) || !(0.35..=0.65).contains(&p.y)
    }
}

#[test]
fn final_gather_resolves_a_shadow_at_the_vertices() {
    // A floor under a point light, a square blocker casting a shadow from
    // 0.2 to 0.8 on each axis. Solved coarsely (ε = 1e-2), the vertices'
    // radiosity averaged from their faces blurs the shadow edge; the final
    // gather evaluates the light at each vertex and matches the exact
    // ρ I cos θ / r² (or 0 in the shadow).
    let k = 16;
    let (p, t) = floor(k);
    let fc = FaceClusters::build(&p, &t, None, &ClusterParams::default()).unwrap();
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let light_at = DVec3::new(0.5, 0.5, 1.0);
    let light = LightInput::Point {
        position: light_at,
        intensity: DVec3::ONE,
    };
    let surfs = surfaces(&fc, |_| (DVec3::splat(0.5), DVec3::ZERO));
    let settings = SolverSettings {
        epsilon: 1e-2,
        ..Default::default()
    };
    let mut solver = Solver::new(vec![mesh], surfs, vec![light], 2.0, settings, &SquareBlocker);
    solver.solve(&SquareBlocker, |_| true);
    // Per vertex: the exact value, the face average, the final gather.
    let faces = solver.face_radiosity(0);
    let mut sum = vec![(0.0f64, 0.0f64); p.len()];
    for (f, sn, b) in &faces {
        for &v in &t[*f as usize] {
            sum[v as usize].0 += b.x * sn.length();
            sum[v as usize].1 += sn.length();
        }
    }
    let face_of: Vec<u32> = (0..p.len())
        .map(|v| t.iter().position(|tri| tri.contains(&(v as u32))).unwrap() as u32)
        .collect();
    let points: Vec<GatherPoint> = (0..p.len())
        .map(|v| GatherPoint {
            surface: 0,
            face: face_of[v],
            position: p[v].as_dvec3(),
            normal: DVec3::Z,
        })
        .collect();
    let (gathered, rays) = solver.final_gather(&points, 4, &SquareBlocker);
    assert!(rays > 0);
    let (mut err_avg, mut err_fg, mut total) = (0.0, 0.0, 0.0);
    for v in 0..p.len() {
        let y = p[v].as_dvec3();
        let d = light_at - y;
        let exact = if hrsolver::transfer::Visibility::visible(&SquareBlocker, y, light_at) {
            0.5 * d.z / d.length().powi(3)
        } else {
            0.0
        };
        err_avg += (sum[v].0 / sum[v].1 - exact).abs();
        err_fg += (gathered[v].x - exact).abs();
        total += exact;
    }
    let (err_avg, err_fg) = (err_avg / total, err_fg / total);
    eprintln!("mean vertex error: face average {err_avg:.4}, final gather {err_fg:.2e}");
    assert!(err_fg < 0.01, "final gather: mean error {err_fg}");
    assert!(
        err_fg < 0.25 * err_avg,
        "final gather {err_fg} against face average {err_avg}"
    );
}

#[test]
fn final_gather_keeps_the_furnace_uniform_up_to_the_corners() {
    // Every vertex of the closed box, corners included, must still give
    // B = E / (1 − ρ) when its light is gathered afresh at the vertex.
    let (p, t, m) = box_mesh(3);
    let fc = FaceClusters::build(&p, &t, Some(&m), &ClusterParams::default()).unwrap();
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let surfs = surfaces(&fc, |_| (DVec3::splat(0.5), DVec3::ONE));
    let settings = SolverSettings {
        epsilon: 1e-5,
        ..Default::default()
    };
    let mut solver = Solver::new(vec![mesh], surfs, Vec::new(), 2.0, settings, &NoOcclusion);
    solver.solve(&NoOcclusion, |_| true);
    let mut points = Vec::new();
    for (s, surf) in fc.surfaces.iter().enumerate() {
        for &f in fc.faces(surf.root) {
            let [a, b, c] = t[f as usize].map(|v| p[v as usize].as_dvec3());
            let normal = (b - a).cross(c - a).normalize();
            for v in t[f as usize] {
                points.push(GatherPoint {
                    surface: s as u32,
                    face: f,
                    position: p[v as usize].as_dvec3(),
                    normal,
                });
            }
        }
    }
    let (b, _) = solver.final_gather(&points, 16, &NoOcclusion);
    let worst = b.iter().map(|b| (b.x - 2.0).abs() / 2.0).fold(0.0, f64::max);
    eprintln!("furnace final gather: worst vertex off by {worst:.2e}");
    assert!(worst < 0.01, "worst vertex off by {worst}");
}

/// Lambert's form factor from a differential area at `y` (unit normal
/// `n`) to the convex polygon `poly` wholly above its horizon: written out
/// here, apart from the solver's own polygon code.
fn lambert(y: DVec3, n: DVec3, poly: &[DVec3]) -> f64 {
    let mut sum = 0.0;
    for i in 0..poly.len() {
        let (a, b) = ((poly[i] - y).normalize(), (poly[(i + 1) % poly.len()] - y).normalize());
        let c = a.cross(b);
        sum += c.length().atan2(a.dot(b)) * n.dot(c.normalize());
    }
    sum.abs() / std::f64::consts::TAU
}

#[test]
fn final_gather_integrates_a_near_wall_of_many_faces_exactly() {
    // An emitting wall of 8 × 8 quads (128 faces, more than a near source
    // is integrated face by face) standing on a grey floor. At points on
    // the floor the gather must give ρ times the exact form factor to the
    // wall: the wall's cluster tree is opened towards the point. Four
    // point samples of the whole wall there were biased low by their
    // regularisation, by up to a third next to the wall.
    // The wall: `floor(8)` turned to face +x (x = 0, y and z in [0, 1]).
    let (p, mut t) = floor(8);
    let mut p: Vec<Vec3> = p.into_iter().map(|v| Vec3::new(v.z, v.x, v.y)).collect();
    let mut m: Vec<u32> = vec![0; t.len()];
    let f0 = p.len() as u32;
    // The floor y = 0, x and z in [0, 1], facing +y.
    p.extend([
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 1.0),
        Vec3::new(0.0, 0.0, 1.0),
    ]);
    t.push([f0, f0 + 3, f0 + 2]);
    t.push([f0, f0 + 2, f0 + 1]);
    m.extend([1, 1]);
    let fc = FaceClusters::build(&p, &t, Some(&m), &ClusterParams::default()).unwrap();
    assert_eq!(fc.surfaces.len(), 2);
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let surfs = surfaces(&fc, |mat| {
        if mat == 0 {
            (DVec3::ZERO, DVec3::ONE)
        } else {
            (DVec3::splat(0.5), DVec3::ZERO)
        }
    });
    let floor = surfs.iter().position(|s| s.emission == DVec3::ZERO).unwrap() as u32;
    // Coarse on purpose: the wall's one link to the floor stays whole, so
    // the gather meets all 128 faces as one source.
    let settings = SolverSettings {
        epsilon_start: 1.0,
        epsilon: 1.0,
        ..Default::default()
    };
    let mut solver = Solver::new(vec![mesh], surfs, Vec::new(), 2.0, settings, &NoOcclusion);
    solver.solve(&NoOcclusion, |_| true);
    assert!(solver.link_count() <= 4, "{} links", solver.link_count());
    let wall = [
        DVec3::ZERO,
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(0.0, 1.0, 1.0),
        DVec3::new(0.0, 0.0, 1.0),
    ];
    let xs = [0.01, 0.03, 0.1, 0.3, 0.6, 0.9];
    let points: Vec<GatherPoint> = xs
        .iter()
        .map(|&x| GatherPoint {
            surface: floor,
            // Either floor triangle holds the line z = 0.5 for x < 0.5.
            face: if x < 0.5 {
                t.len() as u32 - 2
            } else {
                t.len() as u32 - 1
            },
            position: DVec3::new(x, 0.0, 0.5),
            normal: DVec3::Y,
        })
        .collect();
    for reuse in [false, true] {
        let (b, _) = solver.final_gather_with(&points, 4, &NoOcclusion, reuse);
        for (q, got) in points.iter().zip(&b) {
            let exact = 0.5 * lambert(q.position, DVec3::Y, &wall);
            let rel = got.x / exact - 1.0;
            eprintln!(
                "x {:.2}: gathered {:.5}, exact {exact:.5} ({rel:+.2e})",
                q.position.x, got.x
            );
            assert!(
                rel.abs() < 2e-3,
                "reuse {reuse}, x {}: {} against {exact}",
                q.position.x,
                got.x
            );
        }
    }
}

#[test]
fn a_linear_push_follows_the_fall_off_across_a_coarse_link() {
    // A floor of 16 × 16 quads under a small emitting square off to one
    // side, solved coarsely (ε 1e-2) so that few links carry the light:
    // children that take their parent's linear field (its links' gradient)
    // follow the fall-off across the floor; the constant push gives every
    // child its parent's mean. Measured against Lambert's formula at each
    // face's centroid.
    // The floor: `floor(16)` turned to face +y (y = 0, x and z in [0, 1]).
    let (p, mut t) = floor(16);
    let mut p: Vec<Vec3> = p.into_iter().map(|v| Vec3::new(v.y, v.z, v.x)).collect();
    let mut m: Vec<u32> = vec![0; t.len()];
    // The lamp: a 0.1 square at height 1 above the floor's corner, facing down.
    let l0 = p.len() as u32;
    let (lo, hi, h) = (-0.05f32, 0.05f32, 1.0f32);
    p.extend([
        Vec3::new(lo, h, lo),
        Vec3::new(hi, h, lo),
        Vec3::new(hi, h, hi),
        Vec3::new(lo, h, hi),
    ]);
    t.push([l0, l0 + 1, l0 + 2]);
    t.push([l0, l0 + 2, l0 + 3]);
    m.extend([1, 1]);
    let fc = FaceClusters::build(&p, &t, Some(&m), &ClusterParams::default()).unwrap();
    let floor = fc.surfaces.iter().position(|s| s.material == 0).unwrap();
    let lamp: Vec<DVec3> = (0..4).map(|i| p[l0 as usize + i].as_dvec3()).collect();
    let mean_error = |linear: bool| {
        let mesh = MeshInput {
            positions: &p,
            triangles: &t,
            clusters: &fc,
        };
        let surfs = surfaces(&fc, |mat| {
            if mat == 0 {
                (DVec3::splat(0.5), DVec3::ZERO)
            } else {
                (DVec3::ZERO, DVec3::splat(10.0))
            }
        });
        let settings = SolverSettings {
            epsilon: 1e-2,
            linear_push: linear,
            ..Default::default()
        };
        let mut solver = Solver::new(vec![mesh], surfs, Vec::new(), 2.0, settings, &NoOcclusion);
        solver.solve(&NoOcclusion, |_| true);
        let (mut err, mut total) = (0.0, 0.0);
        for (f, _, b) in solver.face_radiosity(floor) {
            let c = t[f as usize].iter().map(|&v| p[v as usize].as_dvec3()).sum::<DVec3>() / 3.0;
            let exact = 0.5 * 10.0 * lambert(c, DVec3::Y, &lamp);
            err += (b.x - exact).abs();
            total += exact;
        }
        err / total
    };
    let (lin, constant) = (mean_error(true), mean_error(false));
    eprintln!("mean face error: linear push {lin:.4}, constant push {constant:.4}");
    // Measured: 0.147 against 0.203.
    assert!(lin < 0.8 * constant, "linear {lin} against constant {constant}");
}

#[test]
fn budgets_stop_refinement_gracefully_and_say_so() {
    // The coloured box refined to ε = 1e-5 needs thousands of links; with
    // a budget of a few hundred links, or of a few hundred kilobytes,
    // refinement stops there, the stats say so, and the solution is still
    // a finite, energy-bounded answer.
    let (p, t, m) = box_mesh(8);
    let fc = FaceClusters::build(&p, &t, Some(&m), &ClusterParams::default()).unwrap();
    let run = |settings: SolverSettings| {
        let mesh = MeshInput {
            positions: &p,
            triangles: &t,
            clusters: &fc,
        };
        let surfs = surfaces(&fc, |mat| {
            if mat == 1 {
                (DVec3::splat(0.5), DVec3::splat(10.0))
            } else {
                (DVec3::splat(0.5), DVec3::ZERO)
            }
        });
        let mut solver = Solver::new(vec![mesh], surfs, Vec::new(), 2.0, settings, &NoOcclusion);
        solver.solve(&NoOcclusion, |_| true);
        let power: f64 = (0..fc.surfaces.len()).map(|s| solver.surface_radiosity(s).x).sum();
        (
            solver.stats.budget_hit,
            solver.link_count(),
            solver.memory_bytes(),
            power,
        )
    };
    let fine = SolverSettings {
        epsilon: 1e-5,
        ..Default::default()
    };
    let (hit, links, bytes, power) = run(fine);
    assert!(!hit);
    assert!(links > 2000, "{links}");
    let (hit, few, _, p_links) = run(SolverSettings { max_links: 300, ..fine });
    assert!(hit && few <= 300 + 16, "{few} links");
    let budget = bytes / 4;
    let (hit, _, small, p_bytes) = run(SolverSettings {
        max_bytes: budget,
        ..fine
    });
    assert!(hit && small <= budget * 2, "{small} bytes against a budget of {budget}");
    for p in [p_links, p_bytes] {
        assert!(
            p.is_finite() && p > 0.3 * power && p < 1.5 * power,
            "{p} against {power}"
        );
    }
}

/// A step-shaped sheet (a floor, a wall rising from its edge, and a top
/// plate running on from the wall's top, one connected surface) under a
/// uniform sky. The top plate sees nothing but the sky, so its radiosity
/// is exactly ρ π L; the floor and the wall light each other. A curved
/// cluster's link to itself spreads its light evenly over the cluster, so
/// a self-link kept on the whole step gave the top plate the corner's
/// light: on the 2CylinderEngine, fully open points were up to 63% too
/// bright. Self-links of folded clusters are now refined as links into
/// folded receivers are (by the curvature weight). The coarse ε is what
/// kept the step's self-link before: at ε 0.5 the top plate was 11.7%
/// over ρπL; at 0.03 and finer that self-link was opened either way.
#[test]
fn a_folds_light_onto_itself_stays_where_the_fold_is() {
    let k = 6;
    // The profile in (x, y); the sheet runs along z from 0 to 1.
    let mut profile = Vec::new();
    for i in 0..=k {
        profile.push((i as f32 / k as f32, 0.0));
    }
    for i in 1..=k {
        profile.push((1.0, i as f32 / k as f32));
    }
    for i in 1..=k {
        profile.push((1.0 + i as f32 / k as f32, 1.0));
    }
    let mut p = Vec::new();
    for &(x, y) in &profile {
        for j in 0..=k {
            p.push(Vec3::new(x, y, j as f32 / k as f32));
        }
    }
    let at = |i: usize, j: usize| (i * (k + 1) + j) as u32;
    let mut t = Vec::new();
    for i in 0..profile.len() - 1 {
        for j in 0..k {
            let (a, b, c, d) = (at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j));
            t.push([a, b, c]);
            t.push([a, c, d]);
        }
    }
    let fc = FaceClusters::build(&p, &t, None, &ClusterParams::default()).unwrap();
    assert_eq!(fc.surfaces.len(), 1);
    let mesh = MeshInput {
        positions: &p,
        triangles: &t,
        clusters: &fc,
    };
    let rho = 0.8;
    let l = 1.0;
    let surfs = surfaces(&fc, |_| (DVec3::splat(rho), DVec3::ZERO));
    let sky = LightInput::Sky {
        zenith: DVec3::splat(l),
        horizon: DVec3::splat(l),
        up: DVec3::Y,
    };
    let want = rho * std::f64::consts::PI * l;
    for eps in [0.5, 0.2, 3e-2] {
        let settings = SolverSettings {
            epsilon: eps,
            ..Default::default()
        };
        let mut solver = Solver::new(vec![mesh], surfs.clone(), vec![sky], 2.0, settings, &NoOcclusion);
        solver.solve(&NoOcclusion, |_| true);
        let top: Vec<f64> = solver
            .face_radiosity(0)
            .into_iter()
            .filter(|&(f, n, _)| {
                let c = t[f as usize].iter().map(|&v| p[v as usize].x).sum::<f32>() / 3.0;
                c > 1.0 && n.y > 0.0
            })
            .map(|(_, _, b)| b.x)
            .collect();
        assert_eq!(top.len(), 2 * k * k);
        let worst = top.iter().map(|b| (b - want).abs() / want).fold(0.0, f64::max);
        println!("ε {eps}: top plate worst {:+.3}%", 100.0 * worst);
        assert!(
            worst < 1e-3,
            "ε {eps}: the open top plate is {:.2}% off ρπL",
            100.0 * worst
        );
    }
}
