//! Light transport against exact answers: where the light goes (the energy
//! audit every bake reports), a sphere's interior (every point sees every
//! area element with the same form factor, so the exact solution is known
//! in closed form), and a quad under a uniform sky. The bounds are small
//! multiples of what is measured (docs/vector-radiosity.md, "Energy").

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

mod common;
/// The solver tests' meshes (the sphere's interior).
#[path = "../../crates/hrsolver/tests/common/mod.rs"]
mod solver_meshes;

use bake::pipeline::{bake, SceneSource, Stage};

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("light-transport-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn energy_of(src: &SceneSource, out: &Path) -> hrsolver::hierarchical::EnergyAudit {
    let (_, report) = bake(src, Stage::Solve, None, out).unwrap();
    report.solve.expect("the solve ran").energy
}

/// A closed 8 × 3 × 6 room with tables and chairs (ρ 0.5, four point
/// lights): nothing escapes, so what the surfaces absorb is what the lights
/// put in. Measured: 1.38% more absorbed than emitted; the lamps' links
/// deliver 1.18% more than the lamps' power, and the links between
/// surfaces 0.2% more since their error bound takes each source's
/// brightest part (1.12% before). Before planar sources were integrated by
/// their boundary it was 1.27% here, and 10.8% light lost at 200k
/// triangles.
#[test]
fn a_sealed_furnished_room_absorbs_what_its_lights_emit() {
    let src = SceneSource::parse("room:6k").unwrap();
    let e = energy_of(&src, &out_dir("room"));
    println!("{e:?}");
    assert!(
        e.escaped < 1e-3 * e.emitted,
        "a sealed room lets {} of {} escape",
        e.escaped,
        e.emitted
    );
    assert!(e.imbalance.abs() < 0.016, "imbalance {:+.3}%", 100.0 * e.imbalance);
    // The lamps' own links: measured 100.97% of their power delivered (the
    // whole imbalance is there).
    let direct = e.direct_delivered / e.direct_emitted - 1.0;
    assert!(direct.abs() < 0.015, "the light links deliver {:+.2}%", 100.0 * direct);
}

/// The same room at 200k triangles, its floor and walls clusters of tens of
/// thousands of faces. A chair seat's underside, 0.43 above the floor,
/// sends nearly all its light to the floor right under it; a link to the
/// whole floor saw that peak only if one of the floor's 16 samples fell
/// there, and the links whose samples missed it were the ones kept (the
/// others were refined): 1.41% of the light was lost, the bake 1.4% dark
/// against the independent reference. Links whose planar end is sampled
/// more sparsely than the light between the ends varies are now held to a
/// bound instead. Measured: +0.28% (the lamps' links deliver 0.57% more
/// than their power, so the reflected light loses 0.85%, against 1.98%).
#[test]
fn a_finely_tessellated_room_keeps_the_light_its_furniture_reflects() {
    let src = SceneSource::parse("room:200000").unwrap();
    let e = energy_of(&src, &out_dir("room200k"));
    println!("{e:?}");
    assert!(e.imbalance.abs() < 0.005, "imbalance {:+.3}%", 100.0 * e.imbalance);
    let reflected = e.imbalance + (e.direct_delivered / e.direct_emitted - 1.0);
    assert!(
        reflected < 0.012,
        "the reflected light loses {:+.3}%",
        100.0 * reflected
    );
}

