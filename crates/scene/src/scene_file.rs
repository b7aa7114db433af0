//! The TOML scene file: what model formats lack.
//!
//! ```toml
//! [[model]]                       # one or more
//! path = "cornell_box.obj"        # relative to this file; `*` matches within a file name
//! mtl = ["a.mtl", "b.mtl"]       # optional (string or list): replaces every mtllib the OBJ names
//! name = "box/"                   # optional prefix for object names
//! transform = { translate = [0, 0, 0], rotate_deg = [0, 90, 0], scale = 0.01 }
//! subdivide = 12                  # optional, 1 to 64: every triangle split into n² (tessellation studies)
//!
//! [sky]                           # optional
//! kind = "gradient"               # or "uniform" with `radiance = [r, g, b]`
//! zenith = [0.4, 0.6, 1.0]
//! horizon = [1.0, 1.0, 1.0]
//!
//! [[light]]                       # optional, any number; world space
//! kind = "point"                  # "point" | "spot" | "directional"
//! position = [0, 5, 0]
//! intensity = [100, 100, 100]     # W/sr per channel
//!
//! [[camera]]
//! name = "front"
//! position = [278, 273, -800]
//! target = [278, 273, 0]
//! fov_y_deg = 39.3
//! znear = 500.0                   # optional; default: fitted to the geometry in view
//! zfar = 1600.0                   # optional; default: just past the farthest geometry in view
//!
//! [tonemap]                       # optional: the exposure of COLOR_0 and the light-map pages
//! exposure = -2.5                 # EV: luminance × 2^exposure (replaces the fit; the bake reports its choice)
//! key = 0.18                      # or: Reinhard's key for the fit (not with exposure)
//! white = 4.0                     # scaled luminance that maps to white; default: 99.5th percentile in view
//! camera = "front"                # fit to this camera's view; default: every camera (none: what the lights see)
//!
//! [[object]]                      # per-object overrides; `*` wildcards
//! name = "floor*"
//! reflectance_scale = 0.8
//! exclude = false
//! lightmap_density = 64.0         # texels per metre
//! representation = "lightmap"     # or "vertex"; default: the bake's choice
//!
//! [settings]                      # see `BakeSettings`
//! cluster_compactness = 0.1
//! ```
//!
//! Unknown keys anywhere are errors that name the key and its line.

use std::path::{Path, PathBuf};

use glam::{EulerRot, Mat4, Quat, Vec3};
use rayon::prelude::*;
use serde::Deserialize;

