//! glTF 2.0 input (`.gltf` with external or data-URI buffers, and `.glb`).
//!
//! - The default scene's node forest is walked with TRS or matrix transforms;
//!   a node hierarchy with a cycle or a node with two parents is an error.
//! - Each glTF mesh becomes one [`Mesh`] however many nodes instance it.
//! - Triangles, strips and fans, indexed or not; points and lines are skipped
//!   with a warning.
//! - Materials: `baseColorFactor × mean(baseColorTexture)` is the diffuse
//!   reflectance; `emissiveFactor × KHR_materials_emissive_strength ×
//!   mean(emissiveTexture)` is the emitted radiance.
//! - `KHR_lights_punctual`: colour × intensity is taken as radiant intensity
//!   (point, spot) or irradiance (directional), per channel, without a
//!   photometric conversion (see `docs/units.md`).
//! - Every accessor's byte range is checked against its buffer before it is
//!   read, so a corrupted file gives an error, never an out-of-bounds read.

use std::collections::HashMap;
use std::path::Path;

use base64::Engine;
use glam::{Mat4, Vec2, Vec3, Vec4};

use crate::error::SceneError;
use crate::model::{Camera, Instance, Light, Material, Mesh, ObjectOverrides, Scene};
use crate::texture::{decode_texture, load_texture_file};
use crate::warning::{Warning, WarningKind};

/// Most elements one accessor may hold (2^28), against corrupted counts.
const MAX_ACCESSOR_COUNT: usize = 1 << 28;

struct Ctx<'a> {
    file: String,
    base: &'a Path,
    buffers: Vec<gltf::buffer::Data>,
    mesh_map: HashMap<usize, u32>,
    image_map: HashMap<usize, Option<u32>>,
    material_base: u32,
    default_material: Option<u32>,
}

pub(crate) fn load_gltf(
    path: &Path,
    world_from_file: Mat4,
    name_prefix: &str,
    scene: &mut Scene,
) -> Result<(), SceneError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|cause| SceneError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    let base = path.parent().unwrap_or(Path::new("."));
    crate::guard_panic(&file, "glTF", || {
        load_inner(&bytes, &file, base, world_from_file, name_prefix, scene)
    })?
}

fn malformed(file: &str, message: impl Into<String>) -> SceneError {
    SceneError::Malformed {
        file: file.to_string(),
        format: "glTF",
        message: message.into(),
    }
}