/// The bundled Cornell box is open at the front: absorbed plus escaped is
/// what the lamp emits. Measured: 66.7% absorbed, 32.6% escaped, 0.76% lost.
#[test]
fn an_open_box_accounts_for_the_light_that_escapes() {
    let src = SceneSource::File(Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/cornell-box/scene.toml"));
    let e = energy_of(&src, &out_dir("cornell"));
    println!("{e:?}");
    let escaped = e.escaped / e.emitted;
    assert!((0.30..0.35).contains(&escaped), "escaped share {escaped}");
    assert!(e.imbalance.abs() < 0.011, "imbalance {:+.3}%", 100.0 * e.imbalance);
}

/// A unit sphere's interior as an icosphere subdivided `levels` times,
/// faces wound to face inwards, the faces whose centre has z > 0.8 an
/// emitting cap (`Ke` 1, exitance π). Returns the scene file and the exact
/// wall radiosity: inside a closed sphere the form factor from any point to
/// an area element is dA / A_total, so the irradiance is everywhere the
/// mean radiosity B̄ = Ē / (1 − ρ), Ē = π A_cap / A_total, and an unlit wall
/// shows ρ B̄ (flat faces lie inside the sphere, but the identity holds for
/// any closed surface's mean; the areas are the polyhedron's own).
fn sphere_interior(dir: &Path, levels: u32, rho: f64) -> (PathBuf, f64) {
    let (v, f, mat) = solver_meshes::sphere_interior(levels, 0.8);
    let area = |t: &[u32; 3]| {
        let [a, b, c] = t.map(|i| v[i as usize].as_dvec3());
        (b - a).cross(c - a).length() / 2.0
    };
    let mut obj = String::from("mtllib s.mtl\n");
    for p in &v {
        writeln!(obj, "v {:.12} {:.12} {:.12}", p.x, p.y, p.z).unwrap();
    }
    let (mut a_total, mut a_cap) = (0.0, 0.0);
    for (name, cap) in [("wall", false), ("cap", true)] {
        writeln!(obj, "o {name}\nusemtl {name}").unwrap();
        // Already wound to face the centre.
        for (t, _) in f.iter().zip(&mat).filter(|(_, &m)| (m == 0) == cap) {
            writeln!(obj, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1).unwrap();
            a_total += area(t);
            if cap {
                a_cap += area(t);
            }
        }
    }
    std::fs::write(dir.join("s.obj"), obj).unwrap();
    std::fs::write(
        dir.join("s.mtl"),
        format!("newmtl wall\nKd {rho} {rho} {rho}\nnewmtl cap\nKd {rho} {rho} {rho}\nKe 1 1 1\n"),
    )
    .unwrap();
    std::fs::write(dir.join("s.toml"), "[[model]]\npath = \"s.obj\"\n").unwrap();
    let mean_b = std::f64::consts::PI * a_cap / a_total / (1.0 - rho);
    (dir.join("s.toml"), rho * mean_b)
}

/// The bake's mean wall radiosity (over the wall's vertices, which an
/// icosphere spreads evenly) and its energy imbalance.
fn sphere_wall(levels: u32, rho: f64) -> (f64, f64, f64) {
    let dir = out_dir(&format!("sphere-{levels}-{rho}"));
    let (scene, exact) = sphere_interior(&dir, levels, rho);
    let (mean, imbalance) = wall_mean(&scene, &dir.join("out"));
    (mean, exact, imbalance)
}

/// Bakes the sphere `scene` into `out`: the wall's mean vertex radiosity
/// and the energy imbalance.
fn wall_mean(scene: &Path, out: &Path) -> (f64, f64) {
    let (_, report) = bake(&SceneSource::File(scene.to_path_buf()), Stage::Output, None, out).unwrap();
    let baked = lightbake::read_scene_glb(&std::fs::read(out.join("baked.glb")).unwrap()).unwrap();
    let wall = baked
        .meshes
        .iter()
        .find(|m| m.name.starts_with("wall"))
        .expect("the wall mesh");
    let mean = wall
        .radiosity
        .iter()
        .map(|b| (b[0] + b[1] + b[2]) as f64 / 3.0)
        .sum::<f64>()
        / wall.radiosity.len() as f64;
    (mean, report.solve.unwrap().energy.imbalance)
}

/// Inside a sphere every bounce reaches every face, so light a hierarchy
/// loses shows up multiplied by 1/(1 − ρ). Curved clusters' links to
/// themselves once carried nothing: the 1,280-face sphere lost 2.4% of the
/// light per bounce, and the wall came out 1.8% (ρ 0.5) and 4.1% (ρ 0.9)
/// dark. Measured now: −0.2% and −0.8%, imbalance 0.27% and 0.81%. (ρ 0.99
/// refines for minutes: not a test.)
#[test]
fn a_sphere_interior_with_an_emitting_cap_matches_the_exact_solution() {
    for (rho, bound) in [(0.5, 0.005), (0.9, 0.012)] {
        let (got, exact, imbalance) = sphere_wall(3, rho);
        check_wall("default", rho, bound, got, exact, imbalance);
    }
}

/// Prints and checks a sphere wall's radiosity `got` against `exact`, and
/// the energy imbalance, both within `bound`.
fn check_wall(preset: &str, rho: f64, bound: f64, got: f64, exact: f64, imbalance: f64) {
    let rel = got / exact - 1.0;
    println!(
        "{preset}, rho {rho}: wall {got} against {exact} ({:+.3}%), imbalance {:+.3}%",
        100.0 * rel,
        100.0 * imbalance
    );
    assert!(
        rel.abs() < bound,
        "{preset}, rho {rho}: wall {got} against the exact {exact} ({:+.2}%)",
        100.0 * rel
    );
    assert!(
        imbalance.abs() < bound,
        "{preset}, rho {rho}: {:+.2}% of the light unaccounted for",
        100.0 * imbalance
    );
}

/// The same sphere at the `draft` preset (ε 1e-2, 4 samples per link),
/// where refinement stops early and keeps links of large curved clusters
/// to themselves. Such a link was once estimated from 4 point pairs, whose
/// regularisation (a disc of a quarter of the cluster's area at every
/// sample) took most of the light the cluster sends itself: the wall came
/// out 9.0% (ρ 0.5) and 17.0% (ρ 0.9) dark. By the cluster's own tree
/// (faces near each receiver sample exact, far nodes as discs) it measured
/// −0.37% and −3.07%, imbalance +0.33% and +3.0%. Since curved clusters'
/// self-links are refined by the curvature weight (a kept one spreads its
/// light evenly, right inside a sphere, wrong on a CAD part's open faces),
/// the sphere's open at `draft` too, into its children's mutual links, and
/// those lose light: −1.55% and −4.76%, imbalance +1.48% and +4.75%
/// (−1.78% and −4.92% with folded sources' radiosity from the children
/// that face the receiver). The same change took the 2CylinderEngine at
/// `preview` from 29.1% to 17.5% mean abs. error against the independent
/// reference (docs/vector-radiosity.md).
#[test]
fn a_sphere_interior_at_the_draft_preset_keeps_its_light() {
    for (rho, bound) in [(0.5, 0.02), (0.9, 0.06)] {
        let dir = out_dir(&format!("sphere-draft-{rho}"));
        let (scene, exact) = sphere_interior(&dir, 3, rho);
        std::fs::write(&scene, "[settings]\npreset = \"draft\"\n[[model]]\npath = \"s.obj\"\n").unwrap();
        let (got, imbalance) = wall_mean(&scene, &dir.join("out"));
        check_wall("draft", rho, bound, got, exact, imbalance);
    }
}

/// The 2CylinderEngine (the thesis's kind of model: CAD parts of many
/// folded, badly shaped faces) under the default sky at the `preview`
/// preset: what it absorbs and lets escape is what the sky puts in.
/// Measured 0.33% unaccounted (0.84% before the error bound took each
/// source's brightest part). Before, kept links of folded clusters to
/// themselves lost most of their light (15.8%; point pairs), and then, by
/// their cluster trees but summed into the same irradiance vector as the
/// light from outside, lost it where the two cancelled (7.1%). With
/// self-links refined by the curvature weight: +4.98% (+4.75% with folded
/// sources' radiosity from the children that face the receiver), the light lost by
/// the links between their children (the open lead of the sealed engine,
/// docs/vector-radiosity.md), where the 0.33% had been light spread from
/// folds onto open faces: against the independent reference the bake
/// went from 29.1% / −3.0% to 17.5% / −4.1% mean abs. error / bias.
#[test]
fn the_engine_at_the_preview_preset_keeps_its_light() {
    let path = common::scenes_dir().join("cad-2cylinder-engine-gltf/2CylinderEngine.glb");
    let dir = out_dir("engine-preview");
    std::fs::write(
        dir.join("scene.toml"),
        format!(
            "[settings]\npreset = \"preview\"\n[[model]]\npath = {:?}\n",
            path.display().to_string()
        ),
    )
    .unwrap();
    let e = energy_of(&SceneSource::File(dir.join("scene.toml")), &dir.join("out"));
    println!("{e:?}");
    assert!(e.imbalance.abs() < 0.06, "imbalance {:+.2}%", 100.0 * e.imbalance);
}

/// A 100 × 100 floor of two triangles under a black roof with a 20 × 20
/// hole, the sun straight down (irradiance 1, floor ρ 0.5): the floor is
/// 0.5 under the hole and 0 elsewhere, and the hole is 4% of it, so a
/// triangle's 16 sun rays can all be blocked although its corner is lit.
/// Such a link was once taken for a uniform shadow and never split: the
/// floor came out black. Measured against the independent reference at
/// points over the floor and roof: bias −100%, mae 100% before; now
/// bias +7.1%, mae 20.9% (the square's edges are vertex-lit patches).
#[test]
fn a_sunlit_square_on_a_floor_of_two_triangles_is_found() {
    let dir = out_dir("sun-hole");
    let quad = |o: &mut String, v: &mut usize, x0: f64, x1: f64, z0: f64, z1: f64, y: f64| {
        for (x, z) in [(x0, z0), (x1, z0), (x1, z1), (x0, z1)] {
            writeln!(o, "v {x} {y} {z}").unwrap();
        }
        writeln!(
            o,
            "f {} {} {}\nf {} {} {}",
            *v + 1,
            *v + 2,
            *v + 3,
            *v + 1,
            *v + 3,
            *v + 4
        )
        .unwrap();
        *v += 4;
    };
    let mut obj = String::from("mtllib s.mtl\no floor\nusemtl grey\n");
    let mut v = 0;
    quad(&mut obj, &mut v, 0.0, 100.0, 0.0, -100.0, 0.0);
    obj.push_str("o roof\nusemtl black\n");
    quad(&mut obj, &mut v, 0.0, 100.0, 0.0, -40.0, 10.0);
    quad(&mut obj, &mut v, 0.0, 100.0, -60.0, -100.0, 10.0);
    quad(&mut obj, &mut v, 0.0, 40.0, -40.0, -60.0, 10.0);
    quad(&mut obj, &mut v, 60.0, 100.0, -40.0, -60.0, 10.0);
    let src = grey_and_black(
        &dir,
        &obj,
        "[[model]]\npath = \"s.obj\"\n[[light]]\nkind = \"directional\"\ndirection = [0, -1, 0]\nirradiance = [1, 1, 1]\n",
    );
    let (_, bias, mae, _) = measured(&src, &dir.join("out"), "sunlit square");
    assert!(
        bias.abs() < 0.1 && mae < 0.3,
        "bias {:+.1}%, mae {:.1}%",
        100.0 * bias,
        100.0 * mae
    );
}

/// A point light 2 above a floor of 28,800 triangles (3.3 cm apart, ρ
/// 0.5; patches off, so they are the finest elements) and a black square
/// turned 27° between them, whose shadow edges cross the triangles
/// slantwise. The floor sees nothing that reflects, so its radiosity is ρ
/// times the light's direct irradiance, exact in the reference (its point
/// light is sampled without noise). The floor's elements are clusters whose
/// 16 rays to the light mostly agree, so the shadow's edges fall inside
/// elements: drawn by their corners, the floor measured 1.05% mean abs.
/// error (bias +0.26%) at these 4,000 points. With the shadow detail at
/// the input triangles (the near light evaluated at every triangle it may
/// shade, on a lattice, light-mapped): 0.24% (+0.10%).
#[test]
fn a_point_lights_shadow_across_a_floors_own_triangles_is_drawn_sharp() {
    let dir = out_dir("point-shadow");
    let n = 120;
    let mut obj = String::from("mtllib s.mtl\no floor\nusemtl grey\n");
    for j in 0..=n {
        for i in 0..=n {
            let (x, z) = (-2.0 + 4.0 * i as f64 / n as f64, 2.0 - 4.0 * j as f64 / n as f64);
            writeln!(obj, "v {x} 0 {z}").unwrap();
        }
    }
    let at = |i: usize, j: usize| j * (n + 1) + i + 1;
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            writeln!(obj, "f {a} {b} {c}\nf {a} {c} {d}").unwrap();
        }
    }
    obj.push_str("o blocker\nusemtl black\n");
    let turn = 27f64.to_radians();
    for k in 0..4 {
        let a = turn + k as f64 * std::f64::consts::FRAC_PI_2;
        let r = 0.35 * std::f64::consts::SQRT_2;
        writeln!(obj, "v {} 0.6 {}", 0.4 + r * a.cos(), -0.2 + r * a.sin()).unwrap();
    }
    let v = (n + 1) * (n + 1);
    writeln!(obj, "f {} {} {}\nf {} {} {}", v + 1, v + 2, v + 3, v + 1, v + 3, v + 4).unwrap();
    let src = grey_and_black(
        &dir,
        &obj,
        "[settings]\nsolver_patches = \"off\"\n[[model]]\npath = \"s.obj\"\n\
         [[light]]\nkind = \"point\"\nposition = [0, 2, 0]\nintensity = [10, 10, 10]\n",
    );
    let (t, _) = baked_and_measured(&src, &dir.join("out"), 4000, 16);
    let (mae, bias, noise) = (t.all.mae[3], t.all.bias[3], t.all.noise[3]);
    println!(
        "point-light shadow: mae {:.2}% bias {:+.2}% noise {:.3}%",
        100.0 * mae,
        100.0 * bias,
        100.0 * noise
    );
    assert!(noise < 1e-3, "the reference should be exact here: noise {noise}");
    assert!(
        mae < 0.006 && bias.abs() < 0.003,
        "mae {:.2}%, bias {:+.2}%",
        100.0 * mae,
        100.0 * bias
    );
}

