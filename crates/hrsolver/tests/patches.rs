//! Patch refinement in the solver: a floor of long, thin triangles under a
//! point light whose half is shadowed by an (analytic) blocker. Refinement
//! goes below the triangles at the shadow boundary, the output mesh is
//! conforming, and the shadow's edge is resolved where input triangles
//! alone blur it across their length.

use std::collections::HashMap;

use facecluster::{ClusterParams, FaceClusters};
use glam::{DMat4, DVec3, Vec3};
use hrsolver::hierarchical::{LightInput, MeshInput, RefinedSurface, Solver, SolverSettings, SurfaceInput};
use hrsolver::transfer::Visibility;
use patchmesh::SplitRule;

/// A half-plane blocker at z = 0.5 over x < 0.5: with the light straight
/// above x = 0.5, it shadows the floor's x < 0.5 half.
struct HalfBlocker;

impl Visibility for HalfBlocker {
    fn visible(&self, a: DVec3, b: DVec3) -> bool {
        let (za, zb) = (a.z - 0.5, b.z - 0.5);
        if za * zb >= 0.0 {
            return true;
        }
        let t = za / (za - zb);
        let p = a + (b - a) * t;
        !(p.x < 0.5)
    }
}

/// The unit floor as `2n` slivers spanning it in x, so the shadow
/// boundary x = 0.5 crosses every one of them (aspect about n).
fn sliver_floor(n: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    for i in 0..=n {
        let y = i as f32 / n as f32;
        p.push(Vec3::new(0.0, y, 0.0));
        p.push(Vec3::new(1.0, y, 0.0));
    }
    let mut t = Vec::new();
    for i in 0..n {
        let (a, b, c, d) = (2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3);
        t.push([a, b, d]);
        t.push([a, d, c]);
    }
    (p, t)
}

const LIGHT: DVec3 = DVec3::new(0.5, 0.5, 1.0);
const RHO: f64 = 0.5;

/// Radiosity of the floor at `x`: ρ × point-light irradiance where lit.
fn exact(x: DVec3) -> f64 {
    if x.x < 0.5 {
        return 0.0;
    }
    let d = LIGHT - x;
    let r2 = d.length_squared();
    RHO * (d.z / r2.sqrt()) / r2
}

struct Bake {
    patches: usize,
    budget_hit: bool,
    bytes: usize,
    refined: Option<RefinedSurface>,
    faces: Vec<(u32, DVec3, DVec3)>,
    corners: Vec<hrsolver::hierarchical::FaceCorners>,
}

fn bake(p: &[Vec3], t: &[[u32; 3]], rule: Option<SplitRule>) -> Bake {
    bake_within(p, t, rule, SolverSettings::default().max_bytes)
}

fn bake_within(p: &[Vec3], t: &[[u32; 3]], rule: Option<SplitRule>, max_bytes: usize) -> Bake {
    bake_seen(p, t, rule, max_bytes, &HalfBlocker, LIGHT)
}

/// Nothing between the light and the floor.
struct Open;

impl Visibility for Open {
    fn visible(&self, _: DVec3, _: DVec3) -> bool {
        true
    }
}

/// A unit point light at `position`.
fn point_light(position: DVec3) -> LightInput {
    LightInput::Point {
        position,
        intensity: DVec3::ONE,
    }
}

/// The floor (ρ = `RHO`) under `light`, solved.
fn solved_floor<'a>(
    p: &'a [Vec3],
    t: &'a [[u32; 3]],
    fc: &'a FaceClusters,
    settings: SolverSettings,
    vis: &impl Visibility,
    light: LightInput,
) -> Solver<'a> {
    solved_floor_lit(p, t, fc, settings, vis, vec![light])
}

/// [`solved_floor`] under several lights.
fn solved_floor_lit<'a>(
    p: &'a [Vec3],
    t: &'a [[u32; 3]],
    fc: &'a FaceClusters,
    settings: SolverSettings,
    vis: &impl Visibility,
    lights: Vec<LightInput>,
) -> Solver<'a> {
    let mesh = MeshInput {
        positions: p,
        triangles: t,
        clusters: fc,
    };
    let surf = SurfaceInput {
        mesh: 0,
        surface: 0,
        world_from_object: DMat4::IDENTITY,
        reflectance: DVec3::splat(RHO),
        emission: DVec3::ZERO,
    };
    let mut solver = Solver::new(vec![mesh], vec![surf], lights, 1.0, settings, vis);
    solver.solve(vis, |_| true);
    solver
}

