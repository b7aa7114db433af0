//! The live viewer, `cargo xtask view SCENE`: a window (winit + wgpu)
//! showing the bake as it happens. A crate of its own, so that the bake's
//! build carries no window system (winit, X11 and Wayland are about a third
//! of a cold build); `cargo xtask view` runs this crate's binary.
//!
//! Main types: [`ViewOptions`] in, [`run`] opens the window and returns a
//! [`ViewReport`] once it closes.
//!
//! ```no_run
//! let scene = bake::pipeline::SceneSource::parse("fixtures/cornell-box/scene.toml").unwrap();
//! let report = viewer::run(viewer::ViewOptions {
//!     scene,
//!     out: "out".into(),
//!     width: 1280,
//!     height: 720,
//!     screenshot: None,
//!     auto_exposure: false,
//! })
//! .unwrap();
//! println!("first picture after {:?} s", report.first_picture);
//! ```
//! The pipeline runs on a worker thread; after every solver
//! iteration the window swaps in the new solution, so the first picture
//! arrives as soon as the first iteration does and improves from there.
//!
//! Keys: `Tab` orbit / fly camera; orbit: drag to turn, wheel to zoom,
//! right-drag to pan; fly: drag to look, W A S D to move, Q E down / up,
//! Shift faster. `P` cycles specular (off, per vertex, per pixel), `L`
//! baked light / plain local lighting, `M` the bake's light maps / the
//! solution's vertex colours on the refined mesh (light maps show once the
//! bake has written them), `F` wireframe, `X` the bake's own
//! exposure (default: what glTF viewers show) / one fitted to the view, `+` `-` exposure in half
//! stops, `C` the next scene camera, `Esc` quits. The title bar shows the bake's progress and the
//! toggles.
#![deny(missing_docs)]

use std::path::PathBuf;
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use glam::Vec3;
use lightbake::{BakedCamera, BakedScene};
use render_gl11::{GpuScene, Lighting, Output, Renderer, SpecularMode, View};
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

use bake::pipeline::{SceneSource, Stage, Update};

/// What the viewer opens.
#[derive(Clone, Debug)]
pub struct ViewOptions {
    /// The scene to bake and show.
    pub scene: SceneSource,
    /// Where the bake writes (as `cargo xtask bake --out`).
    pub out: PathBuf,
    /// Window size.
    pub width: u32,
    /// Window size.
    pub height: u32,
    /// Save the window's last frame here once the bake has finished, then
    /// close (for tests and documentation).
    pub screenshot: Option<PathBuf>,
    /// Start with the exposure fitted to the view (else the bake's own,
    /// which glTF viewers show).
    pub auto_exposure: bool,
}

enum Msg {
    Update(Update),
    Done(Result<(), String>),
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum CameraMode {
    Orbit,
    Fly,
}

struct Camera {
    mode: CameraMode,
    target: Vec3,
    /// Orbit: distance from the target; fly: unused.
    distance: f32,
    yaw: f32,
    pitch: f32,
    position: Vec3,
    fov_y: f32,
    /// Scene size, for speeds and zoom limits.
    scale: f32,
}

impl Camera {
    fn from_baked(c: &BakedCamera, scale: f32) -> Self {
        let (p, t) = (Vec3::from(c.position), Vec3::from(c.target));
        let d = (t - p).normalize_or(Vec3::NEG_Z);
        Camera {
            mode: CameraMode::Orbit,
            target: t,
            distance: (t - p).length().max(scale * 1e-3),
            yaw: d.x.atan2(-d.z),
            pitch: d.y.clamp(-1.0, 1.0).asin(),
            position: p,
            fov_y: c.fov_y,
            scale,
        }
    }

    fn forward(&self) -> Vec3 {
        Vec3::new(
            self.yaw.sin() * self.pitch.cos(),
            self.pitch.sin(),
            -self.yaw.cos() * self.pitch.cos(),
        )
    }

    fn baked(&self) -> BakedCamera {
        let eye = match self.mode {
            CameraMode::Orbit => self.target - self.forward() * self.distance,
            CameraMode::Fly => self.position,
        };
        BakedCamera {
            name: "viewer".into(),
            position: eye.to_array(),
            target: (eye + self.forward()).to_array(),
            up: [0.0, 1.0, 0.0],
            fov_y: self.fov_y,
            znear: None,
            zfar: None,
        }
    }

