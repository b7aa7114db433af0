//! The viewer's window path, under a virtual X server (Xvfb): it opens a
//! window, bakes the Cornell box live, and its screenshot (the window's own
//! image) matches an off-screen render of the same view.
//!
//! Skips, saying why, where Xvfb or a graphics adapter is missing; under CI
//! (`CI` set) it never skips: `.ci/run` installs both.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

fn skip_or_fail(why: &str) {
    if std::env::var_os("CI").is_some() {
        panic!("CI must run the viewer test: {why}");
    }
    eprintln!("skipping the viewer test: {why}");
}

#[test]
fn the_viewer_shows_the_bake_in_a_window() {
    if let Err(e) = bake::render::renderer() {
        if std::env::var("RENDER_ADAPTER_EXPECT").as_deref() == Ok("none") {
            eprintln!("skipping the viewer test: no adapter, as RENDER_ADAPTER_EXPECT=none says ({e})");
            return;
        }
        return skip_or_fail(&format!("no graphics adapter ({e})"));
    }
    let xvfb = Command::new("Xvfb")
        .args(["-displayfd", "1", "-screen", "0", "800x600x24", "-nolisten", "tcp"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn();
    let Ok(mut xvfb) = xvfb else {
        return skip_or_fail("Xvfb is not installed (apt-get install xvfb)");
    };
    let mut line = String::new();
    BufReader::new(xvfb.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let display = format!(":{}", line.trim());
    // The only test in this binary: nothing else reads the environment.
    std::env::set_var("DISPLAY", &display);
    std::env::remove_var("WAYLAND_DISPLAY");
    let dir = std::env::temp_dir().join(format!("viewer-{}", std::process::id()));
    let shot = dir.join("shot.png");
    let scene = xtask::workspace_root().join("fixtures/cornell-box/scene.toml");
    let result = viewer::run(viewer::ViewOptions {
        scene: bake::pipeline::SceneSource::File(scene),
        out: dir.clone(),
        width: 320,
        height: 240,
        screenshot: Some(shot.clone()),
        // The bake's own exposure, so that the off-screen render below can match it.
        auto_exposure: false,
    });
    let _ = xvfb.kill();
    let _ = xvfb.wait();
    let report = result.unwrap();
    assert!(report.first_picture.is_some(), "no solution reached the window");
    // lavapipe's X11 surfaces can be copied: the screenshot is the window's
    // own image, so the comparison below tests the window path.
    assert_eq!(report.screenshot_from_window, Some(true));
    let window = image::open(&shot).unwrap().into_rgb8();
    assert_eq!(window.dimensions(), (320, 240), "the window was not the size asked for");

    // The same view rendered off screen from the bake the viewer wrote.
    let bake = bake::render::read_bake(&dir.join("baked.glb")).unwrap();
    let r = bake::render::renderer().unwrap();
    let gpu = r.upload(&bake).unwrap();
    let view = render_gl11::View {
        camera: bake.cameras[0].clone(),
        width: 320,
        height: 240,
        specular: render_gl11::SpecularMode::PerPixel,
        output: render_gl11::Output::Display,
        lighting: render_gl11::Lighting::Baked,
        wireframe: false,
        exposure: None,
    };
    let f = r.render(&gpu, &view).unwrap();
    let offscreen = image::DynamicImage::ImageRgba8(image::RgbaImage::from_raw(320, 240, f.rgba8).unwrap()).into_rgb8();
    let flip = |img: &image::RgbImage| nv_flip::FlipImageRgb8::with_data(img.width(), img.height(), img);
    let error = nv_flip::flip(flip(&offscreen), flip(&window), nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    let pool = nv_flip::FlipPool::from_image(&error);
    assert!(
        pool.mean() < 0.01,
        "window against off-screen render: FLIP mean {} (window {}, dir {})",
        pool.mean(),
        shot.display(),
        dir.display()
    );
    let lit = window.pixels().filter(|p| p.0.iter().any(|&c| c > 40)).count();
    assert!(lit > 320 * 240 / 2, "the window is mostly dark: {lit} lit pixels");
    let _ = std::fs::remove_dir_all(&dir);
}
