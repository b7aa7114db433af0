//! The viewer's binary: `cargo xtask view [SCENE]` runs it (through
//! `cargo run -p viewer`), so that the bake's own build needs no window
//! system. Errors print their context chain and exit with status 2.

use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;

/// Open a window that shows the scene while it bakes, then the result.
#[derive(Parser)]
#[command(name = "cargo xtask view", version, about)]
struct Args {
    /// Scene file or `cad:…`; default: the bundled Cornell box.
    scene: Option<String>,
    /// Where the bake writes.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Window width (1 to 16384).
    #[arg(long, default_value_t = 1280, value_parser = clap::value_parser!(u32).range(1..=16384))]
    width: u32,
    /// Window height (1 to 16384).
    #[arg(long, default_value_t = 720, value_parser = clap::value_parser!(u32).range(1..=16384))]
    height: u32,
    /// Save the window's image here once the bake is done, then close.
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// Start with the exposure fitted to the current view instead of the
    /// bake's own (the one every glTF viewer shows).
    #[arg(long)]
    auto_exposure: bool,
}

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}

fn run() -> Result<()> {
    let args = Args::parse();
    let scene = match args.scene {
        Some(s) => bake::pipeline::SceneSource::parse(&s)?,
        None => bake::pipeline::SceneSource::File(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/cornell-box/scene.toml"),
        ),
    };
    let report = viewer::run(viewer::ViewOptions {
        scene,
        out: args.out,
        width: args.width,
        height: args.height,
        screenshot: args.screenshot.clone(),
        auto_exposure: args.auto_exposure,
    })?;
    if let Some(t) = report.first_picture {
        println!("first picture of the solution after {t:.2} s");
    }
    if let Some(s) = args.screenshot {
        let how = match report.screenshot_from_window {
            Some(true) => "the window's image",
            _ => "an off-screen render of the window's view",
        };
        println!("wrote {} ({how})", s.display());
    }
    Ok(())
}