    fn switch(&mut self) {
        match self.mode {
            CameraMode::Orbit => {
                self.position = self.target - self.forward() * self.distance;
                self.mode = CameraMode::Fly;
            }
            CameraMode::Fly => {
                self.target = self.position + self.forward() * self.distance;
                self.mode = CameraMode::Orbit;
            }
        }
    }
}

struct Gpu {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    renderer: Renderer,
    depth: wgpu::TextureView,
}

struct App {
    opts: ViewOptions,
    rx: mpsc::Receiver<Msg>,
    gpu: Option<Gpu>,
    scene: Option<(BakedScene, GpuScene)>,
    camera: Option<Camera>,
    camera_index: usize,
    status: String,
    specular: SpecularMode,
    lighting: Lighting,
    light_maps: bool,
    /// The latest solution with vertex colours on the refined mesh, and
    /// the finished bake's light-mapped output (when it has light maps):
    /// `M` switches between them.
    vertex_scene: Option<BakedScene>,
    mapped_scene: Option<BakedScene>,
    wireframe: bool,
    /// Exposure fitted to the view (None: the bake's own, `COLOR_0`).
    exposure: Option<lightbake::ToneMapping>,
    auto_exposure: bool,
    /// Exposure correction in stops (`+` / `-`).
    stops: f32,
    frames: u64,
    uploads: u64,
    held: std::collections::HashSet<String>,
    shift: bool,
    dragging: Option<MouseButton>,
    last_cursor: Option<(f64, f64)>,
    last_frame: Instant,
    started: Instant,
    first_picture: Option<f64>,
    finished: Option<Result<(), String>>,
    frames_after_finish: u32,
    error: Option<anyhow::Error>,
    shot_from_window: Option<bool>,
}

/// What a viewer session did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewReport {
    /// Seconds from opening until the first solution was on screen.
    pub first_picture: Option<f64>,
    /// With a screenshot asked for: whether it is the window's own image
    /// (`true`) or, where the window's images cannot be copied, an
    /// off-screen render of the same view (`false`).
    pub screenshot_from_window: Option<bool>,
}

fn depth_view(renderer: &Renderer, w: u32, h: u32) -> wgpu::TextureView {
    renderer
        .device()
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("depth"),
            size: wgpu::Extent3d {
                width: w.max(1),
                height: h.max(1),
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: renderer.depth_format(),
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        })
        .create_view(&Default::default())
}

