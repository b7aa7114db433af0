//! The light-baking pipeline as a library: a scene file in, `baked.glb`
//! (vertex colours, light maps, lights, cameras) out, through five stages
//! whose results are cached so that a bake restarts at the first stage
//! whose inputs changed.
//!
//! Main types:
//! - [`pipeline::SceneSource`]: what to bake (a file or a generated scene).
//! - [`pipeline::BakeOptions`]: the last stage, the cache folder, a preset,
//!   and a [`progress::Progress`] sink (the library draws nothing itself).
//! - [`pipeline::bake_with`]: runs the stages and returns the
//!   [`pipeline::Baked`] products and a [`pipeline::Report`].
//! - [`stages::CachedStage`]: one cached stage (its inputs, its compute,
//!   what it stores); [`stages::Books`] runs it against the cache and
//!   writes its line of the report.
//! - [`solve::Solution`]: the solved radiosity per placed surface, as the
//!   output stage reads it; [`output::build_scene`] turns it into a
//!   [`lightbake::BakedScene`].
//! - [`error::BakeError`]: every failure, typed by the stage library that
//!   refused (`SceneError`, `SolverError`, `AtlasError`, …) under the
//!   context that names the file, mesh or setting; `{:#}` prints the chain.
//!
//! The scene-to-stage adapters live here ([`solve::surface_material`],
//! [`solve::light_inputs`], [`solve::RayVisibility`]); the algorithms live
//! in the stage crates (`facecluster`, `volbvh`, `patchmesh`, `hrsolver`,
//! `atlas`, `lightbake`, `render-gl11`). `cargo xtask` is the command line
//! over this crate; `examples/bake_scene.rs` is the same in about 30 lines.
//!
//! ```
//! use bake::pipeline::{bake_with, BakeOptions, SceneSource};
//! let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/cornell-box/scene.toml");
//! let out = std::env::temp_dir().join(format!("bake-doc-{}", std::process::id()));
//! let opts = BakeOptions { cache: Some(out.join("cache")), ..Default::default() };
//! let (_baked, report) = bake_with(&SceneSource::parse(scene).unwrap(), &opts, &out, None).unwrap();
//! assert!(out.join("baked.glb").is_file());
//! println!("solved in {:.2} s", report.solve.unwrap().seconds);
//! # std::fs::remove_dir_all(&out).ok();
//! ```

pub mod cache;
pub mod error;
pub mod exposure;
pub mod lightmaps;
pub mod output;
pub mod pipeline;
pub mod preview;
pub mod progress;
pub mod render;
pub mod shadow;
pub mod solve;
pub mod stagekeys;
pub mod stages;

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

/// Asks a running solve to stop after its current iteration; the bake then
/// writes the best solution so far (Ctrl-C does this in `cargo xtask bake`).
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

/// Whether a stop was asked for.
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Forgets a stop request (before the next bake in the same process).
pub fn clear_stop() {
    STOP.store(false, Ordering::SeqCst);
}

/// The workspace root (for tests that read `fixtures/`).
#[cfg(test)]
pub(crate) fn workspace_root() -> std::path::PathBuf {
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    std::fs::canonicalize(&p).unwrap_or(p)
}
