//! Choosing an adapter and the formats it can draw into, and keeping wgpu's
//! errors away from its default panic handler.
//!
//! Adapters differ in what they render to: Mesa's llvmpipe under the GL
//! backend cannot draw into `Rgba32Float`, for example. [`Formats::choose`]
//! reads what the adapter reports for each candidate format and takes the
//! first that works, so that every adapter of at least OpenGL ES 3 draws
//! both outputs:
//! - display: `Rgba8UnormSrgb`, or `Rgba8Unorm` with the shader encoding sRGB;
//! - radiance: `Rgba32Float`, or `Rgba32Uint` holding each channel's f32 bits
//!   (color-renderable on every GLES 3 device; the frame is exact either way);
//! - depth: `Depth32Float`, or `Depth24Plus`.
//!
//! Every device operation runs inside error scopes ([`scoped`]), and each
//! device gets an uncaptured-error handler that records instead of
//! panicking, so a validation error becomes a [`crate::RenderError`].

use std::sync::{Arc, Mutex};

use wgpu::{TextureFormat, TextureUsages};

/// The formats a renderer draws into, chosen from what its adapter reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Formats {
    /// 8-bit display colours.
    pub display: TextureFormat,
    /// Linear radiance: `Rgba32Float`, or `Rgba32Uint` with the f32 bits.
    pub radiance: TextureFormat,
    /// The depth buffer.
    pub depth: TextureFormat,
    /// Light-map pages (linear radiosity, filtered).
    pub light_map: TextureFormat,
}

/// Which formats [`Formats::choose`] may take.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum FormatPolicy {
    /// The first of each list the adapter can draw into (sRGB and float
    /// targets where there are).
    #[default]
    Native,
    /// The formats every OpenGL ES 3 device draws into (`Rgba8Unorm` with
    /// shader sRGB, `Rgba32Uint` radiance bits), whatever the adapter
    /// offers: for testing that these paths give the native frames.
    Portable,
}

impl Formats {
    /// The first usable format of each list, or why there is none.
    pub fn choose(adapter: &wgpu::Adapter, policy: FormatPolicy) -> Result<Formats, String> {
        let target = TextureUsages::RENDER_ATTACHMENT | TextureUsages::COPY_SRC;
        let can = |f: TextureFormat, usage: TextureUsages| {
            let features = adapter.get_texture_format_features(f);
            features.allowed_usages.contains(usage)
        };
        let first = |what: &str, list: &[TextureFormat], usage: TextureUsages| {
            list.iter()
                .copied()
                .find(|&f| can(f, usage))
                .ok_or_else(|| format!("it cannot draw {what} into any of {list:?}"))
        };
        let (display, radiance): (&[TextureFormat], &[TextureFormat]) = match policy {
            FormatPolicy::Native => (
                &[TextureFormat::Rgba8UnormSrgb, TextureFormat::Rgba8Unorm],
                &[TextureFormat::Rgba32Float, TextureFormat::Rgba32Uint],
            ),
            FormatPolicy::Portable => (&[TextureFormat::Rgba8Unorm], &[TextureFormat::Rgba32Uint]),
        };
        let light_map = TextureFormat::Rgba16Float;
        let filterable = adapter
            .get_texture_format_features(light_map)
            .flags
            .contains(wgpu::TextureFormatFeatureFlags::FILTERABLE);
        if !can(light_map, TextureUsages::TEXTURE_BINDING) || !filterable {
            return Err(format!("it cannot sample {light_map:?} textures with filtering"));
        }
        Ok(Formats {
            display: first("display colours", display, target)?,
            radiance: first("radiance", radiance, target)?,
            depth: first(
                "depth",
                &[TextureFormat::Depth32Float, TextureFormat::Depth24Plus],
                TextureUsages::RENDER_ATTACHMENT,
            )?,
            light_map,
        })
    }

    /// Whether the shader must encode sRGB itself for a display target of
    /// `format` (an 8-bit target without hardware sRGB).
    pub fn shader_srgb(format: TextureFormat) -> bool {
        matches!(
            format,
            TextureFormat::Rgba8Unorm | TextureFormat::Bgra8Unorm | TextureFormat::Rgb10a2Unorm
        )
    }
}

/// Errors wgpu reported outside any scope: kept here instead of reaching
/// wgpu's default handler, which panics.
#[derive(Clone, Default)]
pub(crate) struct Uncaptured(Arc<Mutex<Vec<String>>>);

