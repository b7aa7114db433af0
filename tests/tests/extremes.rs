//! Numerical extremes through the whole pipeline, one suite: every stage's
//! extremes (the crates' own tests cover each stage alone) baked end to
//! end, plus adversarial scenes. Each case checks that nothing is NaN or
//! infinite and that the error against a closed form stays bounded.
//!
//! - scale 1e-4 and 1e5, reflectance 0 and 0.99, emission 1e-6 and 1e9:
//!   a closed glowing box (B = πE / (1 − ρ) everywhere), light-mapped;
//! - slivers of aspect 1e5 in every wall of that box;
//! - a point light almost touching a wall;
//! - light maps at extreme densities (one texel per chart, and pages
//!   overflowing into many);
//! - a light sealed in a box but for one tiny hole;
//! - a thousand overlapping coplanar faces.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use bake::pipeline::{bake, SceneSource, Stage};

mod common;

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("bake-adversarial-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Bakes `dir/scene.toml` into `dir/out`; returns the bake read back and
/// that folder.
fn bake_scene(dir: &Path) -> (lightbake::BakedScene, PathBuf) {
    let out = dir.join("out");
    bake(&SceneSource::File(dir.join("scene.toml")), Stage::Output, None, &out).unwrap();
    let baked = lightbake::read_scene_glb(&std::fs::read(out.join("baked.glb")).unwrap()).unwrap();
    (baked, out)
}

/// Bakes `dir/scene.toml` and returns the baked meshes.
fn bake_dir(dir: &Path) -> Vec<lightbake::BakedMesh> {
    let (baked, _) = bake_scene(dir);
    for m in &baked.meshes {
        for b in &m.radiosity {
            assert!(
                b.iter().all(|c| c.is_finite() && *c >= 0.0),
                "mesh '{}': radiosity {b:?}",
                m.name
            );
        }
    }
    baked.meshes
}

fn luminance(b: &[f32; 3]) -> f64 {
    (b[0] + b[1] + b[2]) as f64 / 3.0
}

#[test]
fn a_light_sealed_in_a_box_with_one_tiny_hole_lights_a_spot_outside() {
    hole_box(1.0);
}

/// The same box 1e-4 across: shadows and the spot survive a tiny scene.
/// (The solver's visibility segments measure t in their own length, so
/// they are scale-free; unit-direction rays once lost every hit closer
/// than 1e-4 scene units, see volbvh's `hits_near_the_origin…` test.)
#[test]
fn the_sealed_box_at_scale_1e_minus_4_keeps_its_shadows() {
    hole_box(1e-4);
}

/// The sealed box under `scale` (the light's intensity × scale², so the
/// radiosity is the same).
fn hole_box(scale: f64) {
    let dir = out_dir(&format!("hole-{scale}"));
    // The box [-1, 1]³, faces wound to face inwards; the +x wall has a
    // square hole |y|, |z| < h (0.25% of the wall).
    let h = 0.05f32;
    let mut obj = String::from("mtllib box.mtl\no box\nusemtl wall\n");
    let mut v = 0u32;
    let mut quad = |obj: &mut String, mut p: [[f32; 3]; 4]| {
        // The box is written before the screen.
        if !obj.contains("o screen") {
            p.reverse();
        }
        for q in p {
            writeln!(obj, "v {} {} {}", q[0], q[1], q[2]).unwrap();
        }
        writeln!(obj, "f {} {} {}\nf {} {} {}", v + 1, v + 2, v + 3, v + 1, v + 3, v + 4).unwrap();
        v += 4;
    };
    // Listed counter-clockwise seen from outside; reversed below so
    // that the walls face inwards.
    // z = ±1, y = ±1, x = -1.
    let (a, b) = (-1.0f32, 1.0f32);
    quad(&mut obj, [[a, a, a], [a, b, a], [b, b, a], [b, a, a]]);
    quad(&mut obj, [[a, a, b], [b, a, b], [b, b, b], [a, b, b]]);
    quad(&mut obj, [[a, a, a], [b, a, a], [b, a, b], [a, a, b]]);
    quad(&mut obj, [[a, b, a], [a, b, b], [b, b, b], [b, b, a]]);
    quad(&mut obj, [[a, a, a], [a, a, b], [a, b, b], [a, b, a]]);
    // x = 1, faces -x, around the hole: four bands.
    let x = 1.0;
    let band = |y0: f32, y1: f32, z0: f32, z1: f32| [[x, y0, z0], [x, y1, z0], [x, y1, z1], [x, y0, z1]];
    quad(&mut obj, band(-1.0, 1.0, -1.0, -h));
    quad(&mut obj, band(-1.0, 1.0, h, 1.0));
    quad(&mut obj, band(-1.0, -h, -h, h));
    quad(&mut obj, band(h, 1.0, -h, h));
    // A screen at x = 3 facing the box (-x), 4 × 4.
    obj.push_str("o screen\nusemtl screen\n");
    quad(&mut obj, [[3., -2., -2.], [3., -2., 2.], [3., 2., 2.], [3., 2., -2.]]);
    std::fs::write(dir.join("box.obj"), obj).unwrap();
    std::fs::write(
        dir.join("box.mtl"),
        "newmtl wall\nKd 0.5 0.5 0.5\nnewmtl screen\nKd 0.5 0.5 0.5\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("scene.toml"),
        format!(
            "[settings]\nrepresentation = \"vertex\"\nsolver_epsilon = 1e-5\n\n[[model]]\npath = \"box.obj\"\ntransform = {{ scale = {scale} }}\n\n[[light]]\nkind = \"point\"\nname = \"bulb\"\nposition = [0, 0, 0]\nintensity = [{i}, {i}, {i}]\n",
            i = 10.0 * scale * scale
        ),
    )
    .unwrap();
    let meshes = bake_dir(&dir);
    let screen = meshes
        .iter()
        .find(|m| m.name.contains("screen"))
        .expect("the screen mesh");
    let (peak, at) = screen
        .radiosity
        .iter()
        .zip(&screen.positions)
        .map(|(b, p)| (luminance(b), *p))
        .fold((0.0, [0.0f32; 3]), |a, b| if b.0 > a.0 { b } else { a });
    // Direct light through the hole: ρ I / d² = 0.5 × 10 / 9 at the spot's centre.
    let want = 0.5 * 10.0 / 9.0;
    // (12 cuts below the screen's two triangles, the default, resolve the
    // spot; 8 leave patches wider than it and give about a third.) The
    // spot carries 0.08% of the light, so the error criterion refines it
    // only at ε = 1e-5: at the default 1e-4 its links stop at patches a
    // quarter wide and the peak is a third of this (it passed at 1e-4 while
    // folded receivers' light vectors cancelled, which understated the
    // scene's power that ε is relative to, tenfold here).
    assert!(
        peak > 0.8 * want && peak < 1.3 * want,
        "the spot's peak {peak} (want about {want})"
    );
    assert!(
        at[1].abs() < 0.5 && at[2].abs() < 0.5,
        "the spot is centred behind the hole, not at {at:?}"
    );
    // The spot (radius about 3h = 0.15) is all: the screen's corners stay dark.
    for (b, p) in screen.radiosity.iter().zip(&screen.positions) {
        if p[1].abs() > 1.5 && p[2].abs() > 1.5 {
            assert!(
                luminance(b) < 0.05 * peak,
                "light leaks to the screen's corner {p:?}: {b:?}"
            );
        }
    }
    // Inside, the box is bright.
    let inside = meshes.iter().find(|m| m.name.contains("box")).expect("the box mesh");
    let mean_in = inside.radiosity.iter().map(luminance).sum::<f64>() / inside.radiosity.len() as f64;
    println!("spot peak {peak} at {at:?} (direct alone {want}), inside mean {mean_in}");
    assert!(mean_in > 5.0 * peak, "inside {mean_in}, spot {peak}");
}

#[test]
fn a_thousand_overlapping_coplanar_faces_are_lit_like_one() {
    let mean_of = |copies: u32| {
        let dir = out_dir(&format!("coplanar-{copies}"));
        let mut obj = String::from("mtllib q.mtl\nusemtl grey\n");
        for k in 0..copies {
            // Each copy shifted a hair in its plane: distinct, overlapping, coplanar.
            let d = k as f32 * 1e-5;
            for (x, y) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
                writeln!(obj, "v {} {} 0", x + d, y + d).unwrap();
            }
            let b = 4 * k;
            writeln!(obj, "f {} {} {}\nf {} {} {}", b + 1, b + 2, b + 3, b + 1, b + 3, b + 4).unwrap();
        }
        std::fs::write(dir.join("q.obj"), obj).unwrap();
        std::fs::write(dir.join("q.mtl"), "newmtl grey\nKd 0.5 0.5 0.5\n").unwrap();
        std::fs::write(
            dir.join("scene.toml"),
            "[settings]\nrepresentation = \"vertex\"\n\n[[model]]\npath = \"q.obj\"\n\n[[light]]\nkind = \"point\"\nname = \"bulb\"\nposition = [0.5, 0.5, 1]\nintensity = [1, 1, 1]\n",
        )
        .unwrap();
        let meshes = bake_dir(&dir);
        let all: Vec<f64> = meshes.iter().flat_map(|m| m.radiosity.iter().map(luminance)).collect();
        all.iter().sum::<f64>() / all.len() as f64
    };
    let one = mean_of(1);
    let many = mean_of(1000);
    println!("mean radiosity: one quad {one}, 1000 overlapping {many}");
    assert!(one > 0.0);
    assert!(
        (many - one).abs() < 0.1 * one,
        "1000 overlapping copies {many} against one {one}"
    );
}

