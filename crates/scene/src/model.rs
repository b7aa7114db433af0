//! The scene model every loader produces: meshes in object space, instances
//! that place them in the world, materials, lights, sky and cameras.
//!
//! Units follow `docs/units.md`: emission is radiance, radiosity is
//! exitance (π × radiance), point and spot intensities are radiant intensity
//! per RGB channel and directional intensity is irradiance.

use glam::{Mat4, Vec2, Vec3, Vec4};
use serde::{Deserialize, Serialize};

use crate::settings::BakeSettings;
use crate::warning::Warning;

/// Triangle geometry in its own object space.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Name from the source file (glTF mesh name, OBJ object or group name).
    pub name: String,
    /// Vertex positions, object space.
    pub positions: Vec<Vec3>,
    /// Optional per-vertex normals, same length as `positions`.
    pub normals: Option<Vec<Vec3>>,
    /// Optional `TEXCOORD_0`, same length as `positions`, in glTF's
    /// convention: (0, 0) is the image's top-left texel (OBJ's v is flipped
    /// on loading).
    pub uvs: Option<Vec<Vec2>>,
    /// Optional linear `COLOR_0`, same length as `positions`.
    pub colors: Option<Vec<Vec4>>,
    /// Triangles as vertex indices, counter-clockwise front faces.
    pub triangles: Vec<[u32; 3]>,
    /// Material index into [`Scene::materials`] for each triangle.
    pub material_ids: Vec<u32>,
}

impl Mesh {
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// This mesh with every triangle split into `n²` by a regular
    /// barycentric grid: the same surface, `n²` times the triangles, every
    /// attribute interpolated. Vertices on an edge are shared by the
    /// triangles on both sides, so connectivity (and the face clusters'
    /// surfaces) stays as it was. For tessellation studies: a result that
    /// depends on `n` depends on the tessellation, not on the geometry.
    pub fn subdivided(&self, n: u32) -> Mesh {
        let n = n.max(1);
        if n == 1 {
            return self.clone();
        }
        let mut out = Mesh {
            name: self.name.clone(),
            positions: self.positions.clone(),
            normals: self.normals.clone(),
            uvs: self.uvs.clone(),
            colors: self.colors.clone(),
            triangles: Vec::with_capacity(self.triangles.len() * (n * n) as usize),
            material_ids: Vec::with_capacity(self.triangles.len() * (n * n) as usize),
        };
        // (lower vertex, upper vertex, steps from the lower) → vertex.
        let mut on_edge: std::collections::HashMap<(u32, u32, u32), u32> = std::collections::HashMap::new();
        for (t, &[a, b, c]) in self.triangles.iter().enumerate() {
            let corner = [a, b, c];
            // Grid point (i, j) is a + (b − a) i/n + (c − a) j/n.
            let mut grid = vec![u32::MAX; ((n + 1) * (n + 2) / 2) as usize];
            let index = |i: u32, j: u32| -> usize {
                // Rows of j, each n + 1 − j long.
                let row_start: u32 = (0..j).map(|r| n + 1 - r).sum();
                (row_start + i) as usize
            };
            for j in 0..=n {
                for i in 0..=(n - j) {
                    let k = n - i - j;
                    let w = [k as f32 / n as f32, i as f32 / n as f32, j as f32 / n as f32];
                    let id = if i == 0 && j == 0 {
                        a
                    } else if i == n {
                        b
                    } else if j == n {
                        c
                    } else {
                        // Which edge, if any: j = 0 is a–b, i = 0 is a–c, k = 0 is b–c.
                        let edge = if j == 0 {
                            Some((0usize, 1usize, i))
                        } else if i == 0 {
                            Some((0, 2, j))
                        } else if k == 0 {
                            Some((1, 2, j))
                        } else {
                            None
                        };
                        let mut make = || {
                            out.positions.push(
                                self.positions[a as usize] * w[0]
                                    + self.positions[b as usize] * w[1]
                                    + self.positions[c as usize] * w[2],
                            );
                            if let Some(v) = out.normals.as_mut() {
                                let x = v[a as usize] * w[0] + v[b as usize] * w[1] + v[c as usize] * w[2];
                                v.push(x.normalize_or_zero());
                            }
                            if let Some(v) = out.uvs.as_mut() {
                                let x = v[a as usize] * w[0] + v[b as usize] * w[1] + v[c as usize] * w[2];
                                v.push(x);
                            }
                            if let Some(v) = out.colors.as_mut() {
                                let x = v[a as usize] * w[0] + v[b as usize] * w[1] + v[c as usize] * w[2];
                                v.push(x);
                            }
                            out.positions.len() as u32 - 1
                        };
                        match edge {
                            None => make(),
                            Some((p, q, steps)) => {
                                let (lo, hi) = (corner[p], corner[q]);
                                let key = if lo < hi { (lo, hi, steps) } else { (hi, lo, n - steps) };
                                *on_edge.entry(key).or_insert_with(make)
                            }
                        }
                    };
                    grid[index(i, j)] = id;
                }
            }
            let material = self.material_ids.get(t).copied().unwrap_or(0);
            for j in 0..n {
                for i in 0..(n - j) {
                    let (p, q, r) = (grid[index(i, j)], grid[index(i + 1, j)], grid[index(i, j + 1)]);
                    out.triangles.push([p, q, r]);
                    out.material_ids.push(material);
                    if i + j + 1 < n {
                        let s = grid[index(i + 1, j + 1)];
                        out.triangles.push([q, s, r]);
                        out.material_ids.push(material);
                    }
                }
            }
        }
        out
    }

