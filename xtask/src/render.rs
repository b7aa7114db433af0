//! `cargo xtask render`: headless renders of a bake through `render-gl11`,
//! to PNG (and linear EXR), from the scene's cameras or a fitted default
//! view. `bake` writes its previews through here too, falling back to the
//! CPU preview where no graphics adapter exists.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, Result};
use lightbake::{BakedCamera, BakedScene};
use render_gl11::{Output, RenderError, Renderer, SpecularMode, View};

/// How display colours are exposed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Exposure {
    /// The bake's own tone mapping (`COLOR_0`, the GL 1.1 combination as is).
    #[default]
    Baked,
    /// Reinhard over the pixels in view, from linear radiance: interiors
    /// under a bright shell are not lost in the dark.
    Auto,
}

/// The specular term, as a command-line choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Specular {
    /// None.
    Off,
    /// Per vertex (GL 1.1).
    Vertex,
    /// Per pixel.
    #[default]
    Pixel,
}

impl From<Specular> for SpecularMode {
    fn from(s: Specular) -> Self {
        match s {
            Specular::Off => SpecularMode::Off,
            Specular::Vertex => SpecularMode::PerVertex,
            Specular::Pixel => SpecularMode::PerPixel,
        }
    }
}

/// The light shown, as a command-line choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum LightingChoice {
    /// The bake (the GL 1.1 combination).
    #[default]
    Baked,
    /// Plain local lighting from the scene's lights, for comparison.
    Local,
}

/// What to render.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Only this camera (by name); all cameras otherwise.
    pub camera: Option<String>,
    /// The specular term.
    pub specular: Specular,
    /// Exposure of the PNG.
    pub exposure: Exposure,
    /// Also write linear radiance as EXR.
    pub exr: bool,
    /// The baked light or plain local lighting.
    pub lighting: LightingChoice,
    /// A sphere-map image applied as decal (its alpha is the coverage).
    pub environment: Option<PathBuf>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            width: 960,
            height: 720,
            camera: None,
            specular: Specular::Pixel,
            exposure: Exposure::Baked,
            exr: false,
            lighting: LightingChoice::Baked,
            environment: None,
        }
    }
}

/// The process's renderer, opened once; the error says why there is none.
pub fn renderer() -> Result<&'static Renderer, &'static RenderError> {
    static R: OnceLock<Result<Renderer, RenderError>> = OnceLock::new();
    R.get_or_init(Renderer::new).as_ref()
}

/// The cameras to render: the named one, or all, or the fitted default.
pub fn cameras(scene: &BakedScene, only: Option<&str>) -> Result<Vec<BakedCamera>> {
    match only {
        Some(name) => {
            let c = scene.cameras.iter().find(|c| c.name == name).with_context(|| {
                let names: Vec<&str> = scene.cameras.iter().map(|c| c.name.as_str()).collect();
                format!("no camera '{name}' (the bake has: {names:?})")
            })?;
            Ok(vec![c.clone()])
        }
        None if scene.cameras.is_empty() => Ok(vec![render_gl11::default_camera(scene)]),
        None => Ok(scene.cameras.clone()),
    }
}

/// Renders `scene` from `camera` and writes `stem.png` (and `stem.exr`).
pub fn render_to(
    scene_gpu: &render_gl11::GpuScene,
    camera: &BakedCamera,
    opts: &RenderOptions,
    stem: &Path,
) -> Result<Vec<PathBuf>> {
    let r = renderer().map_err(|e| anyhow::anyhow!("{e}"))?;
    let view = |output| View {
        camera: camera.clone(),
        width: opts.width,
        height: opts.height,
        specular: opts.specular.into(),
        output,
        lighting: match opts.lighting {
            LightingChoice::Baked => render_gl11::Lighting::Baked,
            LightingChoice::Local => render_gl11::Lighting::Local,
        },
        wireframe: false,
        exposure: None,
    };
    let mut written = Vec::new();
    let png = stem.with_extension("png");
    let radiance = if opts.exr || opts.exposure == Exposure::Auto {
        Some(r.render(scene_gpu, &view(Output::Radiance))?)
    } else {
        None
    };
    let mut display = view(Output::Display);
    if opts.exposure == Exposure::Auto {
        display.exposure = radiance.as_ref().and_then(|f| render_gl11::auto_exposure(&f.radiance));
    }
    r.render(scene_gpu, &display)?.save_png(&png)?;
    written.push(png);
    if opts.exr {
        let exr = stem.with_extension("exr");
        radiance.as_ref().expect("rendered").save_exr(&exr)?;
        written.push(exr);
    }
    Ok(written)
}

/// `cargo xtask render`: renders every chosen camera of `bake` into `out`
/// as `render-CAMERA.png` (and `.exr`).
pub fn render_bake(bake: &BakedScene, out: &Path, opts: &RenderOptions) -> Result<Vec<PathBuf>> {
    let r = renderer().map_err(|e| anyhow::anyhow!("{e}"))?;
    let env = opts.environment.as_deref().map(load_environment).transpose()?;
    let gpu = r.upload_with_environment(bake, env.as_ref())?;
    let mut written = Vec::new();
    for c in cameras(bake, opts.camera.as_deref())? {
        let safe: String = c
            .name
            .chars()
            .map(|ch| {
                if ch.is_ascii_alphanumeric() || ch == '-' || ch == '_' {
                    ch
                } else {
                    '_'
                }
            })
            .collect();
        let stem = out.join(format!(
            "render-{}",
            if safe.is_empty() { "camera".into() } else { safe }
        ));
        written.extend(render_to(&gpu, &c, opts, &stem)?);
    }
    Ok(written)
}

/// Loads an environment map (any image the `image` crate reads).
pub fn load_environment(path: &Path) -> Result<lightbake::BakedTexture> {
    let img = image::open(path)
        .with_context(|| format!("reading the environment map {}", path.display()))?
        .into_rgba8();
    Ok(lightbake::BakedTexture {
        name: path.display().to_string(),
        width: img.width(),
        height: img.height(),
        rgba8: img.into_raw(),
    })
}

/// Reads a baked GLB.
pub fn read_bake(path: &Path) -> Result<BakedScene> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    lightbake::read_scene_glb(&bytes).with_context(|| path.display().to_string())
}
