//! `cargo xtask`: the light baker's pipeline driver.
//!
//! | command | what it does |
//! |---|---|
//! | `cargo xtask bake [SCENE] [--out DIR] [--until STAGE]` | runs the pipeline; with no SCENE, the bundled Cornell box |
//! | `cargo xtask gen cad:20k --out cad.obj` | writes a generated CAD-like scene as OBJ + MTL |
//! | `cargo xtask bench preprocess` | load + both hierarchies on Sponza and generated CAD scenes: time and peak memory |
//! | `cargo xtask render SCENE_OR_BAKE --out DIR` | renders a bake (or bakes a scene first) to PNG, and linear EXR with `--exr` |
//! | `cargo xtask view [SCENE]` | a window showing the bake live as it solves (the `viewer` crate; keys in its docs) |
//! | `cargo xtask trade SCENE --out DIR` | the speed/accuracy sweep (ε, samples, final gather) against a fine reference: table, JSON, SVG plots |
//! | `cargo xtask bless` | re-renders the golden images in `tests/goldens/` (after checking a change is intended) |
//! | `cargo xtask compare A.glb B.glb` | area-weighted difference of A's radiosity from reference B's (same scene) |
//! | `cargo xtask bench rays` | ray casting throughput on Sponza, one core and all cores |
//! | `cargo xtask bench render` | frames per second of baked Sponza against plain local lighting; output against input triangles |
//! | `cargo xtask bench solve` | the solve on the Cornell box, Sponza (volume clusters and all pairs) and the CAD tessellation ladder |
//!
//! SCENE is a `.gltf`, `.glb`, `.obj`, `.obj.gz` or `.toml` scene file, or
//! `cad:TRIANGLES[:SEED]` (e.g. `cad:250k`) for a generated CAD-like scene.
//! Errors print their whole context chain and exit with status 2.

use bake::pipeline;
use xtask::{bench, emit, outln, workspace_root};

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use pipeline::{SceneSource, Stage};

/// Radiosity light baker pipeline.
#[derive(Parser)]
#[command(name = "cargo xtask", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// `--preset`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum PresetArg {
    /// ε 1e-2, 4 samples per link, 256k light-map texels: seconds on big scenes.
    Draft,
    /// ε 1e-3, 16 samples per link, 1M texels.
    Preview,
    /// ε 3e-5, 16 samples, 4M texels.
    Production,
}

/// `--representation`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum RepresentationArg {
    /// Light maps where refinement added the most triangles.
    Auto,
    /// Vertex colours everywhere.
    Vertex,
    /// Light maps everywhere.
    Lightmap,
}