fn load_inner(
    bytes: &[u8],
    file: &str,
    base: &Path,
    world_from_file: Mat4,
    name_prefix: &str,
    scene: &mut Scene,
) -> Result<(), SceneError> {
    // Split a GLB into its JSON and binary chunks.
    let (json_bytes, blob): (Vec<u8>, Option<Vec<u8>>) = if bytes.starts_with(b"glTF") {
        let glb = gltf::binary::Glb::from_slice(bytes).map_err(|e| malformed(file, e.to_string()))?;
        (glb.json.into_owned(), glb.bin.map(|b| b.into_owned()))
    } else {
        (bytes.to_vec(), None)
    };
    let mut value: serde_json::Value =
        serde_json::from_slice(&json_bytes).map_err(|e| malformed(file, e.to_string()))?;
    // Animations are not baked, and gltf-json 1.4 cannot even parse some
    // valid ones (KHR_animation_pointer channels without a node).
    if let Some(obj) = value.as_object_mut() {
        if obj.remove("animations").is_some() {
            scene.warnings.push(Warning::new(
                WarningKind::Ignored,
                file,
                "",
                "animations are ignored; the bake uses the rest pose",
            ));
        }
    }
    let json: gltf::json::Root = serde_json::from_value(value).map_err(|e| malformed(file, e.to_string()))?;
    // gltf-json's validation indexes POSITION accessors without a bounds
    // check (gltf-json 1.4.1, mesh.rs), so check those references first.
    for (mi, mesh) in json.meshes.iter().enumerate() {
        for (pi, prim) in mesh.primitives.iter().enumerate() {
            for (sem, acc) in &prim.attributes {
                if acc.value() >= json.accessors.len() {
                    return Err(malformed(
                        file,
                        format!(
                            "mesh {mi} primitive {pi}: attribute {sem:?} refers to accessor {} of {}",
                            acc.value(),
                            json.accessors.len()
                        ),
                    ));
                }
            }
        }
    }
    {
        use gltf::json::validation::{Error as VError, Validate};
        let mut errors = Vec::new();
        json.validate(&json, gltf::json::Path::new, &mut |path, err| {
            errors.push((path(), err))
        });
        let (unsupported, fatal): (Vec<_>, Vec<_>) = errors.into_iter().partition(|(_, e)| *e == VError::Unsupported);
        if !fatal.is_empty() {
            let list: Vec<String> = fatal.iter().map(|(p, e)| format!("{p}: {e}")).collect();
            return Err(malformed(file, format!("invalid glTF: {}", list.join("; "))));
        }
        for (p, _) in unsupported {
            scene.warnings.push(Warning::new(
                WarningKind::Ignored,
                file,
                p.to_string(),
                "unsupported extension; baked with the core glTF material instead",
            ));
        }
    }
    let doc = gltf::Document::from_json_without_validation(json);
    let buffers = gltf::import_buffers(&doc, Some(base), blob).map_err(|e| malformed(file, e.to_string()))?;
    let mut ctx = Ctx {
        file: file.to_string(),
        base,
        buffers,
        mesh_map: HashMap::new(),
        image_map: HashMap::new(),
        material_base: scene.materials.len() as u32,
        default_material: None,
    };

    // Materials first, so mesh material ids are stable.
    for m in doc.materials() {
        let mat = convert_material(&m, &mut ctx, scene)?;
        scene.materials.push(mat);
    }

    // The node hierarchy must be a forest.
    let node_count = doc.nodes().len();
    let mut parents = vec![0u32; node_count];
    for n in doc.nodes() {
        for c in n.children() {
            parents[c.index()] += 1;
            if parents[c.index()] > 1 {
                return Err(SceneError::NodeHierarchy {
                    file: file.to_string(),
                    object: node_name(&c),
                    problem: "has more than one parent".into(),
                });
            }
        }
    }
    let roots: Vec<gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(s) => s.nodes().collect(),
        None => doc.nodes().filter(|n| parents[n.index()] == 0).collect(),
    };
    let mut on_path = vec![false; node_count];
    for root in roots {
        if parents[root.index()] != 0 {
            return Err(SceneError::NodeHierarchy {
                file: file.to_string(),
                object: node_name(&root),
                problem: "is listed as a scene root but also has a parent".into(),
            });
        }
        visit(&root, world_from_file, &mut on_path, &mut ctx, name_prefix, scene)?;
    }
    Ok(())
}

fn node_name(n: &gltf::Node) -> String {
    n.name()
        .map(str::to_string)
        .unwrap_or_else(|| format!("node {}", n.index()))
}

