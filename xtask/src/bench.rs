//! `cargo xtask bench`: benchmarks whose numbers go into `docs/benchmarks.md`.
//!
//! Each preprocessing run is a fresh child process (`xtask bake --until bvh`)
//! so that its peak memory is its own.

use std::time::Instant;

use anyhow::{bail, Context, Result};
use glam::Vec3;
use serde::Serialize;
use volbvh::Ray;

use bake::pipeline::{self, SceneSource};

/// Which benchmark to run.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Which {
    /// Load + face clusters + volume hierarchy + ray BVH: time and peak memory.
    Preprocess,
    /// Closest-hit and any-hit rays per second, one core and all cores.
    Rays,
    /// The solve: first iterations, convergence, links, rays and memory.
    Solve,
    /// Frames per second of a bake against plain local lighting, and the
    /// output's triangle count against the input's.
    Render,
    /// Rebakes from the stage caches after changing only the camera, a
    /// light or the light-map density, against clean bakes of the same
    /// change: time, what was reused, and bit-identity of the output.
    Rebake,
    /// The solve against the number of point lights (a furnished room with
    /// 1 to 1,000 lights), with the light tree and with one link per light
    /// per surface: time, links, and how far apart the two bakes are.
    Lights,
    /// The light-map atlas of every surface: charts, pages and coverage,
    /// with xatlas side by side on the same input given `--xatlas`.
    Atlas,
}

/// One row of results.
#[derive(Debug, Serialize)]
pub struct Row {
    pub(crate) scene: String,
    pub(crate) values: serde_json::Value,
}

fn default_scenes(which: Which) -> Vec<String> {
    let sponza = crate::workspace_root()
        .join("fixtures/sponza/scene.toml")
        .display()
        .to_string();
    match which {
        Which::Preprocess => vec![sponza, "cad:250k".into(), "cad:1M".into(), "cad:4M".into()],
        Which::Rays => vec![sponza],
        Which::Render => vec![sponza],
        Which::Rebake => {
            let cornell = crate::workspace_root()
                .join("fixtures/cornell-box/scene.toml")
                .display()
                .to_string();
            vec![cornell, sponza, "cad:250k:1:40".into()]
        }
        Which::Lights => [1, 10, 100, 1000].map(|n| format!("room:20000:1:{n}")).to_vec(),
        Which::Atlas => {
            let shared = crate::workspace_root().join("../shared/scenes");
            vec![
                sponza,
                shared.join("stanford-bunny/stanford-bunny.obj").display().to_string(),
                shared
                    .join("cad-2cylinder-engine-gltf/2CylinderEngine.glb")
                    .display()
                    .to_string(),
            ]
        }
        Which::Solve => {
            let f = |p: &str| crate::workspace_root().join(p).display().to_string();
            let mut v = vec![
                f("fixtures/cornell-box/scene.toml"),
                sponza,
                f("fixtures/sponza/all-pairs.toml"),
            ];
            v.extend(["cad:16k:1:40", "cad:64k:1:40", "cad:256k:1:40", "cad:1M:1:40"].map(String::from));
            v
        }
    }
}

/// Where `bench rays` starts its rays.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Origins {
    /// Uniform in the middle 80% of the scene's bounding box.
    #[default]
    Middle,
    /// Uniform in the whole bounding box, as Embree's benchmark does.
    Bbox,
}

/// Options of the benchmarks that take them.
#[derive(Clone, Debug, Default)]
pub struct BenchOptions {
    /// Triangles per bottom-level ray BVH (default: the scene's setting).
    pub chunk: Option<usize>,
    /// The ray BVH's split density (default: the scene's setting).
    pub split_density: Option<f64>,
    /// `bench atlas`: a Python with xatlas, to run it beside.
    pub xatlas: Option<std::path::PathBuf>,
    /// `bench rays`: where rays start.
    pub origins: Origins,
    /// `bench rays`: Embree's side (xtask/scripts/embree_rays.c), to run beside.
    pub embree: Option<std::path::PathBuf>,
}

