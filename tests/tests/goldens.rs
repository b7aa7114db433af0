//! Golden images: the bundled scenes baked and rendered headless, compared
//! with `tests/goldens/*.png` by FLIP (a perceptual difference, 0 to 1 per
//! pixel). A failure writes the actual image and the FLIP error map under
//! `target/golden-failures/` and prints their paths; `cargo xtask bless`
//! re-renders the goldens once a change is intended.
//!
//! The goldens are Vulkan renders (lavapipe in CI). Renders on the GL
//! backend are held to them within [`GL_MEAN`], and the same scenes
//! rendered by both backends in one process must agree within it too (see
//! `docs/rendering.md`). Skips, saying why, only where no graphics adapter
//! exists at all; under CI (`CI` set) it never skips unless
//! `RENDER_ADAPTER_EXPECT=none` says there is none.

use render_gl11::{FormatPolicy, Renderer};
use xtask::goldens::{golden_path, render_golden, GOLDENS};

/// Mean FLIP error allowed over the image (Vulkan, against the goldens).
const MEAN: f32 = 0.005;
/// FLIP error allowed at the 99th percentile of pixels (Vulkan). Renders
/// from lavapipe on two CPUs differed by one level on 4% of pixels, which
/// put the edge of the Cornell lamp at 0.06.
const P99: f32 = 0.08;
/// Mean FLIP error allowed between a GL render and the Vulkan one.
const GL_MEAN: f32 = 0.01;

fn rgb(img: &image::RgbaImage) -> nv_flip::FlipImageRgb8 {
    let rgb = image::DynamicImage::ImageRgba8(img.clone()).into_rgb8();
    nv_flip::FlipImageRgb8::with_data(rgb.width(), rgb.height(), &rgb)
}

