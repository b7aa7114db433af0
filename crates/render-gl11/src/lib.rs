//! Stage 5: renders what a bake wrote (`baked.glb`), with the thesis's
//! OpenGL 1.1 lighting combination (§6.5) in WGSL on wgpu.
//!
//! The combination, in one pipeline state for every surface
//! (`src/gl11.wgsl`):
//! - diffuse and ambient are black, so lighting adds only specular;
//! - emission is the per-vertex radiosity colour (`COLOR_0`);
//! - light-mapped surfaces add their light map (texture environment ADD);
//!   vertex-lit surfaces get a black 1×1 light map and light-mapped ones
//!   black vertex colours, so one state serves both;
//! - specular is Blinn-Phong from the scene's point, spot and directional
//!   lights with the material's Ks/Ns ([`SpecularMode::PerVertex`] as in GL
//!   1.1, or [`SpecularMode::PerPixel`]), energy-normalised
//!   (`Ks (Ns + 8) / 8π (n·h)^Ns E⊥ (n·l)`) and tone mapped with the bake's
//!   operator, so that it lands in the same display range as `COLOR_0`;
//! - the base texture modulates the sum, and an environment map is applied
//!   as decal (sphere-mapped), as in the thesis's fig. 6.4 (white and
//!   transparent 1×1 textures where a bake has none).
//!
//! [`Output::Radiance`] instead writes linear radiance (`_RADIOSITY / π`
//! plus specular radiance) for comparison with reference renderers, to be
//! saved as EXR.
//!
//! Main types: [`Renderer`] (a device, headless), [`GpuScene`] (a baked
//! scene uploaded), [`View`] and [`Frame`]. The crate reads only the baked
//! output (`lightbake`'s scene types); it never sees the solver.
//!
//! ```no_run
//! use render_gl11::{Renderer, View, Output, SpecularMode, default_camera};
//! let bytes = std::fs::read("out/baked.glb").unwrap();
//! let scene = lightbake::read_scene_glb(&bytes).unwrap();
//! let renderer = Renderer::new().unwrap(); // Err(NoAdapter) without a GPU or lavapipe
//! let gpu = renderer.upload(&scene).unwrap();
//! let camera = scene.cameras.first().cloned().unwrap_or_else(|| default_camera(&scene));
//! let view = View {
//!     camera,
//!     width: 640,
//!     height: 480,
//!     specular: SpecularMode::PerPixel,
//!     output: Output::Display,
//!     lighting: Default::default(),
//!     wireframe: false,
//!     exposure: None,
//! };
//! let frame = renderer.render(&gpu, &view).unwrap();
//! frame.save_png(std::path::Path::new("out/render.png")).unwrap();
//! ```
#![deny(missing_docs)]

mod adapter;

pub use adapter::{expect_renderer, FormatPolicy, Formats};

use std::path::Path;

use bytemuck::{Pod, Zeroable};
use glam::{Mat3, Mat4, Vec3};
use lightbake::{BakedCamera, BakedLight, BakedScene};
use wgpu::util::DeviceExt;

fn srgb_decode(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear radiosity from a tone-mapped display colour: the inverse of
/// `lightbake::ToneMapping` (Reinhard with white point), per luminance.
/// Identity without an operator.
pub fn inverse_tone(d: [f32; 3], tone: Option<lightbake::ToneMapping>) -> [f32; 3] {
    let Some(t) = tone else { return d };
    let ld = 0.2126 * d[0] + 0.7152 * d[1] + 0.0722 * d[2];
    if !(ld > 0.0) || !(t.scale > 0.0) {
        return [0.0; 3];
    }
    // l (1 + l / w²) / (1 + l) = ld  ⇒  l² / w² + l (1 − ld) − ld = 0.
    let ld = ld.min(0.999_9);
    let w2 = (t.white * t.white).max(1e-30);
    let a = 1.0 / w2;
    let b = 1.0 - ld;
    let l = if a > 0.0 {
        (-b + (b * b + 4.0 * a * ld).sqrt()) / (2.0 * a)
    } else {
        ld / b
    };
    let lw = l / t.scale;
    d.map(|c| c * lw / ld)
}

/// IEEE half from f32 (round to nearest even; overflow to infinity).
fn f32_to_f16(x: f32) -> u16 {
    let b = x.to_bits();
    let sign = ((b >> 16) & 0x8000) as u16;
    let exp = ((b >> 23) & 0xff) as i32;
    let man = b & 0x7f_ffff;
    if exp == 0xff {
        return sign | 0x7c00 | if man != 0 { 0x200 } else { 0 };
    }
    let e = exp - 127 + 15;
    if e >= 0x1f {
        return sign | 0x7c00;
    }
    if e <= 0 {
        if e < -10 {
            return sign;
        }
        let m = man | 0x80_0000;
        let shift = (14 - e) as u32;
        let half = m >> shift;
        let rem = m & ((1 << shift) - 1);
        let mid = 1 << (shift - 1);
        let r = if rem > mid || (rem == mid && half & 1 == 1) {
            half + 1
        } else {
            half
        };
        return sign | r as u16;
    }
    let half = ((e as u32) << 10) | (man >> 13);
    let rem = man & 0x1fff;
    let r = if rem > 0x1000 || (rem == 0x1000 && half & 1 == 1) {
        half + 1
    } else {
        half
    };
    sign | r as u16
}

/// The WGSL source of the renderer's one pipeline.
pub const SHADER: &str = include_str!("gl11.wgsl");

/// Why rendering failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// No adapter renders: none exists (no GPU driver, no Mesa Vulkan or
    /// EGL), or each one tried failed; the message lists them and why.
    #[error("no graphics adapter renders: {0}")]
    NoAdapter(String),
    /// The adapter refused a device, offers no usable formats, or failed
    /// the renderer's test frame.
    #[error("the adapter {adapter} cannot render: {cause}")]
    Device {
        /// The adapter (name, backend, kind).
        adapter: String,
        /// Why.
        cause: String,
    },
    /// The device reported an error while uploading or drawing (a
    /// validation error, out of memory, or the device was lost).
    #[error("the graphics adapter reported: {0}")]
    Gpu(String),
    /// A frame size of zero or beyond the adapter's limit.
    #[error("frame size {width}×{height} is not renderable (limit {limit})")]
    Size {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
        /// Largest texture side.
        limit: u32,
    },
    /// Reading the frame back failed.
    #[error("reading the frame back: {0}")]
    Readback(String),
    /// Writing an image failed.
    #[error("writing {path}: {cause}")]
    Write {
        /// The file.
        path: String,
        /// What went wrong.
        cause: String,
    },
}