impl App {
    fn init_gpu(&mut self, event_loop: &ActiveEventLoop) -> Result<()> {
        let attrs = Window::default_attributes()
            .with_title("light baker")
            .with_inner_size(winit::dpi::PhysicalSize::new(self.opts.width, self.opts.height));
        let window = Arc::new(event_loop.create_window(attrs).context("opening a window")?);
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_with_display_handle_from_env(Box::new(
            event_loop.owned_display_handle(),
        )));
        let surface = instance
            .create_surface(window.clone())
            .context("a drawing surface for the window")?;
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: Some(&surface),
            apply_limit_buckets: false,
        }))
        .context("no graphics adapter can draw to this window")?;
        let renderer = Renderer::with_adapter(&adapter)?;
        let size = window.inner_size();
        let caps = surface.get_capabilities(&adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| f.is_srgb())
            .or_else(|| caps.formats.first().copied())
            .context("the window offers no surface format")?;
        let mut usage = wgpu::TextureUsages::RENDER_ATTACHMENT;
        if caps.usages.contains(wgpu::TextureUsages::COPY_SRC) {
            usage |= wgpu::TextureUsages::COPY_SRC;
        }
        let config = wgpu::SurfaceConfiguration {
            usage,
            format,
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode: wgpu::PresentMode::AutoVsync,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps
                .alpha_modes
                .first()
                .copied()
                .unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: vec![],
            color_space: Default::default(),
        };
        surface.configure(renderer.device(), &config);
        let depth = depth_view(&renderer, config.width, config.height);
        self.gpu = Some(Gpu {
            window,
            surface,
            config,
            renderer,
            depth,
        });
        Ok(())
    }

    fn title(&self) -> String {
        let spec = match self.specular {
            SpecularMode::Off => "off",
            SpecularMode::PerVertex => "per vertex",
            SpecularMode::PerPixel => "per pixel",
        };
        let light = match self.lighting {
            Lighting::Baked => "baked",
            Lighting::Local => "local only",
        };
        let cam = match self.camera.as_ref().map(|c| c.mode) {
            Some(CameraMode::Fly) => "fly",
            _ => "orbit",
        };
        let output = match (self.light_maps, self.mapped_scene.is_some()) {
            (true, true) => "light maps",
            (true, false) if self.finished.is_some() => "light maps (none in this bake: vertex colours shown)",
            (true, false) => "light maps (once the bake finishes; vertex colours now)",
            _ => "vertex colours",
        };
        let exposure = if self.auto_exposure {
            format!("auto exposure {:+.1} EV", self.stops)
        } else {
            "the bake's exposure".to_string()
        };
        format!(
            "light baker — {} | light: {light} | specular: {spec} | {output} | {exposure} | {cam}{}",
            self.status,
            if self.wireframe { " | wireframe" } else { "" }
        )
    }

    fn receive(&mut self) {
        while let Ok(msg) = self.rx.try_recv() {
            match msg {
                Msg::Update(Update::Stage(s)) => {
                    self.status = format!("{} done", format!("{s:?}").to_lowercase());
                }
                Msg::Update(Update::Solution {
                    scene,
                    iteration,
                    links,
                }) => {
                    self.status = format!(
                        "solving: iteration {iteration}, {links} links, {:.1} s",
                        self.started.elapsed().as_secs_f64()
                    );
                    self.vertex_scene = Some((*scene).clone());
                    self.show(*scene);
                }
                Msg::Done(r) => {
                    // The bake's own output: light maps where it made them.
                    if r.is_ok() {
                        if let Ok(baked) = bake::render::read_bake(&self.opts.out.join("baked.glb")) {
                            if !baked.light_maps.is_empty() {
                                self.mapped_scene = Some(baked.clone());
                                self.light_maps = true;
                                self.show(baked);
                            }
                        }
                    }
                    self.status = match &r {
                        Ok(()) => format!("baked in {:.1} s", self.started.elapsed().as_secs_f64()),
                        Err(e) => format!("bake failed: {e}"),
                    };
                    self.finished = Some(r);
                }
            }
        }
    }

    fn show(&mut self, scene: BakedScene) {
        let Some(gpu) = &self.gpu else { return };
        match gpu.renderer.upload(&scene) {
            Ok(g) => {
                if self.camera.is_none() {
                    let scale = scene_scale(&scene);
                    let c = scene
                        .cameras
                        .first()
                        .cloned()
                        .unwrap_or_else(|| render_gl11::default_camera(&scene));
                    self.camera = Some(Camera::from_baked(&c, scale));
                }
                if self.first_picture.is_none() {
                    self.first_picture = Some(self.started.elapsed().as_secs_f64());
                }
                self.scene = Some((scene, g));
                self.uploads += 1;
            }
            Err(e) => self.status = format!("upload failed: {e}"),
        }
    }

    fn view(&self, w: u32, h: u32) -> Option<View> {
        Some(View {
            camera: self.camera.as_ref()?.baked(),
            width: w,
            height: h,
            specular: self.specular,
            output: Output::Display,
            lighting: self.lighting,
            wireframe: self.wireframe,
            exposure: self.exposure.map(|t| lightbake::ToneMapping {
                scale: t.scale * 2f32.powf(self.stops),
                white: t.white,
            }),
        })
    }

    fn step_camera(&mut self) {
        let dt = self.last_frame.elapsed().as_secs_f32().min(0.1);
        self.last_frame = Instant::now();
        let Some(c) = self.camera.as_mut() else { return };
        if c.mode != CameraMode::Fly {
            return;
        }
        let speed = c.scale * 0.4 * if self.shift { 4.0 } else { 1.0 } * dt;
        let f = c.forward();
        let right = f.cross(Vec3::Y).normalize_or(Vec3::X);
        let mut m = Vec3::ZERO;
        for (k, d) in [
            ("w", f),
            ("s", -f),
            ("d", right),
            ("a", -right),
            ("e", Vec3::Y),
            ("q", -Vec3::Y),
        ] {
            if self.held.contains(k) {
                m += d;
            }
        }
        c.position += m * speed;
    }

    /// Fits the exposure to a small radiance frame of the current view.
    fn fit_exposure(&mut self) {
        if !self.auto_exposure {
            self.exposure = None;
            return;
        }
        let (Some(gpu), Some((_, scene))) = (&self.gpu, &self.scene) else {
            return;
        };
        if let Some(mut v) = self.view(192, 108) {
            v.output = Output::Radiance;
            v.exposure = None;
            if let Ok(f) = gpu.renderer.render(scene, &v) {
                self.exposure = render_gl11::auto_exposure(&f.radiance);
            }
        }
    }

    fn redraw(&mut self) -> Result<()> {
        let had = self.uploads;
        self.receive();
        self.step_camera();
        self.frames += 1;
        let updated = self.uploads != had || self.frames % 30 == 1;
        if updated || (self.auto_exposure && self.exposure.is_none()) {
            self.fit_exposure();
        }
        let title = self.title();
        let Some(gpu) = &mut self.gpu else { return Ok(()) };
        gpu.window.set_title(&title);
        let frame = match gpu.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t) | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            _ => {
                gpu.surface.configure(gpu.renderer.device(), &gpu.config);
                return Ok(());
            }
        };
        let target = frame.texture.create_view(&Default::default());
        let mut encoder = gpu.renderer.device().create_command_encoder(&Default::default());
        let (w, h) = (gpu.config.width, gpu.config.height);
        let view = self.view(w, h);
        let gpu = self.gpu.as_ref().expect("set");
        match (&self.scene, view) {
            (Some((_, scene)), Some(view)) => {
                gpu.renderer
                    .draw(&mut encoder, scene, &view, &target, gpu.config.format, &gpu.depth)
            }
            _ => {
                // Still preprocessing: a dark grey frame.
                let _ = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("waiting"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &target,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color {
                                r: 0.05,
                                g: 0.05,
                                b: 0.05,
                                a: 1.0,
                            }),
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    depth_stencil_attachment: None,
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
            }
        }
        let shot = self.finished.is_some() && self.scene.is_some() && self.opts.screenshot.is_some();
        let readback = (shot && gpu.config.usage.contains(wgpu::TextureUsages::COPY_SRC))
            .then(|| copy_out(gpu, &mut encoder, &frame.texture));
        gpu.renderer.queue().submit([encoder.finish()]);
        if let Some((buffer, row)) = readback {
            self.frames_after_finish += 1;
            // A couple of frames after the end, so the last solution is on screen.
            if self.frames_after_finish >= 3 {
                let path = self.opts.screenshot.clone().expect("set");
                save_readback(gpu, &buffer, row, &path)?;
                self.shot_from_window = Some(true);
                self.opts.screenshot = None;
                self.frames_after_finish = u32::MAX;
            }
        } else if shot {
            // The window's images cannot be copied: render the same view
            // off screen instead.
            if let (Some((_, scene)), Some(view)) = (&self.scene, self.view(w, h)) {
                let path = self.opts.screenshot.clone().expect("set");
                gpu.renderer.render(scene, &view)?.save_png(&path)?;
                self.shot_from_window = Some(false);
                self.opts.screenshot = None;
                self.frames_after_finish = u32::MAX;
            }
        }
        gpu.renderer.queue().present(frame);
        Ok(())
    }

    fn key(&mut self, key: &Key, pressed: bool, event_loop: &ActiveEventLoop) {
        let name = match key {
            Key::Character(c) => c.to_lowercase(),
            Key::Named(NamedKey::Shift) => {
                self.shift = pressed;
                return;
            }
            Key::Named(NamedKey::Escape) if pressed => {
                event_loop.exit();
                return;
            }
            Key::Named(NamedKey::Tab) if pressed => {
                if let Some(c) = self.camera.as_mut() {
                    c.switch();
                }
                return;
            }
            _ => return,
        };
        if !pressed {
            self.held.remove(&name);
            return;
        }
        let fly = self.camera.as_ref().is_some_and(|c| c.mode == CameraMode::Fly);
        match name.as_str() {
            "p" => {
                self.specular = match self.specular {
                    SpecularMode::Off => SpecularMode::PerVertex,
                    SpecularMode::PerVertex => SpecularMode::PerPixel,
                    SpecularMode::PerPixel => SpecularMode::Off,
                }
            }
            "l" => {
                self.lighting = match self.lighting {
                    Lighting::Baked => Lighting::Local,
                    Lighting::Local => Lighting::Baked,
                }
            }
            "m" => {
                self.light_maps = !self.light_maps;
                let next = if self.light_maps {
                    &self.mapped_scene
                } else {
                    &self.vertex_scene
                };
                if let Some(scene) = next.clone() {
                    self.show(scene);
                }
            }
            "x" => {
                self.auto_exposure = !self.auto_exposure;
                self.fit_exposure();
            }
            "+" | "=" => self.stops += 0.5,
            "-" => self.stops -= 0.5,
            "f" => {
                let supported = self.gpu.as_ref().is_some_and(|g| g.renderer.supports_wireframe());
                self.wireframe = !self.wireframe && supported;
            }
            "c" => {
                if let Some((scene, _)) = &self.scene {
                    if !scene.cameras.is_empty() {
                        self.camera_index = (self.camera_index + 1) % scene.cameras.len();
                        let scale = scene_scale(scene);
                        self.camera = Some(Camera::from_baked(&scene.cameras[self.camera_index], scale));
                    }
                }
            }
            k if fly => {
                self.held.insert(k.to_string());
            }
            _ => {}
        }
    }
}

