//! Clean-up and checks every loader's output goes through.
//!
//! - Errors: non-finite positions, out-of-range indices, negative emission.
//! - Warnings: zero-area and duplicate triangles are dropped (counted),
//!   unusable normals/UVs/colours are dropped, reflectance outside
//!   `[0, MAX_REFLECTANCE]` is clamped, and a scene without any light gets
//!   a uniform sky.

use std::collections::{HashMap, HashSet};

use glam::Vec3;

use crate::error::SceneError;
use crate::model::{Scene, Sky, MAX_REFLECTANCE};
use crate::warning::{Warning, WarningKind};

/// A triangle is degenerate when twice its area is below this fraction of
/// its longest edge squared (an aspect ratio beyond about 1e14, i.e. below
/// what f32 positions can resolve).
pub const DEGENERATE_RATIO: f64 = 1e-14;

/// Radiance of the sky added to scenes with no light.
pub const DEFAULT_SKY_RADIANCE: f32 = 1.0;

/// Checks and cleans `scene` in place. `file` names the scene for messages.
pub fn validate_scene(scene: &mut Scene, file: &str) -> Result<(), SceneError> {
    scene.settings.check().map_err(|error| SceneError::Setting {
        file: file.to_string(),
        error,
    })?;
    for c in &scene.cameras {
        check_camera(c).map_err(|problem| SceneError::InvalidValue {
            file: file.to_string(),
            object: format!("camera '{}'", c.name),
            problem,
        })?;
    }
    dedupe_materials(scene);
    dedupe_warnings(scene);
    // Meshes.
    let mut warnings = Vec::new();
    for mesh in &mut scene.meshes {
        let object = mesh.name.clone();
        for (i, p) in mesh.positions.iter().enumerate() {
            if !p.is_finite() {
                return Err(SceneError::NonFiniteCoordinate {
                    file: file.to_string(),
                    object,
                    vertex: i,
                    value: format!("{p}"),
                });
            }
        }
        let n = mesh.positions.len();
        for (t, tri) in mesh.triangles.iter().enumerate() {
            if let Some(&bad) = tri.iter().find(|&&i| i as usize >= n) {
                return Err(SceneError::IndexOutOfRange {
                    file: file.to_string(),
                    object,
                    triangle: t,
                    index: bad as u64,
                    vertex_count: n,
                });
            }
        }
        if mesh.material_ids.len() != mesh.triangles.len() {
            return Err(SceneError::InvalidValue {
                file: file.to_string(),
                object,
                problem: "material list does not match the triangle count".into(),
            });
        }
        let drop_attr = |name: &str, warnings: &mut Vec<Warning>| {
            warnings.push(Warning::new(
                WarningKind::DroppedAttribute,
                file,
                &object,
                format!("{name} has non-finite values or the wrong length and is ignored"),
            ))
        };
        if mesh
            .normals
            .as_ref()
            .is_some_and(|v| v.len() != n || v.iter().any(|x| !x.is_finite()))
        {
            mesh.normals = None;
            drop_attr("NORMAL", &mut warnings);
        }
        if mesh
            .uvs
            .as_ref()
            .is_some_and(|v| v.len() != n || v.iter().any(|x| !x.is_finite()))
        {
            mesh.uvs = None;
            drop_attr("TEXCOORD_0", &mut warnings);
        }
        if mesh
            .colors
            .as_ref()
            .is_some_and(|v| v.len() != n || v.iter().any(|x| !x.is_finite()))
        {
            mesh.colors = None;
            drop_attr("COLOR_0", &mut warnings);
        }

        // Degenerate and duplicate triangles, on welded positions.
        let mut weld: HashMap<[u32; 3], u32> = HashMap::with_capacity(n);
        let canon: Vec<u32> = mesh
            .positions
            .iter()
            .map(|p| {
                let key = [(p.x + 0.0).to_bits(), (p.y + 0.0).to_bits(), (p.z + 0.0).to_bits()];
                let next = weld.len() as u32;
                *weld.entry(key).or_insert(next)
            })
            .collect();
        let mut seen: HashSet<[u32; 3]> = HashSet::with_capacity(mesh.triangles.len());
        let (mut degenerate, mut duplicate) = (0usize, 0usize);
        let mut keep = Vec::with_capacity(mesh.triangles.len());
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let c = tri.map(|i| canon[i as usize]);
            if c[0] == c[1] || c[1] == c[2] || c[0] == c[2] || is_degenerate(tri.map(|i| mesh.positions[i as usize])) {
                degenerate += 1;
                continue;
            }
            let mut key = c;
            key.sort_unstable();
            if !seen.insert(key) {
                duplicate += 1;
                continue;
            }
            keep.push(t);
        }
        if degenerate + duplicate > 0 {
            mesh.triangles = keep.iter().map(|&t| mesh.triangles[t]).collect();
            mesh.material_ids = keep.iter().map(|&t| mesh.material_ids[t]).collect();
        }
        if degenerate > 0 {
            warnings.push(Warning::new(
                WarningKind::DroppedDegenerate { count: degenerate },
                file,
                &object,
                format!("dropped {degenerate} zero-area triangle(s)"),
            ));
        }
        if duplicate > 0 {
            warnings.push(Warning::new(
                WarningKind::DroppedDuplicate { count: duplicate },
                file,
                &object,
                format!("dropped {duplicate} duplicate triangle(s)"),
            ));
        }
    }

    // Materials.
    for m in &mut scene.materials {
        if !m.emission.is_finite() || m.emission.min_element() < 0.0 {
            return Err(SceneError::NegativeEmission {
                file: file.to_string(),
                object: m.name.clone(),
                value: format!("{}", m.emission),
            });
        }
        let d = m.diffuse;
        let clean = Vec3::select(d.cmpge(Vec3::ZERO), d, Vec3::ZERO); // also maps NaN to 0
        let clamped = clean.min(Vec3::splat(MAX_REFLECTANCE));
        if clamped != d {
            warnings.push(Warning::new(
                WarningKind::ClampedReflectance,
                file,
                &m.name,
                format!("diffuse reflectance {d} is outside [0, 1) and cannot converge; clamped to {clamped}"),
            ));
            m.diffuse = clamped;
        }
    }

    // Lights.
    for l in &mut scene.lights {
        let s = l.strength();
        if !s.is_finite() || s.min_element() < 0.0 {
            return Err(SceneError::NegativeEmission {
                file: file.to_string(),
                object: l.name().to_string(),
                value: format!("{s}"),
            });
        }
        match l {
            crate::model::Light::Point { position, name, .. } if !position.is_finite() => {
                return Err(invalid(file, name, "position is not finite"));
            }
            crate::model::Light::Spot {
                position,
                direction,
                inner_cone,
                outer_cone,
                name,
                ..
            } => {
                if !position.is_finite() || direction.length_squared() == 0.0 || !direction.is_finite() {
                    return Err(invalid(
                        file,
                        name,
                        "spot light needs a finite position and a non-zero direction",
                    ));
                }
                *direction = direction.normalize();
                let half_pi = std::f32::consts::FRAC_PI_2;
                if !(0.0..=half_pi).contains(outer_cone) || !(0.0..=*outer_cone).contains(inner_cone) {
                    return Err(invalid(
                        file,
                        name,
                        "cone angles must satisfy 0 <= inner <= outer <= π/2",
                    ));
                }
            }
            crate::model::Light::Directional { direction, name, .. } => {
                if direction.length_squared() == 0.0 || !direction.is_finite() {
                    return Err(invalid(file, name, "directional light needs a non-zero direction"));
                }
                *direction = direction.normalize();
            }
            _ => {}
        }
    }
    if let Some(sky) = &scene.sky {
        let bad = match sky {
            Sky::Uniform { radiance } => !radiance.is_finite() || radiance.min_element() < 0.0,
            Sky::Gradient { zenith, horizon, up } => {
                !zenith.is_finite()
                    || !horizon.is_finite()
                    || zenith.min_element() < 0.0
                    || horizon.min_element() < 0.0
                    || !up.is_finite()
                    || up.length_squared() == 0.0
            }
        };
        if bad {
            return Err(SceneError::NegativeEmission {
                file: file.to_string(),
                object: "sky".into(),
                value: format!("{sky:?}"),
            });
        }
    }
    for inst in &scene.instances {
        if !inst.world_from_object.is_finite() {
            return Err(invalid(file, &inst.name, "transform is not finite"));
        }
    }

    scene.warnings.extend(warnings);
    if scene.instanced_triangle_count() == 0 {
        return Err(SceneError::NoGeometry { file: file.to_string() });
    }
    if !scene.has_light() {
        scene.sky = Some(Sky::Uniform {
            radiance: Vec3::splat(DEFAULT_SKY_RADIANCE),
        });
        scene.warnings.push(Warning::new(
            WarningKind::DefaultSky,
            file,
            "",
            format!("the scene has no light; added a uniform sky of radiance {DEFAULT_SKY_RADIANCE}"),
        ));
    }
    check_settings(scene, file, None)
}