/// A closed box (±5, each wall two triangles, ρ 0.05) around an emitting
/// cylinder (radius 1, height 4, 64 sides, black): the walls take the
/// cylinder's light at close range, peaked at their middles, and a viewer
/// sees it through the shadow detail (near sources, evaluated on a lattice
/// over the walls' large triangles), which replaces each link's share of
/// the element's linear field by the light evaluated at the point. Three
/// mistakes made the walls 17% dark, 28% at their edges: the shares were
/// clipped at zero one by one, taken about the receivers' bounding-box
/// centres instead of their area centroids (push-pull too), and far
/// source clusters were point-sampled with the detail's one or two rays
/// per link. At these 2,000 points: mean abs. error 18.2%, bias −17.3%
/// (the reference's noise 4.3%); now 5.6% / −0.3% (2.2% / −0.1% at 4,096
/// paths, noise 1.5%).
#[test]
fn an_emitting_cylinders_light_on_a_dim_box_keeps_its_mean() {
    let dir = out_dir("cylinder");
    let mut obj = String::from("mtllib s.mtl\no box\nusemtl dim\n");
    for i in 0..8 {
        let c = |k: usize| if i >> k & 1 == 0 { -5.0 } else { 5.0 };
        writeln!(obj, "v {} {} {}", c(0), c(1), c(2)).unwrap();
    }
    // Each wall's corners counter-clockwise seen from inside the box.
    for q in [
        [1, 3, 7, 5],
        [2, 6, 8, 4],
        [1, 5, 6, 2],
        [3, 4, 8, 7],
        [1, 2, 4, 3],
        [5, 7, 8, 6],
    ] {
        writeln!(obj, "f {} {} {}\nf {} {} {}", q[0], q[1], q[2], q[0], q[2], q[3]).unwrap();
    }
    let (sides, rows) = (64, 8);
    for r in 0..=rows {
        for i in 0..sides {
            let a = std::f64::consts::TAU * i as f64 / sides as f64;
            writeln!(obj, "v {} {} {}", a.cos(), -2.0 + 4.0 * r as f64 / rows as f64, a.sin()).unwrap();
        }
    }
    writeln!(obj, "v 0 -2 0\nv 0 2 0").unwrap();
    obj.push_str("o lamp\nusemtl lamp\n");
    let at = |r: usize, i: usize| 9 + r * sides + i % sides;
    for r in 0..rows {
        for i in 0..sides {
            let (a, b, c, d) = (at(r, i), at(r, i + 1), at(r + 1, i + 1), at(r + 1, i));
            writeln!(obj, "f {a} {d} {c}\nf {a} {c} {b}").unwrap();
        }
    }
    let (bottom, top) = (9 + (rows + 1) * sides, 10 + (rows + 1) * sides);
    for i in 0..sides {
        writeln!(
            obj,
            "f {bottom} {} {}\nf {top} {} {}",
            at(0, i),
            at(0, i + 1),
            at(rows, i + 1),
            at(rows, i)
        )
        .unwrap();
    }
    std::fs::write(dir.join("s.obj"), obj).unwrap();
    std::fs::write(
        dir.join("s.mtl"),
        "newmtl dim\nKd 0.05 0.05 0.05\nnewmtl lamp\nKd 0 0 0\nKe 1 1 1\n",
    )
    .unwrap();
    let src = SceneSource::File(dir.join("s.obj"));
    let (t, _) = baked_and_measured(&src, &dir.join("out"), 2000, 512);
    let (mae, bias, noise) = (t.all.mae[3], t.all.bias[3], t.all.noise[3]);
    println!(
        "cylinder in a dim box: mae {:.2}% bias {:+.2}% noise {:.2}%",
        100.0 * mae,
        100.0 * bias,
        100.0 * noise
    );
    assert!(
        bias.abs() < 0.015 && mae < noise + 0.025,
        "mae {:.2}% (noise {:.2}%), bias {:+.2}%",
        100.0 * mae,
        100.0 * noise,
        100.0 * bias
    );
}