fn scene_scale(scene: &BakedScene) -> f32 {
    render_gl11::scene_bounds(scene).map_or(1.0, |(lo, hi)| (hi - lo).length().max(1e-6))
}

fn copy_out(gpu: &Gpu, encoder: &mut wgpu::CommandEncoder, texture: &wgpu::Texture) -> (wgpu::Buffer, u32) {
    let (w, h) = (gpu.config.width, gpu.config.height);
    let row = (w * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    let buffer = gpu.renderer.device().create_buffer(&wgpu::BufferDescriptor {
        label: Some("screenshot"),
        size: row as u64 * h as u64,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(h),
            },
        },
        wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
    );
    (buffer, row)
}

fn save_readback(gpu: &Gpu, buffer: &wgpu::Buffer, row: u32, path: &std::path::Path) -> Result<()> {
    let slice = buffer.slice(..);
    let (tx, rx) = mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    gpu.renderer
        .device()
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    rx.recv()?.map_err(|e| anyhow::anyhow!("{e}"))?;
    let data = slice.get_mapped_range().map_err(|e| anyhow::anyhow!("{e}"))?;
    let (w, h) = (gpu.config.width, gpu.config.height);
    let bgra = matches!(
        gpu.config.format,
        wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
    );
    let mut img = image::RgbaImage::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let i = (y * row + x * 4) as usize;
            let p = &data[i..i + 4];
            let rgba = if bgra {
                [p[2], p[1], p[0], 255]
            } else {
                [p[0], p[1], p[2], 255]
            };
            img.put_pixel(x, y, image::Rgba(rgba));
        }
    }
    drop(data);
    buffer.unmap();
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)?;
    Ok(bake::pipeline::write_atomic(path, &bytes)?)
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gpu.is_none() {
            if let Err(e) = self.init_gpu(event_loop) {
                self.error = Some(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                if let Some(gpu) = &mut self.gpu {
                    gpu.config.width = size.width.max(1);
                    gpu.config.height = size.height.max(1);
                    gpu.surface.configure(gpu.renderer.device(), &gpu.config);
                    gpu.depth = depth_view(&gpu.renderer, gpu.config.width, gpu.config.height);
                }
            }
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.redraw() {
                    self.error = Some(e);
                    event_loop.exit();
                    return;
                }
                if self.frames_after_finish == u32::MAX {
                    event_loop.exit();
                }
            }
            WindowEvent::KeyboardInput { event, .. } => {
                self.key(&event.logical_key, event.state == ElementState::Pressed, event_loop);
            }
            WindowEvent::MouseInput { state, button, .. } => {
                self.dragging = (state == ElementState::Pressed).then_some(button);
                self.last_cursor = None;
            }
            WindowEvent::CursorMoved { position, .. } => {
                if let (Some(button), Some((x0, y0))) = (self.dragging, self.last_cursor) {
                    let (dx, dy) = ((position.x - x0) as f32, (position.y - y0) as f32);
                    if let Some(c) = self.camera.as_mut() {
                        match (button, c.mode) {
                            (MouseButton::Right, CameraMode::Orbit) => {
                                let f = c.forward();
                                let right = f.cross(Vec3::Y).normalize_or(Vec3::X);
                                let up = right.cross(f);
                                let k = c.distance * 0.002;
                                c.target += (-right * dx + up * dy) * k;
                            }
                            _ => {
                                c.yaw += dx * 0.005;
                                c.pitch = (c.pitch - dy * 0.005).clamp(-1.55, 1.55);
                            }
                        }
                    }
                }
                self.last_cursor = Some((position.x, position.y));
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let steps = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                };
                if let Some(c) = self.camera.as_mut() {
                    c.distance = (c.distance * 0.9f32.powf(steps)).clamp(c.scale * 1e-4, c.scale * 20.0);
                }
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, _event_loop: &ActiveEventLoop) {
        if let Some(gpu) = &self.gpu {
            gpu.window.request_redraw();
        }
    }
}