#[derive(Subcommand)]
enum Command {
    /// Bake a scene: write DIR/baked.glb and DIR/report.json.
    Bake {
        /// Scene file or `cad:TRIANGLES[:SEED]`; default: fixtures/cornell-box/scene.toml.
        scene: Option<String>,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Last stage to run.
        #[arg(long, value_enum, default_value = "output")]
        until: Stage,
        /// No progress bars (the statistics are still printed).
        #[arg(long)]
        quiet: bool,
        /// Run every hierarchy validator after building (slower).
        #[arg(long)]
        check: bool,
        /// Override the scene's `ray_chunk_triangles` setting.
        #[arg(long)]
        ray_chunk: Option<usize>,
        /// Vertex colours or light maps for every object (default: the
        /// scene's `representation`, per-object overrides, then auto).
        #[arg(long, value_enum)]
        representation: Option<RepresentationArg>,
        /// Stage-cache folder (default: OUT/cache).
        #[arg(long)]
        cache: Option<PathBuf>,
        /// Compute every stage; read and write no cache.
        #[arg(long)]
        no_cache: bool,
        /// Accuracy preset over the scene's settings (see docs/trade.md).
        #[arg(long, value_enum)]
        preset: Option<PresetArg>,
        /// Most MiB the cache keeps; least recently used entries go first (1 to 16777216).
        #[arg(long, default_value_t = 4096, value_parser = clap::value_parser!(u64).range(1..=1 << 24))]
        cache_max_mib: u64,
    },
    /// Write a generated scene (`cad:…` or `room:…`) as OBJ + MTL, and a scene
    /// file with its lights (for other tools, or the facecluster example).
    Gen {
        /// `cad:TRIANGLES[:SEED]`.
        scene: String,
        /// Output `.obj` path; the `.mtl` goes beside it.
        #[arg(long)]
        out: PathBuf,
    },
    /// Render a bake headless: DIR/render-CAMERA.png (and .exr).
    Render {
        /// A `baked.glb`, or a scene (file or `cad:…`) to bake into DIR first.
        scene: String,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Width in pixels (1 to 16384).
        #[arg(long, default_value_t = 960, value_parser = clap::value_parser!(u32).range(1..=16384))]
        width: u32,
        /// Height in pixels (1 to 16384).
        #[arg(long, default_value_t = 720, value_parser = clap::value_parser!(u32).range(1..=16384))]
        height: u32,
        /// Only this camera (default: every camera of the bake, or a view fitted to it).
        #[arg(long)]
        camera: Option<String>,
        /// Specular term.
        #[arg(long, value_enum, default_value = "pixel")]
        specular: bake::render::Specular,
        /// Exposure of the PNG.
        #[arg(long, value_enum, default_value = "baked")]
        exposure: bake::render::Exposure,
        /// Also write linear radiance (W·sr⁻¹·m⁻² per channel) as OpenEXR.
        #[arg(long)]
        exr: bool,
        /// The baked light, or plain local lighting from the scene's lights for comparison.
        #[arg(long, value_enum, default_value = "baked")]
        lighting: bake::render::LightingChoice,
        /// A sphere-map image (mirror ball) applied as decal; its alpha is the coverage.
        #[arg(long)]
        environment: Option<PathBuf>,
        /// Stage- and render-cache folder (default: OUT/cache).
        #[arg(long)]
        cache: Option<PathBuf>,
        /// Bake and render everything again; read and write no cache.
        #[arg(long)]
        no_cache: bool,
    },
    /// Open a window that shows the scene while it bakes, then the result
    /// (`cargo xtask view --help` lists the viewer's own options).
    #[command(disable_help_flag = true)]
    View {
        /// The viewer's arguments, passed on as they are: `[SCENE] [--out
        /// DIR] [--width N] [--height N] [--screenshot PNG] [--auto-exposure]`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true, num_args = 0..)]
        args: Vec<std::ffi::OsString>,
    },
    /// What a viewer shows of a bake against the independent reference
    /// (crates/reference) at points sampled uniformly over its surfaces:
    /// mean absolute error, bias, percentiles; OUT/truth.json.
    Truth {
        /// The bake's folder (with baked.glb and its lightmap-N.exr).
        bake: PathBuf,
        /// The scene the bake was made from (a file, or `cad:…` / `room:…`).
        #[arg(long)]
        scene: String,
        /// Points sampled over the baked surfaces (1 to 1000000).
        #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
        points: u64,
        /// Reference paths per point (1 to 1000000).
        #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
        paths: u64,
        /// Reflections a reference path may make (0: direct light only; default: unlimited).
        #[arg(long)]
        max_bounces: Option<u32>,
        /// Seed of the points and paths.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Also write every point with the reference there, as
        /// `{"points": [{name, p, n, baked, B, B_se}]}`: the input of
        /// `mitsuba_points.py --at-points`, which cross-checks the reference.
        #[arg(long)]
        points_json: Option<PathBuf>,
    },
    /// The accuracy presets as a user meets them: each scene baked whole at
    /// draft, preview, the default settings and production, each bake
    /// measured against the independent reference (as `truth` does);
    /// DIR/presets.md, DIR/presets.json, DIR/presets-error-vs-time.svg.
    Presets {
        /// Scene files, or `cad:…` / `room:…`; `SCENE@draft,default` bakes
        /// only those presets of that scene.
        #[arg(required_unless_present = "replot")]
        scenes: Vec<String>,
        /// Redraw DIR's table and plot from its presets.json instead.
        #[arg(long)]
        replot: bool,
        /// Only these presets (`draft`, `preview`, `default`, `production`; default: all).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Points sampled over each bake's surfaces (1 to 1000000).
        #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
        points: u64,
        /// Reference paths per point (1 to 1000000).
        #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
        paths: u64,
        /// Output folder.
        #[arg(long, default_value = "target/presets")]
        out: PathBuf,
    },
    /// The patch-refinement study (docs/patchmesh.md): a fan panel of
    /// slivers under a sharp shadow, BSP / no snapping / regular / none over
    /// an ε ladder against the exact radiosity; a table, DIR/patches.json,
    /// DIR/patches-error.svg and top views DIR/patches-*.png.
    Patches {
        /// Output folder.
        #[arg(long, default_value = "target/patches")]
        out: PathBuf,
        /// Fan triangles per side of the panel (their aspect ratio is about this).
        #[arg(long, default_value_t = 64)]
        fan: u32,
    },
    /// Sweep the accuracy settings against a fine reference solve: a table,
    /// DIR/trade.json and DIR/{error,memory}-vs-time.svg.
    Trade {
        /// Scene file or `cad:…`.
        scene: String,
        /// Output folder.
        #[arg(long, default_value = "out/trade")]
        out: PathBuf,
        /// ε of the reference solve.
        #[arg(long, default_value_t = 1e-5)]
        reference_epsilon: f64,
        /// Rays per link of the reference's final gather at the vertices (0: none).
        #[arg(long, default_value_t = 0)]
        reference_final_gather: usize,
        /// Leave out the sweep points with a final gather (slow on large meshes).
        #[arg(long)]
        no_final_gather: bool,
        /// Paths per vertex of the Monte Carlo reference (0: none).
        #[arg(long, default_value_t = 256)]
        monte_carlo_paths: usize,
        /// Vertices the Monte Carlo reference samples (by area).
        #[arg(long, default_value_t = 2000)]
        monte_carlo_points: usize,
        /// Leave out the light-map density sweep.
        #[arg(long)]
        no_light_maps: bool,
        /// Only redraw the plots from OUT/trade.json of an earlier run.
        #[arg(long)]
        replot: bool,
    },
    /// Re-render the golden images (`tests/goldens/`) that the tests compare against.
    Bless,
    /// Compare two bakes of the same scene: A's radiosity against reference B's.
    Compare {
        /// The bake to measure (`baked.glb`).
        a: PathBuf,
        /// The reference bake (`baked.glb`).
        b: PathBuf,
    },
    /// Run a benchmark and print a Markdown table.
    Bench {
        /// Which benchmark.
        #[arg(value_enum)]
        what: bench::Which,
        /// Scenes to run (default: the list).
        #[arg(long)]
        scenes: Vec<String>,
        /// Write the JSON results here too.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Triangles per bottom-level ray BVH (default: the scene's setting).
        #[arg(long)]
        chunk: Option<usize>,
        /// The ray BVH's `ray_split_density` (default: the scene's setting;
        /// 0: no density splits, the baseline to compare with).
        #[arg(long)]
        split_density: Option<f64>,
        /// `bench atlas`: a Python with the `xatlas` package, to run xatlas
        /// on the same input (see xtask/scripts/xatlas_pack.py).
        #[arg(long)]
        xatlas: Option<PathBuf>,
        /// `bench rays`: where rays start (`bbox`: uniform in the whole
        /// bounding box, Embree's protocol).
        #[arg(long, value_enum, default_value = "middle")]
        origins: bench::Origins,
        /// `bench rays`: Embree's side, built from
        /// xtask/scripts/embree_rays.c, run on the same triangles and rays.
        #[arg(long)]
        embree: Option<PathBuf>,
    },
}