/// A closed box [-1, 1]³ facing inwards, every wall of reflectance `rho`
/// emitting radiance `e`, under `scale`; `slivers` cuts a sliver of
/// aspect about 1e5 into every wall. Returns the bake (representation
/// `repr`) and its output folder.
fn furnace(
    tag: &str,
    scale: f64,
    rho: f64,
    e: f64,
    slivers: bool,
    repr: &str,
    extra: &str,
) -> (lightbake::BakedScene, PathBuf) {
    let dir = out_dir(tag);
    let mut obj = String::from("mtllib box.mtl\no box\nusemtl glow\n");
    let mut n = 0u32;
    let (a, b) = (-1.0f64, 1.0f64);
    // Corners counter-clockwise seen from inside (so the walls face in).
    let walls: [[[f64; 3]; 4]; 6] = [
        [[a, a, a], [b, a, a], [b, b, a], [a, b, a]],
        [[a, a, b], [a, b, b], [b, b, b], [b, a, b]],
        [[a, a, a], [a, a, b], [b, a, b], [b, a, a]],
        [[a, b, a], [b, b, a], [b, b, b], [a, b, b]],
        [[a, a, a], [a, b, a], [a, b, b], [a, a, b]],
        [[b, a, a], [b, a, b], [b, b, b], [b, b, a]],
    ];
    for w in walls {
        let mut v = |p: [f64; 3]| {
            writeln!(obj, "v {} {} {}", p[0], p[1], p[2]).unwrap();
            n += 1;
            n
        };
        let [p0, p1, p2, p3] = w.map(&mut v);
        if slivers {
            // A point 2e-5 of the way along the edge p0 → p1: the
            // triangle (p0, q, p3) is a sliver of aspect about 1e5.
            let q = [0, 1, 2].map(|k| w[0][k] + (w[1][k] - w[0][k]) * 2e-5);
            let q = v(q);
            writeln!(obj, "f {p0} {q} {p3}\nf {q} {p1} {p2}\nf {q} {p2} {p3}").unwrap();
        } else {
            writeln!(obj, "f {p0} {p1} {p2}\nf {p0} {p2} {p3}").unwrap();
        }
    }
    std::fs::write(dir.join("box.obj"), obj).unwrap();
    std::fs::write(
        dir.join("box.mtl"),
        format!("newmtl glow\nKd {rho} {rho} {rho}\nKe {e} {e} {e}\n"),
    )
    .unwrap();
    std::fs::write(
        dir.join("scene.toml"),
        format!(
            "[settings]\nrepresentation = \"{repr}\"\n{extra}\n[[model]]\npath = \"box.obj\"\ntransform = {{ scale = {scale} }}\n"
        ),
    )
    .unwrap();
    bake_scene(&dir)
}