    /// Total area of the triangles placed by `world_from_object`, in world
    /// units² (f64 sums).
    pub fn world_area(&self, world_from_object: Mat4) -> f64 {
        self.world_triangle_areas(world_from_object).sum()
    }

    /// Each triangle's area placed by `world_from_object` (triangles with an
    /// index out of range are left out).
    pub fn world_triangle_areas(&self, world_from_object: Mat4) -> impl Iterator<Item = f64> + '_ {
        let p: Vec<glam::DVec3> = self
            .positions
            .iter()
            .map(|&v| world_from_object.transform_point3(v).as_dvec3())
            .collect();
        self.triangles.iter().filter_map(move |t| {
            let [a, b, c] = t.map(|i| p.get(i as usize).copied());
            Some(0.5 * (b? - a?).cross(c? - a?).length())
        })
    }
}

/// One placement of a mesh in the world.
#[derive(Clone, Debug)]
pub struct Instance {
    /// Object name (glTF node name, OBJ object/group name).
    pub name: String,
    /// Index into [`Scene::meshes`].
    pub mesh: u32,
    /// Transform from the mesh's object space to world space.
    pub world_from_object: Mat4,
    /// Per-object overrides from the scene file.
    pub overrides: ObjectOverrides,
}

/// Per-object settings a scene file may override.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectOverrides {
    /// Multiplies the diffuse reflectance of this object (default 1).
    pub reflectance_scale: f32,
    /// When true the object is left out of the bake entirely.
    pub exclude: bool,
    /// Light-map density in texels per metre, if overridden.
    pub lightmap_density: Option<f32>,
    /// Vertex colours or light maps for this object, if overridden.
    pub representation: Option<crate::settings::Representation>,
}

impl Default for ObjectOverrides {
    fn default() -> Self {
        Self {
            reflectance_scale: 1.0,
            exclude: false,
            lightmap_density: None,
            representation: None,
        }
    }
}

/// A decoded texture. The solver only needs `mean_linear`; the renderer
/// keeps the texels.
#[derive(Clone, Debug)]
pub struct Texture {
    /// Where it came from: a path, or `embedded:N` for buffer images.
    pub source: String,
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// RGBA8 texels, sRGB-encoded colour, row-major.
    pub rgba8: Vec<u8>,
    /// Mean colour in linear RGB (sRGB decoded before averaging).
    pub mean_linear: Vec3,
}

/// A surface material, reduced to what the radiosity pipeline and the
/// renderer use.
#[derive(Clone, Debug)]
pub struct Material {
    /// Material name.
    pub name: String,
    /// Diffuse reflectance the solver uses, per channel in `[0, 0.99]`: the
    /// base colour factor times the mean of the base colour texture.
    pub diffuse: Vec3,
    /// Base colour factor before the texture mean was applied (linear).
    pub base_color_factor: Vec3,
    /// Index into [`Scene::textures`] of the base colour texture.
    pub base_color_texture: Option<u32>,
    /// Emitted radiance per channel (W·sr⁻¹·m⁻²), ≥ 0.
    pub emission: Vec3,
    /// Specular colour for render-time Blinn-Phong (OBJ `Ks`; for glTF derived
    /// from metallic and roughness, see [`crate::blinn_phong_from_pbr`]).
    pub specular: Vec3,
    /// Blinn-Phong exponent (OBJ `Ns`; derived for glTF).
    pub shininess: f32,
    /// glTF metallic factor (0 for OBJ).
    pub metallic: f32,
    /// glTF roughness factor (1 for OBJ).
    pub roughness: f32,
}

impl Material {
    /// A neutral grey diffuse material used where a file names none.
    pub fn default_grey(name: &str) -> Self {
        Self {
            name: name.to_string(),
            diffuse: Vec3::splat(DEFAULT_ALBEDO),
            base_color_factor: Vec3::splat(DEFAULT_ALBEDO),
            base_color_texture: None,
            emission: Vec3::ZERO,
            specular: Vec3::ZERO,
            shininess: 0.0,
            metallic: 0.0,
            roughness: 1.0,
        }
    }

