//! Golden images: bakes of small scenes rendered headless through
//! `render-gl11`. The `goldens` test compares fresh renders against
//! `tests/goldens/NAME.png` with FLIP; `cargo xtask bless` rewrites them.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use bake::render::{Exposure, RenderOptions, Specular};

/// One golden image.
#[derive(Clone, Copy, Debug)]
pub struct Golden {
    /// File stem under `tests/goldens/`.
    pub name: &'static str,
    /// Scene file, relative to the workspace root.
    pub scene: &'static str,
    /// The specular term.
    pub specular: Specular,
    /// Width and height in pixels.
    pub size: (u32, u32),
}

/// Every golden the tests keep.
pub const GOLDENS: &[Golden] = &[
    Golden {
        name: "cornell-vertex-lit",
        scene: "fixtures/cornell-box/vertex.toml",
        specular: Specular::Off,
        size: (SIZE, SIZE),
    },
    Golden {
        name: "cornell-light-mapped",
        scene: "fixtures/cornell-box/scene.toml",
        specular: Specular::Off,
        size: (SIZE, SIZE),
    },
    Golden {
        name: "cornell-specular",
        scene: "fixtures/cornell-box/specular.toml",
        specular: Specular::Pixel,
        size: (SIZE, SIZE),
    },
    Golden {
        name: "cornell-specular-per-vertex",
        scene: "fixtures/cornell-box/specular.toml",
        specular: Specular::Vertex,
        size: (SIZE, SIZE),
    },
    // Crytek Sponza's nave at the bake's own exposure: what a glTF viewer
    // shows from inside (read from ../shared/scenes).
    Golden {
        name: "sponza-nave",
        scene: "fixtures/sponza/scene.toml",
        specular: Specular::Off,
        size: (256, 192),
    },
];

/// Side of the square golden images, in pixels.
pub const SIZE: u32 = 256;

/// Where a golden lives.
pub fn golden_path(g: &Golden) -> PathBuf {
    crate::workspace_root()
        .join("tests/goldens")
        .join(format!("{}.png", g.name))
}

/// Bakes the golden's scene into `work` and renders it on `r` (the bake's
/// first camera, the bake's own exposure).
pub fn render_golden(g: &Golden, work: &Path, r: &render_gl11::Renderer) -> Result<image::RgbaImage> {
    let src = bake::pipeline::SceneSource::File(crate::workspace_root().join(g.scene));
    let out = work.join(g.name);
    bake::pipeline::bake(&src, bake::pipeline::Stage::Output, None, &out)
        .with_context(|| format!("baking {}", g.scene))?;
    let bake = bake::render::read_bake(&out.join("baked.glb"))?;
    let opts = RenderOptions {
        width: g.size.0,
        height: g.size.1,
        camera: None,
        specular: g.specular,
        exposure: Exposure::Baked,
        exr: false,
        lighting: bake::render::LightingChoice::Baked,
        environment: None,
    };
    let written = bake::render::render_bake_with(r, &bake, &out, &opts)?;
    let png = written.first().context("nothing rendered")?;
    Ok(image::open(png)?.into_rgba8())
}

/// Re-renders every golden into `tests/goldens/`.
///
/// Goldens are Vulkan renders (lavapipe where there is no GPU), the path
/// CI compares them on; other backends are held to them within the looser
/// bound of `docs/rendering.md`.
pub fn bless() -> Result<Vec<PathBuf>> {
    anyhow::ensure!(
        std::env::var_os("CI").is_none(),
        "golden images are not rewritten under CI: run `cargo xtask bless` locally and commit them"
    );
    let r = render_gl11::Renderer::new_on(wgpu::Backends::VULKAN, Default::default())
        .context("goldens are Vulkan renders (install mesa-vulkan-drivers for lavapipe)")?;
    let work = std::env::temp_dir().join(format!("xtask-bless-{}", std::process::id()));
    let mut written = Vec::new();
    for g in GOLDENS {
        let img = render_golden(g, &work, &r)?;
        let path = golden_path(g);
        let mut bytes = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)?;
        bake::pipeline::write_atomic(&path, &bytes)?;
        written.push(path);
    }
    let _ = std::fs::remove_dir_all(&work);
    Ok(written)
}