fn visit(
    node: &gltf::Node,
    parent: Mat4,
    on_path: &mut [bool],
    ctx: &mut Ctx,
    prefix: &str,
    scene: &mut Scene,
) -> Result<(), SceneError> {
    let name = node_name(node);
    if on_path[node.index()] {
        return Err(SceneError::NodeHierarchy {
            file: ctx.file.clone(),
            object: name,
            problem: "is its own ancestor (cycle in the node hierarchy)".into(),
        });
    }
    on_path[node.index()] = true;
    let local = Mat4::from_cols_array_2d(&node.transform().matrix());
    if !local.is_finite() {
        return Err(SceneError::InvalidValue {
            file: ctx.file.clone(),
            object: name,
            problem: "node transform is not finite".into(),
        });
    }
    let world = parent * local;

    if let Some(mesh) = node.mesh() {
        if let Some(mesh_index) = convert_mesh(&mesh, ctx, scene)? {
            scene.instances.push(Instance {
                name: format!("{prefix}{name}"),
                mesh: mesh_index,
                world_from_object: world,
                overrides: ObjectOverrides::default(),
            });
        }
    }
    if let Some(light) = node.light() {
        let position = world.transform_point3(Vec3::ZERO);
        let direction = world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
        let strength = Vec3::from_array(light.color()) * light.intensity();
        let lname = format!("{prefix}{}", light.name().map(str::to_string).unwrap_or(name.clone()));
        if !strength.is_finite() || strength.min_element() < 0.0 {
            return Err(SceneError::NegativeEmission {
                file: ctx.file.clone(),
                object: lname,
                value: format!("{strength}"),
            });
        }
        let kind = light.kind();
        let l = match kind {
            gltf::khr_lights_punctual::Kind::Point => Light::Point {
                name: lname,
                position,
                intensity: strength,
            },
            gltf::khr_lights_punctual::Kind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } => Light::Spot {
                name: lname,
                position,
                direction,
                intensity: strength,
                inner_cone: inner_cone_angle,
                outer_cone: outer_cone_angle,
            },
            gltf::khr_lights_punctual::Kind::Directional => Light::Directional {
                name: lname,
                direction,
                irradiance: strength,
            },
        };
        scene.lights.push(l);
    }
    if let Some(cam) = node.camera() {
        if let gltf::camera::Projection::Perspective(p) = cam.projection() {
            let position = world.transform_point3(Vec3::ZERO);
            let forward = world.transform_vector3(Vec3::NEG_Z).normalize_or(Vec3::NEG_Z);
            scene.cameras.push(Camera {
                name: cam.name().map(str::to_string).unwrap_or(name.clone()),
                position,
                target: position + forward,
                up: world.transform_vector3(Vec3::Y).normalize_or(Vec3::Y),
                fov_y_deg: p.yfov().to_degrees(),
                // The model's clipping range where it is usable; else the
                // bake fits one.
                znear: Some(p.znear()).filter(|n| n.is_finite() && *n > 0.0),
                zfar: p.zfar().filter(|f| f.is_finite() && *f > p.znear().max(0.0)),
            });
        }
    }
    for child in node.children() {
        visit(&child, world, on_path, ctx, prefix, scene)?;
    }
    on_path[node.index()] = false;
    Ok(())
}

fn check_view_range(
    view: &gltf::buffer::View,
    offset: usize,
    count: usize,
    elem: usize,
    stride: usize,
    buffers: &[gltf::buffer::Data],
) -> Result<(), String> {
    let buf_len = buffers
        .get(view.buffer().index())
        .map(|d| d.0.len())
        .ok_or("buffer view refers to a missing buffer")?;
    let view_end = view
        .offset()
        .checked_add(view.length())
        .ok_or("buffer view range overflows")?;
    if view_end > buf_len {
        return Err(format!(
            "buffer view {} ends at byte {view_end}, past its buffer's {buf_len} bytes",
            view.index()
        ));
    }
    if count > 0 {
        let need = stride
            .checked_mul(count - 1)
            .and_then(|x| x.checked_add(offset))
            .and_then(|x| x.checked_add(elem))
            .ok_or("accessor range overflows")?;
        if need > view.length() {
            return Err(format!(
                "accessor needs {need} bytes of buffer view {}, which has {}",
                view.index(),
                view.length()
            ));
        }
    }
    Ok(())
}

fn check_accessor(acc: &gltf::Accessor, buffers: &[gltf::buffer::Data]) -> Result<(), String> {
    let count = acc.count();
    if count > MAX_ACCESSOR_COUNT {
        return Err(format!("accessor {} claims {count} elements", acc.index()));
    }
    let elem = acc.size();
    if let Some(view) = acc.view() {
        let stride = view.stride().unwrap_or(elem).max(1);
        check_view_range(&view, acc.offset(), count, elem, stride, buffers)
            .map_err(|e| format!("accessor {}: {e}", acc.index()))?;
    }
    if let Some(sparse) = acc.sparse() {
        let n = sparse.count();
        if n > count {
            return Err(format!(
                "accessor {}: sparse count {n} exceeds count {count}",
                acc.index()
            ));
        }
        let idx = sparse.indices();
        let isize = match idx.index_type() {
            gltf::accessor::sparse::IndexType::U8 => 1,
            gltf::accessor::sparse::IndexType::U16 => 2,
            gltf::accessor::sparse::IndexType::U32 => 4,
        };
        check_view_range(&idx.view(), idx.offset(), n, isize, isize, buffers)
            .map_err(|e| format!("accessor {} sparse indices: {e}", acc.index()))?;
        let vals = sparse.values();
        check_view_range(&vals.view(), vals.offset(), n, elem, elem, buffers)
            .map_err(|e| format!("accessor {} sparse values: {e}", acc.index()))?;
    }
    Ok(())
}