/// Opens the window and bakes in the background; returns when the window
/// closes (or, with a screenshot asked for, once it is written). Returns
/// when the first picture of the solution was on screen.
pub fn run(opts: ViewOptions) -> Result<ViewReport> {
    let mut builder = EventLoop::builder();
    // Tests drive the viewer from a worker thread.
    #[cfg(target_os = "linux")]
    {
        use winit::platform::wayland::EventLoopBuilderExtWayland;
        use winit::platform::x11::EventLoopBuilderExtX11;
        EventLoopBuilderExtX11::with_any_thread(&mut builder, true);
        EventLoopBuilderExtWayland::with_any_thread(&mut builder, true);
    }
    let event_loop = builder.build().context("opening the window system (is DISPLAY set?)")?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let (tx, rx) = mpsc::channel();
    let auto_exposure = opts.auto_exposure;
    let src = opts.scene.clone();
    let out = opts.out.clone();
    let worker = std::thread::spawn(move || {
        let tx_updates = std::sync::Mutex::new(tx.clone());
        let observer = move |u: Update| {
            let _ = tx_updates.lock().map(|t| t.send(Msg::Update(u)));
        };
        let r = bake::pipeline::bake_observed(&src, Stage::Output, None, &out, Some(&observer), None);
        let r = r.and_then(|(_, report)| {
            bake::pipeline::write_atomic(&out.join("report.json"), &serde_json::to_vec_pretty(&report)?)
        });
        let _ = tx.send(Msg::Done(r.map_err(|e| format!("{e:#}"))));
    });
    let mut app = App {
        opts,
        rx,
        gpu: None,
        scene: None,
        camera: None,
        camera_index: 0,
        status: "loading".into(),
        specular: SpecularMode::PerPixel,
        lighting: Lighting::Baked,
        light_maps: false,
        vertex_scene: None,
        mapped_scene: None,
        wireframe: false,
        held: Default::default(),
        shift: false,
        dragging: None,
        last_cursor: None,
        last_frame: Instant::now(),
        started: Instant::now(),
        first_picture: None,
        finished: None,
        frames_after_finish: 0,
        error: None,
        shot_from_window: None,
        exposure: None,
        auto_exposure,
        stops: 0.0,
        frames: 0,
        uploads: 0,
    };
    event_loop.run_app(&mut app).context("running the window")?;
    if let Some(e) = app.error.take() {
        return Err(e);
    }
    // The window closed; the bake still finishes (and writes its files).
    let _ = worker.join();
    if let Some(Err(e)) = app.finished.take() {
        anyhow::bail!("the bake failed: {e}");
    }
    Ok(ViewReport {
        first_picture: app.first_picture,
        screenshot_from_window: app.shot_from_window,
    })
}