/// FLIP of `b` against reference `a`: the mean, the 99th percentile and the
/// error map.
fn flip(a: &image::RgbaImage, b: &image::RgbaImage) -> (f32, f32, nv_flip::FlipImageFloat) {
    let error = nv_flip::flip(rgb(a), rgb(b), nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    let mut pool = nv_flip::FlipPool::from_image(&error);
    (pool.mean(), pool.get_percentile(0.99, true), error)
}

/// Writes `actual` and the error map under `target/golden-failures/` and
/// returns their paths.
fn keep_failure(name: &str, actual: &image::RgbaImage, error: &nv_flip::FlipImageFloat) -> (String, String) {
    let dir = xtask::workspace_root().join("target/golden-failures");
    std::fs::create_dir_all(&dir).unwrap();
    let actual_path = dir.join(format!("{name}-actual.png"));
    let diff_path = dir.join(format!("{name}-flip.png"));
    actual.save(&actual_path).unwrap();
    let lut = error.apply_color_lut(&nv_flip::magma_lut());
    image::RgbImage::from_raw(lut.width(), lut.height(), lut.to_vec())
        .unwrap()
        .save(&diff_path)
        .unwrap();
    (actual_path.display().to_string(), diff_path.display().to_string())
}

/// What a glTF viewer shows from inside Sponza's nave at the bake's own
/// exposure must read as a lit interior: mean luminance of the displayed
/// (sRGB-encoded) pixels 0.3 to 0.6 of white, under 4% of pixels above
/// 0.95. (The fit over every surface gave a mean pixel of 0.90 when this
/// was reported, and 0.58 with the solver of commit 12e0b2d. Measured
/// now: 0.45 and 2.3%, with the sun on the court's floor. It read 1.5%
/// while curved clusters lost most of the light they send themselves and
/// the floor's sun was missing; since then the folded curtains are
/// brighter, closer to the independent reference.)
fn a_lit_interior(img: &image::RgbaImage) -> Result<(), String> {
    let lum: Vec<f32> = img
        .pixels()
        .map(|p| (0.2126 * f32::from(p[0]) + 0.7152 * f32::from(p[1]) + 0.0722 * f32::from(p[2])) / 255.0)
        .collect();
    let mean = lum.iter().sum::<f32>() / lum.len() as f32;
    let bright = lum.iter().filter(|l| **l > 0.95).count() as f32 / lum.len() as f32;
    eprintln!(
        "sponza-nave: mean luminance {mean:.3} of white, {:.2}% of pixels above 0.95",
        100.0 * bright
    );
    if (0.3..=0.6).contains(&mean) && bright < 0.04 {
        Ok(())
    } else {
        Err(format!(
            "the mean luminance is {mean:.3} of white (0.3 to 0.6 wanted) and {:.2}% of pixels are above 0.95 (under 4% wanted)",
            100.0 * bright
        ))
    }
}

#[test]
fn renders_match_the_golden_images() {
    let Some(r) = render_gl11::expect_renderer(bake::render::renderer()) else {
        return;
    };
    let gl = r.backend() == wgpu::Backend::Gl;
    let (mean_allowed, p99_allowed) = if gl { (GL_MEAN, 1.0) } else { (MEAN, P99) };
    let work = std::env::temp_dir().join(format!("goldens-{}", std::process::id()));
    let mut failures = Vec::new();
    for g in GOLDENS {
        let actual = render_golden(g, &work, r).unwrap();
        if g.name == "sponza-nave" {
            if let Err(e) = a_lit_interior(&actual) {
                failures.push(format!("{}: at the baked exposure {e}", g.name));
            }
        }
        let path = golden_path(g);
        let golden = image::open(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (run `cargo xtask bless` to create it)", path.display()))
            .into_rgba8();
        assert_eq!(golden.dimensions(), actual.dimensions(), "{}: size changed", g.name);
        let (mean, p99, error) = flip(&golden, &actual);
        eprintln!(
            "{} on {}: FLIP mean {mean:.5}, 99th percentile {p99:.5}",
            g.name,
            r.adapter_name()
        );
        if mean > mean_allowed || p99 > p99_allowed {
            let (a, d) = keep_failure(g.name, &actual, &error);
            failures.push(format!(
                "{}: FLIP mean {mean:.4} (allowed {mean_allowed}), p99 {p99:.4} (allowed {p99_allowed}); golden {}, actual {a}, error map {d}",
                g.name,
                path.display(),
            ));
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    assert!(failures.is_empty(), "golden images differ:\n{}", failures.join("\n"));
}

#[test]
fn gl_renders_match_vulkan_renders() {
    // Both backends in one process, on the same bakes: the GL path (an
    // 8-bit or sRGB target, radiance as f32 bits, depth through GL's
    // [−1, 1] clip range) must show what the Vulkan path shows.
    let vulkan = Renderer::new_on(wgpu::Backends::VULKAN, FormatPolicy::Native);
    let gl = Renderer::new_on(wgpu::Backends::GL, FormatPolicy::Native);
    let (vulkan, gl) = match (vulkan, gl) {
        (Ok(v), Ok(g)) => (v, g),
        (v, g) => {
            let why = format!("Vulkan: {:?}; GL: {:?}", v.err(), g.err());
            // Under CI both must exist, unless the run stands for a machine
            // with one backend or none (RENDER_ADAPTER_EXPECT=gl or none).
            let expect = std::env::var("RENDER_ADAPTER_EXPECT").ok();
            if std::env::var_os("CI").is_some() && matches!(expect.as_deref(), None | Some("vulkan")) {
                panic!("CI must have both backends (lavapipe and Mesa's EGL): {why}");
            }
            eprintln!("skipping: both backends are needed ({why})");
            return;
        }
    };
    let work = std::env::temp_dir().join(format!("goldens-gl-{}", std::process::id()));
    let mut worst = 0.0f32;
    for g in GOLDENS {
        // One bake for both: the second render reuses the first's stages.
        let a = render_golden(g, &work, &vulkan).unwrap();
        let b = render_golden(g, &work, &gl).unwrap();
        let (mean, p99, error) = flip(&a, &b);
        eprintln!(
            "{}: GL against Vulkan, FLIP mean {mean:.5}, 99th percentile {p99:.5}",
            g.name
        );
        if mean > GL_MEAN {
            let (a, d) = keep_failure(&format!("{}-gl", g.name), &b, &error);
            panic!(
                "{}: the GL render differs from the Vulkan one by FLIP mean {mean:.4} (allowed {GL_MEAN}); GL render {a}, error map {d}",
                g.name
            );
        }
        worst = worst.max(mean);
    }
    eprintln!("worst FLIP mean between GL and Vulkan: {worst:.5}");
    let _ = std::fs::remove_dir_all(&work);
}

#[test]
fn a_changed_render_fails_the_comparison() {
    // The thresholds must catch a visible change: the vertex-lit golden
    // against the specular one differs only where highlights are.
    let a = image::open(golden_path(&GOLDENS[0])).unwrap().into_rgba8();
    let b = image::open(golden_path(&GOLDENS[1])).unwrap().into_rgba8();
    let (mean, p99, _) = flip(&a, &b);
    assert!(mean > MEAN || p99 > P99, "mean {mean}, p99 {p99}");
}