/// The component types and shapes the gltf crate's readers accept for the
/// attributes we read (they hit `unreachable!` on anything else).
fn check_attribute_type(semantic: &gltf::Semantic, acc: &gltf::Accessor) -> Result<(), String> {
    use gltf::accessor::{DataType as T, Dimensions as D};
    let (t, d) = (acc.data_type(), acc.dimensions());
    let ok = match semantic {
        gltf::Semantic::Positions | gltf::Semantic::Normals => t == T::F32 && d == D::Vec3,
        gltf::Semantic::TexCoords(_) => matches!(t, T::F32 | T::U8 | T::U16) && d == D::Vec2,
        gltf::Semantic::Colors(_) => matches!(t, T::F32 | T::U8 | T::U16) && matches!(d, D::Vec3 | D::Vec4),
        gltf::Semantic::Tangents => t == T::F32 && d == D::Vec4,
        _ => true,
    };
    if ok {
        Ok(())
    } else {
        Err(format!(
            "attribute {semantic:?} (accessor {}) has unsupported type {t:?} {d:?}",
            acc.index()
        ))
    }
}

fn convert_mesh(mesh: &gltf::Mesh, ctx: &mut Ctx, scene: &mut Scene) -> Result<Option<u32>, SceneError> {
    if let Some(&i) = ctx.mesh_map.get(&mesh.index()) {
        return Ok(Some(i));
    }
    let mname = mesh
        .name()
        .map(str::to_string)
        .unwrap_or_else(|| format!("mesh {}", mesh.index()));
    let mut out = Mesh {
        name: mname.clone(),
        ..Default::default()
    };
    let (mut all_normals, mut all_uvs, mut any_colors) = (true, true, false);
    let mut normals = Vec::new();
    let mut uvs = Vec::new();
    let mut colors: Vec<Vec4> = Vec::new();
    for prim in mesh.primitives() {
        use gltf::mesh::Mode;
        let mode = prim.mode();
        if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
            scene.warnings.push(Warning::new(
                WarningKind::Ignored,
                &ctx.file,
                &mname,
                format!("primitive {} has mode {mode:?}; only triangles are baked", prim.index()),
            ));
            continue;
        }
        for (semantic, acc) in prim.attributes() {
            check_accessor(&acc, &ctx.buffers).map_err(|e| malformed(&ctx.file, format!("mesh '{mname}': {e}")))?;
            check_attribute_type(&semantic, &acc).map_err(|e| malformed(&ctx.file, format!("mesh '{mname}': {e}")))?;
        }
        if let Some(acc) = prim.indices() {
            check_accessor(&acc, &ctx.buffers).map_err(|e| malformed(&ctx.file, format!("mesh '{mname}': {e}")))?;
            use gltf::accessor::{DataType, Dimensions};
            if !matches!(acc.data_type(), DataType::U8 | DataType::U16 | DataType::U32)
                || acc.dimensions() != Dimensions::Scalar
            {
                return Err(malformed(
                    &ctx.file,
                    format!(
                        "mesh '{mname}': indices must be unsigned integer scalars, accessor {} is {:?} {:?}",
                        acc.index(),
                        acc.data_type(),
                        acc.dimensions()
                    ),
                ));
            }
        }
        let reader = prim.reader(|b| ctx.buffers.get(b.index()).map(|d| d.0.as_slice()));
        let Some(pos) = reader.read_positions() else {
            scene.warnings.push(Warning::new(
                WarningKind::Ignored,
                &ctx.file,
                &mname,
                format!("primitive {} has no POSITION attribute and is skipped", prim.index()),
            ));
            continue;
        };
        let base = out.positions.len() as u32;
        let before = out.positions.len();
        out.positions.extend(pos.map(Vec3::from_array));
        let n = out.positions.len() - before;
        match reader.read_normals() {
            Some(it) if all_normals => normals.extend(it.map(Vec3::from_array)),
            _ => all_normals = false,
        }
        match reader.read_tex_coords(0) {
            Some(it) if all_uvs => uvs.extend(it.into_f32().map(Vec2::from_array)),
            _ => all_uvs = false,
        }
        match reader.read_colors(0) {
            Some(it) => {
                colors.resize(before, Vec4::ONE);
                colors.extend(it.into_rgba_f32().map(Vec4::from_array));
                any_colors = true;
            }
            None => colors.resize(before + n, Vec4::ONE),
        }
        colors.resize(before + n, Vec4::ONE);
        let idx: Vec<u32> = match reader.read_indices() {
            Some(i) => i.into_u32().collect(),
            None => (0..n as u32).collect(),
        };
        if let Some(&bad) = idx.iter().find(|&&i| i as usize >= n) {
            return Err(SceneError::IndexOutOfRange {
                file: ctx.file.clone(),
                object: mname,
                triangle: 0,
                index: bad as u64,
                vertex_count: n,
            });
        }
        let tris = assemble(mode, &idx);
        let material = match prim.material().index() {
            Some(m) => ctx.material_base + m as u32,
            None => *ctx.default_material.get_or_insert_with(|| {
                scene.materials.push(Material::default_grey("glTF default"));
                scene.materials.len() as u32 - 1
            }),
        };
        out.material_ids.extend(std::iter::repeat_n(material, tris.len()));
        out.triangles.extend(tris.into_iter().map(|t| t.map(|i| i + base)));
    }
    if out.triangles.is_empty() {
        ctx.mesh_map.insert(mesh.index(), u32::MAX);
        return Ok(None);
    }
    let nv = out.positions.len();
    if all_normals && normals.len() == nv {
        out.normals = Some(normals);
    }
    if all_uvs && uvs.len() == nv {
        out.uvs = Some(uvs);
    }
    if any_colors && colors.len() == nv {
        out.colors = Some(colors);
    }
    let index = scene.meshes.len() as u32;
    scene.meshes.push(out);
    ctx.mesh_map.insert(mesh.index(), index);
    Ok(Some(index))
}