/// The bake settings' ranges and the texels the light-map densities would
/// need over this scene: the one check the loader and the command line
/// (after it changes a setting) both run. `forced` is a representation
/// imposed on every object (`--representation`).
pub fn check_settings(
    scene: &Scene,
    file: &str,
    forced: Option<crate::settings::Representation>,
) -> Result<(), SceneError> {
    let err = |error| SceneError::Setting {
        file: file.to_string(),
        error,
    };
    scene.settings.check().map_err(err)?;
    crate::settings::check_light_map_texels(scene, forced).map_err(err)
}

/// Merges materials that are identical in every field (several OBJ parts
/// sharing one MTL file load it once each) and remaps the meshes.
fn dedupe_materials(scene: &mut Scene) {
    let key = |m: &crate::model::Material| {
        let v = |x: Vec3| x.to_array().map(f32::to_bits);
        (
            m.name.clone(),
            v(m.diffuse),
            v(m.base_color_factor),
            m.base_color_texture,
            v(m.emission),
            v(m.specular),
            m.shininess.to_bits(),
            m.metallic.to_bits(),
            m.roughness.to_bits(),
        )
    };
    let mut first: HashMap<_, u32> = HashMap::new();
    let mut remap = Vec::with_capacity(scene.materials.len());
    let mut kept = Vec::new();
    for m in scene.materials.drain(..) {
        let next = kept.len() as u32;
        let id = *first.entry(key(&m)).or_insert(next);
        if id == next {
            kept.push(m);
        }
        remap.push(id);
    }
    scene.materials = kept;
    for mesh in &mut scene.meshes {
        for id in &mut mesh.material_ids {
            if let Some(&r) = remap.get(*id as usize) {
                *id = r;
            }
        }
    }
}

