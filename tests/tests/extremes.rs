//! Adversarial scenes through the whole pipeline: a light sealed in a box
//! but for one tiny hole, and a thousand overlapping coplanar faces.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use xtask::pipeline::{bake, SceneSource, Stage};

mod common;

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("bake-adversarial-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Bakes `dir/scene.toml` and returns the baked meshes.
fn bake_dir(dir: &Path) -> Vec<lightbake::BakedMesh> {
    let out = dir.join("out");
    bake(
        &SceneSource::File(dir.join("scene.toml")),
        Stage::Output,
        true,
        None,
        &out,
    )
    .unwrap();
    let baked = lightbake::read_scene_glb(&std::fs::read(out.join("baked.glb")).unwrap()).unwrap();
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
    let dir = out_dir("hole");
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
        "[settings]\nrepresentation = \"vertex\"\n\n[[model]]\npath = \"box.obj\"\n\n[[light]]\nkind = \"point\"\nname = \"bulb\"\nposition = [0, 0, 0]\nintensity = [10, 10, 10]\n",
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
    // spot; 8 leave patches wider than it and give about a third.)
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