fn bake_seen(
    p: &[Vec3],
    t: &[[u32; 3]],
    rule: Option<SplitRule>,
    max_bytes: usize,
    vis: &impl Visibility,
    light: DVec3,
) -> Bake {
    let fc = FaceClusters::build(p, t, None, &ClusterParams::default()).unwrap();
    assert_eq!(fc.surfaces.len(), 1);
    let settings = SolverSettings {
        epsilon: 1e-4,
        patches: rule,
        max_bytes,
        ..Default::default()
    };
    let solver = solved_floor(p, t, &fc, settings, vis, point_light(light));
    Bake {
        patches: solver.stats.patches,
        budget_hit: solver.stats.budget_hit,
        bytes: solver.memory_bytes(),
        refined: solver.refined_surface(0),
        faces: solver.face_radiosity(0),
        corners: solver.face_corners(0),
    }
}

/// Output triangles as (positions, radiosity at vertices: the area-weighted
/// mean over the triangles around each vertex of their corner values, as
/// the baker outputs).
fn output(p: &[Vec3], t: &[[u32; 3]], b: &Bake) -> Vec<([DVec3; 3], [f64; 3])> {
    output_with(p, t, b, true)
}

/// [`output`]; without `corners`, each triangle counts with its mean (the
/// baker before corner fields).
fn output_with(p: &[Vec3], t: &[[u32; 3]], b: &Bake, corners: bool) -> Vec<([DVec3; 3], [f64; 3])> {
    let pick = |c: [DVec3; 3], mean: DVec3| if corners { c.map(|x| x.x) } else { [mean.x; 3] };
    let tris: Vec<([u32; 3], DVec3, [f64; 3])> = match &b.refined {
        Some(r) => r
            .triangles
            .iter()
            .map(|x| (x.vertices, x.sum_normal, pick(x.corners, x.radiosity)))
            .collect(),
        None => b
            .faces
            .iter()
            .zip(&b.corners)
            .map(|(&(f, sn, r), c)| (t[f as usize], sn, pick(c.corners, r)))
            .collect(),
    };
    let pos = |v: u32| match &b.refined {
        Some(r) if v >= r.first_new_vertex => r.new_positions[(v - r.first_new_vertex) as usize],
        _ => p[v as usize].as_dvec3(),
    };
    let mut acc: HashMap<u32, (f64, f64)> = HashMap::new();
    for (vs, sn, r) in &tris {
        for (&v, r) in vs.iter().zip(r) {
            let e = acc.entry(v).or_default();
            e.0 += r * sn.length();
            e.1 += sn.length();
        }
    }
    tris.iter()
        .map(|(vs, _, _)| (vs.map(pos), vs.map(|v| acc[&v].0 / acc[&v].1)))
        .collect()
}

/// Area-weighted mean absolute error of the interpolated output against the
/// exact radiosity, sampled on a grid inside every output triangle.
fn error(out: &[([DVec3; 3], [f64; 3])]) -> f64 {
    error_against(out, exact)
}

fn error_against(out: &[([DVec3; 3], [f64; 3])], exact: impl Fn(DVec3) -> f64) -> f64 {
    let (mut err, mut area) = (0.0, 0.0);
    for (x, b) in out {
        let a = (x[1] - x[0]).cross(x[2] - x[0]).length() * 0.5;
        let n = 6;
        for i in 0..n {
            for j in 0..n - i {
                let (u, v) = ((i as f64 + 1.0 / 3.0) / n as f64, (j as f64 + 1.0 / 3.0) / n as f64);
                let w = 1.0 - u - v;
                let y = x[0] * w + x[1] * u + x[2] * v;
                let got = b[0] * w + b[1] * u + b[2] * v;
                err += (got - exact(y)).abs() * a;
                area += a;
            }
        }
    }
    err / area
}