/// Collapses warnings that repeat across files into one that counts them.
/// A camera's position, target, field of view and clipping range.
fn check_camera(c: &crate::Camera) -> Result<(), String> {
    if !(c.position.is_finite() && c.target.is_finite() && c.up.is_finite()) {
        return Err(format!(
            "position {}, target {} and up {} must be finite",
            c.position, c.target, c.up
        ));
    }
    if c.position == c.target {
        return Err(format!("target {} is its position: it looks nowhere", c.target));
    }
    if !(c.fov_y_deg > 0.0 && c.fov_y_deg < 180.0) {
        return Err(format!("fov_y_deg = {}: must be above 0 and below 180", c.fov_y_deg));
    }
    if let Some(n) = c.znear {
        if !(n.is_finite() && n > 0.0) {
            return Err(format!("znear = {n}: must be a positive number"));
        }
    }
    if let Some(f) = c.zfar {
        let n = c.znear.unwrap_or(0.0);
        if !(f.is_finite() && f > n) {
            return Err(format!("zfar = {f}: must be a finite number above znear ({n})"));
        }
    }
    Ok(())
}

fn dedupe_warnings(scene: &mut Scene) {
    let mut index: HashMap<(String, String), usize> = HashMap::new();
    let mut counts: Vec<usize> = Vec::new();
    let mut kept: Vec<Warning> = Vec::new();
    for w in scene.warnings.drain(..) {
        let k = (format!("{:?}|{}", w.kind, w.object), w.message.replace(&w.file, ""));
        match index.get(&k) {
            Some(&i) => counts[i] += 1,
            None => {
                index.insert(k, kept.len());
                counts.push(1);
                kept.push(w);
            }
        }
    }
    for (w, c) in kept.iter_mut().zip(counts) {
        if c > 1 {
            w.message.push_str(&format!(" (also in {} more files)", c - 1));
        }
    }
    scene.warnings = kept;
}

fn invalid(file: &str, object: &str, problem: &str) -> SceneError {
    SceneError::InvalidValue {
        file: file.to_string(),
        object: object.to_string(),
        problem: problem.to_string(),
    }
}

/// True when the triangle's area is zero at f32 resolution.
pub fn is_degenerate(p: [Vec3; 3]) -> bool {
    let [a, b, c] = p.map(|v| v.as_dvec3());
    let area2 = (b - a).cross(c - a).length();
    let l2 = (b - a)
        .length_squared()
        .max((c - b).length_squared())
        .max((a - c).length_squared());
    !(area2 > DEGENERATE_RATIO * l2) // also true for NaN
}