/// How specular light is evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SpecularMode {
    /// No specular term: the baked diffuse light only.
    Off,
    /// Per vertex and interpolated, as fixed-function OpenGL 1.1 does.
    PerVertex,
    /// Per pixel.
    #[default]
    PerPixel,
}

/// What a frame holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Output {
    /// Display colours, 8-bit sRGB.
    #[default]
    Display,
    /// Linear radiance, 32-bit float per channel (for EXR).
    Radiance,
}

/// Which light a frame shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Lighting {
    /// The bake: the GL 1.1 combination.
    #[default]
    Baked,
    /// Plain local lighting from the scene's lights only (`Kd / π Σ E⊥
    /// (n·l)` plus specular, no shadows, no interreflection), tone mapped
    /// with the bake's operator: what the model looks like without the
    /// bake, and the baseline for render speed.
    Local,
}

/// One frame to render.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// The camera.
    pub camera: BakedCamera,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Specular evaluation.
    pub specular: SpecularMode,
    /// Display colours or linear radiance.
    pub output: Output,
    /// The baked light, or plain local lighting.
    pub lighting: Lighting,
    /// Triangle edges only (where the adapter can draw lines; see
    /// [`Renderer::supports_wireframe`]).
    pub wireframe: bool,
    /// `None`: the bake's own exposure (`COLOR_0`, GL 1.1 as is). Some:
    /// tone map the linear radiosity per pixel with this operator instead
    /// (see [`auto_exposure`]).
    pub exposure: Option<lightbake::ToneMapping>,
}

/// A rendered frame, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `Display`: RGBA8 sRGB, 4 bytes a pixel.
    pub rgba8: Vec<u8>,
    /// `Radiance`: linear RGBA, 4 floats a pixel.
    pub radiance: Vec<f32>,
}

impl Frame {
    /// Writes the display colours as PNG (atomically: a temporary file,
    /// then a rename).
    pub fn save_png(&self, path: &Path) -> Result<(), RenderError> {
        let img = image::RgbaImage::from_raw(self.width, self.height, self.rgba8.clone()).ok_or_else(|| {
            RenderError::Write {
                path: path.display().to_string(),
                cause: "this frame holds no display colours".into(),
            }
        })?;
        save_atomic(path, |tmp| img.save_with_format(tmp, image::ImageFormat::Png))
    }

    /// Writes the linear radiance as OpenEXR (32-bit float RGBA).
    pub fn save_exr(&self, path: &Path) -> Result<(), RenderError> {
        let img = image::Rgba32FImage::from_raw(self.width, self.height, self.radiance.clone()).ok_or_else(|| {
            RenderError::Write {
                path: path.display().to_string(),
                cause: "this frame holds no radiance".into(),
            }
        })?;
        save_atomic(path, |tmp| img.save_with_format(tmp, image::ImageFormat::OpenExr))
    }
}

fn save_atomic(path: &Path, write: impl FnOnce(&Path) -> image::ImageResult<()>) -> Result<(), RenderError> {
    let err = |cause: String| RenderError::Write {
        path: path.display().to_string(),
        cause,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
    }
    let tmp = path.with_extension(format!(
        "tmp{}.{}",
        std::process::id(),
        path.extension().and_then(|e| e.to_str()).unwrap_or("img")
    ));
    write(&tmp).map_err(|e| err(e.to_string()))?;
    std::fs::rename(&tmp, path).map_err(|e| err(e.to_string()))
}

/// A camera that frames the whole scene: looking at the centre of its
/// bounds from the front (+z), a little above and to the right, far
/// enough that the bounding sphere fits a 45° vertical view.
pub fn default_camera(scene: &BakedScene) -> BakedCamera {
    let (lo, hi) = scene_bounds(scene).unwrap_or((Vec3::splat(-1.0), Vec3::splat(1.0)));
    let centre = (lo + hi) * 0.5;
    let radius = ((hi - lo).length() * 0.5).max(1e-6);
    let fov = 45f32.to_radians();
    let dir = Vec3::new(0.35, 0.3, 1.0).normalize();
    BakedCamera {
        name: "default".into(),
        position: (centre + dir * (radius / (fov * 0.5).sin())).to_array(),
        target: centre.to_array(),
        up: [0.0, 1.0, 0.0],
        fov_y: fov,
        znear: None,
        zfar: None,
    }
}