    /// True when the material emits light.
    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }
}

/// Albedo used when a material is missing or its texture cannot be read.
pub const DEFAULT_ALBEDO: f32 = 0.5;

/// Reflectances at or above 1 cannot converge; they are clamped to this.
pub const MAX_REFLECTANCE: f32 = 0.99;

/// A non-geometric light source.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Light {
    /// Isotropic point light.
    Point {
        /// Name for messages.
        #[serde(default)]
        name: String,
        /// World position.
        position: Vec3,
        /// Radiant intensity per channel, W/sr.
        intensity: Vec3,
    },
    /// Spot light with a smooth fall-off between the inner and outer cone.
    Spot {
        /// Name for messages.
        #[serde(default)]
        name: String,
        /// World position.
        position: Vec3,
        /// Unit direction the spot points along.
        direction: Vec3,
        /// Radiant intensity on the axis, per channel, W/sr.
        intensity: Vec3,
        /// Inner cone half-angle, radians: full intensity inside.
        inner_cone: f32,
        /// Outer cone half-angle, radians: zero outside.
        outer_cone: f32,
    },
    /// A distant light.
    Directional {
        /// Name for messages.
        #[serde(default)]
        name: String,
        /// Unit direction the light travels along (from the light to the scene).
        direction: Vec3,
        /// Irradiance on a surface facing the light, per channel, W/m².
        irradiance: Vec3,
    },
}

impl Light {
    /// The light's name.
    pub fn name(&self) -> &str {
        match self {
            Light::Point { name, .. } | Light::Spot { name, .. } | Light::Directional { name, .. } => name,
        }
    }

    /// Its strength per channel (intensity or irradiance).
    pub fn strength(&self) -> Vec3 {
        match self {
            Light::Point { intensity, .. } | Light::Spot { intensity, .. } => *intensity,
            Light::Directional { irradiance, .. } => *irradiance,
        }
    }
}

/// Light arriving from infinitely far away in every direction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Sky {
    /// The same radiance from every direction of the upper and lower hemisphere.
    Uniform {
        /// Radiance per channel, W·sr⁻¹·m⁻².
        radiance: Vec3,
    },
    /// Radiance interpolated between the horizon and the zenith by the
    /// sine of the elevation; below the horizon it is the horizon's.
    Gradient {
        /// Radiance straight up.
        zenith: Vec3,
        /// Radiance at and below the horizon.
        horizon: Vec3,
        /// World up direction.
        #[serde(default = "default_up")]
        up: Vec3,
    },
}

fn default_up() -> Vec3 {
    Vec3::Y
}

impl Sky {
    /// Radiance arriving from unit direction `dir` (pointing towards the sky).
    pub fn radiance(&self, dir: Vec3) -> Vec3 {
        match self {
            Sky::Uniform { radiance } => *radiance,
            Sky::Gradient { zenith, horizon, up } => {
                let s = dir.dot(up.normalize_or(Vec3::Y)).clamp(0.0, 1.0);
                horizon.lerp(*zenith, s)
            }
        }
    }
}

/// A pinhole camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Name, used to pick a camera for rendering.
    #[serde(default)]
    pub name: String,
    /// Eye position, world space.
    pub position: Vec3,
    /// Point looked at, world space.
    pub target: Vec3,
    /// Up vector.
    #[serde(default = "default_up")]
    pub up: Vec3,
    /// Vertical field of view in degrees.
    #[serde(default = "default_fov")]
    pub fov_y_deg: f32,
    /// Near clipping distance for viewers; `None`: the bake fits it to the
    /// nearest geometry in view.
    #[serde(default)]
    pub znear: Option<f32>,
    /// Far clipping distance for viewers; `None`: the bake fits it just past
    /// the farthest geometry in view.
    #[serde(default)]
    pub zfar: Option<f32>,
}

/// The `[tonemap]` table: how the bake chooses the exposure of `COLOR_0`
/// and the light-map pages (Reinhard 2002, see docs/rendering.md).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToneSettings {
    /// Exposure in EV: world luminance is scaled by `2^exposure` before the
    /// operator. Set, it replaces the fit (and `key`); the bake reports the
    /// value it chose, so that a fitted exposure can be pinned.
    pub exposure: Option<f64>,
    /// Reinhard's key: the log-average of what is seen maps to it (0.18).
    pub key: Option<f64>,
    /// White point in scaled luminance (what maps to full white); default:
    /// the 99.5th percentile of what the cameras show (the brightest seen
    /// surface without cameras).
    pub white: Option<f64>,
    /// The camera whose view sets the exposure; default: every camera.
    pub camera: Option<String>,
}

