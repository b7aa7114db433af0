//! Stage 5 of the light baker: the baked output.
//!
//! [`write_glb`] turns plain per-vertex data into a binary glTF 2.0 file:
//! - `COLOR_0` (VEC3 float): the tone-mapped colour, display-linear, so any
//!   glTF viewer shows the lighting (viewers apply the sRGB transfer when
//!   they write the framebuffer). Materials are `KHR_materials_unlit` with
//!   a white base colour, so nothing else changes the colour.
//! - `_RADIOSITY` (VEC3 float): linear radiosity per RGB channel before tone
//!   mapping, π × outgoing radiance, in the scene's units. Emitters carry
//!   their own emission plus what they reflect.
//! - `POSITION`, `NORMAL` and `TEXCOORD_0` (when present), and u32 indices.
//!
//! Each [`BakedMesh`] becomes one mesh and one node with its transform, one
//! primitive per material run. [`write_scene_glb`] also writes materials
//! (Ks/Ns for the renderer's specular term), lights, cameras (with the
//! `znear`/`zfar` given) and the tone mapping; [`read_scene_glb`] reads
//! all of it back. [`viewed`] finds what a person will look at (the points
//! a camera's pixels show, what the lights see, the depth range in view),
//! for choosing the exposure and the cameras' clipping range.
//! [`vertices::VertexGroups`] reconstructs the vertex colours: each
//! corner's radiosity summed, by lit area, into its vertex's smoothing
//! group, so a crease splits a vertex and a smooth bend does not. The
//! crate knows nothing of the solver: it takes arrays.
//!
//! ```
//! use lightbake::{write_glb, BakedMesh};
//! let mesh = BakedMesh {
//!     name: "quad".into(),
//!     world_from_object: glam::Mat4::IDENTITY,
//!     positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
//!     normals: vec![[0.0, 0.0, 1.0]; 4],
//!     uvs: None,
//!     colors: vec![[0.5, 0.5, 0.5]; 4],
//!     radiosity: vec![[1.0, 1.0, 1.0]; 4],
//!     indices: vec![0, 1, 2, 0, 2, 3],
//!     primitives: Vec::new(),
//!     light_map_uvs: None,
//! };
//! let glb = write_glb(&[mesh]).unwrap();
//! assert_eq!(&glb[0..4], b"glTF");
//! ```
#![deny(missing_docs)]

pub mod lightmap;
pub mod representation;
pub mod vertices;
pub mod viewed;

use serde_json::{json, Value};

/// One output mesh: vertex arrays of equal length and a triangle list.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedMesh {
    /// Node and mesh name.
    pub name: String,
    /// The node's transform.
    pub world_from_object: glam::Mat4,
    /// Object-space positions.
    pub positions: Vec<[f32; 3]>,
    /// Unit normals.
    pub normals: Vec<[f32; 3]>,
    /// Optional `TEXCOORD_0`.
    pub uvs: Option<Vec<[f32; 2]>>,
    /// Tone-mapped, display-linear colours in [0, 1].
    pub colors: Vec<[f32; 3]>,
    /// Linear radiosity per channel.
    pub radiosity: Vec<[f32; 3]>,
    /// Triangles, three indices each.
    pub indices: Vec<u32>,
    /// Runs of triangles per material; empty: one run, material 0.
    pub primitives: Vec<BakedPrimitive>,
    /// Light-map UVs (`TEXCOORD_1`, page-normalized) on light-mapped
    /// meshes. Such a mesh carries its light in the maps: its `colors` are
    /// black and `COLOR_0` is not written, so that glTF viewers show the
    /// map unmodulated.
    pub light_map_uvs: Option<Vec<[f32; 2]>>,
}

/// A run of a mesh's triangles with one material.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BakedPrimitive {
    /// Index into [`BakedScene::materials`].
    pub material: u32,
    /// First index (a multiple of 3) into [`BakedMesh::indices`].
    pub first: u32,
    /// Number of indices (a multiple of 3).
    pub count: u32,
    /// The light-map page (index into [`BakedScene::light_maps`]) of a run
    /// on a light-mapped mesh.
    pub light_map: Option<u32>,
}

/// What the renderer needs of a material beyond the baked light: the
/// fixed-function specular term (Blinn-Phong), `Ks` and `Ns`.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedMaterial {
    /// Name.
    pub name: String,
    /// Specular colour Ks, linear.
    pub specular: [f32; 3],
    /// Blinn-Phong exponent Ns.
    pub shininess: f32,
    /// Diffuse reflectance Kd (what the solver used), for the renderer's
    /// plain local lighting comparison.
    pub diffuse: [f32; 3],
    /// Base colour texture (index into [`BakedScene::textures`]). The baked
    /// light already holds the material's mean reflectance, so a renderer
    /// modulates with the texture over its linear mean `base_mean`: the
    /// texture's detail, not its reflectance a second time.
    pub base_texture: Option<u32>,
    /// Linear mean colour of the base texture (1 without one).
    pub base_mean: [f32; 3],
}

