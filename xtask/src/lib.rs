//! `cargo xtask`: the command line over the `bake` library, with the
//! benchmarks, studies (trade, truth, presets, patches), goldens and the
//! viewer's launcher. No stage algorithm lives here (tests/tests/architecture.rs).

/// `println!` that ends the program quietly when stdout is a closed pipe.
#[macro_export]
macro_rules! outln {
    ($($t:tt)*) => {
        $crate::emit(&format!("{}\n", format_args!($($t)*)))
    };
}

pub mod bars;
pub mod bench;
pub mod bench_atlas;
pub mod compare;
pub mod goldens;
pub mod patches;
pub mod presets;
pub mod reference;
pub mod trade;
pub mod truth;

use std::path::PathBuf;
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