/// One upward quad under a uniform sky of radiance 1, ρ 0.5: B = ρ π
/// exactly, vertex-lit and light-mapped, measured by the independent
/// reference at uniformly sampled points (both within 4e-8: f32 output).
/// The sky's quadrature once left it 1/128 short.
#[test]
fn a_quad_under_a_uniform_sky_is_exact_in_both_representations() {
    for rep in ["vertex", "lightmap"] {
        let dir = out_dir(&format!("sky-{rep}"));
        std::fs::write(
            dir.join("q.obj"),
            "mtllib q.mtl\no quad\nusemtl g\nv 0 0 0\nv 1 0 0\nv 1 0 -1\nv 0 0 -1\nf 1 2 3\nf 1 3 4\n",
        )
        .unwrap();
        std::fs::write(dir.join("q.mtl"), "newmtl g\nKd 0.5 0.5 0.5\n").unwrap();
        std::fs::write(
            dir.join("scene.toml"),
            format!("[settings]\nrepresentation = \"{rep}\"\n[[model]]\npath = \"q.obj\"\n[sky]\nkind = \"uniform\"\nradiance = [1, 1, 1]\n"),
        )
        .unwrap();
        let src = SceneSource::File(dir.join("scene.toml"));
        let (t, _) = baked_and_measured(&src, &dir.join("out"), 200, 16);
        let want = 0.5 * std::f64::consts::PI;
        assert!(
            (t.all.mean_reference[3] - want).abs() < 1e-9,
            "reference {:?}",
            t.all.mean_reference
        );
        assert_eq!(t.all.points, 200);
        assert!(
            t.all.mae[3] < 1e-6 && t.all.bias[3].abs() < 1e-6,
            "{rep}: mae {} bias {}",
            t.all.mae[3],
            t.all.bias[3]
        );
    }
}

