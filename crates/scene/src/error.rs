//! Typed loader errors. Each names the file, the object and what is wrong.

use std::path::PathBuf;

/// Why a scene could not be loaded.
///
/// Every variant carries the file and, where there is one, the object, so a
/// message can be acted on without a debugger.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// The file could not be read. Check the path and permissions.
    #[error("{path}: cannot read: {cause}")]
    Io {
        /// File that failed.
        path: PathBuf,
        /// Underlying error (already part of the message).
        cause: std::io::Error,
    },
    /// The extension is not one of `.gltf`, `.glb`, `.obj`, `.obj.gz`, `.toml`.
    #[error("{path}: unsupported file type (expected .gltf, .glb, .obj, .obj.gz or .toml)")]
    UnsupportedFormat {
        /// The file.
        path: PathBuf,
    },
    /// The file is not valid for its format (bad JSON, broken GLB chunk,
    /// missing buffer, unparsable OBJ line, ...).
    #[error("{file}: malformed {format} file: {message}")]
    Malformed {
        /// The file.
        file: String,
        /// `glTF`, `OBJ`, `MTL` or `scene`.
        format: &'static str,
        /// What the parser reported.
        message: String,
    },
    /// A scene file (TOML) has a syntax error, an unknown key or a bad value.
    /// The message names the key.
    #[error("{file}: {message}")]
    SceneFile {
        /// The scene file.
        file: String,
        /// The TOML error, naming the key and line.
        message: String,
    },
    /// A bake setting is outside its range, or the light maps it asks for
    /// would take more than `lightmap_max_texels`. The message names the
    /// key, the value and the range (see the `[settings]` table).
    #[error("{file}: [settings] {error}")]
    Setting {
        /// The scene file (or the model, for a scene without one).
        file: String,
        /// The key, the value and what is wrong.
        error: crate::settings::SettingError,
    },
    /// A vertex position is NaN or infinite. Fix the exporter or the file.
    #[error("{file}: object '{object}': vertex {vertex} has a non-finite position {value}")]
    NonFiniteCoordinate {
        /// The file.
        file: String,
        /// The object.
        object: String,
        /// Vertex index within the object.
        vertex: usize,
        /// The offending value, as text.
        value: String,
    },
    /// A triangle refers to a vertex that does not exist.
    #[error("{file}: object '{object}': triangle {triangle} uses vertex index {index}, but there are only {vertex_count} vertices")]
    IndexOutOfRange {
        /// The file.
        file: String,
        /// The object.
        object: String,
        /// Triangle index within the object.
        triangle: usize,
        /// The bad index.
        index: u64,
        /// How many vertices the object has.
        vertex_count: usize,
    },
    /// A material or light has negative (or non-finite) emission or intensity.
    #[error("{file}: '{object}': emission must be finite and non-negative, got {value}")]
    NegativeEmission {
        /// The file.
        file: String,
        /// The material or light.
        object: String,
        /// The value, as text.
        value: String,
    },
    /// The node hierarchy is not a forest: a cycle, or a node with two parents.
    #[error("{file}: node '{object}': {problem}")]
    NodeHierarchy {
        /// The file.
        file: String,
        /// The node.
        object: String,
        /// What is wrong.
        problem: String,
    },
    /// A value is out of its documented range (a transform that is not
    /// finite, a cone angle outside 0..π/2, ...).
    #[error("{file}: '{object}': {problem}")]
    InvalidValue {
        /// The file.
        file: String,
        /// The object.
        object: String,
        /// What is wrong.
        problem: String,
    },
    /// Nothing was left to bake: no triangles after clean-up.
    #[error("{file}: the scene has no triangles to bake")]
    NoGeometry {
        /// The file.
        file: String,
    },
    /// A third-party parser panicked on this input. This is a bug guard:
    /// please report the file.
    #[error("{file}: the {format} parser failed on this input: {message}")]
    ParserPanic {
        /// The file.
        file: String,
        /// Which parser.
        format: &'static str,
        /// The panic message.
        message: String,
    },
}
