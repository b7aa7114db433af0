//! OBJ/MTL input through tobj.
//!
//! - Polygons are triangulated by ear clipping in the polygon's own plane,
//!   so concave faces come out right (tobj's built-in fan does not).
//! - Every tobj model (object or group, split at material changes) becomes
//!   one mesh and one instance with an identity transform.
//! - `Kd`, `Ke`, `Ks`, `Ns` and `map_Kd` are read. With `map_Kd` the
//!   reflectance is `Kd × mean(map_Kd)`, or the map's mean alone when `Kd`
//!   is black (a common exporter habit).
//! - Fallbacks: a missing `.mtl` gives every face the grey default
//!   material; a missing `map_Kd` uses `Kd`, or grey 0.5 when `Kd` is black.
//!   Both warn.

use std::io::{BufReader, Cursor};
use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3, Vec4};

use crate::error::SceneError;
use crate::model::{Instance, Material, Mesh, ObjectOverrides, Scene, DEFAULT_ALBEDO};
use crate::texture::load_texture_file;
use crate::warning::{Warning, WarningKind};

/// Loads an OBJ (optionally gzip-compressed) into `scene`.
///
/// `mtl_override`, when not empty, replaces every `mtllib` the file names:
/// its files' materials are merged in order.
pub(crate) fn load_obj(
    path: &Path,
    mtl_override: &[PathBuf],
    name_prefix: &str,
    scene: &mut Scene,
) -> Result<(), SceneError> {
    let file = path.display().to_string();
    let bytes = crate::read_maybe_gz(path)?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();

    // Some LoadOptions fields exist only with tobj features another crate may enable.
    #[allow(clippy::needless_update)]
    let opts = tobj::LoadOptions {
        triangulate: false,
        single_index: true,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    let mtl_paths: std::cell::RefCell<Vec<PathBuf>> = Default::default();
    let mtl_error: std::cell::RefCell<Option<String>> = Default::default();
    let parsed = crate::guard_panic(&file, "OBJ", || {
        tobj::load_obj_buf(&mut BufReader::new(Cursor::new(&bytes)), &opts, |p| {
            if mtl_override.is_empty() {
                let full = dir.join(p);
                mtl_paths.borrow_mut().push(full.clone());
                return match std::fs::read(&full) {
                    Ok(b) => parse_mtl(&b, &full, &mtl_error),
                    Err(e) => {
                        *mtl_error.borrow_mut() = Some(format!("{}: {e}", full.display()));
                        Err(tobj::LoadError::OpenFileFailed)
                    }
                };
            }
            if !mtl_paths.borrow().is_empty() {
                return Ok((Vec::new(), Default::default())); // already merged
            }
            let mut all: Vec<tobj::Material> = Vec::new();
            let mut names = std::collections::HashMap::new();
            for full in mtl_override {
                mtl_paths.borrow_mut().push(full.clone());
                let b = std::fs::read(full).map_err(|e| {
                    *mtl_error.borrow_mut() = Some(format!("{}: {e}", full.display()));
                    tobj::LoadError::OpenFileFailed
                })?;
                let (mats, _) = parse_mtl(&b, full, &mtl_error)?;
                for m in mats {
                    names.insert(m.name.clone(), all.len());
                    all.push(m);
                }
            }
            Ok((all, names))
        })
    })?;
    let (models, materials) = parsed.map_err(|e| SceneError::Malformed {
        file: file.clone(),
        format: "OBJ",
        message: e.to_string(),
    })?;
    let mtl_paths = mtl_paths.into_inner();
    let mtl_dir = mtl_paths
        .first()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or(dir.clone());

    // Materials.
    let material_base = scene.materials.len() as u32;
    let mut default_material: Option<u32> = None;
    let mut tobj_materials = Vec::new();
    match materials {
        Ok(mats) => tobj_materials = mats,
        Err(e) => {
            if !mtl_paths.is_empty() {
                let names: Vec<String> = mtl_paths.iter().map(|p| p.display().to_string()).collect();
                scene.warnings.push(Warning::new(
                    WarningKind::MissingMaterialLibrary,
                    &file,
                    "",
                    format!(
                        "material library {} could not be read ({}); all faces use the grey default material (albedo {DEFAULT_ALBEDO})",
                        names.join(", "),
                        mtl_error.borrow().clone().unwrap_or_else(|| e.to_string())
                    ),
                ));
            }
        }
    }
    for m in &tobj_materials {
        let mat = convert_material(m, &mtl_dir, &file, scene)?;
        scene.materials.push(mat);
    }

    for model in models {
        let object = format!("{name_prefix}{}", model.name);
        let m = &model.mesh;
        let n = m.positions.len() / 3;
        let positions: Vec<Vec3> = m
            .positions
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect();
        let normals = (m.normals.len() == n * 3 && n > 0)
            .then(|| m.normals.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect());
        let uvs = (m.texcoords.len() == n * 2 && n > 0).then(|| {
            m.texcoords
                .chunks_exact(2)
                .map(|c| Vec2::new(c[0], 1.0 - c[1]))
                .collect()
        });
        let colors = (m.vertex_color.len() == n * 3 && n > 0).then(|| {
            m.vertex_color
                .chunks_exact(3)
                .map(|c| Vec4::new(c[0], c[1], c[2], 1.0))
                .collect()
        });

        // Faces: arities empty means all triangles.
        let mut triangles = Vec::with_capacity(m.indices.len() / 3);
        let mut start = 0usize;
        let arities: Vec<u32> = if m.face_arities.is_empty() {
            vec![3; m.indices.len() / 3]
        } else {
            m.face_arities.clone()
        };
        for (face, &arity) in arities.iter().enumerate() {
            let end = start + arity as usize;
            let Some(poly) = m.indices.get(start..end) else {
                return Err(SceneError::Malformed {
                    file: file.clone(),
                    format: "OBJ",
                    message: format!("object '{object}': face {face} runs past the index list"),
                });
            };
            start = end;
            if let Some(&bad) = poly.iter().find(|&&i| i as usize >= n) {
                return Err(SceneError::IndexOutOfRange {
                    file: file.clone(),
                    object: object.clone(),
                    triangle: face,
                    index: bad as u64,
                    vertex_count: n,
                });
            }
            triangulate_polygon(poly, &positions, &mut triangles);
        }
        if triangles.is_empty() {
            continue;
        }

        let material = match m.material_id {
            Some(id) if id < tobj_materials.len() => material_base + id as u32,
            _ => *default_material.get_or_insert_with(|| {
                scene.materials.push(Material::default_grey("default"));
                scene.materials.len() as u32 - 1
            }),
        };
        let mesh_index = scene.meshes.len() as u32;
        scene.meshes.push(Mesh {
            name: object.clone(),
            material_ids: vec![material; triangles.len()],
            positions,
            normals,
            uvs,
            colors,
            triangles,
        });
        scene.instances.push(Instance {
            name: object,
            mesh: mesh_index,
            world_from_object: glam::Mat4::IDENTITY,
            overrides: ObjectOverrides::default(),
        });
    }
    Ok(())
}

/// Parses an MTL file after checking the colour lines tobj would panic on
/// (tobj 4.0.5 unwraps `Kd` lines with fewer than three numbers). A single
/// number means grey, as the MTL specification allows.
fn parse_mtl(
    bytes: &[u8],
    path: &Path,
    error: &std::cell::RefCell<Option<String>>,
) -> Result<(Vec<tobj::Material>, std::collections::HashMap<String, usize>), tobj::LoadError> {
    let text = String::from_utf8_lossy(bytes);
    let mut clean = String::with_capacity(text.len());
    for (n, line) in text.lines().enumerate() {
        let t = line.trim_start();
        let mut words = t.split_whitespace();
        let key = words.next().unwrap_or("");
        if matches!(key, "Ka" | "Kd" | "Ks" | "Ke" | "Tf" | "Kt") {
            let rest: Vec<&str> = words.take_while(|w| !w.starts_with('#')).collect();
            let ok = !rest.is_empty() && rest.iter().all(|w| w.parse::<f32>().is_ok());
            match (ok, rest.len()) {
                (true, 1) => {
                    clean.push_str(&format!("{key} {0} {0} {0}\n", rest[0]));
                    continue;
                }
                (true, n3) if n3 >= 3 => {}
                _ => {
                    *error.borrow_mut() = Some(format!(
                        "{}: line {}: '{key}' needs 1 or 3 numbers",
                        path.display(),
                        n + 1
                    ));
                    return Err(tobj::LoadError::MaterialParseError);
                }
            }
        }
        clean.push_str(line);
        clean.push('\n');
    }
    tobj::load_mtl_buf(&mut BufReader::new(Cursor::new(clean.into_bytes()))).inspect_err(|e| {
        error
            .borrow_mut()
            .get_or_insert_with(|| format!("{}: {e}", path.display()));
    })
}

fn convert_material(m: &tobj::Material, dir: &Path, file: &str, scene: &mut Scene) -> Result<Material, SceneError> {
    let v3 = |a: Option<[f32; 3]>| a.map(Vec3::from_array);
    let kd = v3(m.diffuse).unwrap_or(Vec3::splat(DEFAULT_ALBEDO));
    let ke = v3(m.emissive)
        .or_else(|| m.unknown_param.get("Ke").and_then(|s| parse_vec3(s)))
        .unwrap_or(Vec3::ZERO);
    if !ke.is_finite() || ke.min_element() < 0.0 {
        return Err(SceneError::NegativeEmission {
            file: file.to_string(),
            object: m.name.clone(),
            value: format!("Ke {ke}"),
        });
    }
    let mut diffuse = kd;
    let mut texture = None;
    if let Some(tex) = m.diffuse_texture.as_ref().filter(|t| !t.trim().is_empty()) {
        let tex_path = dir.join(tex.trim());
        match load_texture_file(&tex_path) {
            Ok(t) => {
                diffuse = if kd.max_element() > 0.0 {
                    kd * t.mean_linear
                } else {
                    t.mean_linear
                };
                scene.textures.push(t);
                texture = Some(scene.textures.len() as u32 - 1);
            }
            Err(why) => {
                let fallback = if kd.max_element() > 0.0 {
                    kd
                } else {
                    Vec3::splat(DEFAULT_ALBEDO)
                };
                diffuse = fallback;
                scene.warnings.push(Warning::new(
                    WarningKind::MissingTexture,
                    file,
                    &m.name,
                    format!(
                        "map_Kd {} unusable ({why}); using reflectance {} instead",
                        tex_path.display(),
                        fallback
                    ),
                ));
            }
        }
    }
    Ok(Material {
        name: m.name.clone(),
        diffuse,
        base_color_factor: kd,
        base_color_texture: texture,
        emission: ke,
        specular: v3(m.specular).unwrap_or(Vec3::ZERO),
        shininess: m.shininess.unwrap_or(0.0),
        metallic: 0.0,
        roughness: 1.0,
    })
}

fn parse_vec3(s: &str) -> Option<Vec3> {
    let v: Vec<f32> = s.split_whitespace().filter_map(|t| t.parse().ok()).collect();
    match v.as_slice() {
        [r, g, b, ..] => Some(Vec3::new(*r, *g, *b)),
        [x] => Some(Vec3::splat(*x)),
        _ => None,
    }
}

/// Triangulates one polygon (vertex indices into `positions`) by ear
/// clipping in the plane of its Newell normal. Falls back to a fan when the
/// polygon is self-intersecting and no ear can be found.
pub(crate) fn triangulate_polygon(poly: &[u32], positions: &[Vec3], out: &mut Vec<[u32; 3]>) {
    match poly.len() {
        0..=2 => {}
        3 => out.push([poly[0], poly[1], poly[2]]),
        _ => {
            let p = |i: u32| positions[i as usize].as_dvec3();
            // Newell normal.
            let mut nrm = glam::DVec3::ZERO;
            for k in 0..poly.len() {
                let a = p(poly[k]);
                let b = p(poly[(k + 1) % poly.len()]);
                nrm += glam::DVec3::new(
                    (a.y - b.y) * (a.z + b.z),
                    (a.z - b.z) * (a.x + b.x),
                    (a.x - b.x) * (a.y + b.y),
                );
            }
            if !nrm.is_finite() || nrm.length_squared() == 0.0 {
                fan(poly, out);
                return;
            }
            let n = nrm.normalize();
            let u = n.any_orthonormal_vector();
            let v = n.cross(u);
            let pts: Vec<glam::DVec2> = poly
                .iter()
                .map(|&i| glam::DVec2::new(p(i).dot(u), p(i).dot(v)))
                .collect();
            let mut idx: Vec<usize> = (0..poly.len()).collect();
            let cross = |a: glam::DVec2, b: glam::DVec2, c: glam::DVec2| (b - a).perp_dot(c - a);
            let mut guard = 0;
            while idx.len() > 3 && guard < poly.len() * poly.len() {
                guard += 1;
                let m = idx.len();
                let mut clipped = false;
                for k in 0..m {
                    let (ia, ib, ic) = (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
                    let (a, b, c) = (pts[ia], pts[ib], pts[ic]);
                    if cross(a, b, c) <= 0.0 {
                        continue; // reflex or degenerate corner
                    }
                    let inside = idx.iter().any(|&j| {
                        j != ia && j != ib && j != ic && {
                            let q = pts[j];
                            cross(a, b, q) >= 0.0 && cross(b, c, q) >= 0.0 && cross(c, a, q) >= 0.0
                        }
                    });
                    if !inside {
                        out.push([poly[ia], poly[ib], poly[ic]]);
                        idx.remove(k);
                        clipped = true;
                        break;
                    }
                }
                if !clipped {
                    let rest: Vec<u32> = idx.iter().map(|&j| poly[j]).collect();
                    fan(&rest, out);
                    return;
                }
            }
            if idx.len() == 3 {
                out.push([poly[idx[0]], poly[idx[1]], poly[idx[2]]]);
            }
        }
    }
}

fn fan(poly: &[u32], out: &mut Vec<[u32; 3]>) {
    for k in 1..poly.len().saturating_sub(1) {
        out.push([poly[0], poly[k], poly[k + 1]]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn concave_polygon_is_ear_clipped_not_fanned() {
        // An L shape: a fan from vertex 0 would leave the notch covered.
        let pos: Vec<Vec3> = [(0., 0.), (2., 0.), (2., 1.), (1., 1.), (1., 2.), (0., 2.)]
            .iter()
            .map(|&(x, y)| Vec3::new(x, y, 0.0))
            .collect();
        let mut out = Vec::new();
        triangulate_polygon(&[0, 1, 2, 3, 4, 5], &pos, &mut out);
        assert_eq!(out.len(), 4);
        let area: f32 = out
            .iter()
            .map(|t| {
                let (a, b, c) = (pos[t[0] as usize], pos[t[1] as usize], pos[t[2] as usize]);
                (b - a).cross(c - a).z * 0.5
            })
            .sum();
        assert!((area - 3.0).abs() < 1e-5, "area {area}");
        assert!(out.iter().all(|t| {
            let (a, b, c) = (pos[t[0] as usize], pos[t[1] as usize], pos[t[2] as usize]);
            (b - a).cross(c - a).z > 0.0
        }));
    }
}