/// Bakes `src` into `out` and measures it by the independent reference at
/// 1,000 area-uniform points, 256 paths each: the report and its luminance
/// bias, mean abs. error and the reference's noise (printed as `name`).
fn measured(src: &SceneSource, out: &Path, name: &str) -> (xtask::truth::TruthReport, f64, f64, f64) {
    let (t, bias, mae, noise, _) = measured_with(src, out, name, 256);
    (t, bias, mae, noise)
}

/// Asserts a measure `(bias, mae, noise)` against the reference: |bias|
/// below `bias_max` and the mean abs. error below the noise plus `margin`.
fn assert_within(name: &str, (bias, mae, noise): (f64, f64, f64), bias_max: f64, margin: f64) {
    assert!(bias.abs() < bias_max, "{name}: bias {:+.2}%", 100.0 * bias);
    assert!(
        mae < noise + margin,
        "{name}: mean abs. error {:.2}% (noise {:.2}%)",
        100.0 * mae,
        100.0 * noise
    );
}

/// Writes `obj` as `dir/s.obj` with materials `grey` (ρ 0.5) and `black`
/// (ρ 0) in `s.mtl`, and `scene` as `dir/scene.toml`; returns the scene.
fn grey_and_black(dir: &Path, obj: &str, scene: &str) -> SceneSource {
    std::fs::write(dir.join("s.obj"), obj).unwrap();
    std::fs::write(
        dir.join("s.mtl"),
        "newmtl grey\nKd 0.5 0.5 0.5\nnewmtl black\nKd 0 0 0\n",
    )
    .unwrap();
    std::fs::write(dir.join("scene.toml"), scene).unwrap();
    SceneSource::File(dir.join("scene.toml"))
}