/// World-space bounds of every mesh vertex; `None` without any (or with
/// non-finite positions).
pub fn scene_bounds(scene: &BakedScene) -> Option<(Vec3, Vec3)> {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for m in &scene.meshes {
        for p in &m.positions {
            let w = m.world_from_object.transform_point3(Vec3::from(*p));
            lo = lo.min(w);
            hi = hi.max(w);
        }
    }
    (lo.is_finite() && hi.is_finite()).then_some((lo, hi))
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Vertex {
    position: [f32; 3],
    normal: [f32; 3],
    color: [f32; 3],
    radiosity: [f32; 3],
    uv: [f32; 2],
    light_map_uv: [f32; 2],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Globals {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    tone: [f32; 4],
    counts: [u32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GpuLight {
    position: [f32; 4],
    direction: [f32; 4],
    strength: [f32; 4],
}

/// A baked scene on the device: one vertex buffer (world space), one
/// index buffer, one draw per material run.
pub struct GpuScene {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    /// (material bind group index, first index, index count)
    draws: Vec<(usize, u32, u32)>,
    materials: Vec<wgpu::BindGroup>,
    lights: wgpu::Buffer,
    light_count: u32,
    tone: [f32; 2],
    triangles: u64,
    /// World bounds of every vertex (for the near plane).
    bounds: Option<(Vec3, Vec3)>,
}

impl GpuScene {
    /// Triangles drawn per frame.
    pub fn triangle_count(&self) -> u64 {
        self.triangles
    }
}

/// A wgpu device with the renderer's pipelines, headless.
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: String,
    backend: wgpu::Backend,
    formats: Formats,
    uncaptured: adapter::Uncaptured,
    globals_layout: wgpu::BindGroupLayout,
    material_layout: wgpu::BindGroupLayout,
    module: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    /// Pipelines per colour format and fill.
    pipelines: std::sync::Mutex<Vec<((wgpu::TextureFormat, bool), wgpu::RenderPipeline)>>,
    white: wgpu::TextureView,
    black: wgpu::TextureView,
    clear: wgpu::TextureView,
    sampler: wgpu::Sampler,
}

impl Renderer {
    /// Opens the best adapter that renders. Every adapter wgpu offers
    /// (`WGPU_BACKEND=vulkan|gl` limits the backends) is tried in order of
    /// preference — GPUs before software, Vulkan before GL — and the first
    /// that passes [`Renderer::with_adapter`] (formats, device, a test
    /// frame) is kept. Lavapipe or llvmpipe serve without a GPU.
    /// [`RenderError::NoAdapter`] lists every adapter tried and why it failed.
    pub fn new() -> Result<Self, RenderError> {
        Self::new_with(FormatPolicy::Native)
    }

    /// [`Renderer::new`] with a format policy.
    pub fn new_with(policy: FormatPolicy) -> Result<Self, RenderError> {
        let from_env = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        Self::open(from_env.backends, policy)
    }

    /// [`Renderer::new`] on the given backends only, whatever
    /// `WGPU_BACKEND` says (to compare backends in one process).
    pub fn new_on(backends: wgpu::Backends, policy: FormatPolicy) -> Result<Self, RenderError> {
        Self::open(backends, policy)
    }

    fn open(backends: wgpu::Backends, policy: FormatPolicy) -> Result<Self, RenderError> {
        adapter::headless_vulkan_environment();
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        adapters.sort_by_key(|a| adapter::preference(&a.get_info()));
        let mut failures = Vec::new();
        for a in &adapters {
            match Self::with_adapter_policy(a, policy) {
                Ok(r) => return Ok(r),
                Err(e) => failures.push(e.to_string()),
            }
        }
        Err(RenderError::NoAdapter(if failures.is_empty() {
            let backends = std::env::var("WGPU_BACKEND").map_or(String::new(), |b| format!(" (WGPU_BACKEND={b})"));
            format!(
                "none found{backends}: no GPU driver, and no software one \
                 (Mesa's lavapipe: apt-get install mesa-vulkan-drivers; or llvmpipe through EGL: libegl-mesa0)"
            )
        } else {
            failures.join("; ")
        }))
    }

    /// Sets the renderer up on a given adapter (a viewer passes the one
    /// that serves its window): chooses the formats it can draw into,
    /// opens a device, builds the pipelines and renders a test frame, all
    /// inside error scopes, so that an adapter that cannot render is an
    /// error here and never a panic later.
    pub fn with_adapter(adapter: &wgpu::Adapter) -> Result<Self, RenderError> {
        Self::with_adapter_policy(adapter, FormatPolicy::Native)
    }

    /// [`Renderer::with_adapter`] with a format policy.
    pub fn with_adapter_policy(adapter: &wgpu::Adapter, policy: FormatPolicy) -> Result<Self, RenderError> {
        let info = adapter.get_info();
        let name = adapter::describe(&info);
        let refused = |cause: String| RenderError::Device {
            adapter: name.clone(),
            cause,
        };
        let formats = Formats::choose(adapter, policy).map_err(refused)?;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("render-gl11"),
            required_features: adapter.features() & wgpu::Features::POLYGON_MODE_LINE,
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| refused(adapter::one_line(&e.to_string())))?;
        let uncaptured = adapter::Uncaptured::install(&device);
        let renderer = adapter::scoped(&device, &uncaptured, || {
            Self::build(
                device.clone(),
                queue.clone(),
                (name.clone(), info.backend),
                formats,
                uncaptured.clone(),
            )
        })
        .map_err(refused)?;
        renderer.self_test().map_err(refused)?;
        Ok(renderer)
    }

    /// The pipelines, layouts and fixed textures on `device`.
    fn build(
        device: wgpu::Device,
        queue: wgpu::Queue,
        (adapter, backend): (String, wgpu::Backend),
        formats: Formats,
        uncaptured: adapter::Uncaptured,
    ) -> Renderer {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("gl11.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let buffer_entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let globals_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[
                buffer_entry(0, wgpu::BufferBindingType::Uniform),
                buffer_entry(1, wgpu::BufferBindingType::Storage { read_only: true }),
            ],
        });
        let texture_entry = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: true },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        };
        let material_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("material"),
            entries: &[
                buffer_entry(0, wgpu::BufferBindingType::Uniform),
                texture_entry(1),
                texture_entry(2),
                texture_entry(3),
                wgpu::BindGroupLayoutEntry {
                    binding: 4,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("gl11"),
            bind_group_layouts: &[Some(&globals_layout), Some(&material_layout)],
            immediate_size: 0,
        });
        let pipelines = std::sync::Mutex::new(
            [formats.display, formats.radiance]
                .into_iter()
                .map(|f| {
                    (
                        (f, false),
                        make_pipeline(&device, &module, &layout, f, formats.depth, false),
                    )
                })
                .collect(),
        );
        let solid = |rgba: [u8; 4]| {
            device
                .create_texture_with_data(
                    &queue,
                    &wgpu::TextureDescriptor {
                        label: Some("1×1"),
                        size: wgpu::Extent3d {
                            width: 1,
                            height: 1,
                            depth_or_array_layers: 1,
                        },
                        mip_level_count: 1,
                        sample_count: 1,
                        dimension: wgpu::TextureDimension::D2,
                        format: wgpu::TextureFormat::Rgba8Unorm,
                        usage: wgpu::TextureUsages::TEXTURE_BINDING,
                        view_formats: &[],
                    },
                    wgpu::util::TextureDataOrder::LayerMajor,
                    &rgba,
                )
                .create_view(&Default::default())
        };
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("linear"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        Renderer {
            adapter,
            backend,
            formats,
            uncaptured,
            white: solid([255; 4]),
            black: solid([0, 0, 0, 255]),
            clear: solid([0; 4]),
            device,
            queue,
            globals_layout,
            material_layout,
            module,
            layout,
            pipelines,
            sampler,
        }
    }

    /// Renders a small known scene both ways and checks the pixels: a
    /// device that builds its pipelines but draws wrongly (or not at all)
    /// is found here rather than in a user's bake.
    fn self_test(&self) -> Result<(), String> {
        let scene = BakedScene {
            meshes: vec![lightbake::BakedMesh {
                name: "test".into(),
                world_from_object: Mat4::IDENTITY,
                positions: vec![[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]],
                normals: vec![[0.0, 0.0, 1.0]; 4],
                uvs: None,
                colors: vec![[0.5, 0.25, 1.0]; 4],
                radiosity: vec![[std::f32::consts::PI, 2.0 * std::f32::consts::PI, 0.0]; 4],
                indices: vec![0, 1, 2, 0, 2, 3],
                primitives: vec![],
                light_map_uvs: None,
            }],
            materials: vec![],
            lights: vec![],
            cameras: vec![],
            tone_mapping: None,
            textures: vec![],
            light_maps: vec![lightbake::BakedTexture {
                name: "test".into(),
                width: 2,
                height: 2,
                rgba8: vec![128; 16],
            }],
        };
        let gpu = self.upload(&scene).map_err(|e| e.to_string())?;
        let mut view = View {
            camera: BakedCamera {
                name: "test".into(),
                position: [0.0, 0.0, 2.0],
                target: [0.0; 3],
                up: [0.0, 1.0, 0.0],
                fov_y: 1.5,
                znear: None,
                zfar: None,
            },
            width: 8,
            height: 8,
            specular: SpecularMode::PerPixel,
            output: Output::Display,
            lighting: Lighting::Baked,
            wireframe: false,
            exposure: None,
        };
        let display = self.render(&gpu, &view).map_err(|e| e.to_string())?;
        let centre = 4 * (4 * 8 + 4);
        let got = &display.rgba8[centre..centre + 3];
        // sRGB of (0.5, 0.25, 1.0).
        let want = [188u8, 137, 255];
        if got.iter().zip(want).any(|(&g, w)| g.abs_diff(w) > 2) {
            return Err(format!("its test frame shows {got:?} where {want:?} belongs"));
        }
        view.output = Output::Radiance;
        let radiance = self.render(&gpu, &view).map_err(|e| e.to_string())?;
        let got = &radiance.radiance[centre..centre + 3];
        if (got[0] - 1.0).abs() > 1e-5 || (got[1] - 2.0).abs() > 1e-5 || got[2] != 0.0 {
            return Err(format!("its test frame's radiance is {got:?} where [1, 2, 0] belongs"));
        }
        Ok(())
    }

    /// The backend the adapter runs on.
    pub fn backend(&self) -> wgpu::Backend {
        self.backend
    }

    /// The formats this renderer draws into.
    pub fn formats(&self) -> Formats {
        self.formats
    }

    /// Runs `f` inside error scopes: an error the device reports becomes
    /// [`RenderError::Gpu`].
    fn checked<T>(&self, f: impl FnOnce() -> Result<T, RenderError>) -> Result<T, RenderError> {
        adapter::scoped(&self.device, &self.uncaptured, f).map_err(RenderError::Gpu)?
    }

    /// An sRGB texture of `t` (white 1×1 where its size is wrong or beyond
    /// the adapter's limit).
    fn texture_view(&self, t: &lightbake::BakedTexture) -> wgpu::TextureView {
        if !self.fits(t) {
            return self.white.clone();
        }
        self.upload_texture(
            "texture",
            t.width,
            t.height,
            1,
            wgpu::TextureFormat::Rgba8UnormSrgb,
            &t.rgba8,
        )
    }

    /// Whether a texture's size is valid and within the adapter's limit.
    fn fits(&self, t: &lightbake::BakedTexture) -> bool {
        let limit = self.device.limits().max_texture_dimension_2d;
        t.width > 0
            && t.height > 0
            && t.width <= limit
            && t.height <= limit
            && t.rgba8.len() == t.width as usize * t.height as usize * 4
    }

    /// A 2D texture with `mips` levels from `data` (levels one after another).
    fn upload_texture(
        &self,
        label: &str,
        width: u32,
        height: u32,
        mips: u32,
        format: wgpu::TextureFormat,
        data: &[u8],
    ) -> wgpu::TextureView {
        self.device
            .create_texture_with_data(
                &self.queue,
                &wgpu::TextureDescriptor {
                    label: Some(label),
                    size: wgpu::Extent3d {
                        width,
                        height,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: mips,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                },
                wgpu::util::TextureDataOrder::LayerMajor,
                data,
            )
            .create_view(&Default::default())
    }

    /// A light-map page as a linear-radiosity texture (RGBA16F) with a full
    /// mip chain (2 × 2 box means). The page holds the bake's tone-mapped
    /// sRGB colour; it is brought back to radiosity with the inverse of the
    /// bake's operator, so re-exposure and radiance output see the same
    /// light as vertex-lit surfaces.
    fn light_map_view(&self, t: &lightbake::BakedTexture, tone: Option<lightbake::ToneMapping>) -> wgpu::TextureView {
        if !self.fits(t) {
            return self.black.clone();
        }
        let (mut w, mut h) = (t.width as usize, t.height as usize);
        let mut level: Vec<[f32; 4]> = t
            .rgba8
            .chunks_exact(4)
            .map(|c| {
                let d = [c[0], c[1], c[2]].map(|x| srgb_decode(x as f32 / 255.0));
                let r = inverse_tone(d, tone);
                [r[0], r[1], r[2], 1.0]
            })
            .collect();
        let mut bytes: Vec<u8> = Vec::new();
        let mut levels = 0u32;
        loop {
            bytes.extend(level.iter().flatten().flat_map(|&x| f32_to_f16(x).to_le_bytes()));
            levels += 1;
            if w == 1 && h == 1 {
                break;
            }
            let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
            let mut next = vec![[0.0f32; 4]; nw * nh];
            for y in 0..nh {
                for x in 0..nw {
                    let mut acc = [0.0f32; 4];
                    let mut n = 0.0;
                    for dy in 0..2 {
                        for dx in 0..2 {
                            let (sx, sy) = ((2 * x + dx).min(w - 1), (2 * y + dy).min(h - 1));
                            let v = level[sy * w + sx];
                            for k in 0..4 {
                                acc[k] += v[k];
                            }
                            n += 1.0;
                        }
                    }
                    next[y * nw + x] = acc.map(|a| a / n);
                }
            }
            level = next;
            w = nw;
            h = nh;
        }
        self.upload_texture("light map", t.width, t.height, levels, self.formats.light_map, &bytes)
    }

    /// The adapter's name, backend and kind.
    pub fn adapter_name(&self) -> &str {
        &self.adapter
    }

    /// The device, for callers that draw more (a viewer's overlays).
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// Uploads a baked scene: vertices to world space, one draw per
    /// material run, the lights, the tone mapping.
    pub fn upload(&self, scene: &BakedScene) -> Result<GpuScene, RenderError> {
        self.upload_with_environment(scene, None)
    }

    /// [`Renderer::upload`] with an environment map applied as decal to
    /// every surface (sphere-mapped: the texture is the mirror-ball image
    /// of the surroundings, its alpha how much it covers the surface).
    pub fn upload_with_environment(
        &self,
        scene: &BakedScene,
        environment: Option<&lightbake::BakedTexture>,
    ) -> Result<GpuScene, RenderError> {
        self.checked(|| self.upload_unchecked(scene, environment))
    }

    fn upload_unchecked(
        &self,
        scene: &BakedScene,
        environment: Option<&lightbake::BakedTexture>,
    ) -> Result<GpuScene, RenderError> {
        let env_view = environment.map(|t| self.texture_view(t));
        let env = env_view.as_ref().unwrap_or(&self.clear);
        let mut vertices = Vec::new();
        let mut indices = Vec::new();
        let mut draws = Vec::new();
        for m in &scene.meshes {
            let base = vertices.len() as u32;
            // Light-mapped meshes carry their light in the maps only.
            let mapped = m.light_map_uvs.is_some();
            let xf = m.world_from_object;
            let nxf = Mat3::from_mat4(xf).inverse().transpose();
            for i in 0..m.positions.len() {
                vertices.push(Vertex {
                    position: xf.transform_point3(Vec3::from(m.positions[i])).to_array(),
                    normal: (nxf * Vec3::from(m.normals[i])).normalize_or_zero().to_array(),
                    color: if mapped { [0.0; 3] } else { m.colors[i] },
                    radiosity: if mapped { [0.0; 3] } else { m.radiosity[i] },
                    uv: m.uvs.as_ref().map_or([0.0; 2], |u| u[i]),
                    light_map_uv: m.light_map_uvs.as_ref().map_or([0.0; 2], |u| u[i]),
                });
            }
            let first = indices.len() as u32;
            indices.extend(m.indices.iter().map(|&i| i + base));
            if m.primitives.is_empty() {
                draws.push(((0, None), first, m.indices.len() as u32));
            } else {
                for p in &m.primitives {
                    draws.push(((p.material as usize, p.light_map), first + p.first, p.count));
                }
            }
        }
        let n_materials = scene.materials.len().max(1);
        let textures: Vec<wgpu::TextureView> = scene.textures.iter().map(|t| self.texture_view(t)).collect();
        let light_maps: Vec<wgpu::TextureView> = scene
            .light_maps
            .iter()
            .map(|t| self.light_map_view(t, scene.tone_mapping))
            .collect();
        // One bind group per (material, light-map page) drawn.
        let mut groups: Vec<(usize, Option<u32>)> = Vec::new();
        let draws: Vec<(usize, u32, u32)> = draws
            .into_iter()
            .filter(|d| d.2 > 0)
            .map(|((m, l), f, c)| {
                let key = (m.min(n_materials - 1), l.filter(|&l| (l as usize) < light_maps.len()));
                let g = groups.iter().position(|&k| k == key).unwrap_or_else(|| {
                    groups.push(key);
                    groups.len() - 1
                });
                (g, f, c)
            })
            .collect();
        if groups.is_empty() {
            groups.push((0, None));
        }
        let materials = groups
            .iter()
            .map(|&(i, lm)| {
                let m = scene.materials.get(i);
                let base = m
                    .and_then(|m| m.base_texture)
                    .and_then(|t| textures.get(t as usize))
                    .unwrap_or(&self.white);
                let mean = match m {
                    Some(m) if m.base_texture.is_some_and(|t| (t as usize) < textures.len()) => m.base_mean,
                    _ => [1.0; 3],
                };
                let (ks, ns, kd) = scene.materials.get(i).map_or(([0.0; 3], 1.0, [0.5; 3]), |m| {
                    (m.specular, m.shininess.max(1.0), m.diffuse)
                });
                let uniform = self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("material"),
                    contents: bytemuck::cast_slice(&[
                        ks[0], ks[1], ks[2], ns, kd[0], kd[1], kd[2], 0.0, mean[0], mean[1], mean[2], 1.0,
                    ]),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("material"),
                    layout: &self.material_layout,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: uniform.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: wgpu::BindingResource::TextureView(base),
                        },
                        wgpu::BindGroupEntry {
                            binding: 2,
                            resource: wgpu::BindingResource::TextureView(
                                lm.map_or(&self.black, |l| &light_maps[l as usize]),
                            ),
                        },
                        wgpu::BindGroupEntry {
                            binding: 3,
                            resource: wgpu::BindingResource::TextureView(env),
                        },
                        wgpu::BindGroupEntry {
                            binding: 4,
                            resource: wgpu::BindingResource::Sampler(&self.sampler),
                        },
                    ],
                })
            })
            .collect();
        let mut lights: Vec<GpuLight> = scene.lights.iter().map(gpu_light).collect();
        let light_count = lights.len() as u32;
        if lights.is_empty() {
            lights.push(GpuLight::zeroed()); // a storage buffer may not be empty
        }
        let tone = scene.tone_mapping.map_or([1.0, 1.0], |t| [t.scale, t.white]);
        let triangles = indices.len() as u64 / 3;
        if indices.is_empty() {
            indices.extend([0, 0, 0]);
            vertices.push(Vertex::zeroed());
        }
        Ok(GpuScene {
            vertices: self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("vertices"),
                contents: bytemuck::cast_slice(&vertices),
                usage: wgpu::BufferUsages::VERTEX,
            }),
            indices: self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("indices"),
                contents: bytemuck::cast_slice(&indices),
                usage: wgpu::BufferUsages::INDEX,
            }),
            draws,
            materials,
            lights: self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("lights"),
                contents: bytemuck::cast_slice(&lights),
                usage: wgpu::BufferUsages::STORAGE,
            }),
            light_count,
            tone,
            triangles,
            bounds: scene_bounds(scene),
        })
    }

    /// The camera's view-projection (reversed depth, no far plane) with
    /// its near plane at `near` (see [`near_plane`]).
    pub fn view_projection(camera: &BakedCamera, aspect: f32, near: f32) -> Mat4 {
        let eye = Vec3::from(camera.position);
        let dir = (Vec3::from(camera.target) - eye).normalize_or(Vec3::NEG_Z);
        let up = Vec3::from(camera.up).normalize_or(Vec3::Y);
        let up = if up.cross(dir).length_squared() < 1e-12 {
            dir.any_orthonormal_vector()
        } else {
            up
        };
        let fov = if camera.fov_y > 0.0 && camera.fov_y < std::f32::consts::PI {
            camera.fov_y
        } else {
            std::f32::consts::FRAC_PI_3
        };
        let near = near.max(f32::MIN_POSITIVE);
        glam::camera::rh::proj::directx::perspective_infinite_reverse(fov, aspect.max(1e-6), near)
            * glam::camera::rh::view::look_to_mat4(eye, dir, up)
    }

    /// A render pipeline for colour target `format` (the display and
    /// radiance ones are made up front; a window's format on first use).
    fn pipeline_for(&self, format: wgpu::TextureFormat, wireframe: bool) -> wgpu::RenderPipeline {
        let wireframe = wireframe && self.supports_wireframe();
        let mut cache = self.pipelines.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, p)) = cache.iter().find(|(k, _)| *k == (format, wireframe)) {
            return p.clone();
        }
        let p = make_pipeline(
            &self.device,
            &self.module,
            &self.layout,
            format,
            self.formats.depth,
            wireframe,
        );
        cache.push(((format, wireframe), p.clone()));
        p
    }

    /// Whether [`View::wireframe`] draws edges here (else it is ignored).
    pub fn supports_wireframe(&self) -> bool {
        self.device.features().contains(wgpu::Features::POLYGON_MODE_LINE)
    }

    /// The queue, for callers that submit their own work (a viewer).
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    fn globals_group(&self, scene: &GpuScene, view: &View, format: wgpu::TextureFormat) -> wgpu::BindGroup {
        let floor = if self.backend == wgpu::Backend::Gl { 1e-3 } else { 1e-5 };
        let near = near_plane(&view.camera, scene.bounds, floor);
        let vp = Self::view_projection(&view.camera, view.width as f32 / view.height.max(1) as f32, near);
        let globals = Globals {
            view_proj: vp.to_cols_array_2d(),
            eye: [
                view.camera.position[0],
                view.camera.position[1],
                view.camera.position[2],
                1.0,
            ],
            tone: [
                view.exposure.map_or(scene.tone[0], |t| t.scale),
                view.exposure.map_or(scene.tone[1], |t| t.white),
                match view.output {
                    Output::Display => 0.0,
                    Output::Radiance => 1.0,
                },
                match view.specular {
                    SpecularMode::Off => 0.0,
                    SpecularMode::PerVertex => 1.0,
                    SpecularMode::PerPixel => 2.0,
                },
            ],
            counts: [
                scene.light_count,
                match view.lighting {
                    Lighting::Baked => 0,
                    Lighting::Local => 1,
                },
                u32::from(view.exposure.is_some()),
                u32::from(Formats::shader_srgb(format)),
            ],
        };
        let globals_buffer = self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("globals"),
            contents: bytemuck::bytes_of(&globals),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &self.globals_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: globals_buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: scene.lights.as_entire_binding(),
                },
            ],
        })
    }

    /// Records one frame of `scene` into `target` (of `format`, the size
    /// of the view) with depth buffer `depth` (of [`Renderer::depth_format`],
    /// same size):
    /// for windows, and for timing without reading back.
    pub fn draw(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        scene: &GpuScene,
        view: &View,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        depth: &wgpu::TextureView,
    ) {
        let pipeline = self.pipeline_for(format, view.wireframe);
        let globals_group = self.globals_group(scene, view, format);
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("gl11"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(if format == wgpu::TextureFormat::Rgba32Uint {
                        // Opaque black as f32 bits: alpha 1.0 is 0x3f80_0000.
                        wgpu::Color {
                            a: f64::from(1f32.to_bits()),
                            ..wgpu::Color::TRANSPARENT
                        }
                    } else {
                        wgpu::Color::BLACK
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(0.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &globals_group, &[]);
        pass.set_vertex_buffer(0, scene.vertices.slice(..));
        pass.set_index_buffer(scene.indices.slice(..), wgpu::IndexFormat::Uint32);
        for &(material, first, count) in &scene.draws {
            pass.set_bind_group(1, &scene.materials[material], &[]);
            pass.draw_indexed(first..first + count, 0, 0..1);
        }
    }

    /// A colour target and a depth buffer of the view's size.
    fn targets(&self, view: &View, format: wgpu::TextureFormat) -> Result<(wgpu::Texture, wgpu::Texture), RenderError> {
        let limit = self.device.limits().max_texture_dimension_2d;
        if view.width == 0 || view.height == 0 || view.width > limit || view.height > limit {
            return Err(RenderError::Size {
                width: view.width,
                height: view.height,
                limit,
            });
        }
        let size = wgpu::Extent3d {
            width: view.width,
            height: view.height,
            depth_or_array_layers: 1,
        };
        let target = |format, usage| {
            self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("target"),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        Ok((
            target(
                format,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            ),
            target(self.formats.depth, wgpu::TextureUsages::RENDER_ATTACHMENT),
        ))
    }

    /// Renders `frames` frames of the view without reading them back and
    /// returns the seconds they took, from the first submission until the
    /// device is idle (for frames-per-second measurements).
    pub fn time_frames(&self, scene: &GpuScene, view: &View, frames: u32) -> Result<f64, RenderError> {
        self.checked(|| self.time_frames_unchecked(scene, view, frames))
    }

    /// The depth format [`Renderer::draw`] expects.
    pub fn depth_format(&self) -> wgpu::TextureFormat {
        self.formats.depth
    }

    fn time_frames_unchecked(&self, scene: &GpuScene, view: &View, frames: u32) -> Result<f64, RenderError> {
        let format = self.target_format(view.output);
        let (color, depth) = self.targets(view, format)?;
        let (cv, dv) = (
            color.create_view(&Default::default()),
            depth.create_view(&Default::default()),
        );
        // One warm-up frame, outside the timing.
        let mut encoder = self.device.create_command_encoder(&Default::default());
        self.draw(&mut encoder, scene, view, &cv, format, &dv);
        self.queue.submit([encoder.finish()]);
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let t = std::time::Instant::now();
        for _ in 0..frames {
            let mut encoder = self.device.create_command_encoder(&Default::default());
            self.draw(&mut encoder, scene, view, &cv, format, &dv);
            self.queue.submit([encoder.finish()]);
        }
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        Ok(t.elapsed().as_secs_f64())
    }

    /// The colour format of a headless frame of `output`.
    fn target_format(&self, output: Output) -> wgpu::TextureFormat {
        match output {
            Output::Display => self.formats.display,
            Output::Radiance => self.formats.radiance,
        }
    }

    /// Renders one frame and reads it back.
    pub fn render(&self, scene: &GpuScene, view: &View) -> Result<Frame, RenderError> {
        self.checked(|| self.render_unchecked(scene, view))
    }

    fn render_unchecked(&self, scene: &GpuScene, view: &View) -> Result<Frame, RenderError> {
        let format = self.target_format(view.output);
        // Rgba32Uint radiance holds the f32 bits: the same bytes.
        let bytes_per_pixel = match view.output {
            Output::Display => 4u32,
            Output::Radiance => 16u32,
        };
        let (color, depth) = self.targets(view, format)?;
        let size = color.size();
        let row = (view.width * bytes_per_pixel).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: row as u64 * view.height as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let color_view = color.create_view(&Default::default());
        let depth_view = depth.create_view(&Default::default());
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        self.draw(&mut encoder, scene, view, &color_view, format, &depth_view);
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &color,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(view.height),
                },
            },
            size,
        );
        self.queue.submit([encoder.finish()]);
        let slice = readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let data = slice
            .get_mapped_range()
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let used = (view.width * bytes_per_pixel) as usize;
        let mut bytes = Vec::with_capacity(used * view.height as usize);
        for r in 0..view.height as usize {
            bytes.extend_from_slice(&data[r * row as usize..r * row as usize + used]);
        }
        drop(data);
        readback.unmap();
        let mut frame = Frame {
            width: view.width,
            height: view.height,
            rgba8: Vec::new(),
            radiance: Vec::new(),
        };
        match view.output {
            Output::Display => frame.rgba8 = bytes,
            Output::Radiance => frame.radiance = bytemuck::cast_slice(&bytes).to_vec(),
        }
        Ok(frame)
    }
}