/// Runs a benchmark and prints a Markdown table.
pub fn run(which: Which, scenes: &[String], opts: &BenchOptions) -> Result<Vec<Row>> {
    let (chunk, xatlas) = (opts.chunk, opts.xatlas.as_deref());
    let scenes = if scenes.is_empty() {
        default_scenes(which)
    } else {
        scenes.to_vec()
    };
    match which {
        Which::Preprocess => preprocess(&scenes, chunk),
        Which::Rays => rays(&scenes, chunk, opts.split_density, opts.origins, opts.embree.as_deref()),
        Which::Solve => solve(&scenes),
        Which::Render => render(&scenes),
        Which::Rebake => rebake(&scenes),
        Which::Lights => lights(&scenes),
        Which::Atlas => crate::bench_atlas::atlas(&scenes, xatlas),
    }
}

fn preprocess(scenes: &[String], chunk: Option<usize>) -> Result<Vec<Row>> {
    let exe = std::env::current_exe()?;
    let tmp = std::env::temp_dir().join(format!("xtask-bench-{}", std::process::id()));
    let mut rows = Vec::new();
    outln!(
        "machine: {} threads; each run is `cargo xtask bake SCENE --until bvh` in a fresh process\n",
        rayon::current_num_threads()
    );
    outln!(
        "| scene | triangles | load s | cluster s | rays + bvh s | total s | peak MiB | bytes/tri | s per (n log2 n) × 1e7 |"
    );
    outln!("|---|---|---|---|---|---|---|---|---|");
    for s in scenes {
        let out = tmp.join(rows.len().to_string());
        let mut cmd = std::process::Command::new(&exe);
        cmd.args(["bake", s, "--until", "bvh", "--quiet", "--out"]).arg(&out);
        if let Some(c) = chunk {
            cmd.args(["--ray-chunk", &c.to_string()]);
        }
        let status = cmd
            .stdout(std::process::Stdio::null())
            .status()
            .with_context(|| format!("running bake on {s}"))?;
        if !status.success() {
            bail!("bake of {s} failed");
        }
        let report: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("report.json"))?)?;
        let n = report["load"]["instanced_triangles"].as_f64().unwrap_or(0.0);
        let total = report["total_seconds"].as_f64().unwrap_or(0.0);
        let peak = report["peak_memory_bytes"].as_f64().unwrap_or(0.0);
        let nlogn = n * n.max(2.0).log2();
        outln!(
            "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.0} | {:.0} | {:.3} |",
            s,
            n,
            report["load"]["seconds"].as_f64().unwrap_or(0.0),
            report["cluster"]["seconds"].as_f64().unwrap_or(0.0),
            report["rays"]["seconds"].as_f64().unwrap_or(0.0) + report["bvh"]["seconds"].as_f64().unwrap_or(0.0),
            total,
            peak / 1048576.0,
            peak / n.max(1.0),
            total / nlogn * 1e7
        );
        rows.push(Row {
            scene: s.clone(),
            values: report,
        });
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(rows)
}

/// Runs `cargo xtask bake SCENE` (whole pipeline) in a fresh process and
/// returns its report.
fn bake_report(exe: &std::path::Path, scene: &str, until: &str, out: &std::path::Path) -> Result<serde_json::Value> {
    let status = std::process::Command::new(exe)
        .args(["bake", scene, "--until", until, "--quiet", "--out"])
        .arg(out)
        .stdout(std::process::Stdio::null())
        .status()
        .with_context(|| format!("running bake on {scene}"))?;
    if !status.success() {
        bail!("bake of {scene} failed");
    }
    Ok(serde_json::from_slice(&std::fs::read(out.join("report.json"))?)?)
}

fn stage_peak(report: &serde_json::Value, stage: &str) -> f64 {
    report["stage_peak_bytes"]
        .as_array()
        .and_then(|a| a.iter().find(|e| e[0] == stage))
        .and_then(|e| e[1].as_f64())
        .unwrap_or(0.0)
}