/// Bakes `src` into `out` whole and measures it by the independent
/// reference at `points` area-uniform points, `paths` paths each.
fn baked_and_measured(
    src: &SceneSource,
    out: &Path,
    points: usize,
    paths: usize,
) -> (xtask::truth::TruthReport, bake::pipeline::Report) {
    let (_, report) = bake(src, Stage::Output, None, out).unwrap();
    let opts = xtask::truth::TruthOptions {
        points,
        paths,
        ..Default::default()
    };
    (xtask::truth::run(out, src, &opts).unwrap(), report)
}

/// [`measured`] with `paths` paths per point, and the bake's report.
fn measured_with(
    src: &SceneSource,
    out: &Path,
    name: &str,
    paths: usize,
) -> (xtask::truth::TruthReport, f64, f64, f64, bake::pipeline::Report) {
    let (t, report) = baked_and_measured(src, out, 1000, paths);
    let (bias, mae, noise) = (t.all.bias[3], t.all.mae[3], t.all.noise[3]);
    println!(
        "{name}: bias {:+.2}% mae {:.2}% noise {:.2}%",
        100.0 * bias,
        100.0 * mae,
        100.0 * noise
    );
    (t, bias, mae, noise, report)
}

/// The solver's error estimate (from the residual at uniform surface
/// points, `Solver::residual_estimate`) against the error the independent
/// reference measures, on the Cornell box from `draft` to the default. The
/// reference's own noise is taken out of its measure in quadrature (1,024
/// paths: 1.5%). Measured: estimate over error 1.22 at `draft` (36.9%
/// against 30.2%), 1.10 at `preview`, 1.04 at the default (4.3% against
/// 4.2%); issue 18 asks for 0.5–3. The sum of the links' error bounds, the
/// estimate before, was 3.4, 8.6 and 9.9 times the error.
#[test]
fn the_solvers_error_estimate_follows_the_measured_error() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/cornell-box");
    let obj = fixtures.join("cornell_box.obj");
    for preset in ["draft", "preview", "default"] {
        let dir = out_dir(&format!("estimate-{preset}"));
        let settings = if preset == "default" {
            String::new()
        } else {
            format!("[settings]\npreset = {preset:?}\n")
        };
        std::fs::write(
            dir.join("scene.toml"),
            format!("{settings}[[model]]\npath = {:?}\n", obj.display().to_string()),
        )
        .unwrap();
        let src = SceneSource::File(dir.join("scene.toml"));
        let out = dir.join("out");
        let (_, _, mae, noise, report) = measured_with(&src, &out, preset, 1024);
        let estimate = report.solve.expect("the solve ran").final_error_estimate;
        let error = xtask::presets::without_noise(mae, noise);
        let ratio = estimate / error;
        println!(
            "{preset}: estimate {:.2}% error {:.2}% (noise {:.2}%): {ratio:.2}",
            100.0 * estimate,
            100.0 * error,
            100.0 * noise
        );
        assert!((0.6..=2.0).contains(&ratio), "{preset}: estimate / error {ratio:.2}");
    }
}

