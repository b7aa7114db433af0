//! Drawing a frame: the view and projection, the per-frame globals, the
//! targets, and reading pixels back (sRGB bytes or linear radiance).

use super::*;

impl Renderer {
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
    pub(crate) fn pipeline_for(&self, format: wgpu::TextureFormat, wireframe: bool) -> wgpu::RenderPipeline {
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

    pub(crate) fn globals_group(&self, scene: &GpuScene, view: &View, format: wgpu::TextureFormat) -> wgpu::BindGroup {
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
    pub(crate) fn targets(
        &self,
        view: &View,
        format: wgpu::TextureFormat,
    ) -> Result<(wgpu::Texture, wgpu::Texture), RenderError> {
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

    pub(crate) fn time_frames_unchecked(&self, scene: &GpuScene, view: &View, frames: u32) -> Result<f64, RenderError> {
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
    pub(crate) fn target_format(&self, output: Output) -> wgpu::TextureFormat {
        match output {
            Output::Display => self.formats.display,
            Output::Radiance => self.formats.radiance,
        }
    }

    /// Renders one frame and reads it back.
    pub fn render(&self, scene: &GpuScene, view: &View) -> Result<Frame, RenderError> {
        self.checked(|| self.render_unchecked(scene, view))
    }

    pub(crate) fn render_unchecked(&self, scene: &GpuScene, view: &View) -> Result<Frame, RenderError> {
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

pub(crate) fn make_pipeline(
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