/// The scene named on the command line, or the bundled Cornell box.
fn scene_or_default(scene: Option<String>) -> Result<SceneSource> {
    Ok(match scene {
        Some(s) => SceneSource::parse(&s)?,
        None => SceneSource::File(workspace_root().join("fixtures/cornell-box/scene.toml")),
    })
}

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}

fn run() -> Result<()> {
    let cli = Cli::parse();
    // Ctrl-C: the solve stops after its current iteration and the bake
    // writes the best solution so far; a second Ctrl-C quits at once.
    let _ = ctrlc::set_handler(|| {
        if bake::stop_requested() {
            eprintln!("\ninterrupted again: quitting without writing");
            std::process::exit(130);
        }
        eprintln!("\ninterrupted: finishing this iteration, then writing the solution so far (Ctrl-C again to quit)");
        bake::request_stop();
    });
    match cli.command {
        Command::Bake {
            scene,
            out,
            until,
            quiet,
            check,
            ray_chunk,
            representation,
            cache,
            no_cache,
            preset,
            cache_max_mib,
        } => {
            let src = scene_or_default(scene)?;
            let representation = representation.map(|r| match r {
                RepresentationArg::Auto => scene::Representation::Auto,
                RepresentationArg::Vertex => scene::Representation::Vertex,
                RepresentationArg::Lightmap => scene::Representation::Lightmap,
            });
            let opts = pipeline::BakeOptions {
                until,
                progress: xtask::bars::Bars::reporter(quiet),
                ray_chunk,
                representation,
                cache: (!no_cache).then(|| cache.unwrap_or_else(|| out.join("cache"))),
                edit: None,
                preset: preset.map(|p| match p {
                    PresetArg::Draft => scene::Preset::Draft,
                    PresetArg::Preview => scene::Preset::Preview,
                    PresetArg::Production => scene::Preset::Production,
                }),
                cache_max_bytes: cache_max_mib.saturating_mul(1 << 20),
            };
            let (baked, report) = pipeline::bake_with(&src, &opts, &out, None)?;
            print_report(&report);
            if check {
                pipeline::check_well_formed(&baked)?;
                emit("validators: all hierarchies well formed\n");
            }
            let json = serde_json::to_vec_pretty(&report)?;
            let path = out.join("report.json");
            pipeline::write_atomic(&path, &json)?;
            drop(baked);
            emit(&format!(
                "results: {}\n",
                std::fs::canonicalize(&out).unwrap_or(out).display()
            ));
            Ok(())
        }
        Command::Render {
            scene,
            out,
            width,
            height,
            camera,
            specular,
            exposure,
            exr,
            lighting,
            environment,
            cache,
            no_cache,
        } => {
            // Without an adapter there is nothing to render: say so before
            // any bake is started.
            let r = bake::render::renderer_or_explain()?;
            let cache_dir = (!no_cache).then(|| cache.unwrap_or_else(|| out.join("cache")));
            let mut path = PathBuf::from(&scene);
            // A bake's folder stands for the baked.glb in it.
            if path.is_dir() {
                let glb = path.join("baked.glb");
                anyhow::ensure!(
                    glb.is_file(),
                    "{}: a folder without a baked.glb (bake into it first: cargo xtask bake SCENE --out {})",
                    path.display(),
                    path.display()
                );
                path = glb;
            }
            let is_glb = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("glb"));
            // A .glb is read as a bake first; anything else (or a .glb that
            // is not a bake) is baked into `out` first.
            let as_bake = if is_glb {
                Some(bake::render::read_bake(&path))
            } else {
                None
            };
            let bake = match as_bake {
                Some(Ok(b)) => b,
                not_a_bake => {
                    let baked = SceneSource::parse(&scene).and_then(|src| {
                        let opts = pipeline::BakeOptions {
                            cache: cache_dir.clone(),
                            ..Default::default()
                        };
                        let (_, report) = pipeline::bake_with(&src, &opts, &out, None)?;
                        print_cache_line(&report);
                        pipeline::write_atomic(&out.join("report.json"), &serde_json::to_vec_pretty(&report)?)?;
                        bake::render::read_bake(&out.join("baked.glb"))
                    });
                    match (baked, not_a_bake) {
                        (Ok(b), _) => b,
                        (Err(scene_err), Some(Err(bake_err))) => anyhow::bail!(
                            "{scene}: neither a readable bake ({bake_err:#}) nor a scene that bakes ({scene_err:#})"
                        ),
                        (Err(e), _) => return Err(e.into()),
                    }
                }
            };
            let opts = bake::render::RenderOptions {
                width,
                height,
                camera,
                specular,
                exposure,
                exr,
                lighting,
                environment,
            };
            let glb_path = if is_glb { path.clone() } else { out.join("baked.glb") };
            let render_cache = cache_dir.as_ref().map(bake::cache::Cache::at);
            let bake_key = std::fs::read(&glb_path)
                .map(|b| bake::cache::KeyBuilder::new("bake").bytes("glb", &b).finish())
                .ok();
            let (written, reused) =
                bake::render::render_bake_cached(&bake, &out, &opts, render_cache.as_ref().zip(bake_key))?;
            if render_cache.is_some() {
                outln!("renders: {reused} of {} from the cache", written_cameras(&written));
            }
            outln!("adapter: {}", r.adapter_name());
            for w in written {
                outln!("wrote {}", w.display());
            }
            Ok(())
        }
        Command::View { args } => {
            // The viewer is a crate of its own (winit, X11 and Wayland are a
            // third of a cold build that a bake does not need): built and
            // run here, the first time it is asked for; its arguments are its own.
            let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
            let status = std::process::Command::new(cargo)
                .current_dir(workspace_root())
                .args(["run", "--release", "--quiet", "-p", "viewer", "--"])
                .args(&args)
                .status()
                .context("starting the viewer (cargo run -p viewer)")?;
            match status.code() {
                Some(0) => Ok(()),
                Some(c) => std::process::exit(c),
                None => anyhow::bail!("the viewer was killed ({status})"),
            }
        }
        Command::Trade {
            scene,
            out,
            reference_epsilon,
            reference_final_gather,
            no_final_gather,
            monte_carlo_paths,
            monte_carlo_points,
            no_light_maps,
            replot,
        } => {
            if replot {
                xtask::trade::replot(&out)?;
                outln!("redrew the plots in {}", out.display());
                return Ok(());
            }
            let opts = xtask::trade::TradeOptions {
                reference_epsilon,
                reference_final_gather,
                final_gather: !no_final_gather,
                mc_paths: monte_carlo_paths,
                mc_points: monte_carlo_points,
                light_maps: !no_light_maps,
            };
            xtask::trade::run(&scene, &opts, &out)?;
            Ok(())
        }
        Command::Truth {
            bake,
            scene,
            points,
            paths,
            max_bounces,
            seed,
            points_json,
        } => {
            let opts = xtask::truth::TruthOptions {
                points: points as usize,
                paths: paths as usize,
                max_bounces,
                seed,
            };
            let report = xtask::truth::run(&bake, &SceneSource::parse(&scene)?, &opts)?;
            let path = bake.join("truth.json");
            pipeline::write_atomic(&path, &serde_json::to_vec_pretty(&report)?)?;
            outln!("{}", xtask::truth::summary(&report));
            outln!("wrote {}", path.display());
            if let Some(p) = points_json {
                let body = serde_json::json!({ "points": report.points });
                pipeline::write_atomic(&p, &serde_json::to_vec(&body)?)?;
                outln!("wrote {} ({} points)", p.display(), report.points.len());
            }
            Ok(())
        }
        Command::Presets {
            scenes,
            replot,
            only,
            points,
            paths,
            out,
        } => {
            if replot {
                xtask::presets::replot(&out)?;
                outln!("wrote {}", out.display());
                return Ok(());
            }
            for o in &only {
                anyhow::ensure!(
                    ["draft", "preview", "default", "production"].contains(&o.as_str()),
                    "--only {o}: not a preset (draft, preview, default, production)"
                );
            }
            let opts = xtask::truth::TruthOptions {
                points: points as usize,
                paths: paths as usize,
                ..Default::default()
            };
            let all = xtask::presets::run(&scenes, &only, &opts, &out)?;
            outln!("{}", xtask::presets::table(&all));
            outln!("wrote {}", out.display());
            Ok(())
        }
        Command::Patches { out, fan } => {
            xtask::patches::run(&out, fan)?;
            outln!("wrote {}", out.display());
            Ok(())
        }
        Command::Bless => {
            for p in xtask::goldens::bless()? {
                outln!("blessed {}", p.display());
            }
            let r = bake::render::renderer().map_err(|e| anyhow::anyhow!("{e}"))?;
            outln!("adapter: {}", r.adapter_name());
            Ok(())
        }
        Command::Compare { a, b } => {
            let c = xtask::compare::compare(&a, &b)?;
            outln!(
                "{} vertices: relative RMS {:.3}%, mean |A − B| {:.3}%, mean {:.6e} against {:.6e}",
                c.vertices,
                c.relative_rms * 100.0,
                c.relative_mean_abs * 100.0,
                c.mean,
                c.mean_reference
            );
            Ok(())
        }
        Command::Gen { scene, out } => {
            let s = match SceneSource::parse(&scene)? {
                SceneSource::Cad(params) => scene::generate::cad_scene(&params),
                SceneSource::Room(params) => scene::generate::room_scene(&params),
                SceneSource::File(_) => anyhow::bail!("'{scene}': gen takes cad:… or room:…"),
            };
            let (obj, mtl) = write_obj(&s, &out);
            pipeline::write_atomic(&out, obj.as_bytes())?;
            pipeline::write_atomic(&out.with_extension("mtl"), mtl.as_bytes())?;
            // Lights that OBJ cannot hold go into a scene file beside it.
            let mut toml = format!(
                "# {scene}, as `cargo xtask gen` wrote it\n[[model]]\npath = \"{}\"\n",
                out.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default()
            );
            for l in &s.lights {
                if let scene::Light::Point {
                    position: p,
                    intensity: i,
                    ..
                } = l
                {
                    toml += &format!(
                        "\n[[light]]\nkind = \"point\"\nposition = [{}, {}, {}]\nintensity = [{}, {}, {}]\n",
                        p.x, p.y, p.z, i.x, i.y, i.z
                    );
                }
            }
            pipeline::write_atomic(&out.with_extension("toml"), toml.as_bytes())?;
            outln!(
                "wrote {} ({} triangles), its .mtl and a scene file {}",
                out.display(),
                s.unique_triangle_count(),
                out.with_extension("toml").display()
            );
            Ok(())
        }
        Command::Bench {
            what,
            scenes,
            json,
            chunk,
            split_density,
            xatlas,
            origins,
            embree,
        } => {
            let opts = bench::BenchOptions {
                chunk,
                split_density,
                xatlas,
                origins,
                embree,
            };
            let results = bench::run(what, &scenes, &opts).context("benchmark failed")?;
            if let Some(p) = json {
                pipeline::write_atomic(&p, &serde_json::to_vec_pretty(&results)?)?;
            }
            Ok(())
        }
    }
}