/// The largest relative deviation of any vertex's radiosity (and, when
/// light-mapped, any covered texel's, from the linear EXR) from `want`.
fn worst_deviation(baked: &lightbake::BakedScene, out: &Path, dir_tag: &str, want: f64) -> f64 {
    let mut worst = 0.0f64;
    for m in &baked.meshes {
        for b in &m.radiosity {
            assert!(
                b.iter().all(|c| c.is_finite() && *c >= 0.0),
                "{dir_tag}: radiosity {b:?}"
            );
            worst = worst.max((luminance(b) - want).abs() / want);
        }
    }
    for p in 0..baked.light_maps.len() {
        let exr = image::open(out.join(format!("lightmap-{p}.exr")))
            .unwrap()
            .into_rgb32f();
        for px in exr.pixels() {
            assert!(
                px.0.iter().all(|c| c.is_finite() && *c >= 0.0),
                "{dir_tag}: texel {:?}",
                px.0
            );
            let l = (px.0[0] + px.0[1] + px.0[2]) as f64 / 3.0;
            worst = worst.max((l - want).abs() / want);
        }
    }
    worst
}

#[test]
fn a_glowing_closed_box_is_exact_at_every_scale_reflectance_and_emission() {
    let pi = std::f64::consts::PI;
    // (tag, scale, ρ, emitted radiance, slivers, bound on the relative error)
    let cases = [
        ("scale-1e-4", 1e-4, 0.5, 1.0, false, 0.01),
        ("scale-1e5", 1e5, 0.5, 1.0, false, 0.01),
        ("rho-0", 1.0, 0.0, 1.0, false, 1e-6),
        ("rho-0.99", 1.0, 0.99, 1.0, false, 0.05),
        ("emission-1e-6", 1.0, 0.5, 1e-6, false, 0.01),
        ("emission-1e9", 1.0, 0.5, 1e9, false, 0.01),
        ("slivers-1e5", 1.0, 0.5, 1.0, true, 0.01),
    ];
    for (tag, scale, rho, e, slivers, bound) in cases {
        let want = pi * e / (1.0 - rho);
        let (baked, out) = furnace(tag, scale, rho, e, slivers, "lightmap", "");
        assert!(!baked.light_maps.is_empty(), "{tag}: light-mapped");
        let worst = worst_deviation(&baked, &out, tag, want);
        println!(
            "{tag}: B = {want:e}, worst vertex or texel off by {:.4}%",
            worst * 100.0
        );
        assert!(worst < bound, "{tag}: off by {worst} (bound {bound})");
    }
}

