//! Non-fatal problems found while loading, each naming the file and object.

use std::fmt;

/// What kind of fix-up or omission a [`Warning`] reports.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum WarningKind {
    /// Triangles with (numerically) zero area were dropped.
    DroppedDegenerate {
        /// How many were dropped.
        count: usize,
    },
    /// Triangles repeating an earlier triangle's vertices were dropped.
    DroppedDuplicate {
        /// How many were dropped.
        count: usize,
    },
    /// A reflectance at or above 1 (or below 0) was clamped into range.
    ClampedReflectance,
    /// A material library could not be read; a grey default is used.
    MissingMaterialLibrary,
    /// A texture could not be read; the documented fallback is used.
    MissingTexture,
    /// The scene has no light at all; a uniform sky was added.
    DefaultSky,
    /// A vertex attribute other than position was unusable and was dropped.
    DroppedAttribute,
    /// Something the pipeline does not use was skipped (points, lines, ...).
    Ignored,
    /// A scene-file object override matched no object.
    UnmatchedOverride,
}

/// A problem the loader worked around.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Warning {
    /// What happened.
    pub kind: WarningKind,
    /// The file it happened in.
    pub file: String,
    /// The object, material or light concerned (may be empty).
    pub object: String,
    /// Human-readable explanation including the fallback taken.
    pub message: String,
}

impl Warning {
    /// Creates a warning.
    pub fn new(
        kind: WarningKind,
        file: impl Into<String>,
        object: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self {
            kind,
            file: file.into(),
            object: object.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.object.is_empty() {
            write!(f, "{}: {}", self.file, self.message)
        } else {
            write!(f, "{}: {}: {}", self.file, self.object, self.message)
        }
    }
}