#[test]
fn shadow_boundaries_are_refined_below_the_triangles() {
    let (p, t) = sliver_floor(16);
    let off = bake(&p, &t, None);
    let bsp = bake(&p, &t, Some(SplitRule::default()));
    let reg = bake(&p, &t, Some(SplitRule::Regular));
    assert_eq!(off.patches, 0);
    assert!(off.refined.is_none());
    assert!(
        bsp.patches > 0 && reg.patches > 0,
        "patches: bsp {}, regular {}",
        bsp.patches,
        reg.patches
    );
    let r = bsp.refined.as_ref().unwrap();
    // Every refined output vertex lies on the floor; output covers it once.
    let out = output(&p, &t, &bsp);
    let area: f64 = out
        .iter()
        .map(|(x, _)| (x[1] - x[0]).cross(x[2] - x[0]).length() * 0.5)
        .sum();
    assert!((area - 1.0).abs() < 1e-9, "output area {area}");
    assert!(r.new_positions.iter().all(|x| x.z == 0.0 && x.x >= 0.0 && x.x <= 1.0));
    // Conforming: interior edges are shared by exactly two triangles.
    let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
    for tr in &r.triangles {
        for k in 0..3 {
            let (a, b) = (tr.vertices[k], tr.vertices[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let pos = |v: u32| {
        if v >= r.first_new_vertex {
            r.new_positions[(v - r.first_new_vertex) as usize]
        } else {
            p[v as usize].as_dvec3()
        }
    };
    for (&(a, b), &c) in &edges {
        let on_border = |x: DVec3| x.x == 0.0 || x.x == 1.0 || x.y == 0.0 || x.y == 1.0;
        let (pa, pb) = (pos(a), pos(b));
        let border = on_border(pa) && on_border(pb) && (pa.x == pb.x || pa.y == pb.y);
        assert!(
            c == 2 || (c == 1 && border),
            "edge {a}-{b} ({pa:?}, {pb:?}) has {c} triangles"
        );
    }
    // The shadow's edge, resolved.
    let (e_off, e_bsp, e_reg) = (error(&output(&p, &t, &off)), error(&out), error(&output(&p, &t, &reg)));
    println!(
        "mean abs error: off {e_off:.4}, bsp {e_bsp:.4} ({} patches), regular {e_reg:.4} ({} patches)",
        bsp.patches, reg.patches
    );
    assert!(e_bsp < 0.5 * e_off, "BSP {e_bsp} against {e_off} without patches");
}

#[test]
fn corner_fields_follow_the_light_across_each_triangle() {
    // The baker's vertex value is the mean over the triangles around it of
    // each one's linear field at that corner. Taking each triangle's mean
    // instead smears the fall-off under the light and the shadow's edge
    // over the triangles beside each vertex.
    let (p, t) = sliver_floor(16);
    // Off to one side, so that the light falls off along each sliver.
    let side = DVec3::new(-0.25, 0.5, 0.5);
    let lit = |x: DVec3| {
        let d = side - x;
        let r2 = d.length_squared();
        RHO * (d.z / r2.sqrt()) / r2
    };
    let max = SolverSettings::default().max_bytes;
    // (case, bake, truth, largest ratio of corner to mean error): patches
    // fine enough to follow the fall-off leave corners little to add.
    for (name, b, exact, ratio) in [
        (
            "unshadowed floor",
            bake_seen(&p, &t, None, max, &Open, side),
            &lit as &dyn Fn(DVec3) -> f64,
            0.65,
        ),
        (
            "unshadowed floor, BSP patches",
            bake_seen(&p, &t, Some(SplitRule::default()), max, &Open, side),
            &lit,
            1.01,
        ),
    ] {
        let means = error_against(&output_with(&p, &t, &b, false), exact);
        let corners = error_against(&output(&p, &t, &b), exact);
        println!("{name}: mean abs error {means:.4} with triangle means, {corners:.4} with corner fields");
        assert!(
            corners < ratio * means,
            "{name}: corners {corners} against means {means}"
        );
    }
}

#[test]
fn patch_refinement_is_deterministic() {
    let (p, t) = sliver_floor(8);
    let a = bake(&p, &t, Some(SplitRule::default()));
    let b = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| bake(&p, &t, Some(SplitRule::default())));
    assert_eq!(a.refined, b.refined);
    assert_eq!(a.faces, b.faces);
}

#[test]
fn the_memory_budget_counts_the_patch_meshes() {
    let (p, t) = sliver_floor(16);
    let free = bake(&p, &t, Some(SplitRule::default()));
    assert!(!free.budget_hit);
    let budget = free.bytes / 2;
    let tight = bake_within(&p, &t, Some(SplitRule::default()), budget);
    assert!(
        tight.budget_hit,
        "a budget of half the free solve's {} bytes stops refinement",
        free.bytes
    );
    assert!(tight.patches < free.patches);
    // Within the budget up to the vectors' spare capacity.
    assert!(
        tight.bytes < budget * 2,
        "{} bytes against a budget of {budget}",
        tight.bytes
    );
}

/// Points inside, on the corners and on the edges of every output
/// triangle of surface 0 (moved a thousandth of the way in, as the baker
/// does: they belong to this triangle's element), each with the value the
/// triangle's own corners interpolate there (red channel).
fn detail_points(solver: &Solver, p: &[Vec3], t: &[[u32; 3]]) -> (Vec<hrsolver::hierarchical::GatherPoint>, Vec<f64>) {
    let r = solver.refined_surface(0);
    let tris: Vec<(u32, [DVec3; 3], [f64; 3])> = match &r {
        Some(r) => r
            .triangles
            .iter()
            .map(|x| {
                let pos = |v: u32| {
                    if v >= r.first_new_vertex {
                        r.new_positions[(v - r.first_new_vertex) as usize]
                    } else {
                        p[v as usize].as_dvec3()
                    }
                };
                (x.face, x.vertices.map(pos), x.corners.map(|c| c.x))
            })
            .collect(),
        None => solver
            .face_corners(0)
            .iter()
            .zip(solver.face_radiosity(0))
            .map(|(c, (f, _, _))| {
                (
                    f,
                    t[f as usize].map(|v| p[v as usize].as_dvec3()),
                    c.corners.map(|c| c.x),
                )
            })
            .collect(),
    };
    let mut points = Vec::new();
    let mut fields = Vec::new();
    for (f, x, b) in &tris {
        // Inside, and on the corners and edges (moved a thousandth of the
        // way in, as the baker does: they belong to this triangle's element).
        let at = [
            (0.2, 0.2),
            (0.6, 0.2),
            (0.2, 0.6),
            (0.0, 0.0),
            (1.0, 0.0),
            (0.0, 1.0),
            (0.5, 0.0),
            (0.5, 0.5),
        ];
        let centre = (1.0 / 3.0, 1.0 / 3.0);
        for (u, v) in at {
            let (u, v): (f64, f64) = (u + (centre.0 - u) * 1e-3, v + (centre.1 - v) * 1e-3);
            let w = 1.0 - u - v;
            points.push(hrsolver::hierarchical::GatherPoint {
                surface: 0,
                face: *f,
                position: x[0] * w + x[1] * u + x[2] * v,
                normal: DVec3::Z,
            });
            fields.push(b[0] * w + b[1] * u + b[2] * v);
        }
    }
    (points, fields)
}

/// The relative mean abs. error against `exact` at the points of the
/// triangles' own fields and of the fields with the detail's changes.
fn detail_errors(
    points: &[hrsolver::hierarchical::GatherPoint],
    fields: &[f64],
    delta: &[DVec3],
    exact: impl Fn(DVec3) -> f64,
) -> (f64, f64) {
    let (mut before, mut after, mut sum) = (0.0, 0.0, 0.0);
    for ((pt, f), d) in points.iter().zip(fields).zip(delta) {
        let e = exact(pt.position);
        before += (f - e).abs();
        after += (f + d.x - e).abs();
        sum += e;
    }
    (before / sum, after / sum)
}

/// Shadow detail: at points of the output triangles (inside, on corners
/// and edges), each triangle's own corner field plus
/// [`Solver::shadow_detail`] is the exact radiosity
/// under a point light whose shadow edge crosses the triangles (one ray per
/// point: a point light is exact), where the field alone blurs the edge
/// across the triangles.
#[test]
fn shadow_detail_puts_the_exact_shadow_inside_the_elements() {
    let (p, t) = sliver_floor(8);
    let fc = FaceClusters::build(&p, &t, None, &ClusterParams::default()).unwrap();
    let settings = SolverSettings {
        epsilon: 1e-2,
        ..Default::default()
    };
    let vis = HalfBlocker;
    let solver = solved_floor(&p, &t, &fc, settings, &vis, point_light(LIGHT));
    let (points, fields) = detail_points(&solver, &p, &t);
    let (delta, _) = solver.shadow_detail(&points, &[], &[], 1, &vis);
    let (before, after) = detail_errors(&points, &fields, &delta, exact);
    eprintln!("field alone {before:.4}, with the detail {after:.4} (relative mean abs. error)");
    assert!(before > 0.02, "the field alone blurs the edge: {before}");
    assert!(after < 1e-3, "{after} against {before}");
}

/// A wall of height [`WALL`] along the floor's edge x = 0 (infinite in y),
/// standing on the floor's side x ≤ 0.
struct Wall;

const WALL: f64 = 0.5;

impl Visibility for Wall {
    fn visible(&self, a: DVec3, b: DVec3) -> bool {
        if a.x * b.x >= 0.0 {
            return true;
        }
        let t = a.x / (a.x - b.x);
        let z = a.z + (b.z - a.z) * t;
        !(0.0..=WALL).contains(&z)
    }
}

/// A uniform sky of radiance 1, the zenith along +z.
const UNIFORM_SKY: LightInput = LightInput::Sky {
    zenith: DVec3::ONE,
    horizon: DVec3::ONE,
    up: DVec3::Z,
};

/// The floor's exact radiosity under [`UNIFORM_SKY`] at `x`, beside the
/// [`Wall`]: the sky but for the part of the cosine-weighted hemisphere the
/// wall hides, `(1 − x / √(x² + h²)) / 2`.
fn under_wall(x: DVec3) -> f64 {
    let d = x.x.max(1e-9);
    RHO * std::f64::consts::PI * (1.0 - 0.5 * (1.0 - d / (d * d + WALL * WALL).sqrt()))
}

/// The shadow detail's sky under a wall against the exact irradiance: a
/// point at distance x from an infinitely long wall of height h sees the
/// uniform sky but for `(1 − x / √(x² + h²)) / 2` of its cosine-weighted
/// hemisphere, and the floor's sky links are partly visible. With four
/// times as many directions there the detail is within 2% of the exact
/// radiosity (measured 1.11% since the directions' radial coordinate moved
/// up by half a stratum, `Solver::light_irradiance`; 1.04% before,
/// when the count followed each point's own first directions; 1.64% with
/// a rotation per point). At 32 directions 1.70%, the field alone 4.25%.
#[test]
fn a_partly_hidden_sky_takes_more_directions() {
    let (p, t) = sliver_floor(8);
    let fc = FaceClusters::build(&p, &t, None, &ClusterParams::default()).unwrap();
    let sky = UNIFORM_SKY;
    // One sky direction per link sample: the coarse field the detail is
    // to correct (with four the field alone is 1.51%, the detail 1.00%).
    let settings = SolverSettings {
        epsilon: 1e-2,
        sky_directions: 1,
        ..Default::default()
    };
    let vis = Wall;
    let solver = solved_floor(&p, &t, &fc, settings, &vis, sky);
    let (points, fields) = detail_points(&solver, &p, &t);
    let (delta, rays) = solver.shadow_detail(&points, &[], &[], 32, &vis);
    let (before, after) = detail_errors(&points, &fields, &delta, under_wall);
    eprintln!(
        "field alone {before:.4}, with the detail {after:.4} (relative mean abs. error), {:.0} rays a point",
        rays as f64 / points.len() as f64
    );
    assert!(after < 0.02, "{after} against the field's {before}");
}

/// The same floor and wall, the field alone (no detail): the elements'
/// sky links. Where the sky is partly hidden, one direction per receiver
/// sample leaves each link's estimate to 16 directions of the whole
/// hemisphere; `sky_directions` casts several from each sample. Measured
/// at ε 1e-3: one direction 3.2% mean abs. error and +1.6% bias (5,821
/// links), four 1.3% and +0.4% (10,196 links: partial visibility found
/// where one direction missed it refines those elements).
#[test]
fn sky_links_cast_several_directions_from_each_sample() {
    let (p, t) = sliver_floor(8);
    let fc = FaceClusters::build(&p, &t, None, &ClusterParams::default()).unwrap();
    let sky = UNIFORM_SKY;
    let vis = Wall;
    let error = |directions: usize| {
        let settings = SolverSettings {
            epsilon: 1e-3,
            sky_directions: directions,
            ..Default::default()
        };
        let solver = solved_floor(&p, &t, &fc, settings, &vis, sky);
        let (points, fields) = detail_points(&solver, &p, &t);
        let zero = vec![DVec3::ZERO; points.len()];
        let (field, _) = detail_errors(&points, &fields, &zero, under_wall);
        let bias = points
            .iter()
            .zip(&fields)
            .map(|(pt, f)| f - under_wall(pt.position))
            .sum::<f64>()
            / points.iter().map(|pt| under_wall(pt.position)).sum::<f64>();
        (field, bias, solver.link_count())
    };
    let one = error(1);
    let four = error(4);
    eprintln!("one direction {one:?}, four {four:?} (mean abs. error, bias, links)");
    assert!(four.0 < 0.017 && four.1.abs() < 0.006, "{four:?} against {one:?}");
    // One direction is measurably worse (3.2% / +1.6%): the setting is what
    // makes the difference.
    assert!(one.0 > 1.5 * four.0 && one.1 > four.1, "{one:?} against {four:?}");
}

/// The visibility signature of the shadow detail tells the lamps apart.
/// Two unit point lights over a floor of two triangles, at x = −1 and x = 1,
/// each hidden from the half of the floor on its own side: points on the
/// left see the left lamp hidden and the right one open, points on the
/// right the other way round. The states alone (one link hidden, one
/// open) are the same on both sides, so a boundary between such elements
/// went unseen; the sources' fingerprint differs.
#[test]
fn the_visibility_signature_tells_the_lamps_apart() {
    struct OwnSideHidden;
    impl Visibility for OwnSideHidden {
        fn visible(&self, a: DVec3, b: DVec3) -> bool {
            let (lamp, point) = if a.z > b.z { (a, b) } else { (b, a) };
            (lamp.x > 0.0) != (point.x > 0.0)
        }
    }
    let p = [
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(-1.0, 1.0, 0.0),
    ];
    let t = [[0, 1, 2], [0, 2, 3]];
    let fc = FaceClusters::build(&p, &t, None, &ClusterParams::default()).unwrap();
    let lamps = vec![
        point_light(DVec3::new(-1.0, 0.0, 1.0)),
        point_light(DVec3::new(1.0, 0.0, 1.0)),
    ];
    let solver = solved_floor_lit(&p, &t, &fc, SolverSettings::default(), &OwnSideHidden, lamps);
    // Face 0 lies below the diagonal y = x, face 1 above it.
    let at = |x: f64, y: f64, face: u32| hrsolver::hierarchical::GatherPoint {
        surface: 0,
        face,
        position: DVec3::new(x, y, 0.0),
        normal: DVec3::Z,
    };
    let v = solver.direct_visibility(&[at(-0.9, 0.5, 1), at(-0.9, 0.7, 1), at(0.9, -0.5, 0)]);
    // One lamp's links all blocked, the other's all open, near lights.
    assert_eq!(v[0].bits, 0b1110, "{v:?}");
    assert_eq!(v[0].bits, v[2].bits, "{v:?}");
    assert_ne!(v[0].sources, v[2].sources, "{v:?}");
    assert_eq!(v[0], v[1], "{v:?}");
}