fn make_pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    format: wgpu::TextureFormat,
    depth: wgpu::TextureFormat,
    wireframe: bool,
) -> wgpu::RenderPipeline {
    let attributes = wgpu::vertex_attr_array![
        0 => Float32x3, 1 => Float32x3, 2 => Float32x3, 3 => Float32x3, 4 => Float32x2, 5 => Float32x2
    ];
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("gl11"),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attributes,
            })],
        },
        // No culling: baked surfaces are seen from both sides, as with
        // GL 1.1's defaults.
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            cull_mode: None,
            polygon_mode: if wireframe {
                wgpu::PolygonMode::Line
            } else {
                wgpu::PolygonMode::Fill
            },
            ..Default::default()
        },
        // Reversed depth (1 near, 0 at infinity): no far plane, and
        // precision for scenes of any scale.
        depth_stencil: Some(wgpu::DepthStencilState {
            format: depth,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Greater),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            // Integer targets take the f32 bits of the radiance.
            entry_point: Some(if format == wgpu::TextureFormat::Rgba32Uint {
                "fs_bits"
            } else {
                "fs_main"
            }),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// The near plane for `camera` over a scene with world bounds `bounds`:
/// as far out as nothing in the scene is cut, which is what depth precision
/// depends on. That is just short of the scene's bounding box when the
/// camera is outside it, and `floor` times the distance to the box's far
/// corner when inside (or with no bounds, the distance to the target).
///
/// Reversed depth into a float buffer keeps its precision at any near
/// plane, so a `floor` of 1e-5 is fine on Vulkan, Metal and DX12. The GL
/// backend maps clip depth to [−1, 1] in the shader (`z′ = 2z − w`, GL has
/// no zero-to-one clip control there), which leaves it the resolution of an
/// f32 near 1: surfaces closer than about `6e-8 d² / near` fight at distance
/// d. It takes a floor of 1e-3 (`docs/rendering.md`).
pub fn near_plane(camera: &BakedCamera, bounds: Option<(Vec3, Vec3)>, floor: f32) -> f32 {
    let eye = Vec3::from(camera.position);
    let Some((lo, hi)) = bounds else {
        let d = (Vec3::from(camera.target) - eye).length();
        return (d * 1e-4).max(1e-6);
    };
    let outside = (lo - eye).max(eye - hi).max(Vec3::ZERO).length();
    let far = (eye - lo).abs().max((eye - hi).abs()).length();
    (outside * 0.9).max(far * floor).max(1e-6)
}

fn gpu_light(l: &BakedLight) -> GpuLight {
    let v4 = |v: [f32; 3], w: f32| [v[0], v[1], v[2], w];
    let unit = |d: [f32; 3]| Vec3::from(d).normalize_or(Vec3::NEG_Y).to_array();
    match *l {
        BakedLight::Point { position, intensity } => GpuLight {
            position: v4(position, 0.0),
            direction: [0.0; 4],
            strength: v4(intensity, 0.0),
        },
        BakedLight::Spot {
            position,
            direction,
            intensity,
            inner_cone,
            outer_cone,
        } => GpuLight {
            position: v4(position, 1.0),
            direction: v4(unit(direction), outer_cone.cos()),
            strength: v4(intensity, inner_cone.cos()),
        },
        BakedLight::Directional { direction, irradiance } => GpuLight {
            position: [0.0, 0.0, 0.0, 2.0],
            direction: v4(unit(direction), 0.0),
            strength: v4(irradiance, 0.0),
        },
    }
}

/// Reinhard fitted to what a radiance frame shows: the key 0.18 over the
/// log-average exitance (π × radiance) of the lit pixels, the white point
/// at the 99.5th percentile (so a few highlights do not set it). `None`
/// when nothing is lit.
pub fn auto_exposure(radiance: &[f32]) -> Option<lightbake::ToneMapping> {
    let mut lum: Vec<f32> = radiance
        .chunks_exact(4)
        .map(|c| std::f32::consts::PI * (0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]))
        .filter(|l| l.is_finite() && *l > 0.0)
        .collect();
    if lum.is_empty() {
        return None;
    }
    let log_avg = (lum.iter().map(|l| (*l as f64).ln()).sum::<f64>() / lum.len() as f64).exp();
    let scale = (0.18 / log_avg) as f32;
    lum.sort_by(f32::total_cmp);
    let white = lum[((lum.len() - 1) as f64 * 0.995) as usize] * scale;
    Some(lightbake::ToneMapping {
        scale,
        white: white.max(1e-6),
    })
}