impl Uncaptured {
    /// Installs the handler on `device`.
    pub(crate) fn install(device: &wgpu::Device) -> Self {
        let me = Uncaptured::default();
        let log = me.0.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            log.lock().unwrap_or_else(|p| p.into_inner()).push(e.to_string());
        }));
        me
    }

    /// The errors recorded since the last call.
    pub(crate) fn take(&self) -> Vec<String> {
        std::mem::take(&mut *self.0.lock().unwrap_or_else(|p| p.into_inner()))
    }
}

/// Runs `f` inside validation, out-of-memory and internal error scopes on
/// `device`; the first error any of them caught (or one recorded by the
/// uncaptured handler meanwhile) is returned instead of `f`'s result.
pub(crate) fn scoped<T>(device: &wgpu::Device, uncaptured: &Uncaptured, f: impl FnOnce() -> T) -> Result<T, String> {
    let memory = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
    let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let internal = device.push_error_scope(wgpu::ErrorFilter::Internal);
    let out = f();
    let mut errors: Vec<String> = [internal.pop(), validation.pop(), memory.pop()]
        .into_iter()
        .filter_map(|p| pollster::block_on(p).map(|e| e.to_string()))
        .collect();
    errors.extend(uncaptured.take());
    match errors.into_iter().next() {
        None => Ok(out),
        Some(e) => Err(one_line(&e)),
    }
}

/// A wgpu error's message on one line (its causes joined by ": ").
pub(crate) fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && *l != "Caused by:")
        .collect::<Vec<_>>()
        .join(": ")
}

/// Prepares the process for a headless Vulkan instance, once, before the
/// first.
///
/// wgpu enables `VK_KHR_wayland_surface` on every Vulkan instance, and
/// Mesa's device-select layer (an implicit layer that ships with
/// `mesa-vulkan-drivers`), seeing it, connects to the Wayland compositor to
/// learn the desktop's default GPU. Where there is no session
/// (`XDG_RUNTIME_DIR` unset: ssh, containers, CI) libwayland prints
/// `error: XDG_RUNTIME_DIR is invalid or not set in the environment.` on
/// every instance. A headless renderer has no window and ranks the adapters
/// itself ([`preference`]), so it turns the layer off with the loader's
/// switch for it, `NODEVICE_SELECT=1`. It leaves the layer on where the user
/// asked it to choose (`MESA_VK_DEVICE_SELECT`, `DRI_PRIME`) or set
/// `NODEVICE_SELECT` already. The variable is set once, before this
/// process creates any graphics instance (every headless one waits on the
/// same `Once`).
pub(crate) fn headless_vulkan_environment() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let user_choice = ["NODEVICE_SELECT", "MESA_VK_DEVICE_SELECT", "DRI_PRIME"]
            .iter()
            .any(|v| std::env::var_os(v).is_some());
        if !user_choice {
            std::env::set_var("NODEVICE_SELECT", "1");
        }
    });
}

/// How much an adapter is preferred: real GPUs first, then virtual ones,
/// then software; Vulkan (or the platform's native API) before GL.
pub(crate) fn preference(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    let backend = match info.backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        wgpu::Backend::Gl => 1,
        _ => 2,
    };
    (kind, backend)
}

/// An adapter's name, backend and kind, as the renderer reports them.
pub(crate) fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
}

/// The adapter a test run expects, from `RENDER_ADAPTER_EXPECT`: `vulkan`,
/// `gl` (the backend the renderer must have chosen) or `none` (no adapter
/// may render). Unset, any outcome is accepted, and a missing adapter
/// skips the renderer's tests outside CI.
pub fn expect_renderer<'r>(r: Result<&'r crate::Renderer, &crate::RenderError>) -> Option<&'r crate::Renderer> {
    let expect = std::env::var("RENDER_ADAPTER_EXPECT").ok();
    match (r, expect.as_deref()) {
        (Err(e), Some("none")) => {
            eprintln!("no adapter, as RENDER_ADAPTER_EXPECT=none says: {e}");
            None
        }
        (Ok(r), Some("none")) => panic!("RENDER_ADAPTER_EXPECT=none, yet {} renders", r.adapter_name()),
        (Ok(r), Some(backend)) => {
            let got = format!("{:?}", r.backend()).to_lowercase();
            assert_eq!(
                got,
                backend,
                "RENDER_ADAPTER_EXPECT={backend}, but {} renders",
                r.adapter_name()
            );
            Some(r)
        }
        (Ok(r), None) => Some(r),
        (Err(e), Some(backend)) => panic!("RENDER_ADAPTER_EXPECT={backend}, but {e}"),
        (Err(e), None) if std::env::var_os("CI").is_some() => {
            panic!("CI must have a graphics adapter (lavapipe from mesa-vulkan-drivers), or set RENDER_ADAPTER_EXPECT=none: {e}")
        }
        (Err(e), None) => {
            eprintln!("skipping: {e}");
            None
        }
    }
}