fn solve(scenes: &[String]) -> Result<Vec<Row>> {
    let exe = std::env::current_exe()?;
    let tmp = std::env::temp_dir().join(format!("xtask-bench-solve-{}", std::process::id()));
    let mut rows = Vec::new();
    outln!(
        "machine: {} threads; each run is `cargo xtask bake SCENE` in a fresh process\n",
        rayon::current_num_threads()
    );
    outln!("| scene | triangles | surfaces | iteration 1 s | iteration 2 s | converged s | iterations | links | elements | rays | whole bake s | solver MiB | process peak MiB |");
    outln!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for s in scenes {
        let out = tmp.join(rows.len().to_string());
        let r = bake_report(&exe, s, "output", &out)?;
        let sv = &r["solve"];
        let it = |i: usize| sv["convergence"][i]["seconds"].as_f64().unwrap_or(f64::NAN);
        let peak = stage_peak(&r, "solve");
        outln!(
            "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {} | {:.2} | {:.1} | {:.0} |",
            s,
            r["load"]["instanced_triangles"],
            sv["surfaces"],
            it(0),
            it(1),
            sv["seconds"].as_f64().unwrap_or(0.0),
            sv["iterations"],
            sv["links"],
            sv["elements"],
            sv["rays"],
            r["total_seconds"].as_f64().unwrap_or(0.0),
            sv["solver_bytes"].as_f64().unwrap_or(0.0) / 1048576.0,
            peak / 1048576.0,
        );
        rows.push(Row {
            scene: s.clone(),
            values: r,
        });
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(rows)
}

fn render(scenes: &[String]) -> Result<Vec<Row>> {
    use render_gl11::{Lighting, Output, SpecularMode, View};
    let r = bake::render::renderer().map_err(|e| anyhow::anyhow!("{e}"))?;
    outln!(
        "adapter: {}; 1280×720, 60 frames after one warm-up, no readback\n",
        r.adapter_name()
    );
    outln!("| scene | input triangles | output triangles | output vertices | lighting | specular | frames/s | vs baked, no specular |");
    outln!("|---|---|---|---|---|---|---|---|");
    let tmp = std::env::temp_dir().join(format!("xtask-bench-render-{}", std::process::id()));
    let mut rows = Vec::new();
    for s in scenes {
        let src = SceneSource::parse(s)?;
        let out = tmp.join(rows.len().to_string());
        let (baked, _) = pipeline::bake(&src, pipeline::Stage::Output, None, &out)?;
        let input = baked.scene.instanced_triangle_count();
        let bake = bake::render::read_bake(&out.join("baked.glb"))?;
        let vertices: usize = bake.meshes.iter().map(|m| m.positions.len()).sum();
        let gpu = r.upload(&bake)?;
        let camera = bake
            .cameras
            .first()
            .cloned()
            .unwrap_or_else(|| render_gl11::default_camera(&bake));
        let cases = [
            (Lighting::Baked, SpecularMode::Off, "baked", "off"),
            (Lighting::Baked, SpecularMode::PerVertex, "baked", "per vertex"),
            (Lighting::Baked, SpecularMode::PerPixel, "baked", "per pixel"),
            (Lighting::Local, SpecularMode::PerPixel, "local (no bake)", "per pixel"),
        ];
        let mut base = None;
        for (lighting, specular, lname, sname) in cases {
            let view = View {
                camera: camera.clone(),
                width: 1280,
                height: 720,
                specular,
                output: Output::Display,
                lighting,
                wireframe: false,
                exposure: None,
            };
            let frames = 60;
            let secs = r.time_frames(&gpu, &view, frames)?;
            let fps = frames as f64 / secs;
            let b = *base.get_or_insert(fps);
            outln!(
                "| {s} | {input} | {} | {vertices} | {lname} | {sname} | {fps:.1} | {:.2}× |",
                gpu.triangle_count(),
                fps / b
            );
            rows.push(Row {
                scene: s.clone(),
                values: serde_json::json!({"lighting": lname, "specular": sname, "fps": fps, "input_triangles": input, "output_triangles": gpu.triangle_count(), "output_vertices": vertices, "adapter": r.adapter_name()}),
            });
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(rows)
}

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

fn rays(
    scenes: &[String],
    chunk: Option<usize>,
    split_density: Option<f64>,
    origins: Origins,
    embree: Option<&std::path::Path>,
) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    outln!("| scene | triangles | chunks | query | threads | Mrays/s | hit rate | tests/ray | nodes/ray |");
    outln!("|---|---|---|---|---|---|---|---|---|");
    for s in scenes {
        let src = SceneSource::parse(s)?;
        let (mut scene, _) = pipeline::load(&src, &bake::progress::Silent)?;
        if let Some(c) = chunk {
            scene.settings.ray_chunk_triangles = c.max(1);
        }
        if let Some(d) = split_density {
            scene::check_value("ray_split_density", d).context("--split-density")?;
            scene.settings.ray_split_density = d;
        }
        let (rs, _) = pipeline::rays(&scene, &bake::progress::Silent);
        let (lo, hi) = scene.world_bounds().context("empty scene")?;
        let share = match origins {
            Origins::Middle => 0.4,
            Origins::Bbox => 0.5,
        };
        let (c, e) = ((lo + hi) * 0.5, (hi - lo) * share);
        let mut rng = Rng(42);
        let n = 2_000_000;
        let rays: Vec<Ray> = (0..n)
            .map(|_| {
                let o = c + e * Vec3::new(rng.f() * 2.0 - 1.0, rng.f() * 2.0 - 1.0, rng.f() * 2.0 - 1.0);
                let d = loop {
                    let v = Vec3::new(rng.f() * 2.0 - 1.0, rng.f() * 2.0 - 1.0, rng.f() * 2.0 - 1.0);
                    if v.length_squared() > 1e-3 && v.length_squared() <= 1.0 {
                        break v.normalize();
                    }
                };
                Ray::new(o, d)
            })
            .collect();
        let (tests, visits) = rays[..20_000].iter().fold((0u64, 0u64), |(t, v), r| {
            let s = rs.intersect_counted(r).1;
            (t + s.triangle_tests, v + s.node_visits)
        });
        let per_ray = tests as f64 / 20_000.0;
        let nodes_per_ray = visits as f64 / 20_000.0;
        let (any_tests, any_visits) = rays[..20_000].iter().fold((0u64, 0u64), |(t, v), r| {
            let s = rs.occluded_counted(r).1;
            (t + s.triangle_tests, v + s.node_visits)
        });
        let (any_per_ray, any_nodes_per_ray) = (any_tests as f64 / 20_000.0, any_visits as f64 / 20_000.0);
        for threads in [1, rayon::current_num_threads()] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
            // Best of three: these machines are shared and noisy.
            let (mut closest, mut any, mut hits, mut occluded) = (0f64, 0f64, 0, 0);
            for _ in 0..3 {
                let t = Instant::now();
                hits = pool
                    .install(|| rs.intersect_batch(&rays))
                    .iter()
                    .filter(|h| h.is_some())
                    .count();
                closest = closest.max(n as f64 / t.elapsed().as_secs_f64() / 1e6);
                let t = Instant::now();
                occluded = pool.install(|| rs.occluded_batch(&rays)).iter().filter(|&&b| b).count();
                any = any.max(n as f64 / t.elapsed().as_secs_f64() / 1e6);
            }
            let tri = rs.triangle_count();
            let ch = match rs.split_boxes() {
                0 => rs.chunk_count().to_string(),
                b => format!(
                    "{} (+{:.2} boxes/tri)",
                    rs.chunk_count(),
                    b as f64 / rs.triangle_count().max(1) as f64
                ),
            };
            outln!(
                "| {s} | {tri} | {ch} | closest-hit | {threads} | {closest:.2} | {:.3} | {per_ray:.1} | {nodes_per_ray:.1} |",
                hits as f64 / n as f64
            );
            outln!(
                "| {s} | {tri} | {ch} | any-hit | {threads} | {any:.2} | {:.3} | {any_per_ray:.1} | {any_nodes_per_ray:.1} |",
                occluded as f64 / n as f64
            );
            rows.push(Row {
                scene: s.clone(),
                values: serde_json::json!({"threads": threads, "origins": format!("{origins:?}").to_lowercase(), "closest_mrays": closest, "any_mrays": any, "tests_per_ray": per_ray, "nodes_per_ray": nodes_per_ray, "any_tests_per_ray": any_per_ray, "any_nodes_per_ray": any_nodes_per_ray, "split_boxes": rs.split_boxes()}),
            });
        }
        if let Some(exe) = embree {
            let e = run_embree(exe, &rs.world_triangles(), &rays)?;
            let f = |k: &str| e[k].as_f64().unwrap_or(0.0);
            let tri = rs.triangle_count();
            outln!(
                "| {s} | {tri} | Embree | closest-hit | 1 | {:.2} | {:.3} | | |",
                f("closest_mrays"),
                f("hits") / n as f64
            );
            outln!(
                "| {s} | {tri} | Embree | any-hit | 1 | {:.2} | {:.3} | | |",
                f("any_mrays"),
                f("occluded") / n as f64
            );
            outln!(
                "\nEmbree build (robust, default quality, all threads): {:.3} s",
                f("build_s")
            );
            rows.push(Row {
                scene: s.clone(),
                values: serde_json::json!({"embree": e}),
            });
        }
    }
    Ok(rows)
}

/// Runs Embree's side of `bench rays` (xtask/scripts/embree_rays.c) on the
/// same triangles and rays; returns its JSON line.
fn run_embree(exe: &std::path::Path, tris: &[[Vec3; 3]], rays: &[Ray]) -> Result<serde_json::Value> {
    let dir = std::env::temp_dir().join(format!("xtask-embree-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let result = embree_in(&dir, exe, tris, rays);
    // The inputs go whatever happened (they are tens of megabytes).
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn embree_in(
    dir: &std::path::Path,
    exe: &std::path::Path,
    tris: &[[Vec3; 3]],
    rays: &[Ray],
) -> Result<serde_json::Value> {
    let write = |name: &str, count: usize, floats: &mut dyn Iterator<Item = f32>| -> Result<std::path::PathBuf> {
        let mut bytes = (count as u32).to_le_bytes().to_vec();
        for f in floats {
            bytes.extend_from_slice(&f.to_le_bytes());
        }
        let p = dir.join(name);
        std::fs::write(&p, bytes)?;
        Ok(p)
    };
    let tp = write(
        "tris.bin",
        tris.len(),
        &mut tris.iter().flatten().flat_map(|v| v.to_array()),
    )?;
    let rp = write(
        "rays.bin",
        rays.len(),
        &mut rays
            .iter()
            .flat_map(|r| [r.origin.to_array(), r.direction.to_array()].concat()),
    )?;
    let out = std::process::Command::new(exe)
        .arg(&tp)
        .arg(&rp)
        .output()
        .with_context(|| format!("running {}", exe.display()))?;
    anyhow::ensure!(
        out.status.success(),
        "{} failed: {}",
        exe.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).with_context(|| format!("reading {}'s output", exe.display()))
}

/// Moves the first camera a tenth of the way to its target (adds one
/// looking at the scene's centre when there is none).
fn move_camera(s: &mut scene::Scene) {
    match s.cameras.first_mut() {
        Some(c) => c.position += (c.target - c.position) * 0.1,
        None => {
            let (lo, hi) = s.world_bounds().unwrap_or((Vec3::ZERO, Vec3::ONE));
            s.cameras.push(scene::Camera {
                name: "moved".into(),
                position: hi + (hi - lo) * 0.5,
                target: (lo + hi) * 0.5,
                up: Vec3::Y,
                fov_y_deg: 45.0,
                znear: None,
                zfar: None,
            });
        }
    }
}

/// Every light, the sky and every emitter 1.5× as bright.
fn brighter_lights(s: &mut scene::Scene) {
    for l in &mut s.lights {
        match l {
            scene::Light::Point { intensity, .. } | scene::Light::Spot { intensity, .. } => *intensity *= 1.5,
            scene::Light::Directional { irradiance, .. } => *irradiance *= 1.5,
        }
    }
    match &mut s.sky {
        Some(scene::Sky::Uniform { radiance }) => *radiance *= 1.5,
        Some(scene::Sky::Gradient { zenith, horizon, .. }) => {
            *zenith *= 1.5;
            *horizon *= 1.5;
        }
        None => {}
    }
    for m in &mut s.materials {
        m.emission *= 1.5;
    }
}

/// Twice the light-map texel budget (√2× the density).
fn denser_maps(s: &mut scene::Scene) {
    s.settings.lightmap_budget_texels *= 2;
}

/// A rebake row: its name, the change, and the representation forced.
type RebakeCase = (
    &'static str,
    Option<fn(&mut scene::Scene)>,
    Option<scene::Representation>,
);

fn rebake(scenes: &[String]) -> Result<Vec<Row>> {
    use bake::cache::Outcome;
    use pipeline::BakeOptions;
    let tmp = std::env::temp_dir().join(format!("xtask-rebake-{}", std::process::id()));
    let has_renderer = bake::render::renderer().is_ok();
    outln!(
        "machine: {} threads; each time is load + bake + {} (640×480); rebakes read the stage caches the earlier rows filled\n",
        rayon::current_num_threads(),
        if has_renderer { "render of every camera" } else { "no render (no adapter)" }
    );
    outln!("| scene | change | rebake s | clean bake s | speed-up | reused | output identical |");
    outln!("|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    for (i, scene) in scenes.iter().enumerate() {
        let src = SceneSource::parse(scene)?;
        let base = tmp.join(format!("scene-{i}"));
        let _ = std::fs::remove_dir_all(&base);
        let cache = base.join("cache");
        let run = |tag: &str,
                   edit: Option<fn(&mut scene::Scene)>,
                   representation: Option<scene::Representation>,
                   cached: bool|
         -> Result<(f64, Vec<u8>, pipeline::Report)> {
            let out = base.join(tag);
            let opts = BakeOptions {
                cache: cached.then(|| cache.clone()),
                edit,
                representation,
                ..Default::default()
            };
            let t = Instant::now();
            let (_, report) = pipeline::bake_with(&src, &opts, &out, None)?;
            let glb = std::fs::read(out.join("baked.glb"))?;
            if has_renderer {
                let bake = lightbake::read_scene_glb(&glb)?;
                let ropts = bake::render::RenderOptions {
                    width: 640,
                    height: 480,
                    ..Default::default()
                };
                let render_cache = bake::cache::Cache::at(&cache);
                let key = bake::cache::KeyBuilder::new("bake").bytes("glb", &glb).finish();
                bake::render::render_bake_cached(&bake, &out, &ropts, cached.then_some((&render_cache, key)))?;
            }
            Ok((t.elapsed().as_secs_f64(), glb, report))
        };
        let lightmap = Some(scene::Representation::Lightmap);
        let (clean_s, clean_glb, _) = run("clean", None, None, false)?;
        let (first_s, first_glb, _) = run("first", None, None, true)?;
        anyhow::ensure!(
            first_glb == clean_glb,
            "{scene}: a caching bake differs from a clean one"
        );
        let cases: [RebakeCase; 4] = [
            ("nothing", None, None),
            ("camera", Some(move_camera), None),
            ("light", Some(brighter_lights), None),
            ("light-map density", Some(denser_maps), lightmap),
        ];
        let mut values = serde_json::json!({
            "clean_seconds": clean_s,
            "first_cached_seconds": first_s,
        });
        for (name, edit, repr) in cases {
            // The density row starts from a light-mapped bake (whose
            // solution is the first row's).
            if repr.is_some() {
                run("lightmapped", None, repr, true)?;
            }
            let tag = name.replace(' ', "-");
            let (s, glb, report) = run(&tag, edit, repr, true)?;
            let (clean_variant_s, clean_variant) = if edit.is_none() && repr.is_none() {
                (clean_s, clean_glb.clone())
            } else {
                let (t, g, _) = run(&format!("{tag}-clean"), edit, repr, false)?;
                (t, g)
            };
            let reused: Vec<String> = report
                .cache
                .iter()
                .filter(|e| e.outcome == Outcome::Reused)
                .map(|e| e.stage.clone())
                .collect();
            let identical = glb == clean_variant;
            outln!(
                "| {} | {name} | {s:.3} | {clean_variant_s:.3} | {:.1}× | {} | {} |",
                short_name(&src.name()),
                clean_variant_s / s.max(1e-9),
                reused.join(", "),
                if identical { "yes" } else { "NO" }
            );
            anyhow::ensure!(
                identical,
                "{scene}: the rebake after changing {name} differs from a clean bake"
            );
            values[name] = serde_json::json!({
                "seconds": s,
                "clean_seconds": clean_variant_s,
                "speedup": clean_variant_s / s.max(1e-9),
                "reused": reused,
                "identical": identical,
            });
        }
        rows.push(Row {
            scene: src.name(),
            values,
        });
        let _ = std::fs::remove_dir_all(&base);
    }
    Ok(rows)
}

/// `fixtures/sponza/scene.toml` → `sponza/scene.toml`; `cad:…` as it is.
fn short_name(name: &str) -> String {
    let parts: Vec<&str> = name.rsplit('/').take(2).collect();
    parts.into_iter().rev().collect::<Vec<_>>().join("/")
}

fn no_light_clusters(s: &mut scene::Scene) {
    s.settings.solver_light_clusters = false;
}

fn light_clusters(s: &mut scene::Scene) {
    s.settings.solver_light_clusters = true;
}

/// Each scene baked in this process with the light tree and without it
/// (the default), alternating, at the scene's other settings.
fn lights(scenes: &[String]) -> Result<Vec<Row>> {
    let tmp = std::env::temp_dir().join(format!("xtask-bench-lights-{}", std::process::id()));
    outln!(
        "machine: {} threads; each scene baked twice in one process, light tree on and off\n",
        rayon::current_num_threads()
    );
    outln!("| scene | point lights | solve s, tree | solve s, per light | ratio | links, tree | links, per light | vertices: mean abs. difference | relative RMS |");
    outln!("|---|---|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    for s in scenes {
        let src = SceneSource::parse(s)?;
        let run =
            |edit: Option<fn(&mut scene::Scene)>, name: &str| -> Result<(bake::pipeline::Report, std::path::PathBuf)> {
                let out = tmp.join(format!("{}-{name}", rows.len()));
                // Vertex colours everywhere, so that the two bakes compare vertex
                // by vertex whatever the light-map choice.
                let opts = pipeline::BakeOptions {
                    edit,
                    representation: Some(scene::Representation::Vertex),
                    ..Default::default()
                };
                let (baked, r) = pipeline::bake_with(&src, &opts, &out, None).with_context(|| format!("baking {s}"))?;
                drop(baked);
                Ok((r, out.join("baked.glb")))
            };
        // Twice each, alternating; the faster of each pair is reported.
        let (off, off_glb) = run(Some(no_light_clusters), "per-light")?;
        let (on, on_glb) = run(Some(light_clusters), "tree")?;
        let (off2, _) = run(Some(no_light_clusters), "per-light-2")?;
        let (on2, _) = run(Some(light_clusters), "tree-2")?;
        let faster = |x: bake::pipeline::Report, y: bake::pipeline::Report| {
            let t = |r: &bake::pipeline::Report| r.solve.as_ref().map_or(f64::INFINITY, |s| s.seconds);
            if t(&y) < t(&x) {
                y
            } else {
                x
            }
        };
        let (on, off) = (faster(on, on2), faster(off, off2));
        let (a, b) = (
            on.solve.as_ref().context("no solve")?,
            off.solve.as_ref().context("no solve")?,
        );
        let c = crate::compare::compare(&on_glb, &off_glb)?;
        outln!(
            "| {s} | {} | {:.2} | {:.2} | {:.2} | {} | {} | {:.2}% | {:.2}% |",
            a.lights,
            a.seconds,
            b.seconds,
            a.seconds / b.seconds.max(1e-9),
            a.links,
            b.links,
            100.0 * c.relative_mean_abs,
            100.0 * c.relative_rms
        );
        rows.push(Row {
            scene: s.clone(),
            values: serde_json::json!({
                "tree": { "solve_seconds": a.seconds, "links": a.links, "rays": a.rays, "iterations": a.iterations },
                "per_light": { "solve_seconds": b.seconds, "links": b.links, "rays": b.rays, "iterations": b.iterations },
                "relative_mean_abs": c.relative_mean_abs,
                "relative_rms": c.relative_rms,
            }),
        });
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(rows)
}
