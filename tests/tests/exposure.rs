//! What a glTF viewer shows: the bake's exposure is fitted to what its
//! cameras see (or, without cameras, to what its lights see), and every
//! exported camera's clipping range holds the geometry in its view at a
//! far/near ratio standard depth buffers resolve. (The Sponza nave's
//! brightness at the baked exposure is checked on its golden render, in
//! `goldens.rs`.)

mod common;

use std::path::PathBuf;

use bake::exposure::{clip_ranges, FitGeometry, CLIP_ASPECT, MAX_DEPTH_RATIO};
use bake::pipeline::{bake, SceneSource, Stage};
use glam::Vec3;

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("exposure-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Bakes `src` into `out` and returns its report as `report.json` has it.
fn bake_report(src: &SceneSource, out: &std::path::Path) -> serde_json::Value {
    let (_, report) = bake(src, Stage::Output, None, out).unwrap();
    serde_json::to_value(&report).unwrap()
}

/// Every placed triangle of `s` in world space.
fn world_triangles(s: &scene::Scene) -> Vec<[Vec3; 3]> {
    let mut out = Vec::new();
    for inst in s.instances.iter().filter(|i| !i.overrides.exclude) {
        let m = &s.meshes[inst.mesh as usize];
        out.extend(
            m.triangles
                .iter()
                .map(|t| t.map(|v| inst.world_from_object.transform_point3(m.positions[v as usize]))),
        );
    }
    out
}

/// Nearest and farthest hit of a dense grid of rays over `c`'s view at the
/// aspect the clipping range allows for: a second way (rays, not clipping)
/// to find the depth range.
fn ray_depths(rays: &volbvh::RayScene, c: &scene::Camera) -> (f32, f32) {
    let view = lightbake::viewed::View::new(c.position, c.target, c.up, c.fov_y_deg.to_radians(), CLIP_ASPECT);
    let hits = lightbake::viewed::camera_hits(rays, &view, 800, 400);
    let depths: Vec<f32> = hits.iter().flatten().map(|h| h.depth).collect();
    assert!(!depths.is_empty(), "camera '{}' sees nothing", c.name);
    (
        depths.iter().copied().fold(f32::INFINITY, f32::min),
        depths.iter().copied().fold(0.0, f32::max),
    )
}

#[test]
fn the_cornell_box_keeps_its_exposure_and_gets_a_tight_clipping_range() {
    let out = out_dir("cornell");
    let src = SceneSource::File(common::root().join("fixtures/cornell-box/scene.toml"));
    let r = bake_report(&src, &out);
    let baked = lightbake::read_scene_glb(&std::fs::read(out.join("baked.glb")).unwrap()).unwrap();
    let tone = baked.tone_mapping.unwrap();
    // Before the exposure was fitted to the view (commit 12e0b2d) the fit
    // over every surface gave a scale of 1.3372; the camera sees most of
    // the box, so the two agree within a third of a stop.
    let ev = (tone.scale / 1.3372).log2();
    assert!(
        ev.abs() <= 1.0 / 3.0,
        "exposure moved {ev:+.2} EV (scale {})",
        tone.scale
    );
    let e = &r["output"]["exposure"];
    assert_eq!(e["fitted_to"], "cameras", "{e}");
    assert!((e["scale"].as_f64().unwrap() - f64::from(tone.scale)).abs() < 1e-6 * f64::from(tone.scale));
    // The exported camera: near just in front of the box's open side
    // (800 mm away), far just behind its back wall (1,359 mm).
    let cam = &baked.cameras[0];
    let (near, far) = (cam.znear.unwrap(), cam.zfar.unwrap());
    assert!(
        (690.0..800.0).contains(&near) && (1359.0..1420.0).contains(&far),
        "{near} {far}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_bundled_cameras_hold_their_view_within_the_depth_ratio() {
    for file in ["fixtures/cornell-box/scene.toml", "fixtures/sponza/scene.toml"] {
        let s = scene::load(&common::root().join(file)).unwrap();
        let tris = world_triangles(&s);
        let geo = FitGeometry {
            corners: vec![[0; 3]; tris.len()],
            emission: vec![0.0; tris.len()],
            triangles: tris.clone(),
        };
        let clips = clip_ranges(&s, &geo);
        let rays = volbvh::RayScene::from_triangles(tris);
        assert!(!clips.is_empty(), "{file}: no camera");
        for (c, k) in s.cameras.iter().zip(&clips) {
            let (nearest, farthest) = ray_depths(&rays, c);
            eprintln!(
                "{file} '{}': znear {} zfar {} (rays: {nearest} to {farthest}), far/near {:.0}",
                c.name,
                k.znear,
                k.zfar,
                k.zfar / k.znear
            );
            assert!(
                k.zfar / k.znear <= MAX_DEPTH_RATIO && k.warning.is_none(),
                "{file}: {k:?}"
            );
            assert!(
                k.znear <= nearest,
                "{file} '{}': geometry at {nearest} is nearer than znear {}",
                c.name,
                k.znear
            );
            assert!(
                k.zfar >= farthest,
                "{file} '{}': geometry at {farthest} is beyond zfar {}",
                c.name,
                k.zfar
            );
            // Tight: not more than 10% short of the nearest geometry.
            assert!(
                k.znear >= 0.85 * nearest,
                "{file} '{}': znear {} for geometry at {nearest}",
                c.name,
                k.znear
            );
        }
    }
}

#[test]
fn without_cameras_the_exposure_is_fitted_to_what_the_lights_see() {
    let out = out_dir("cad");
    let r = bake_report(&SceneSource::parse("cad:3000").unwrap(), &out);
    let e = &r["output"]["exposure"];
    assert_eq!(e["fitted_to"], "lights", "{e}");
    assert!(e["how"].as_str().unwrap().contains("the light sources see"), "{e}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_scene_file_can_fix_the_exposure() {
    let dir = out_dir("pinned");
    std::fs::create_dir_all(&dir).unwrap();
    let box_obj = common::root().join("fixtures/cornell-box/cornell_box.obj");
    let file = dir.join("scene.toml");
    std::fs::write(
        &file,
        format!(
            "[[model]]\npath = {:?}\n[[camera]]\nname = \"front\"\nposition = [278, 273, -800]\ntarget = [278, 273, 0]\nznear = 100.0\nzfar = 5000.0\n[tonemap]\nexposure = -1.5\nwhite = 2.0\n",
            box_obj.display().to_string()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let r = bake_report(&SceneSource::File(file), &out);
    let baked = lightbake::read_scene_glb(&std::fs::read(out.join("baked.glb")).unwrap()).unwrap();
    let t = baked.tone_mapping.unwrap();
    assert!(
        (t.scale / 2f32.powf(-1.5) - 1.0).abs() < 1e-6 && t.white == 2.0,
        "{t:?}"
    );
    assert_eq!(
        (baked.cameras[0].znear, baked.cameras[0].zfar),
        (Some(100.0), Some(5000.0))
    );
    assert_eq!(r["output"]["exposure"]["fitted_to"], "scene file");
    let _ = std::fs::remove_dir_all(&dir);
}
