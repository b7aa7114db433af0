//! Opening a device: the adapter chosen, the pipelines built, and a test
//! frame checked before the renderer is kept.

use super::draw::make_pipeline;
use super::*;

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

    pub(crate) fn open(backends: wgpu::Backends, policy: FormatPolicy) -> Result<Self, RenderError> {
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
    pub(crate) fn build(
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
    pub(crate) fn self_test(&self) -> Result<(), String> {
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
    pub(crate) fn checked<T>(&self, f: impl FnOnce() -> Result<T, RenderError>) -> Result<T, RenderError> {
        adapter::scoped(&self.device, &self.uncaptured, f).map_err(RenderError::Gpu)?
    }
}
