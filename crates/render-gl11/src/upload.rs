//! Uploading a baked scene: vertex buffers per mesh, base textures and
//! light maps (as half floats where the adapter filters them), lights.

use super::*;

impl Renderer {
    /// An sRGB texture of `t` (white 1×1 where its size is wrong or beyond
    /// the adapter's limit).
    pub(crate) fn texture_view(&self, t: &lightbake::BakedTexture) -> wgpu::TextureView {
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
    pub(crate) fn fits(&self, t: &lightbake::BakedTexture) -> bool {
        let limit = self.device.limits().max_texture_dimension_2d;
        t.width > 0
            && t.height > 0
            && t.width <= limit
            && t.height <= limit
            && t.rgba8.len() == t.width as usize * t.height as usize * 4
    }

    /// A 2D texture with `mips` levels from `data` (levels one after another).
    pub(crate) fn upload_texture(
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
    pub(crate) fn light_map_view(
        &self,
        t: &lightbake::BakedTexture,
        tone: Option<lightbake::ToneMapping>,
    ) -> wgpu::TextureView {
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

    pub(crate) fn upload_unchecked(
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
}