#[test]
fn light_maps_at_extreme_densities_stay_valid() {
    let pi = std::f64::consts::PI;
    let want = pi * 1.0 / 0.5;
    // One texel per unit over a 2-unit wall (charts of a few texels), and
    // 3000 per unit with 512-texel pages (dozens of pages).
    for (tag, extra) in [
        ("density-tiny", "lightmap_density = 1.0\n"),
        ("density-huge", "lightmap_density = 3000.0\nlightmap_max_page = 512\n"),
    ] {
        let (baked, out) = furnace(tag, 1.0, 0.5, 1.0, false, "lightmap", extra);
        let worst = worst_deviation(&baked, &out, tag, want);
        println!(
            "{tag}: {} pages, worst off by {:.4}%",
            baked.light_maps.len(),
            worst * 100.0
        );
        assert!(worst < 0.01, "{tag}: off by {worst}");
        if tag == "density-huge" {
            assert!(baked.light_maps.len() > 4, "{tag}: {} pages", baked.light_maps.len());
            assert!(baked.light_maps.iter().all(|p| p.width <= 512 && p.height <= 512));
        }
    }
}

#[test]
fn a_point_light_almost_touching_a_wall_stays_finite_and_exact() {
    let dir = out_dir("touching");
    std::fs::write(
        dir.join("wall.obj"),
        "mtllib w.mtl\nusemtl grey\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3\nf 1 3 4\n",
    )
    .unwrap();
    std::fs::write(dir.join("w.mtl"), "newmtl grey\nKd 0.5 0.5 0.5\n").unwrap();
    let d = 1e-6f64;
    std::fs::write(
        dir.join("scene.toml"),
        format!("[settings]\nrepresentation = \"vertex\"\nsolver_final_gather_samples = 4\n\n[[model]]\npath = \"wall.obj\"\n\n[[light]]\nkind = \"point\"\nposition = [0.1, 0.2, {d}]\nintensity = [1, 1, 1]\n"),
    )
    .unwrap();
    let meshes = bake_dir(&dir);
    // One plane, no interreflection: B = ρ I cos θ / r² = ρ I d / r³ at
    // every vertex (final-gathered) away from the light's foot point.
    let (mut worst, mut sum, mut n) = (0.0f64, 0.0f64, 0);
    for m in &meshes {
        for (p, b) in m.positions.iter().zip(&m.radiosity) {
            let r = ((p[0] as f64 - 0.1).powi(2) + (p[1] as f64 - 0.2).powi(2) + d * d).sqrt();
            if r < 1e-2 {
                continue;
            }
            let want = 0.5 * d / (r * r * r);
            let e = (luminance(b) - want).abs() / want;
            worst = worst.max(e);
            sum += e;
            n += 1;
        }
    }
    let mean = sum / n.max(1) as f64;
    println!(
        "light {d} from the wall: {n} vertices, mean off by {:.3}%, worst {:.3}%",
        mean * 100.0,
        worst * 100.0
    );
    assert!(n >= 4);
    // (A few vertices of the refined spot are a few % off: their gather
    // point sits a little into a small patch, where B falls as r⁻³.)
    assert!(mean < 0.005 && worst < 0.06, "mean {mean}, worst {worst}");
}
