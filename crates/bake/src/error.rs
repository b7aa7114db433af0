//! The pipeline's error: which stage or library refused, with the context a
//! user needs (the file, the mesh, the setting) layered on as the error
//! travels up. [`BakeError::root`] gives the first cause, to match on;
//! `Display` with `{:#}` through anyhow, or walking
//! [`std::error::Error::source`], gives the whole chain.

use std::fmt::Display;

/// The error enum: its own variants (a usage message, a failed check, a
/// context layer) and one per library error, each with its `From`; the
/// library errors are listed once, below.
macro_rules! bake_error {
    ($($(#[$doc:meta])* $variant:ident($ty:ty),)*) => {
        /// Why a bake, or one of its stages, failed. `{}` shows the
        /// outermost message; `{:#}` the whole chain, `a: b: c`, as anyhow
        /// does.
        #[derive(Debug)]
        pub enum BakeError {
            /// A scene source, count or option could not be understood
            /// (`cad:abc`, `room:0`, a camera that does not exist).
            Usage(String),
            $($(#[$doc])* $variant($ty),)*
            /// A bake's own invariant failed (the well-formedness check of
            /// the output, a hierarchy that does not match its scene).
            Check(String),
            /// An error with what was being done when it happened.
            Context {
                /// What was being done.
                context: String,
                /// What went wrong.
                source: Box<BakeError>,
            },
        }

        $(impl From<$ty> for BakeError {
            fn from(e: $ty) -> Self {
                BakeError::$variant(e)
            }
        })*

        impl BakeError {
            /// The wrapped library error, if this is one.
            fn inner(&self) -> Option<&(dyn std::error::Error + 'static)> {
                match self {
                    $(BakeError::$variant(e) => Some(e),)*
                    _ => None,
                }
            }
        }
    };
}

bake_error!(
    /// The scene could not be loaded or its settings are out of range.
    Scene(scene::SceneError),
    /// A setting given outside the scene file is out of range.
    Setting(scene::SettingError),
    /// Face clustering refused a mesh.
    Cluster(facecluster::ClusterError),
    /// The solver refused its inputs.
    Solver(hrsolver::hierarchical::SolverError),
    /// The light-map atlas could not be made or failed its checks.
    Atlas(atlas::AtlasError),
    /// Writing or reading `baked.glb` failed.
    Output(lightbake::BakeOutputError),
    /// The headless renderer could not start or draw.
    Render(render_gl11::RenderError),
    /// A file could not be read or written.
    Io(std::io::Error),
    /// An image could not be encoded or decoded.
    Image(image::ImageError),
    /// `report.json` or another JSON file could not be written or read.
    Json(serde_json::Error),
);

impl std::fmt::Display for BakeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BakeError::Usage(m) | BakeError::Check(m) => write!(f, "{m}")?,
            BakeError::Context { context, .. } => write!(f, "{context}")?,
            other => {
                if let Some(e) = other.inner() {
                    write!(f, "{e}")?;
                }
            }
        }
        if f.alternate() {
            let mut next = std::error::Error::source(self);
            while let Some(e) = next {
                write!(f, ": {e}")?;
                next = e.source();
            }
        }
        Ok(())
    }
}

impl std::error::Error for BakeError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            BakeError::Context { source, .. } => Some(source.as_ref()),
            // A library error shows its own message; its causes follow.
            _ => self.inner().and_then(|e| e.source()),
        }
    }
}

impl From<std::num::ParseIntError> for BakeError {
    fn from(e: std::num::ParseIntError) -> Self {
        BakeError::Usage(e.to_string())
    }
}

impl From<std::num::ParseFloatError> for BakeError {
    fn from(e: std::num::ParseFloatError) -> Self {
        BakeError::Usage(e.to_string())
    }
}

impl BakeError {
    /// The first cause, below every [`BakeError::Context`] layer.
    pub fn root(&self) -> &BakeError {
        match self {
            BakeError::Context { source, .. } => source.root(),
            e => e,
        }
    }
}

/// The pipeline's result.
pub type Result<T, E = BakeError> = std::result::Result<T, E>;

/// Context for results and options, as anyhow's `Context` gives it, but
/// keeping the error typed.
pub trait Context<T> {
    /// Wraps the error with what was being done.
    fn context(self, context: impl Display) -> Result<T>;
    /// [`Context::context`], the message made only on failure.
    fn with_context<C: Display>(self, f: impl FnOnce() -> C) -> Result<T>;
}

impl<T, E: Into<BakeError>> Context<T> for std::result::Result<T, E> {
    fn context(self, context: impl Display) -> Result<T> {
        self.map_err(|e| BakeError::Context {
            context: context.to_string(),
            source: Box::new(e.into()),
        })
    }
    fn with_context<C: Display>(self, f: impl FnOnce() -> C) -> Result<T> {
        self.map_err(|e| BakeError::Context {
            context: f().to_string(),
            source: Box::new(e.into()),
        })
    }
}

impl<T> Context<T> for Option<T> {
    fn context(self, context: impl Display) -> Result<T> {
        self.ok_or_else(|| BakeError::Usage(context.to_string()))
    }
    fn with_context<C: Display>(self, f: impl FnOnce() -> C) -> Result<T> {
        self.ok_or_else(|| BakeError::Usage(f().to_string()))
    }
}

/// Returns a [`BakeError::Usage`] unless `cond` holds.
macro_rules! ensure {
    ($cond:expr, $($msg:tt)+) => {
        if !$cond {
            return Err($crate::error::BakeError::Usage(format!($($msg)+)));
        }
    };
}
pub(crate) use ensure;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn context_layers_keep_the_first_cause_typed() {
        let e: Result<()> = Err(std::io::Error::new(std::io::ErrorKind::NotFound, "gone")).context("reading a.obj");
        let e = e.context("stage 1 (load) failed").unwrap_err();
        assert_eq!(e.to_string(), "stage 1 (load) failed");
        assert!(matches!(e.root(), BakeError::Io(_)));
        let chain: Vec<String> = std::iter::successors(Some(&e as &dyn std::error::Error), |e| e.source())
            .map(|e| e.to_string())
            .collect();
        assert_eq!(chain, ["stage 1 (load) failed", "reading a.obj", "gone"]);
        assert_eq!(format!("{e:#}"), "stage 1 (load) failed: reading a.obj: gone");
        let none: Result<u32> = None.context("no camera 'top'");
        assert!(matches!(none, Err(BakeError::Usage(m)) if m == "no camera 'top'"));
    }
}