/// OBJ and MTL text for a scene whose instances have identity transforms.
fn write_obj(s: &scene::Scene, obj_path: &std::path::Path) -> (String, String) {
    use std::fmt::Write as _;
    let mtl_name = obj_path.with_extension("mtl");
    let mtl_name = mtl_name
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut mtl = String::new();
    for m in &s.materials {
        let (d, e) = (m.diffuse, m.emission);
        let _ = writeln!(
            mtl,
            "newmtl {}\nKd {} {} {}\nKe {} {} {}\n",
            m.name, d.x, d.y, d.z, e.x, e.y, e.z
        );
    }
    let mut obj = format!("# generated by cargo xtask gen\nmtllib {mtl_name}\n");
    let mut base = 1usize;
    for inst in &s.instances {
        let mesh = &s.meshes[inst.mesh as usize];
        let _ = writeln!(obj, "o {}", inst.name);
        for p in &mesh.positions {
            let w = inst.world_from_object.transform_point3(*p);
            let _ = writeln!(obj, "v {} {} {}", w.x, w.y, w.z);
        }
        let mut current = u32::MAX;
        for (t, &m) in mesh.triangles.iter().zip(&mesh.material_ids) {
            if m != current {
                let _ = writeln!(obj, "usemtl {}", s.materials[m as usize].name);
                current = m;
            }
            let _ = writeln!(
                obj,
                "f {} {} {}",
                t[0] as usize + base,
                t[1] as usize + base,
                t[2] as usize + base
            );
        }
        base += mesh.positions.len();
    }
    (obj, mtl)
}