fn assemble(mode: gltf::mesh::Mode, idx: &[u32]) -> Vec<[u32; 3]> {
    use gltf::mesh::Mode;
    match mode {
        Mode::Triangles => idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        Mode::TriangleStrip => (2..idx.len())
            .map(|k| {
                if k % 2 == 0 {
                    [idx[k - 2], idx[k - 1], idx[k]]
                } else {
                    [idx[k - 1], idx[k - 2], idx[k]]
                }
            })
            .collect(),
        Mode::TriangleFan => (2..idx.len()).map(|k| [idx[0], idx[k - 1], idx[k]]).collect(),
        _ => Vec::new(),
    }
}

/// Decodes an image once; `None` when it could not be read (warned).
fn texture_for(image: gltf::Image, ctx: &mut Ctx, owner: &str, scene: &mut Scene) -> Option<u32> {
    if let Some(t) = ctx.image_map.get(&image.index()) {
        return *t;
    }
    let result = match image.source() {
        gltf::image::Source::View { view, .. } => {
            match check_view_range(&view, 0, 1, view.length(), view.length(), &ctx.buffers) {
                Ok(()) => {
                    let data = &ctx.buffers[view.buffer().index()].0[view.offset()..view.offset() + view.length()];
                    decode_texture(data, format!("embedded:{}", image.index()))
                }
                Err(e) => Err(e),
            }
        }
        gltf::image::Source::Uri { uri, .. } => {
            if let Some(rest) = uri.strip_prefix("data:") {
                match rest.split_once(";base64,") {
                    Some((_, b64)) => base64::engine::general_purpose::STANDARD
                        .decode(b64)
                        .map_err(|e| e.to_string())
                        .and_then(|b| decode_texture(&b, format!("data-uri:{}", image.index()))),
                    None => Err("data URI is not base64".to_string()),
                }
            } else {
                load_texture_file(&ctx.base.join(percent_decode(uri)))
            }
        }
    };
    let idx = match result {
        Ok(t) => {
            scene.textures.push(t);
            Some(scene.textures.len() as u32 - 1)
        }
        Err(why) => {
            scene.warnings.push(Warning::new(
                WarningKind::MissingTexture,
                &ctx.file,
                owner,
                format!("image {} unusable ({why}); its factor alone is used", image.index()),
            ));
            None
        }
    };
    ctx.image_map.insert(image.index(), idx);
    idx
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() && s.is_char_boundary(i + 1) && s.is_char_boundary(i + 3) {
            if let Ok(v) = u8::from_str_radix(&s[i + 1..i + 3], 16) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn convert_material(m: &gltf::Material, ctx: &mut Ctx, scene: &mut Scene) -> Result<Material, SceneError> {
    let name = m
        .name()
        .map(str::to_string)
        .unwrap_or_else(|| format!("material {}", m.index().unwrap_or(0)));
    let pbr = m.pbr_metallic_roughness();
    let f = pbr.base_color_factor();
    let factor = Vec3::new(f[0], f[1], f[2]);
    let mut diffuse = factor;
    let mut base_tex = None;
    if let Some(info) = pbr.base_color_texture() {
        base_tex = texture_for(info.texture().source(), ctx, &name, scene);
        if let Some(t) = base_tex {
            diffuse = factor * scene.textures[t as usize].mean_linear;
        }
    }
    let strength = m.emissive_strength().unwrap_or(1.0);
    let mut emission = Vec3::from_array(m.emissive_factor()) * strength;
    if let Some(info) = m.emissive_texture() {
        if let Some(t) = texture_for(info.texture().source(), ctx, &name, scene) {
            emission *= scene.textures[t as usize].mean_linear;
        }
    }
    if !emission.is_finite() || emission.min_element() < 0.0 || !strength.is_finite() || strength < 0.0 {
        return Err(SceneError::NegativeEmission {
            file: ctx.file.clone(),
            object: name,
            value: format!("emissiveFactor × strength = {emission}"),
        });
    }
    let (specular, shininess) = blinn_phong_from_pbr(factor, pbr.metallic_factor(), pbr.roughness_factor());
    Ok(Material {
        name,
        diffuse,
        base_color_factor: factor,
        base_color_texture: base_tex,
        emission,
        specular,
        shininess,
        metallic: pbr.metallic_factor(),
        roughness: pbr.roughness_factor(),
    })
}

/// The render-time Blinn-Phong terms of a metallic-roughness material:
/// `Ks` is the Fresnel reflectance at normal incidence, 0.04 for
/// dielectrics blending to the base colour for metals; `Ns = 2 / α² − 2`
/// with `α = roughness²`, the exponent whose Blinn-Phong lobe matches a
/// Beckmann lobe of that roughness (Walter et al. 2007), kept in [1, 2048].
pub fn blinn_phong_from_pbr(base: Vec3, metallic: f32, roughness: f32) -> (Vec3, f32) {
    let metallic = if metallic.is_finite() {
        metallic.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let roughness = if roughness.is_finite() {
        roughness.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let ks = Vec3::splat(0.04).lerp(base.clamp(Vec3::ZERO, Vec3::ONE), metallic);
    let alpha = (roughness * roughness).max(1e-3);
    let ns = (2.0 / (alpha * alpha) - 2.0).clamp(1.0, 2048.0);
    (ks, ns)
}

#[cfg(test)]
mod tests {
    use super::*;
    use gltf::mesh::Mode;

    #[test]
    fn strips_and_fans_assemble_with_consistent_winding() {
        let idx = [0, 1, 2, 3, 4];
        assert_eq!(assemble(Mode::Triangles, &idx[..3]), vec![[0, 1, 2]]);
        // Strip: every other triangle swaps its first two vertices.
        assert_eq!(
            assemble(Mode::TriangleStrip, &idx),
            vec![[0, 1, 2], [2, 1, 3], [2, 3, 4]]
        );
        assert_eq!(assemble(Mode::TriangleFan, &idx), vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
        assert!(assemble(Mode::TriangleStrip, &idx[..2]).is_empty());
        assert!(assemble(Mode::Lines, &idx).is_empty());
    }

    #[test]
    fn percent_escapes_in_uris_are_decoded() {
        assert_eq!(percent_decode("my%20tex.png"), "my tex.png");
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(percent_decode("a%zzb"), "a%zzb");
    }
}