/// An RGBA8 image, sRGB-encoded colour, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedTexture {
    /// Name (its source).
    pub name: String,
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Texels, 4 bytes each.
    pub rgba8: Vec<u8>,
}

/// A light that the renderer's specular term uses (the sky is in the
/// baked light only). Strengths in the scene's radiometric units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BakedLight {
    /// Point light: radiant intensity per channel.
    Point {
        /// World position.
        position: [f32; 3],
        /// Radiant intensity.
        intensity: [f32; 3],
    },
    /// Spot light: a point light with a cone.
    Spot {
        /// World position.
        position: [f32; 3],
        /// Unit direction it points along.
        direction: [f32; 3],
        /// Radiant intensity on the axis.
        intensity: [f32; 3],
        /// Inner cone half-angle, radians.
        inner_cone: f32,
        /// Outer cone half-angle, radians.
        outer_cone: f32,
    },
    /// Distant light.
    Directional {
        /// Unit travel direction.
        direction: [f32; 3],
        /// Irradiance on a surface facing it.
        irradiance: [f32; 3],
    },
}

/// A perspective camera.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedCamera {
    /// Name.
    pub name: String,
    /// World position.
    pub position: [f32; 3],
    /// A point it looks at.
    pub target: [f32; 3],
    /// Up vector.
    pub up: [f32; 3],
    /// Vertical field of view, radians.
    pub fov_y: f32,
    /// Near clipping distance written to the glTF camera (`None`: 1e-3).
    pub znear: Option<f32>,
    /// Far clipping distance (`None`: an infinite projection).
    pub zfar: Option<f32>,
}

/// The global tone mapping the bake used for `COLOR_0` (Reinhard 2002):
/// display = `L (1 + L / white²) / (1 + L)` of the scaled luminance
/// `L = scale · luminance`, applied to each channel by ratio.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToneMapping {
    /// Key over log-average luminance.
    pub scale: f32,
    /// White point, scaled luminance.
    pub white: f32,
}

/// Everything a bake writes: meshes, their materials, lights, cameras and
/// the tone mapping.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BakedScene {
    /// Meshes (one node each).
    pub meshes: Vec<BakedMesh>,
    /// Materials; a mesh without primitives uses material 0 (a default
    /// non-specular one is written when this is empty).
    pub materials: Vec<BakedMaterial>,
    /// Lights.
    pub lights: Vec<BakedLight>,
    /// Cameras.
    pub cameras: Vec<BakedCamera>,
    /// The tone mapping of `COLOR_0`.
    pub tone_mapping: Option<ToneMapping>,
    /// Base colour textures of the materials.
    pub textures: Vec<BakedTexture>,
    /// Light-map pages, tone-mapped like `COLOR_0` (sRGB-encoded).
    pub light_maps: Vec<BakedTexture>,
}

/// Why a mesh could not be written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BakeOutputError {
    /// Vertex arrays differ in length, or an index is out of range.
    #[error("mesh '{mesh}': {problem}")]
    InvalidMesh {
        /// The mesh.
        mesh: String,
        /// What is wrong.
        problem: String,
    },
    /// Bytes that are not a GLB this crate wrote.
    #[error("not a baked GLB: {0}")]
    InvalidFile(String),
}

fn check(m: &BakedMesh) -> Result<(), BakeOutputError> {
    let n = m.positions.len();
    let bad = |problem: String| BakeOutputError::InvalidMesh {
        mesh: m.name.clone(),
        problem,
    };
    if m.normals.len() != n
        || m.colors.len() != n
        || m.radiosity.len() != n
        || m.uvs.as_ref().is_some_and(|u| u.len() != n)
        || m.light_map_uvs.as_ref().is_some_and(|u| u.len() != n)
    {
        return Err(bad("vertex arrays have different lengths".into()));
    }
    if !m.indices.len().is_multiple_of(3) {
        return Err(bad("index count is not a multiple of 3".into()));
    }
    if let Some(&i) = m.indices.iter().find(|&&i| i as usize >= n) {
        return Err(bad(format!("index {i} out of range for {n} vertices")));
    }
    for p in &m.primitives {
        if !p.first.is_multiple_of(3)
            || !p.count.is_multiple_of(3)
            || p.first as usize + p.count as usize > m.indices.len()
        {
            return Err(bad(format!(
                "primitive {}..{} is not a run of whole triangles",
                p.first,
                p.first + p.count
            )));
        }
    }
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    if !m.positions.iter().all(|p| finite(p))
        || !m.radiosity.iter().all(|p| finite(p))
        || !m.colors.iter().all(|p| finite(p))
        || !m.light_map_uvs.iter().flatten().all(|p| finite(p))
    {
        return Err(bad("non-finite vertex data".into()));
    }
    Ok(())
}

struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Builder {
    fn push_view(&mut self, bytes: &[u8], target: u32) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.views
            .push(json!({"buffer": 0, "byteOffset": offset, "byteLength": bytes.len(), "target": target}));
        self.views.len() - 1
    }

    fn vec_accessor<const N: usize>(&mut self, data: &[[f32; N]], with_bounds: bool) -> usize {
        let bytes: Vec<u8> = data
            .iter()
            .flat_map(|v| v.iter().flat_map(|x| x.to_le_bytes()))
            .collect();
        let view = self.push_view(&bytes, 34962);
        let kind = match N {
            2 => "VEC2",
            3 => "VEC3",
            _ => "VEC4",
        };
        let mut acc = json!({"bufferView": view, "componentType": 5126, "count": data.len(), "type": kind});
        if with_bounds {
            let mut lo = [f32::INFINITY; N];
            let mut hi = [f32::NEG_INFINITY; N];
            for v in data {
                for k in 0..N {
                    lo[k] = lo[k].min(v[k]);
                    hi[k] = hi[k].max(v[k]);
                }
            }
            acc["min"] = json!(lo.to_vec());
            acc["max"] = json!(hi.to_vec());
        }
        self.accessors.push(acc);
        self.accessors.len() - 1
    }
}

/// Writes the meshes as a binary glTF (`.glb`) file's bytes, with one
/// default material and no lights or cameras.
pub fn write_glb(meshes: &[BakedMesh]) -> Result<Vec<u8>, BakeOutputError> {
    write_scene_glb(&BakedScene {
        meshes: meshes.to_vec(),
        ..Default::default()
    })
}

/// A rotation taking −Z (glTF's forward for lights and cameras) to `dir`.
fn rotation_to(dir: glam::Vec3) -> glam::Quat {
    glam::Quat::from_rotation_arc(glam::Vec3::NEG_Z, dir.normalize_or(glam::Vec3::NEG_Z))
}

/// The strength per channel as glTF's colour (largest channel 1) and intensity.
fn color_intensity(v: [f32; 3]) -> (Vec<f32>, f32) {
    let m = v[0].max(v[1]).max(v[2]);
    if m > 0.0 && m.is_finite() {
        (v.iter().map(|x| x / m).collect(), m)
    } else {
        (vec![1.0, 1.0, 1.0], 0.0)
    }
}