use crate::error::SceneError;
use crate::model::{Camera, Light, Scene, Sky};
use crate::warning::{Warning, WarningKind};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Doc {
    #[serde(default)]
    model: Vec<ModelEntry>,
    sky: Option<Sky>,
    #[serde(default)]
    light: Vec<Light>,
    #[serde(default)]
    camera: Vec<Camera>,
    #[serde(default)]
    tonemap: crate::model::ToneSettings,
    #[serde(default)]
    object: Vec<ObjectEntry>,
    #[serde(default)]
    settings: crate::settings::SettingsTable,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelEntry {
    path: String,
    #[serde(default)]
    mtl: MtlList,
    name: Option<String>,
    #[serde(default)]
    transform: TransformEntry,
    /// Split every triangle into n² (1 to 64): the same geometry, finer.
    subdivide: Option<u32>,
}

#[derive(Deserialize, Default)]
#[serde(untagged)]
enum MtlList {
    #[default]
    None,
    One(String),
    Many(Vec<String>),
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct TransformEntry {
    #[serde(default)]
    translate: Option<Vec3>,
    #[serde(default)]
    rotate_deg: Option<Vec3>,
    #[serde(default)]
    scale: Option<Scale>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Scale {
    Uniform(f32),
    PerAxis(Vec3),
}

impl TransformEntry {
    fn matrix(&self) -> Mat4 {
        let t = self.translate.unwrap_or(Vec3::ZERO);
        let r = self.rotate_deg.unwrap_or(Vec3::ZERO);
        let s = match self.scale {
            None => Vec3::ONE,
            Some(Scale::Uniform(k)) => Vec3::splat(k),
            Some(Scale::PerAxis(v)) => v,
        };
        let q = Quat::from_euler(EulerRot::XYZ, r.x.to_radians(), r.y.to_radians(), r.z.to_radians());
        Mat4::from_scale_rotation_translation(s, q, t)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectEntry {
    name: String,
    reflectance_scale: Option<f32>,
    exclude: Option<bool>,
    lightmap_density: Option<f32>,
    representation: Option<crate::settings::Representation>,
}

/// Loads a scene file and every model it names.
pub(crate) fn load_scene_file(path: &Path) -> Result<Scene, SceneError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|cause| SceneError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    let doc: Doc = toml::from_str(&text).map_err(|e| SceneError::SceneFile {
        file: file.clone(),
        message: e.to_string().trim_end().to_string(),
    })?;
    if doc.model.is_empty() {
        return Err(SceneError::SceneFile {
            file,
            message: "no [[model]] entries: a scene file must reference at least one model".into(),
        });
    }
    doc.tonemap.check().map_err(|message| SceneError::SceneFile {
        file: file.clone(),
        message: format!("[tonemap] {message}"),
    })?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut scene = Scene {
        settings: doc.settings.0,
        ..Default::default()
    };
    // Expand every entry first, then load the files in parallel, each into
    // its own scene, and append them in file order (deterministic).
    let mut jobs: Vec<(PathBuf, Vec<PathBuf>, glam::Mat4, String, u32)> = Vec::new();
    for entry in &doc.model {
        let paths = expand(&dir.join(&entry.path)).map_err(|message| SceneError::SceneFile {
            file: file.clone(),
            message,
        })?;
        let mtl: Vec<PathBuf> = match &entry.mtl {
            MtlList::None => Vec::new(),
            MtlList::One(m) => vec![dir.join(m)],
            MtlList::Many(v) => v.iter().map(|m| dir.join(m)).collect(),
        };
        let prefix = entry.name.clone().unwrap_or_default();
        let m = entry.transform.matrix();
        if !m.is_finite() {
            return Err(SceneError::InvalidValue {
                file,
                object: entry.path.clone(),
                problem: "model transform is not finite".into(),
            });
        }
        let subdivide = entry.subdivide.unwrap_or(1);
        if !(1..=64).contains(&subdivide) {
            return Err(SceneError::InvalidValue {
                file,
                object: entry.path.clone(),
                problem: format!("subdivide = {subdivide}: must be an integer from 1 to 64"),
            });
        }
        for p in paths {
            jobs.push((p, mtl.clone(), m, prefix.clone(), subdivide));
        }
    }
    let parts: Vec<Result<Scene, SceneError>> = jobs
        .par_iter()
        .map(|(p, mtl, m, prefix, subdivide)| {
            let mut part = Scene::default();
            crate::load_model_into(p, mtl, *m, prefix, &mut part)?;
            if *subdivide > 1 {
                for mesh in &mut part.meshes {
                    *mesh = mesh.subdivided(*subdivide);
                }
            }
            if crate::is_obj(p) {
                // glTF applies `m` at its root; OBJ instances start at identity.
                for inst in &mut part.instances {
                    inst.world_from_object = *m * inst.world_from_object;
                }
            }
            Ok(part)
        })
        .collect();
    for part in parts {
        append(&mut scene, part?);
    }
    if let Some(sky) = doc.sky {
        scene.sky = Some(sky);
    }
    scene.lights.extend(doc.light);
    scene.cameras.extend(doc.camera);
    if let Some(c) = &doc.tonemap.camera {
        if !scene.cameras.iter().any(|k| &k.name == c) {
            let names: Vec<&str> = scene.cameras.iter().map(|k| k.name.as_str()).collect();
            return Err(SceneError::SceneFile {
                file: file.clone(),
                message: format!("[tonemap] camera = {c:?}: no camera has that name (cameras: {names:?})"),
            });
        }
    }
    scene.tonemap = doc.tonemap;
    for o in &doc.object {
        let mut matched = 0;
        for inst in scene.instances.iter_mut().filter(|i| wildcard(&o.name, &i.name)) {
            matched += 1;
            if let Some(s) = o.reflectance_scale {
                if !(s.is_finite() && (0.0..=1000.0).contains(&s)) {
                    return Err(SceneError::InvalidValue {
                        file,
                        object: o.name.clone(),
                        problem: format!("reflectance_scale = {s}: must be a number from 0 to 1000 (the reflectance it gives is capped below 1)"),
                    });
                }
                inst.overrides.reflectance_scale = s;
            }
            if let Some(e) = o.exclude {
                inst.overrides.exclude = e;
            }
            if let Some(d) = o.lightmap_density {
                if let Err(e) = crate::settings::check_value("lightmap_density", f64::from(d)) {
                    return Err(SceneError::InvalidValue {
                        file,
                        object: o.name.clone(),
                        problem: format!("{e} texels per unit of length"),
                    });
                }
                inst.overrides.lightmap_density = Some(d);
            }
            if let Some(r) = o.representation {
                inst.overrides.representation = Some(r);
            }
        }
        if matched == 0 {
            scene.warnings.push(Warning::new(
                WarningKind::UnmatchedOverride,
                &file,
                &o.name,
                "this [[object]] override matches no object",
            ));
        }
    }
    Ok(scene)
}

/// Appends `src` to `dst`, renumbering its meshes, materials and textures.
fn append(dst: &mut Scene, src: Scene) {
    let (mesh_base, mat_base, tex_base) = (
        dst.meshes.len() as u32,
        dst.materials.len() as u32,
        dst.textures.len() as u32,
    );
    dst.textures.extend(src.textures);
    dst.materials.extend(src.materials.into_iter().map(|mut m| {
        m.base_color_texture = m.base_color_texture.map(|t| t + tex_base);
        m
    }));
    dst.meshes.extend(src.meshes.into_iter().map(|mut m| {
        for id in &mut m.material_ids {
            *id += mat_base;
        }
        m
    }));
    dst.instances.extend(src.instances.into_iter().map(|mut i| {
        i.mesh += mesh_base;
        i
    }));
    dst.lights.extend(src.lights);
    dst.cameras.extend(src.cameras);
    dst.warnings.extend(src.warnings);
}

/// Expands a `*` in the last path component (sorted for determinism).
fn expand(path: &Path) -> Result<Vec<PathBuf>, String> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if !name.contains('*') {
        return Ok(vec![path.to_path_buf()]);
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok())
        .filter(|e| wildcard(&name, &e.file_name().to_string_lossy()))
        .map(|e| e.path())
        .collect();
    out.sort();
    if out.is_empty() {
        return Err(format!("model pattern {} matches no file", path.display()));
    }
    Ok(out)
}

/// Matches `*` against any run of characters.
pub(crate) fn wildcard(pattern: &str, text: &str) -> bool {
    let parts: Vec<&str> = pattern.split('*').collect();
    if parts.len() == 1 {
        return pattern == text;
    }
    let mut rest = text;
    if !rest.starts_with(parts[0]) {
        return false;
    }
    rest = &rest[parts[0].len()..];
    for (i, part) in parts.iter().enumerate().skip(1) {
        if i == parts.len() - 1 {
            return rest.ends_with(part);
        }
        match rest.find(part) {
            Some(k) => rest = &rest[k + part.len()..],
            None => return false,
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wildcards_match_prefixes_suffixes_and_middles() {
        assert!(wildcard("sponza_*.obj.gz", "sponza_arch.obj.gz"));
        assert!(!wildcard("sponza_*.obj.gz", "sponza.mtl"));
        assert!(wildcard("*", "anything"));
        assert!(wildcard("a*b*c", "a123b45c"));
        assert!(!wildcard("a*b*c", "a123c45b"));
        assert!(wildcard("floor", "floor"));
        assert!(!wildcard("floor", "floor2"));
    }

    #[test]
    fn unknown_keys_are_errors_naming_the_key() {
        let err = toml::from_str::<Doc>("[[model]]\npath = \"x.obj\"\ncolour = 3\n")
            .err()
            .unwrap();
        assert!(err.to_string().contains("colour"), "{err}");
        let err = toml::from_str::<Doc>("[[model]]\npath = \"x.obj\"\n[settings]\nbogus = 1\n")
            .err()
            .unwrap();
        assert!(err.to_string().contains("bogus"), "{err}");
        let err = toml::from_str::<Doc>("[[model]]\npath = \"x.obj\"\n[[light]]\nkind = \"point\"\nposition = [0,0,0]\nintensity = [1,1,1]\nradius = 2\n")
            .err()
            .unwrap();
        assert!(err.to_string().contains("radius"), "{err}");
    }

    #[test]
    fn tonemap_values_are_checked_and_the_camera_must_exist() {
        let dir = std::env::temp_dir().join(format!("tonemap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.toml");
        for (body, says) in [
            ("exposure = 100.0", "exposure = 100"),
            ("exposure = nan", "exposure = NaN"),
            ("key = 0.0", "key = 0"),
            ("key = 2.0", "key = 2"),
            ("white = -1.0", "white = -1"),
            ("exposure = 1.0\nkey = 0.2", "both set"),
            ("shutter = 1.0", "shutter"),
        ] {
            std::fs::write(&path, format!("[[model]]\npath = \"x.obj\"\n[tonemap]\n{body}\n")).unwrap();
            let err = load_scene_file(&path).unwrap_err().to_string();
            assert!(err.contains(says) && err.contains("s.toml"), "{body}: {err}");
        }
        std::fs::write(dir.join("t.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        let camera = "[[camera]]\nname = \"front\"\nposition = [0, 0, 5]\ntarget = [0, 0, 0]\n";
        std::fs::write(
            &path,
            format!("[[model]]\npath = \"t.obj\"\n{camera}[tonemap]\ncamera = \"back\"\n"),
        )
        .unwrap();
        let err = load_scene_file(&path).unwrap_err().to_string();
        assert!(err.contains("\"back\"") && err.contains("front"), "{err}");
        std::fs::write(
            &path,
            format!("[[model]]\npath = \"t.obj\"\n{camera}[tonemap]\ncamera = \"front\"\nkey = 0.25\n"),
        )
        .unwrap();
        let s = load_scene_file(&path).unwrap();
        assert_eq!(
            (s.tonemap.camera.as_deref(), s.tonemap.key),
            (Some("front"), Some(0.25))
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_patch_snap_outside_its_range_is_an_error_naming_the_key() {
        let dir = std::env::temp_dir().join(format!("snap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for bad in ["-3.0", "0.9", "nan"] {
            let path = dir.join("s.toml");
            std::fs::write(
                &path,
                format!("[[model]]\npath = \"x.obj\"\n[settings]\nsolver_patch_snap = {bad}\n"),
            )
            .unwrap();
            let err = load_scene_file(&path).unwrap_err().to_string();
            assert!(err.contains("solver_patch_snap") && err.contains("s.toml"), "{err}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn light_map_settings_out_of_range_are_errors_naming_the_key() {
        let dir = std::env::temp_dir().join(format!("lm-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.toml");
        for (key, bad) in [
            ("lightmap_density", "0.0"),
            ("lightmap_density", "-4.0"),
            ("lightmap_density", "nan"),
            ("lightmap_budget_texels", "10"),
            ("lightmap_gutter", "65"),
            ("lightmap_max_page", "32"),
            ("lightmap_max_page", "100000"),
            ("lightmap_crease_deg", "-1.0"),
            ("lightmap_crease_deg", "nan"),
            ("representation", "\"texture\""),
        ] {
            std::fs::write(
                &path,
                format!("[[model]]\npath = \"x.obj\"\n[settings]\n{key} = {bad}\n"),
            )
            .unwrap();
            let err = load_scene_file(&path).unwrap_err().to_string();
            assert!(err.contains(key) && err.contains("s.toml"), "{key} = {bad}: {err}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_bad_object_light_map_override_names_the_object() {
        let dir = std::env::temp_dir().join(format!("lmo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("x.obj"), "o box\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        let path = dir.join("s.toml");
        for bad in [
            "lightmap_density = 0",
            "lightmap_density = -1",
            "representation = \"pixels\"",
        ] {
            std::fs::write(
                &path,
                format!("[[model]]\npath = \"x.obj\"\n[[object]]\nname = \"box\"\n{bad}\n"),
            )
            .unwrap();
            let err = load_scene_file(&path).unwrap_err().to_string();
            assert!(err.contains("s.toml"), "{bad}: {err}");
            assert!(err.contains("box") || err.contains("representation"), "{bad}: {err}");
        }
        std::fs::write(
            &path,
            "[[model]]\npath = \"x.obj\"\n[[object]]\nname = \"box\"\nrepresentation = \"lightmap\"\n",
        )
        .unwrap();
        let scene = load_scene_file(&path).unwrap();
        assert_eq!(
            scene.instances[0].overrides.representation,
            Some(crate::settings::Representation::Lightmap)
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