/// The same Cornell box at 1×, 4×, 16× and 144× tessellation
/// (`subdivide`), each measured by the independent reference at the same
/// 1,000 area-uniform points of what a viewer shows. Face clusters make
/// the answer independent of the mesh: before, the 144× box was 15% dark
/// while the 36-triangle box was within 2%. Measured, with the lamp's own
/// points and the ceiling it covers left out of the measure: bias −0.70%,
/// −0.45%, −0.92%, −0.11% (the spread 0.81%; issue 18 asks for 1%); mean
/// abs. error 4.83%, 4.70%, 4.69%, 4.42% (the reference's own noise 3.1%).
/// Before light-mapped surfaces took the shadow detail's change at the
/// corners of triangles whose corners stay (docs/vector-radiosity.md) the
/// biases were −0.01%, +0.47%, −0.62%, −0.11% (the spread 1.09%): the
/// coarse boxes' walls showed the elements' field where the detail found
/// less light. Before visibility rays aimed at the front of a source,
/// −0.38%, +0.04%, −0.51%, −0.20%. Without the shadow detail it was
/// −1.25% to −0.47% and 5.97%, 5.69%, 5.50%, 4.94%; when vertices took the
/// mean of the triangles around them, before the corner fields, 10.2%,
/// 10.6%, 9.0%, 6.3%.
#[test]
fn the_cornell_box_at_any_tessellation_agrees_with_the_reference() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/cornell-box");
    let mut biases = Vec::new();
    for name in ["scene", "split-4", "split-16", "split-144"] {
        let src = SceneSource::File(fixtures.join(format!("{name}.toml")));
        let out = out_dir(&format!("tess-{name}"));
        let (_, bias, mae, noise) = measured(&src, &out, name);
        assert_within(name, (bias, mae, noise), 0.01, 0.025);
        biases.push(bias);
    }
    let spread = biases.iter().cloned().fold(f64::MIN, f64::max) - biases.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread < 0.01, "the tessellations disagree by {:.2}%", 100.0 * spread);
}

/// The 4× Cornell box with every reflectance × 0.05, so that its light is
/// nearly all direct and its walls' elements stay coarse: the shadow detail
/// draws the lamp's fall-off inside their triangles. Measured: mean abs.
/// error 1.94%, bias −0.16% at 3,717 points (`cargo xtask truth`), and
/// here (1,000 points, 256 paths) 2.77% / −0.21% against a noise of 1.03%;
/// 15.9% and +13.1% when the light maps lost the detail's change at the
/// corners of triangles whose corners stay (they showed the elements'
/// field, at the back wall's top 2.4 times the reference).
#[test]
fn the_direct_light_on_coarse_elements_agrees_with_the_reference() {
    let dir = out_dir("direct-coarse");
    let obj = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/cornell-box/cornell_box.obj");
    let text = format!(
        "[settings]\nsolver_epsilon = 1e-5\n\n[[model]]\npath = {:?}\nsubdivide = 2\n\n[[object]]\nname = \"*\"\nreflectance_scale = 0.05\n",
        obj.display().to_string()
    );
    std::fs::write(dir.join("scene.toml"), text).unwrap();
    let src = SceneSource::File(dir.join("scene.toml"));
    let (_, bias, mae, noise) = measured(&src, &dir.join("out"), "direct light, 4x");
    assert_within("direct light, 4x", (bias, mae, noise), 0.01, 0.025);
}