impl ToneSettings {
    /// `(key, range)` of each number, for range checks and the docs.
    pub const RANGES: [(&'static str, f64, f64); 3] =
        [("exposure", -64.0, 64.0), ("key", 1e-4, 1.0), ("white", 1e-4, 1e6)];

    /// Checks every number against its range and that `exposure` and
    /// `key` are not both set; the message names the key and the range.
    pub fn check(&self) -> Result<(), String> {
        let values = [self.exposure, self.key, self.white];
        for ((key, lo, hi), v) in Self::RANGES.iter().zip(values) {
            if let Some(v) = v {
                if !(v.is_finite() && (*lo..=*hi).contains(&v)) {
                    return Err(format!("{key} = {v}: must be a number from {lo} to {hi}"));
                }
            }
        }
        if self.exposure.is_some() && self.key.is_some() {
            return Err("exposure and key are both set: exposure fixes the scale the key would fit; set one".into());
        }
        Ok(())
    }
}

fn default_fov() -> f32 {
    45.0
}

/// A loaded, validated scene.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// Unique meshes, object space.
    pub meshes: Vec<Mesh>,
    /// Placements of meshes; a mesh may be placed many times.
    pub instances: Vec<Instance>,
    /// Materials referenced by `Mesh::material_ids`.
    pub materials: Vec<Material>,
    /// Decoded textures referenced by materials.
    pub textures: Vec<Texture>,
    /// Point, spot and directional lights.
    pub lights: Vec<Light>,
    /// Optional sky.
    pub sky: Option<Sky>,
    /// Cameras from the model and the scene file.
    pub cameras: Vec<Camera>,
    /// How the output's exposure is chosen (the scene file's `[tonemap]`).
    pub tonemap: ToneSettings,
    /// Bake settings (defaults unless a scene file sets them).
    pub settings: BakeSettings,
    /// What was fixed up or ignored while loading.
    pub warnings: Vec<Warning>,
}

impl Scene {
    /// Number of triangles in the world, counting every instance.
    pub fn instanced_triangle_count(&self) -> usize {
        self.instances
            .iter()
            .filter(|i| !i.overrides.exclude)
            .map(|i| self.meshes[i.mesh as usize].triangles.len())
            .sum()
    }

    /// Number of unique triangles over all meshes.
    pub fn unique_triangle_count(&self) -> usize {
        self.meshes.iter().map(|m| m.triangles.len()).sum()
    }

    /// True when anything in the scene emits light.
    pub fn has_light(&self) -> bool {
        if self.sky.is_some() || !self.lights.is_empty() {
            return true;
        }
        self.instances.iter().filter(|i| !i.overrides.exclude).any(|inst| {
            let mesh = &self.meshes[inst.mesh as usize];
            mesh.material_ids
                .iter()
                .any(|&m| self.materials.get(m as usize).is_some_and(Material::is_emissive))
        })
    }

    /// World-space axis-aligned bounds of all included instances, or `None`
    /// for an empty scene.
    pub fn world_bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for inst in self.instances.iter().filter(|i| !i.overrides.exclude) {
            let mesh = &self.meshes[inst.mesh as usize];
            for p in &mesh.positions {
                let w = inst.world_from_object.transform_point3(*p);
                lo = lo.min(w);
                hi = hi.max(w);
            }
        }
        (lo.x <= hi.x).then_some((lo, hi))
    }
}

#[cfg(test)]
mod subdivide_tests {
    use super::*;

    #[test]
    fn subdividing_keeps_the_area_and_shares_edge_vertices() {
        // Two triangles sharing an edge: a unit square.
        let m = Mesh {
            name: "quad".into(),
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            normals: None,
            uvs: Some(vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y]),
            colors: None,
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            material_ids: vec![0, 1],
        };
        for n in [1u32, 2, 5, 12] {
            let s = m.subdivided(n);
            assert_eq!(s.triangles.len(), 2 * (n * n) as usize);
            assert!((s.world_area(Mat4::IDENTITY) - 1.0).abs() < 1e-6);
            // (n + 1)² grid points: the diagonal's are shared, not doubled.
            assert_eq!(s.positions.len(), ((n + 1) * (n + 1)) as usize, "n = {n}");
            assert_eq!(s.uvs.as_ref().unwrap().len(), s.positions.len());
            // Counter-clockwise, as the input: every normal is +z.
            for t in &s.triangles {
                let [a, b, c] = t.map(|i| s.positions[i as usize]);
                assert!((b - a).cross(c - a).z > 0.0);
            }
            assert_eq!(s.material_ids.iter().filter(|&&m| m == 1).count(), (n * n) as usize);
        }
    }
}
