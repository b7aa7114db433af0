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
mod device;
mod draw;
mod upload;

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
