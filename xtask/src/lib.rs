//! The pipeline behind `cargo xtask`, as a library so that the tests in
//! `tests/` can run bakes in process. The binary (`main.rs`) is the CLI.

/// `println!` that ends the program quietly when stdout is a closed pipe.
#[macro_export]
macro_rules! outln {
    ($($t:tt)*) => {
        $crate::emit(&format!("{}\n", format_args!($($t)*)))
    };
}

pub mod bench;
pub mod cache;
pub mod compare;
pub mod exposure;
pub mod goldens;
pub mod lightmaps;
pub mod patches;
pub mod pipeline;
pub mod presets;
pub mod preview;
pub mod reference;
pub mod render;
pub mod solve;
pub mod stagekeys;
pub mod trade;
pub mod truth;

use std::path::PathBuf;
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

/// The workspace root, so `cargo xtask` works from any folder.
pub fn workspace_root() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    std::fs::canonicalize(&p).unwrap_or(p)
}

/// Writes to stdout; a closed pipe (`| head`) ends the program quietly.
pub fn emit(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: writing to stdout: {e}");
        std::process::exit(2);
    }
}