/// Writes a whole baked scene as a binary glTF (`.glb`) file's bytes:
/// meshes with one primitive per material run, materials (unlit for glTF
/// viewers; the specular Ks/Ns in `extras.gl11`), lights as
/// `KHR_lights_punctual` (intensities in the scene's radiometric units:
/// W/sr, or W/m² for directional lights), cameras, and the tone mapping in
/// the asset's `extras.tone_mapping`.
pub fn write_scene_glb(scene: &BakedScene) -> Result<Vec<u8>, BakeOutputError> {
    let mut b = Builder {
        bin: Vec::new(),
        views: Vec::new(),
        accessors: Vec::new(),
    };
    let n_materials = scene.materials.len().max(1);
    // Light-mapped runs get a material of their own per (material, page):
    // unlit, the page as base colour texture on TEXCOORD_1, so any glTF
    // viewer shows the baked light; extras.gl11.light_map_of names the
    // material it stands for.
    let mut lm_materials: Vec<(u32, u32)> = Vec::new();
    let mut gl_meshes = Vec::new();
    let mut nodes = Vec::new();
    for m in &scene.meshes {
        check(m)?;
        if let Some(p) = m.primitives.iter().find(|p| p.material as usize >= n_materials) {
            return Err(BakeOutputError::InvalidMesh {
                mesh: m.name.clone(),
                problem: format!("material {} out of range ({n_materials} materials)", p.material),
            });
        }
        if m.indices.is_empty() {
            continue;
        }
        let pos = b.vec_accessor(&m.positions, true);
        let nrm = b.vec_accessor(&m.normals, false);
        if let Some(p) = m.primitives.iter().find(|p| {
            p.light_map.is_some_and(|l| l as usize >= scene.light_maps.len())
                || (p.light_map.is_some() != m.light_map_uvs.is_some())
        }) {
            return Err(BakeOutputError::InvalidMesh {
                mesh: m.name.clone(),
                problem: format!(
                    "light map {:?} of a run does not match the mesh ({} pages, light-map UVs {})",
                    p.light_map,
                    scene.light_maps.len(),
                    m.light_map_uvs.is_some()
                ),
            });
        }
        let col = m.light_map_uvs.is_none().then(|| b.vec_accessor(&m.colors, false));
        let rad = b.vec_accessor(&m.radiosity, false);
        let uv = m.uvs.as_ref().map(|u| b.vec_accessor(u, false));
        let uv1 = m.light_map_uvs.as_ref().map(|u| b.vec_accessor(u, false));
        let ibytes: Vec<u8> = m.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        let iview = b.push_view(&ibytes, 34963);
        let mut attributes = json!({"POSITION": pos, "NORMAL": nrm, "_RADIOSITY": rad});
        if let Some(col) = col {
            attributes["COLOR_0"] = json!(col);
        }
        if let Some(uv) = uv {
            attributes["TEXCOORD_0"] = json!(uv);
        }
        if let Some(uv1) = uv1 {
            // glTF needs TEXCOORD_0 before TEXCOORD_1: a mesh without its own
            // UVs shares the light-map accessor for both (read back as none).
            if uv.is_none() {
                attributes["TEXCOORD_0"] = json!(uv1);
            }
            attributes["TEXCOORD_1"] = json!(uv1);
        }
        let runs = if m.primitives.is_empty() {
            vec![BakedPrimitive {
                material: 0,
                first: 0,
                count: m.indices.len() as u32,
                light_map: None,
            }]
        } else {
            m.primitives.iter().copied().filter(|p| p.count > 0).collect()
        };
        let prims: Vec<Value> = runs
            .iter()
            .map(|p| {
                b.accessors.push(json!({"bufferView": iview, "byteOffset": p.first * 4, "componentType": 5125, "count": p.count, "type": "SCALAR"}));
                let material = match p.light_map {
                    Some(l) => {
                        let key = (p.material, l);
                        let k = lm_materials.iter().position(|&x| x == key).unwrap_or_else(|| {
                            lm_materials.push(key);
                            lm_materials.len() - 1
                        });
                        n_materials + k
                    }
                    None => p.material as usize,
                };
                json!({"attributes": attributes, "indices": b.accessors.len() - 1, "material": material, "mode": 4})
            })
            .collect();
        gl_meshes.push(json!({"name": m.name, "primitives": prims}));
        let matrix: Vec<f32> = m.world_from_object.to_cols_array().to_vec();
        let mut node = json!({"name": m.name, "mesh": gl_meshes.len() - 1});
        if m.world_from_object != glam::Mat4::IDENTITY {
            node["matrix"] = json!(matrix);
        }
        nodes.push(node);
    }
    let mut gl_lights = Vec::new();
    for l in &scene.lights {
        let (light, position, direction) = match *l {
            BakedLight::Point { position, intensity } => {
                let (c, i) = color_intensity(intensity);
                (json!({"type": "point", "color": c, "intensity": i}), position, None)
            }
            BakedLight::Spot {
                position,
                direction,
                intensity,
                inner_cone,
                outer_cone,
            } => {
                let (c, i) = color_intensity(intensity);
                let outer = outer_cone.clamp(1e-4, std::f32::consts::FRAC_PI_2);
                let inner = inner_cone.clamp(0.0, outer * 0.9999);
                (
                    json!({"type": "spot", "color": c, "intensity": i, "spot": {"innerConeAngle": inner, "outerConeAngle": outer}}),
                    position,
                    Some(direction),
                )
            }
            BakedLight::Directional { direction, irradiance } => {
                let (c, i) = color_intensity(irradiance);
                (
                    json!({"type": "directional", "color": c, "intensity": i}),
                    [0.0; 3],
                    Some(direction),
                )
            }
        };
        gl_lights.push(light);
        let mut node = json!({"name": format!("light {}", gl_lights.len() - 1), "extensions": {"KHR_lights_punctual": {"light": gl_lights.len() - 1}}});
        if position != [0.0; 3] {
            node["translation"] = json!(position);
        }
        if let Some(d) = direction {
            let q = rotation_to(glam::Vec3::from(d));
            node["rotation"] = json!([q.x, q.y, q.z, q.w]);
        }
        nodes.push(node);
    }
    let mut gl_cameras = Vec::new();
    for c in &scene.cameras {
        let (p, t) = (glam::Vec3::from(c.position), glam::Vec3::from(c.target));
        let fov = if c.fov_y.is_finite() && c.fov_y > 0.0 && c.fov_y < std::f32::consts::PI {
            c.fov_y
        } else {
            std::f32::consts::FRAC_PI_3
        };
        let znear = c.znear.filter(|n| n.is_finite() && *n > 0.0).unwrap_or(1e-3);
        let mut perspective = json!({"yfov": fov, "znear": znear});
        if let Some(f) = c.zfar.filter(|f| f.is_finite() && *f > znear) {
            perspective["zfar"] = json!(f);
        }
        gl_cameras.push(json!({"name": c.name, "type": "perspective", "perspective": perspective}));
        let dir = (t - p).normalize_or(glam::Vec3::NEG_Z);
        let up = glam::Vec3::from(c.up).normalize_or(glam::Vec3::Y);
        let up = if up.cross(dir).length_squared() < 1e-12 {
            dir.any_orthonormal_vector()
        } else {
            up
        };
        // Camera to world: its −Z looks along dir, its +Y is towards up.
        let x = dir.cross(up).normalize();
        let y = x.cross(dir);
        let q = glam::Quat::from_mat3(&glam::Mat3::from_cols(x, y, -dir));
        nodes.push(json!({"name": c.name, "camera": gl_cameras.len() - 1, "translation": c.position, "rotation": [q.x, q.y, q.z, q.w], "extras": {"target": c.target}}));
    }
    // Base textures, embedded as PNG. They are for this project's renderer
    // (materials name them in extras.gl11): glTF viewers would multiply
    // COLOR_0, which already holds the mean reflectance, by them again.
    let mut images = Vec::new();
    let n_textures = scene.textures.len();
    for (i, t) in scene.textures.iter().chain(&scene.light_maps).enumerate() {
        if t.rgba8.len() != t.width as usize * t.height as usize * 4 || t.width == 0 || t.height == 0 {
            return Err(BakeOutputError::InvalidMesh {
                mesh: format!("texture {i} ({})", t.name),
                problem: format!("{} bytes for {}×{} texels", t.rgba8.len(), t.width, t.height),
            });
        }
        let mut png = Vec::new();
        image::RgbaImage::from_raw(t.width, t.height, t.rgba8.clone())
            .expect("size checked")
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| BakeOutputError::InvalidMesh {
                mesh: format!("texture {i} ({})", t.name),
                problem: e.to_string(),
            })?;
        while !b.bin.len().is_multiple_of(4) {
            b.bin.push(0);
        }
        let offset = b.bin.len();
        b.bin.extend_from_slice(&png);
        b.views
            .push(json!({"buffer": 0, "byteOffset": offset, "byteLength": png.len()}));
        let mut img = json!({"name": t.name, "bufferView": b.views.len() - 1, "mimeType": "image/png"});
        if i >= n_textures {
            img["extras"] = json!({"light_map": true});
        }
        images.push(img);
    }
    if let Some(m) = scene
        .materials
        .iter()
        .find(|m| m.base_texture.is_some_and(|t| t as usize >= scene.textures.len()))
    {
        return Err(BakeOutputError::InvalidMesh {
            mesh: format!("material {}", m.name),
            problem: format!("texture {:?} out of range", m.base_texture),
        });
    }
    while !b.bin.len().is_multiple_of(4) {
        b.bin.push(0);
    }
    let base_materials: Vec<BakedMaterial> = if scene.materials.is_empty() {
        vec![BakedMaterial {
            name: "baked".into(),
            specular: [0.0; 3],
            shininess: 1.0,
            diffuse: [0.5; 3],
            base_texture: None,
            base_mean: [1.0; 3],
        }]
    } else {
        scene.materials.clone()
    };
    let gl11 = |m: &BakedMaterial| json!({"specular": m.specular, "shininess": m.shininess, "diffuse": m.diffuse, "base_texture": m.base_texture, "base_mean": m.base_mean});
    let mut materials: Vec<Value> = base_materials
        .iter()
        .map(|m| {
            json!({
                "name": m.name,
                "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0},
                "extensions": {"KHR_materials_unlit": {}},
                "extras": {"gl11": gl11(m)}
            })
        })
        .collect();
    for &(mat, page) in &lm_materials {
        let m = &base_materials[mat as usize];
        let mut g = gl11(m);
        g["light_map_of"] = json!(mat);
        g["light_map"] = json!(page);
        materials.push(json!({
            "name": format!("{} (light map {page})", m.name),
            "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "baseColorTexture": {"index": page, "texCoord": 1}, "metallicFactor": 0.0, "roughnessFactor": 1.0},
            "extensions": {"KHR_materials_unlit": {}},
            "extras": {"gl11": g}
        }));
    }
    let node_ids: Vec<usize> = (0..nodes.len()).collect();
    let mut asset = json!({"version": "2.0", "generator": "radiosity light baker (lightbake)"});
    if let Some(t) = scene.tone_mapping {
        asset["extras"] = json!({"tone_mapping": {"operator": "reinhard2002", "scale": t.scale, "white": t.white}});
    }
    let mut used = vec!["KHR_materials_unlit"];
    if !gl_lights.is_empty() {
        used.push("KHR_lights_punctual");
    }
    let no_meshes = gl_meshes.is_empty();
    let mut doc = json!({
        "asset": asset,
        "extensionsUsed": used,
        "scene": 0,
        "scenes": [{"nodes": node_ids}],
        "nodes": nodes,
        "meshes": gl_meshes,
        "materials": materials,
        "accessors": b.accessors,
        "bufferViews": b.views,
        "buffers": [{"byteLength": b.bin.len()}],
    });
    if !gl_lights.is_empty() {
        doc["extensions"] = json!({"KHR_lights_punctual": {"lights": gl_lights}});
    }
    if !gl_cameras.is_empty() {
        doc["cameras"] = json!(gl_cameras);
    }
    if !images.is_empty() {
        doc["images"] = json!(images);
    }
    if !scene.light_maps.is_empty() {
        // Linear filtering with mip-maps, clamped: the pages are filled by
        // pull-push, so mip levels stay free of black bleeding.
        doc["samplers"] = json!([{"magFilter": 9729, "minFilter": 9987, "wrapS": 33071, "wrapT": 33071}]);
        let textures: Vec<Value> = (0..scene.light_maps.len())
            .map(|i| json!({"sampler": 0, "source": n_textures + i, "name": format!("light map {i}")}))
            .collect();
        doc["textures"] = json!(textures);
    }
    let obj = doc.as_object_mut().expect("object");
    if no_meshes {
        // A valid scene without geometry.
        for key in ["meshes", "accessors", "bufferViews", "buffers", "materials"] {
            obj.remove(key);
        }
        if gl_lights.is_empty() {
            obj.remove("extensionsUsed");
        } else {
            obj.insert("extensionsUsed".into(), json!(["KHR_lights_punctual"]));
        }
    }
    let mut json_bytes = serde_json::to_vec(&doc).expect("serialisable");
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let has_bin = !b.bin.is_empty();
    let total = 12 + 8 + json_bytes.len() + if has_bin { 8 + b.bin.len() } else { 0 };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json_bytes);
    if has_bin {
        out.extend_from_slice(&(b.bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&b.bin);
    }
    Ok(out)
}

