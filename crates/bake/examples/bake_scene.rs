//! Bakes a scene with the library alone, printing each stage as it ends:
//!
//! ```text
//! cargo run --release -p bake --example bake_scene -- fixtures/cornell-box/scene.toml out-example
//! ```

use anyhow::{Context, Result};
use bake::pipeline::{bake_with, BakeOptions, SceneSource, Update};
use bake::progress::{Progress, Reporter};

/// Prints each task as it begins.
struct Log;

impl Progress for Log {
    fn begin(&self, task: &str, total: Option<u64>, unit: &str) {
        match total {
            Some(n) if n > 0 => eprintln!("{task}: {n} {unit}"),
            _ => eprintln!("{task}"),
        }
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [scene, out] = args.as_slice() else {
        anyhow::bail!("usage: bake_scene SCENE OUTDIR");
    };
    let src = SceneSource::parse(scene)?;
    let out = std::path::Path::new(out);
    let opts = BakeOptions {
        cache: Some(out.join("cache")),
        progress: Reporter::new(Log),
        ..Default::default()
    };
    let tell = |u: Update| {
        if let Update::Stage(s) = u {
            eprintln!("  done: {s:?}");
        }
    };
    let (baked, report) = bake_with(&src, &opts, out, Some(&tell)).with_context(|| format!("baking {scene}"))?;
    let solve = report.solve.context("the bake stopped before the solve")?;
    println!(
        "{} triangles, {} links, solved in {:.2} s; wrote {}",
        baked.scene.instanced_triangle_count(),
        solve.links,
        solve.seconds,
        out.join("baked.glb").display()
    );
    Ok(())
}
