//! Golden images: the bundled scenes baked and rendered headless, compared
//! with `tests/goldens/*.png` by FLIP (a perceptual difference, 0 to 1 per
//! pixel). A failure writes the actual image and the FLIP error map under
//! `target/golden-failures/` and prints their paths; `cargo xtask bless`
//! re-renders the goldens once a change is intended.
//!
//! Skips, saying why, only where no graphics adapter exists at all; under
//! CI (`CI` set) it never skips: `.ci/run` installs lavapipe.

use xtask::goldens::{golden_path, render_golden, GOLDENS};

/// Mean FLIP error allowed over the image.
const MEAN: f32 = 0.005;
/// FLIP error allowed at the 99th percentile of pixels.
const P99: f32 = 0.05;

fn rgb(img: &image::RgbaImage) -> nv_flip::FlipImageRgb8 {
    let rgb = image::DynamicImage::ImageRgba8(img.clone()).into_rgb8();
    nv_flip::FlipImageRgb8::with_data(rgb.width(), rgb.height(), &rgb)
}

#[test]
fn renders_match_the_golden_images() {
    if let Err(e) = xtask::render::renderer() {
        if std::env::var_os("CI").is_some() {
            panic!("CI must have a graphics adapter (lavapipe from mesa-vulkan-drivers): {e}");
        }
        eprintln!("skipping the golden images: {e}");
        return;
    }
    let root = xtask::workspace_root();
    let work = std::env::temp_dir().join(format!("goldens-{}", std::process::id()));
    let failures_dir = root.join("target/golden-failures");
    let mut failures = Vec::new();
    for g in GOLDENS {
        let actual = render_golden(g, &work).unwrap();
        let path = golden_path(g);
        let golden = image::open(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (run `cargo xtask bless` to create it)", path.display()))
            .into_rgba8();
        assert_eq!(golden.dimensions(), actual.dimensions(), "{}: size changed", g.name);
        let error = nv_flip::flip(rgb(&golden), rgb(&actual), nv_flip::DEFAULT_PIXELS_PER_DEGREE);
        let mut pool = nv_flip::FlipPool::from_image(&error);
        let (mean, p99) = (pool.mean(), pool.get_percentile(0.99, true));
        eprintln!("{}: FLIP mean {mean:.5}, 99th percentile {p99:.5}", g.name);
        if mean > MEAN || p99 > P99 {
            std::fs::create_dir_all(&failures_dir).unwrap();
            let actual_path = failures_dir.join(format!("{}-actual.png", g.name));
            let diff_path = failures_dir.join(format!("{}-flip.png", g.name));
            actual.save(&actual_path).unwrap();
            let lut = error.apply_color_lut(&nv_flip::magma_lut());
            image::RgbImage::from_raw(lut.width(), lut.height(), lut.to_vec())
                .unwrap()
                .save(&diff_path)
                .unwrap();
            failures.push(format!(
                "{}: FLIP mean {mean:.4} (allowed {MEAN}), p99 {p99:.4} (allowed {P99}); golden {}, actual {}, error map {}",
                g.name,
                path.display(),
                actual_path.display(),
                diff_path.display()
            ));
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    assert!(failures.is_empty(), "golden images differ:\n{}", failures.join("\n"));
}

#[test]
fn a_changed_render_fails_the_comparison() {
    // The thresholds must catch a visible change: the vertex-lit golden
    // against the specular one differs only where highlights are.
    let a = image::open(golden_path(&GOLDENS[0])).unwrap().into_rgba8();
    let b = image::open(golden_path(&GOLDENS[1])).unwrap().into_rgba8();
    let error = nv_flip::flip(rgb(&a), rgb(&b), nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    let mut pool = nv_flip::FlipPool::from_image(&error);
    assert!(
        pool.mean() > MEAN || pool.get_percentile(0.99, true) > P99,
        "mean {}, p99 {}",
        pool.mean(),
        pool.get_percentile(0.99, true)
    );
}
