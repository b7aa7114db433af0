//! Stage 1 of the light baker: scene input.
//!
//! Loads glTF 2.0 (`.gltf`, `.glb`), OBJ/MTL (`.obj`, `.obj.gz`) and TOML
//! scene files into one [`Scene`] model, then validates and cleans it so
//! that later stages can trust it: finite coordinates, in-range indices,
//! no zero-area or duplicate triangles, reflectance below 1, non-negative
//! emission, and at least one light.
//!
//! Main types:
//! - [`Scene`]: meshes (object space), instances (world placements),
//!   materials, textures, lights, sky, cameras, settings and warnings.
//! - [`SceneError`]: why a file could not be loaded, naming file and object.
//! - [`Warning`]: what was fixed up on the way.
//! - [`generate::cad_scene`]: deterministic CAD-like test scenes of any size.
//!
//! Units are documented in `docs/units.md`: emission is radiance,
//! radiosity is exitance (π × radiance), point and spot intensities are
//! radiant intensity per RGB channel and directional intensity is irradiance.
//!
//! ```
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/cornell-box/scene.toml");
//! let scene = scene::load(std::path::Path::new(path)).unwrap();
//! assert!(scene.instanced_triangle_count() > 30);
//! assert!(scene.has_light());
//! ```
#![deny(missing_docs)]

mod error;
pub mod generate;
mod gltf_load;
mod model;
mod obj;
pub mod scene_file;
mod settings;
mod texture;
pub mod validate;
mod warning;

use std::io::Read;
use std::path::Path;

pub use error::SceneError;
pub use gltf_load::blinn_phong_from_pbr;
pub use model::{
    Camera, Instance, Light, Material, Mesh, ObjectOverrides, Scene, Sky, Texture, ToneSettings, DEFAULT_ALBEDO,
    MAX_REFLECTANCE,
};
pub use settings::{
    check_light_map_texels, check_value, BakeSettings, Limit, PatchRefinement, Preset, Representation, SettingError,
    SolverSchedule, LIMITS,
};
pub use texture::srgb_to_linear;
pub use warning::{Warning, WarningKind};

/// Largest decompressed `.gz` model accepted (1 GiB).
const MAX_GZ_BYTES: u64 = 1 << 30;

/// Loads and validates a scene from a model file or a TOML scene file.
///
/// The format is chosen by extension: `.gltf`, `.glb`, `.obj`, `.obj.gz`
/// or `.toml`.
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    let file = path.display().to_string();
    let mut scene = if has_ext(path, "toml") {
        scene_file::load_scene_file(path)?
    } else {
        let mut scene = Scene::default();
        load_model_into(path, &[], glam::Mat4::IDENTITY, "", &mut scene)?;
        scene
    };
    validate::validate_scene(&mut scene, &file)?;
    Ok(scene)
}

/// Validates and cleans a scene built in memory (for example by
/// [`generate::cad_scene`]), exactly as [`load`] does for files.
pub fn validate(mut scene: Scene, name: &str) -> Result<Scene, SceneError> {
    validate::validate_scene(&mut scene, name)?;
    Ok(scene)
}

fn has_ext(path: &Path, ext: &str) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case(ext))
}

pub(crate) fn is_obj(path: &Path) -> bool {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    name.ends_with(".obj") || name.ends_with(".obj.gz")
}

pub(crate) fn load_model_into(
    path: &Path,
    mtl: &[std::path::PathBuf],
    world_from_file: glam::Mat4,
    prefix: &str,
    scene: &mut Scene,
) -> Result<(), SceneError> {
    if is_obj(path) {
        obj::load_obj(path, mtl, prefix, scene)
    } else if has_ext(path, "gltf") || has_ext(path, "glb") {
        gltf_load::load_gltf(path, world_from_file, prefix, scene)
    } else {
        Err(SceneError::UnsupportedFormat {
            path: path.to_path_buf(),
        })
    }
}

/// Reads a file, gunzipping it when its name ends in `.gz`.
pub(crate) fn read_maybe_gz(path: &Path) -> Result<Vec<u8>, SceneError> {
    let io = |cause| SceneError::Io {
        path: path.to_path_buf(),
        cause,
    };
    let raw = std::fs::read(path).map_err(io)?;
    if !has_ext(path, "gz") {
        return Ok(raw);
    }
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(&raw[..])
        .take(MAX_GZ_BYTES)
        .read_to_end(&mut out)
        .map_err(|e| SceneError::Malformed {
            file: path.display().to_string(),
            format: "gzip",
            message: e.to_string(),
        })?;
    Ok(out)
}

/// Runs a third-party parser, turning a panic into [`SceneError::ParserPanic`].
/// Our own code must never rely on this: it guards against parser bugs only.
pub(crate) fn guard_panic<T>(file: &str, format: &'static str, f: impl FnOnce() -> T) -> Result<T, SceneError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|payload| {
        let message = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        SceneError::ParserPanic {
            file: file.to_string(),
            format,
            message,
        }
    })
}