/// The generated furnished room (20,000 triangles, tables and chairs,
/// ρ 0.5, four point lights: occlusion everywhere) against the independent
/// reference at 1,000 area-uniform points. Measured: mean abs. error 5.95%
/// against a noise of 3.49%, bias −0.45% (6.19% and −0.23% before the
/// near lights' shadow detail on surfaces at their input triangles, 6.79%
/// before the corner fields). (Issue 18 asks for the noise plus 2%.)
#[test]
fn a_furnished_room_lit_by_point_lights_agrees_with_the_reference() {
    let src = SceneSource::parse("room:20000").unwrap();
    let out = out_dir("room-truth");
    let (t, bias, mae, noise) = measured(&src, &out, "room");
    assert!(t.all.points > 950, "{} points measured", t.all.points);
    assert_within("room", (bias, mae, noise), 0.015, 0.03);
}

/// A sealed box of six 8 × 8 grids (128 triangles a wall, so that a wall
/// next to a wall is a close source integrated by its boundary), a point
/// light inside; and the same box mirrored (x → −x, faces wound the other
/// way so that they still face in). Both keep their energy: the boundary
/// of a mirrored cluster once ran the wrong way round and the mirrored box
/// lost 50% of its light (measured now: +0.46% and +0.56%).
#[test]
fn a_sealed_box_of_grids_keeps_its_energy_mirrored_or_not() {
    let k = 8;
    let mut obj = String::from("mtllib b.mtl\no box\nusemtl g\n");
    let mut mirrored = obj.clone();
    let mut v = 0;
    // Each wall: origin and two edges; its faces are wound about w × u,
    // into the box.
    let walls = [
        ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]), // floor
        ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), // ceiling
        ([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]), // z = 0
        ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), // z = 1
        ([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]), // x = 0
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]), // x = 1
    ];
    for (o, u, w) in walls {
        for j in 0..=k {
            for i in 0..=k {
                let (s, t) = (i as f64 / k as f64, j as f64 / k as f64);
                let p = [0, 1, 2].map(|c| o[c] + u[c] * s + w[c] * t);
                writeln!(obj, "v {} {} {}", p[0], p[1], p[2]).unwrap();
                writeln!(mirrored, "v {} {} {}", p[0], p[1], p[2]).unwrap();
            }
        }
        let at = |i: usize, j: usize| v + j * (k + 1) + i + 1;
        for j in 0..k {
            for i in 0..k {
                let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                writeln!(obj, "f {a} {c} {b}\nf {a} {d} {c}").unwrap();
                writeln!(mirrored, "f {a} {b} {c}\nf {a} {c} {d}").unwrap();
            }
        }
        v += (k + 1) * (k + 1);
    }
    let mut imbalances = Vec::new();
    for (tag, text, scale, x) in [("plain", &obj, "1", 0.3), ("mirrored", &mirrored, "[-1, 1, 1]", -0.3)] {
        let dir = out_dir(&format!("grid-box-{tag}"));
        std::fs::write(dir.join("b.obj"), text).unwrap();
        std::fs::write(dir.join("b.mtl"), "newmtl g\nKd 0.5 0.5 0.5\n").unwrap();
        std::fs::write(
            dir.join("scene.toml"),
            format!("[[model]]\npath = \"b.obj\"\ntransform = {{ scale = {scale} }}\n\n[[light]]\nkind = \"point\"\nposition = [{x}, 0.6, 0.4]\nintensity = [1, 1, 1]\n"),
        )
        .unwrap();
        let e = energy_of(&SceneSource::File(dir.join("scene.toml")), &dir.join("out"));
        println!("{tag}: {e:?}");
        assert!(
            e.to_back_faces < 1e-3 * e.emitted,
            "{tag}: {} of {} reaches back faces",
            e.to_back_faces,
            e.emitted
        );
        imbalances.push(e.imbalance);
    }
    for (tag, i) in ["plain", "mirrored"].iter().zip(&imbalances) {
        assert!(
            i.abs() < 0.015,
            "{tag}: {:+.2}% of the light unaccounted for",
            100.0 * i
        );
    }
}
