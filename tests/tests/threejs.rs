//! A real web client: the bundled Cornell bake as three.js (from npm) shows
//! it in headless Chromium from the file's own camera must match
//! `render-gl11`'s picture of the same view. Before the cameras carried a
//! far plane, three.js put it at 2·10⁶ and the lamp and the small block
//! z-fought.
//!
//! Needs `three` and `puppeteer-core` under `target/node/node_modules` (or
//! `THREE_NODE_MODULES`) and Chromium (`/usr/bin/chromium`, or `CHROMIUM`):
//! `.ci/run` installs them. Without them the test skips with a message,
//! except under CI.

mod common;

use std::path::PathBuf;
use std::process::Command;

use bake::pipeline::{bake, SceneSource, Stage};
use bake::render::{Exposure, LightingChoice, RenderOptions, Specular};

/// Where the npm packages and the browser are, or why they are not.
fn tools() -> Result<(PathBuf, PathBuf), String> {
    let modules = std::env::var_os("THREE_NODE_MODULES")
        .map(PathBuf::from)
        .unwrap_or_else(|| common::root().join("target/node/node_modules"));
    let chromium = std::env::var_os("CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    for (what, p) in [
        ("three", modules.join("three/build/three.module.js")),
        ("puppeteer-core", modules.join("puppeteer-core/package.json")),
        ("Chromium", chromium.clone()),
    ] {
        if !p.exists() {
            return Err(format!(
                "{what} not found at {} (npm install --prefix target/node three puppeteer-core; apt-get install chromium)",
                p.display()
            ));
        }
    }
    if Command::new("node").arg("--version").output().is_err() {
        return Err("node is not installed".into());
    }
    Ok((modules, chromium))
}

#[test]
fn three_js_shows_the_bundled_bake_as_render_gl11_does() {
    let (modules, chromium) = match tools() {
        Ok(t) => t,
        Err(why) if std::env::var_os("CI").is_none() => {
            eprintln!("skipping: {why}");
            return;
        }
        Err(why) => panic!("CI must install the web client: {why}"),
    };
    let Some(r) = render_gl11::expect_renderer(bake::render::renderer()) else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("threejs-{}", std::process::id()));
    let src = SceneSource::File(common::root().join("fixtures/cornell-box/scene.toml"));
    bake(&src, Stage::Output, None, &dir).unwrap();
    let glb = dir.join("baked.glb");
    let (w, h) = (512u32, 384u32);
    // render-gl11 without specular: three.js shows the unlit materials'
    // COLOR_0 and light maps only.
    let bake_scene = bake::render::read_bake(&glb).unwrap();
    let opts = RenderOptions {
        width: w,
        height: h,
        camera: None,
        specular: Specular::Off,
        exposure: Exposure::Baked,
        exr: false,
        lighting: LightingChoice::Baked,
        environment: None,
    };
    let ours = bake::render::render_bake_with(r, &bake_scene, &dir, &opts).unwrap();
    let ours = image::open(&ours[0]).unwrap().into_rgb8();
    let shot = dir.join("three.png");
    let run = Command::new("node")
        .arg(common::root().join("tests/threejs_shot.mjs"))
        .args([glb.as_os_str(), shot.as_os_str()])
        .args([w.to_string(), h.to_string()])
        .env("THREE_NODE_MODULES", &modules)
        .env("CHROMIUM", &chromium)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&run.stdout).to_string();
    assert!(run.status.success(), "{said}{}", String::from_utf8_lossy(&run.stderr));
    // three.js took the exported clipping range.
    let planes: serde_json::Value = serde_json::from_str(said.trim()).unwrap();
    let cam = &bake_scene.cameras[0];
    assert_eq!(planes["near"].as_f64().map(|v| v as f32), cam.znear, "{said}");
    assert_eq!(planes["far"].as_f64().map(|v| v as f32), cam.zfar, "{said}");
    let theirs = image::open(&shot).unwrap().into_rgb8();
    assert_eq!(theirs.dimensions(), ours.dimensions());
    let off = ours
        .pixels()
        .zip(theirs.pixels())
        .filter(|(a, b)| (0..3).any(|c| a[c].abs_diff(b[c]) > 40))
        .count() as f64
        / f64::from(w * h);
    let flip = nv_flip::flip(
        nv_flip::FlipImageRgb8::with_data(w, h, &ours),
        nv_flip::FlipImageRgb8::with_data(w, h, &theirs),
        nv_flip::DEFAULT_PIXELS_PER_DEGREE,
    );
    let mean = nv_flip::FlipPool::from_image(&flip).mean();
    eprintln!(
        "three.js against render-gl11: FLIP mean {mean:.4}, {:.3}% of pixels more than 40 levels apart",
        100.0 * off
    );
    // Measured: FLIP mean 0.01, 0.04% of pixels; with three.js's default
    // far plane it was 0.90% (issue 17).
    assert!(
        mean < 0.03 && off < 0.002,
        "FLIP mean {mean}, {:.3}% of pixels off; three.js: {}",
        100.0 * off,
        shot.display()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
