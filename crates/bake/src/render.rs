//! `cargo xtask render`: headless renders of a bake through `render-gl11`,
//! to PNG (and linear EXR), from the scene's cameras or a fitted default
//! view. `bake` writes its previews through here too, falling back to the
//! CPU preview where no graphics adapter exists.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crate::error::{Context, Result};
use lightbake::{BakedCamera, BakedScene};
use render_gl11::{Output, RenderError, Renderer, SpecularMode, View};

/// How display colours are exposed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Exposure {
    /// The bake's own tone mapping (`COLOR_0`, the GL 1.1 combination as is).
    #[default]
    Baked,
    /// Reinhard over the pixels in view, from linear radiance: interiors
    /// under a bright shell are not lost in the dark.
    Auto,
}

/// The specular term, as a command-line choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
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
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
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

/// One line saying what draws a bake's previews: the adapter and backend,
/// or the CPU rasterizer and why no adapter renders.
pub fn preview_renderer() -> String {
    match renderer() {
        Ok(r) => format!("render-gl11 on {}", r.adapter_name()),
        Err(e) => format!("the CPU rasterizer ({e})"),
    }
}

/// [`renderer`], or the error `cargo xtask render` reports without one.
pub fn renderer_or_explain() -> Result<&'static Renderer> {
    renderer().map_err(|e| {
        crate::error::BakeError::Usage(format!(
            "cannot render: {e}\n(a bake works without a graphics adapter: `cargo xtask bake` \
             writes baked.glb and CPU previews; for renders install a GPU driver or \
             Mesa's software one: apt-get install mesa-vulkan-drivers)"
        ))
    })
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

/// Renders `scene` (uploaded to `r`) from `camera` and writes `stem.png`
/// (and `stem.exr`).
pub fn render_to(
    r: &Renderer,
    scene_gpu: &render_gl11::GpuScene,
    camera: &BakedCamera,
    opts: &RenderOptions,
    stem: &Path,
) -> Result<Vec<PathBuf>> {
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
    render_bake_with(renderer_or_explain()?, bake, out, opts)
}

/// [`render_bake`] on a given renderer.
pub fn render_bake_with(r: &Renderer, bake: &BakedScene, out: &Path, opts: &RenderOptions) -> Result<Vec<PathBuf>> {
    Ok(render_bake_on(r, bake, out, opts, None)?.0)
}

/// [`render_bake`] with a render cache: `cache` and the key of the bake's
/// content (the hash of its `baked.glb`). A camera whose render (same bake,
/// camera, options, environment image and adapter) is in the cache is
/// copied from it; the others are rendered and stored. Also returns how
/// many cameras came from the cache.
pub fn render_bake_cached(
    bake: &BakedScene,
    out: &Path,
    opts: &RenderOptions,
    cache: Option<(&crate::cache::Cache, crate::cache::Key)>,
) -> Result<(Vec<PathBuf>, usize)> {
    render_bake_on(renderer_or_explain()?, bake, out, opts, cache)
}

fn render_bake_on(
    r: &Renderer,
    bake: &BakedScene,
    out: &Path,
    opts: &RenderOptions,
    cache: Option<(&crate::cache::Cache, crate::cache::Key)>,
) -> Result<(Vec<PathBuf>, usize)> {
    use crate::cache::{KeyBuilder, Lookup};
    let env_bytes = match &opts.environment {
        Some(p) => std::fs::read(p).with_context(|| format!("reading the environment map {}", p.display()))?,
        None => Vec::new(),
    };
    let mut gpu = None;
    let mut written = Vec::new();
    let mut reused = 0;
    for c in cameras(bake, opts.camera.as_deref())? {
        let stem = render_stem(out, &c);
        let key = cache.as_ref().map(|(_, bake_key)| {
            KeyBuilder::new("render")
                .key("bake", bake_key)
                .debug("camera", &c)
                .debug(
                    "options",
                    &(
                        opts.width,
                        opts.height,
                        opts.specular,
                        opts.exposure,
                        opts.exr,
                        opts.lighting,
                    ),
                )
                .bytes("environment", &env_bytes)
                .bytes("adapter", r.adapter_name().as_bytes())
                .finish()
        });
        if let (Some((cache, _)), Some(k)) = (&cache, &key) {
            if let Lookup::Hit(files) = cache.load::<Vec<(String, Vec<u8>)>>("render", k) {
                for (ext, bytes) in files {
                    let path = stem.with_extension(ext);
                    crate::pipeline::write_atomic(&path, &bytes)?;
                    written.push(path);
                }
                reused += 1;
                continue;
            }
        }
        if gpu.is_none() {
            let env = opts.environment.as_deref().map(load_environment).transpose()?;
            gpu = Some(r.upload_with_environment(bake, env.as_ref())?);
        }
        let files = render_to(r, gpu.as_ref().expect("uploaded"), &c, opts, &stem)?;
        if let (Some((cache, _)), Some(k)) = (&cache, &key) {
            let entry: Vec<(String, Vec<u8>)> = files
                .iter()
                .map(|f| {
                    let ext = f
                        .extension()
                        .map(|e| e.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    Ok((ext, std::fs::read(f)?))
                })
                .collect::<std::io::Result<_>>()?;
            if let Some(w) = cache.store("render", k, &entry) {
                eprintln!("warning: {w}");
            }
        }
        written.extend(files);
    }
    Ok((written, reused))
}

/// `OUT/render-CAMERA` with the camera's name made safe for a file name.
fn render_stem(out: &Path, c: &BakedCamera) -> PathBuf {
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
    out.join(format!(
        "render-{}",
        if safe.is_empty() { "camera".into() } else { safe }
    ))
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