/// Parses and validates the shader with naga (all validation flags, all
/// capabilities), as the tests do; returns naga's message on failure.
pub fn validate_shader() -> Result<(), String> {
    let module = naga::front::wgsl::parse_str(SHADER).map_err(|e| e.emit_to_string(SHADER))?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .map(|_| ())
        .map_err(|e| e.emit_to_string(SHADER))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shader's `tone_map`, on the CPU.
    fn tone(c: [f32; 3], t: lightbake::ToneMapping) -> [f32; 3] {
        let lw = 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
        let l = lw * t.scale;
        let ld = l * (1.0 + l / (t.white * t.white)) / (1.0 + l);
        c.map(|x| (x * ld / lw).clamp(0.0, 1.0))
    }

    #[test]
    fn a_device_error_is_an_error_not_a_panic() {
        // A buffer both read- and write-mapped is a validation error in
        // WebGPU: it must come back as RenderError::Gpu, and the renderer
        // must go on working after it.
        let opened = Renderer::new();
        let Some(r) = crate::expect_renderer(opened.as_ref()) else {
            return;
        };
        let e = r
            .checked(|| {
                let _ = r.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("invalid"),
                    size: 4,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::MAP_WRITE,
                    mapped_at_creation: false,
                });
                Ok(())
            })
            .unwrap_err();
        assert!(matches!(e, RenderError::Gpu(_)), "{e}");
        assert!(!e.to_string().contains('\n'), "one line: {e}");
        r.self_test().unwrap();
    }

    #[test]
    fn the_near_plane_reaches_the_scene_and_no_further() {
        let camera = BakedCamera {
            name: "c".into(),
            position: [0.0, 0.0, 10.0],
            target: [0.0; 3],
            up: [0.0, 1.0, 0.0],
            fov_y: 1.0,
            znear: None,
            zfar: None,
        };
        let bounds = Some((Vec3::splat(-1.0), Vec3::splat(1.0)));
        // Outside the box: just short of its nearest face, 9 away.
        assert!((near_plane(&camera, bounds, 1e-5) - 8.1).abs() < 1e-4);
        // Inside: the floor times the distance to the far corner.
        let inside = BakedCamera {
            position: [0.0; 3],
            ..camera.clone()
        };
        let far = 3f32.sqrt();
        assert!((near_plane(&inside, bounds, 1e-3) - far * 1e-3).abs() < 1e-7);
        assert!(near_plane(&camera, None, 1e-3) > 0.0);
    }

    #[test]
    fn inverse_tone_undoes_the_bake_operator() {
        let t = lightbake::ToneMapping { scale: 0.7, white: 3.0 };
        for c in [[0.01f32, 0.02, 0.03], [0.5, 0.4, 0.3], [2.0, 1.5, 1.0]] {
            let back = inverse_tone(tone(c, t), Some(t));
            for k in 0..3 {
                assert!((back[k] - c[k]).abs() < 1e-3 * c[k].max(1.0), "{c:?} → {back:?}");
            }
        }
        assert_eq!(inverse_tone([0.0; 3], Some(t)), [0.0; 3]);
        assert_eq!(inverse_tone([0.3; 3], None), [0.3; 3]);
    }

    #[test]
    fn half_floats_round_trip_the_values_light_maps_hold() {
        let to_f32 = |h: u16| {
            let (s, e, m) = ((h >> 15) as u32, ((h >> 10) & 0x1f) as i32, (h & 0x3ff) as f32);
            let v = if e == 0 {
                m / 1024.0 * 2f32.powi(-14)
            } else {
                (1.0 + m / 1024.0) * 2f32.powi(e - 15)
            };
            if s == 1 {
                -v
            } else {
                v
            }
        };
        for x in [0.0f32, 1.0, 0.5, 1e-3, 2.7, 1000.0, 6e-5] {
            let y = to_f32(f32_to_f16(x));
            assert!((y - x).abs() <= x * 1e-3 + 1e-7, "{x} → {y}");
        }
        assert_eq!(f32_to_f16(1e9), 0x7c00);
    }
}