/// Cameras among rendered files (one PNG each).
fn written_cameras(files: &[PathBuf]) -> usize {
    files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "png"))
        .count()
}

/// The report's `cache:` line alone (the render command's bake).
fn print_cache_line(r: &pipeline::Report) {
    let mut o = String::new();
    cache_line(&mut o, r);
    emit(&o);
}

fn cache_line(o: &mut String, r: &pipeline::Report) {
    use std::fmt::Write as _;
    if !r.cache.is_empty() {
        use bake::cache::Outcome;
        let list = |want: Outcome| {
            r.cache
                .iter()
                .filter(|e| e.outcome == want)
                .map(|e| match (e.items, want) {
                    (n, Outcome::Reused) if n > 1 => format!("{} ({n})", e.stage),
                    (n, Outcome::Computed) if n > 1 && e.reused > 0 => {
                        format!("{} ({} of {n} reused)", e.stage, e.reused)
                    }
                    _ => e.stage.clone(),
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut parts = Vec::new();
        for (name, o) in [
            ("reused", Outcome::Reused),
            ("computed", Outcome::Computed),
            ("recomputed (cache entry failed its check)", Outcome::Recomputed),
            ("skipped", Outcome::Skipped),
        ] {
            let l = list(o);
            if !l.is_empty() {
                parts.push(format!("{name}: {l}"));
            }
        }
        let _ = writeln!(o, "cache: {}", parts.join("; "));
    }
}

fn mb(b: usize) -> f64 {
    b as f64 / (1024.0 * 1024.0)
}

fn print_report(r: &pipeline::Report) {
    use std::fmt::Write as _;
    let mut o = String::new();
    let reused = |stage: &str| {
        r.cache
            .iter()
            .any(|e| e.stage == stage && e.outcome == bake::cache::Outcome::Reused)
    };
    let from_cache = |stage: &str| if reused(stage) { "  (from the cache)" } else { "" };
    if let Some(l) = &r.load {
        let _ = writeln!(o, "stage 1 load      {:8.3} s  {}", l.seconds, l.scene);
        let _ = writeln!(
            o,
            "  {} meshes, {} instances, {} triangles ({} unique), {} materials ({} emissive), {} lights, sky: {}",
            l.meshes,
            l.instances,
            l.instanced_triangles,
            l.unique_triangles,
            l.materials,
            l.emissive_materials,
            l.lights,
            l.sky
        );
        for w in l.warnings.iter().take(20) {
            let _ = writeln!(o, "  warning: {w}");
        }
        if l.warnings.len() > 20 {
            let _ = writeln!(o, "  ... and {} more warnings (see report.json)", l.warnings.len() - 20);
        }
    }
    if let Some(x) = &r.rays {
        let _ = writeln!(o, "stage 2b rays     {:8.3} s", x.seconds);
        let _ = writeln!(
            o,
            "  ray BVH: {} triangles in {} chunks, {} nodes, {:.1} MiB",
            x.triangles,
            x.chunks,
            x.nodes,
            mb(x.bytes)
        );
    }
    if let Some(c) = &r.cluster {
        let _ = writeln!(o, "stage 2a cluster  {:8.3} s{}", c.seconds, from_cache("cluster"));
        let _ = writeln!(
            o,
            "  {} surfaces ({} placed), {} face-cluster nodes, max depth {}, {:.1} MiB",
            c.surfaces,
            c.instanced_surfaces,
            c.nodes,
            c.max_depth,
            mb(c.bytes)
        );
    }
    if let Some(b) = &r.bvh {
        let _ = writeln!(o, "stage 2b bvh      {:8.3} s", b.seconds);
        let _ = writeln!(
            o,
            "  volume clusters: {} nodes over {} surfaces, depth {}; lights: {} nodes over {} items, depth {}, {} distant; {:.1} MiB",
            b.volume_nodes,
            b.volume_items,
            b.volume_depth,
            b.light_nodes,
            b.light_items,
            b.light_depth,
            b.distant_lights,
            mb(b.bytes)
        );
    }
    if let Some(sv) = &r.solve {
        let _ = writeln!(
            o,
            "stage 3-4 solve   {:8.3} s{}",
            sv.seconds,
            if reused("solve") {
                "  (from the cache: the time of the solve that computed it)"
            } else {
                ""
            }
        );
        let _ = writeln!(
            o,
            "  {} surfaces, {} lights, {} links, {} elements, {} rays, {} iterations, final change {:.2e}{}",
            sv.surfaces,
            sv.lights,
            sv.links,
            sv.elements,
            sv.rays,
            sv.iterations,
            sv.final_residual,
            if sv.budget_hit {
                " (memory or link budget reached: refinement stopped early; raise solver_memory_budget_mib)"
            } else {
                ""
            }
        );
        if sv.residual.points > 0 {
            let _ = writeln!(
                o,
                "  estimated error: {:.1}% mean abs. over the mean radiosity (the residual at {} surface points, {:.2} s)",
                100.0 * sv.final_error_estimate,
                sv.residual.points,
                sv.residual.seconds
            );
        }
        if sv.shadow_detail_points > 0 {
            let _ = writeln!(
                o,
                "  shadow detail: direct light at {} points below the elements, {} rays, {:.2} s (lightmap_shadow_samples; 0 turns it off)",
                sv.shadow_detail_points, sv.shadow_detail_rays, sv.shadow_detail_seconds
            );
        }
        let e = &sv.energy;
        if e.emitted > 0.0 {
            let pct = |x: f64| 100.0 * x / e.emitted;
            let _ = writeln!(
                o,
                "  energy: of the light put in, {:.1}% absorbed, {:.1}% escaped, {:.1}% to back faces; {:+.2}% unaccounted for",
                pct(e.absorbed),
                pct(e.escaped),
                pct(e.to_back_faces),
                100.0 * e.imbalance
            );
            if e.direct_emitted > 0.0 {
                let _ = writeln!(
                    o,
                    "  direct light: the point and spot lights' links deliver {:.2}% of their power",
                    100.0 * e.direct_delivered / e.direct_emitted
                );
            }
        }
        if sv.interrupted {
            outln!(
                "  interrupted: the output holds the solution after {} iterations",
                sv.iterations
            );
        }
    }
    if let Some(x) = &r.output {
        let _ = writeln!(o, "stage 5 output    {:8.3} s", x.seconds);
        let _ = writeln!(
            o,
            "  baked.glb: {} vertices, {} triangles, {:.1} MiB",
            x.vertices,
            x.triangles,
            mb(x.bytes)
        );
        let _ = writeln!(o, "  previews: {}", x.previews);
        if let Some(e) = &x.exposure {
            let _ = writeln!(
                o,
                "  exposure: {:+.2} EV, white {:.3}: {}",
                e.exposure_ev, e.white, e.how
            );
        }
        for c in &x.cameras {
            let _ = writeln!(
                o,
                "  camera '{}': znear {:.4}, zfar {:.4} (far/near {:.0}{})",
                c.name,
                c.znear,
                c.zfar,
                c.zfar / c.znear,
                if c.given { ", from the scene" } else { "" }
            );
            if let Some(w) = &c.warning {
                let _ = writeln!(o, "  warning: {w}");
            }
        }
        if let Some(l) = &x.light_maps {
            let _ = writeln!(
                o,
                "  light maps: {} of {} surfaces ({} for their shadow detail; {} added triangles left vertex-lit, threshold {}), {} charts on {} page(s) {}, {:.1} texels/unit, utilization {:.0}% ({:.0}% with half gutters, as xatlas counts), stretch L2 {:.3}, seams {:.2}% → {:.2}% after stitching; atlas {:.2} s, maps {:.2} s",
                l.light_mapped,
                l.surfaces,
                l.for_detail,
                l.added_remaining,
                l.threshold,
                l.atlas.charts,
                l.pages.len(),
                l.pages.iter().map(|(w, h)| format!("{w}×{h}")).collect::<Vec<_>>().join(" "),
                l.density,
                100.0 * l.atlas.utilization,
                100.0 * l.atlas.padded_utilization,
                l.atlas.stretch_l2,
                100.0 * l.seam_before.0,
                100.0 * l.seam_after.0,
                l.atlas_seconds,
                l.raster_seconds
            );
        }
    }
    cache_line(&mut o, r);
    if let Some(p) = r.peak_memory_bytes {
        // Per triangle only where triangles dominate: below 100,000 the
        // process's own fixed memory (code, the renderer) does, and the
        // figure reads as millions of bytes per triangle.
        let triangles = r.load.as_ref().map_or(0, |l| l.instanced_triangles);
        let per = match r.peak_bytes_per_triangle {
            Some(b) if triangles >= 100_000 => format!(" ({b:.0} bytes/triangle)"),
            _ => String::new(),
        };
        let _ = writeln!(
            o,
            "total {:.3} s on {} threads, peak memory {:.1} MiB{per}",
            r.total_seconds,
            r.threads,
            mb(p as usize)
        );
    }
    emit(&o);
}