/// Reads a GLB written by [`write_glb`] back into meshes (for comparing
/// bakes and for tests). Other glTF files are refused with a reason: this
/// is not a general glTF reader.
pub fn read_glb(bytes: &[u8]) -> Result<Vec<BakedMesh>, BakeOutputError> {
    Ok(read_scene_glb(bytes)?.meshes)
}

/// Reads a GLB written by [`write_scene_glb`] back into the scene.
pub fn read_scene_glb(bytes: &[u8]) -> Result<BakedScene, BakeOutputError> {
    let bad = |why: &str| BakeOutputError::InvalidFile(why.to_string());
    let u32_at = |o: usize| -> Result<u32, BakeOutputError> {
        bytes
            .get(o..o + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| bad("truncated"))
    };
    if bytes.get(0..4) != Some(b"glTF") || u32_at(4)? != 2 {
        return Err(bad("no glTF 2 header"));
    }
    let json_len = u32_at(12)? as usize;
    if bytes.get(16..20) != Some(b"JSON") {
        return Err(bad("first chunk is not JSON"));
    }
    let json_bytes = bytes
        .get(20..20usize.saturating_add(json_len))
        .ok_or_else(|| bad("truncated JSON chunk"))?;
    let doc: Value = serde_json::from_slice(json_bytes).map_err(|e| bad(&format!("JSON: {e}")))?;
    let bin_at = 20 + json_len;
    let bin: &[u8] = if bytes.len() > bin_at {
        let n = u32_at(bin_at)? as usize;
        bytes
            .get(bin_at + 8..(bin_at + 8).saturating_add(n))
            .ok_or_else(|| bad("truncated BIN chunk"))?
    } else {
        &[]
    };
    let index = |v: &Value, what: &str| -> Result<usize, BakeOutputError> {
        v.as_u64().map(|x| x as usize).ok_or_else(|| bad(what))
    };
    let f32s = |v: &Value| -> Vec<f32> {
        v.as_array()
            .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(0.0) as f32).collect())
            .unwrap_or_default()
    };
    let vec3_of = |v: &Value| -> [f32; 3] {
        let a = f32s(v);
        [0, 1, 2].map(|i| a.get(i).copied().unwrap_or(0.0))
    };
    // Raw bytes of an accessor after checking its type.
    let accessor = |i: usize, component: u64, comps: usize| -> Result<&[u8], BakeOutputError> {
        let a = &doc["accessors"][i];
        if a["componentType"].as_u64() != Some(component) {
            return Err(bad("unexpected component type"));
        }
        let count = index(&a["count"], "accessor count")?;
        let v = &doc["bufferViews"][index(&a["bufferView"], "buffer view")?];
        let off = v["byteOffset"].as_u64().unwrap_or(0) as usize + a["byteOffset"].as_u64().unwrap_or(0) as usize;
        let len = count.checked_mul(comps * 4).ok_or_else(|| bad("accessor size"))?;
        bin.get(off..off.saturating_add(len))
            .ok_or_else(|| bad("accessor out of the buffer"))
    };
    let floats = |acc: &Value, comps: usize| -> Result<Vec<f32>, BakeOutputError> {
        Ok(accessor(index(acc, "accessor index")?, 5126, comps)?
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    };
    let vec3 = |acc: &Value| -> Result<Vec<[f32; 3]>, BakeOutputError> {
        Ok(floats(acc, 3)?.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
    };
    let mut scene = BakedScene::default();
    // glTF material → (the material it stands for, light-map page).
    let mut material_of: Vec<(u32, Option<u32>)> = Vec::new();
    for m in doc["materials"].as_array().map(Vec::as_slice).unwrap_or(&[]) {
        let g = &m["extras"]["gl11"];
        if let Some(of) = g["light_map_of"].as_u64() {
            material_of.push((of as u32, g["light_map"].as_u64().map(|p| p as u32)));
            continue;
        }
        material_of.push((scene.materials.len() as u32, None));
        scene.materials.push(BakedMaterial {
            name: m["name"].as_str().unwrap_or("").to_string(),
            specular: vec3_of(&g["specular"]),
            shininess: g["shininess"].as_f64().unwrap_or(1.0) as f32,
            diffuse: vec3_of(&g["diffuse"]),
            base_texture: g["base_texture"].as_u64().map(|t| t as u32),
            base_mean: if g["base_mean"].is_array() {
                vec3_of(&g["base_mean"])
            } else {
                [1.0; 3]
            },
        });
    }
    for img in doc["images"].as_array().map(Vec::as_slice).unwrap_or(&[]) {
        let v = &doc["bufferViews"][index(&img["bufferView"], "image view")?];
        let off = v["byteOffset"].as_u64().unwrap_or(0) as usize;
        let len = index(&v["byteLength"], "image length")?;
        let png = bin
            .get(off..off.saturating_add(len))
            .ok_or_else(|| bad("image out of the buffer"))?;
        let decoded = image::load_from_memory(png)
            .map_err(|e| bad(&format!("image: {e}")))?
            .into_rgba8();
        let t = BakedTexture {
            name: img["name"].as_str().unwrap_or("").to_string(),
            width: decoded.width(),
            height: decoded.height(),
            rgba8: decoded.into_raw(),
        };
        if img["extras"]["light_map"].as_bool() == Some(true) {
            scene.light_maps.push(t);
        } else {
            scene.textures.push(t);
        }
    }
    let t = &doc["asset"]["extras"]["tone_mapping"];
    if let (Some(scale), Some(white)) = (t["scale"].as_f64(), t["white"].as_f64()) {
        scene.tone_mapping = Some(ToneMapping {
            scale: scale as f32,
            white: white as f32,
        });
    }
    let lights = doc["extensions"]["KHR_lights_punctual"]["lights"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    let quat = |n: &Value| -> glam::Quat {
        let r = f32s(&n["rotation"]);
        if r.len() == 4 {
            glam::Quat::from_xyzw(r[0], r[1], r[2], r[3])
        } else {
            glam::Quat::IDENTITY
        }
    };
    for node in doc["nodes"].as_array().map(Vec::as_slice).unwrap_or(&[]) {
        if let Some(li) = node["extensions"]["KHR_lights_punctual"]["light"].as_u64() {
            let l = lights.get(li as usize).ok_or_else(|| bad("light index"))?;
            let c = vec3_of(&l["color"]);
            let i = l["intensity"].as_f64().unwrap_or(1.0) as f32;
            let strength = c.map(|x| x * i);
            let position = vec3_of(&node["translation"]);
            let direction = (quat(node) * glam::Vec3::NEG_Z).to_array();
            scene.lights.push(match l["type"].as_str() {
                Some("point") => BakedLight::Point {
                    position,
                    intensity: strength,
                },
                Some("spot") => BakedLight::Spot {
                    position,
                    direction,
                    intensity: strength,
                    inner_cone: l["spot"]["innerConeAngle"].as_f64().unwrap_or(0.0) as f32,
                    outer_cone: l["spot"]["outerConeAngle"]
                        .as_f64()
                        .unwrap_or(std::f64::consts::FRAC_PI_4) as f32,
                },
                Some("directional") => BakedLight::Directional {
                    direction,
                    irradiance: strength,
                },
                _ => return Err(bad("unknown light type")),
            });
            continue;
        }
        if let Some(ci) = node["camera"].as_u64() {
            let c = &doc["cameras"][ci as usize];
            let position = vec3_of(&node["translation"]);
            let target = match node["extras"]["target"].as_array() {
                Some(_) => vec3_of(&node["extras"]["target"]),
                None => (glam::Vec3::from(position) + quat(node) * glam::Vec3::NEG_Z).to_array(),
            };
            scene.cameras.push(BakedCamera {
                name: c["name"].as_str().unwrap_or("").to_string(),
                position,
                target,
                up: (quat(node) * glam::Vec3::Y).to_array(),
                fov_y: c["perspective"]["yfov"].as_f64().unwrap_or(1.0) as f32,
                znear: c["perspective"]["znear"].as_f64().map(|v| v as f32),
                zfar: c["perspective"]["zfar"].as_f64().map(|v| v as f32),
            });
            continue;
        }
        let Some(mi) = node["mesh"].as_u64() else { continue };
        let mesh = &doc["meshes"][mi as usize];
        let prims = mesh["primitives"].as_array().map(Vec::as_slice).unwrap_or(&[]);
        let first = prims.first().ok_or_else(|| bad("mesh without primitives"))?;
        let attrs = &first["attributes"];
        let mut indices = Vec::new();
        let mut primitives = Vec::new();
        for p in prims {
            if p["attributes"] != *attrs {
                return Err(bad("primitives of one mesh with different vertices"));
            }
            let ids = accessor(index(&p["indices"], "no indices")?, 5125, 1)?;
            let start = indices.len() as u32;
            indices.extend(
                ids.chunks_exact(4)
                    .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])),
            );
            let gl_material = p["material"].as_u64().unwrap_or(0) as usize;
            let (material, light_map) = material_of
                .get(gl_material)
                .copied()
                .unwrap_or((gl_material as u32, None));
            primitives.push(BakedPrimitive {
                material,
                first: start,
                count: indices.len() as u32 - start,
                light_map,
            });
        }
        let matrix = match node["matrix"].as_array() {
            Some(m) if m.len() == 16 => glam::Mat4::from_cols_slice(&f32s(&node["matrix"])),
            Some(_) => return Err(bad("node matrix")),
            None => glam::Mat4::IDENTITY,
        };
        let shared_uv = attrs.get("TEXCOORD_1").is_some() && attrs.get("TEXCOORD_0") == attrs.get("TEXCOORD_1");
        let uvs = match attrs.get("TEXCOORD_0").filter(|_| !shared_uv) {
            Some(a) => Some(floats(a, 2)?.chunks_exact(2).map(|c| [c[0], c[1]]).collect()),
            None => None,
        };
        let light_map_uvs: Option<Vec<[f32; 2]>> = match attrs.get("TEXCOORD_1") {
            Some(a) => Some(floats(a, 2)?.chunks_exact(2).map(|c| [c[0], c[1]]).collect()),
            None => None,
        };
        let positions = vec3(&attrs["POSITION"])?;
        let colors = match attrs.get("COLOR_0") {
            Some(c) => vec3(c)?,
            None if light_map_uvs.is_some() => vec![[0.0; 3]; positions.len()],
            None => return Err(bad("a mesh with neither COLOR_0 nor light-map UVs")),
        };
        let m = BakedMesh {
            name: node["name"].as_str().unwrap_or("").to_string(),
            world_from_object: matrix,
            positions,
            normals: vec3(&attrs["NORMAL"])?,
            uvs,
            colors,
            radiosity: vec3(&attrs["_RADIOSITY"])?,
            indices,
            primitives,
            light_map_uvs,
        };
        check(&m).map_err(|e| bad(&e.to_string()))?;
        scene.meshes.push(m);
    }
    Ok(scene)
}
