//! The bake pipeline's stages, each a plain function with a `Stats` struct
//! that the CLI prints and `report.json` records, and [`bake_with`], which
//! runs them in order through [`crate::stages`]'s bookkeeping.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::error::{Context, Result};
use facecluster::{ClusterParams, FaceClusters};
use rayon::prelude::*;
use scene::Scene;

use crate::progress::{task, Progress};
use serde::Serialize;
use volbvh::{Aabb, MeshRef, RayScene, VolumeHierarchy};

/// Where a bake stops.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// Stage 1: read and validate the scene.
    Load,
    /// Stage 2b, first half: the ray-casting BVH over all triangles. It needs
    /// only the scene, and runs before clustering so that its builder's
    /// transient memory never coincides with the face-cluster hierarchies.
    Rays,
    /// Stage 2a: face-cluster hierarchies.
    Cluster,
    /// Stage 2b, second half: the volume and light hierarchies.
    Bvh,
    /// Stages 3–4: the hierarchical radiosity solve.
    Solve,
    /// Stage 5: reconstruction, tone mapping and `baked.glb`.
    Output,
}

/// What to bake: a file, a generated CAD-like scene
/// (`cad:TRIANGLES[:SEED[:PARTS]]`), or a generated furnished room lit by
/// point lights (`room:TRIANGLES[:SEED[:LIGHTS]]`).
#[derive(Clone, Debug)]
pub enum SceneSource {
    /// A `.gltf`, `.glb`, `.obj`, `.obj.gz` or `.toml` file.
    File(PathBuf),
    /// A generated scene.
    Cad(scene::generate::CadParams),
    /// A generated closed room with tables and chairs.
    Room(scene::generate::RoomParams),
}

impl SceneSource {
    /// Parses a command-line scene argument.
    pub fn parse(arg: &str) -> Result<Self> {
        // `TRIANGLES[:SEED[:THIRD]]` after a generator's prefix.
        let generated = |rest: &str, usage: &str| -> Result<(usize, u64, Option<String>)> {
            let mut it = rest.split(':');
            let tris = parse_count(it.next().unwrap_or("")).with_context(|| format!("'{arg}': expected {usage}"))?;
            let seed = match it.next() {
                Some(s) => s.parse().with_context(|| format!("'{arg}': bad seed '{s}'"))?,
                None => 1,
            };
            Ok((tris, seed, it.next().map(str::to_string)))
        };
        if let Some(rest) = arg.strip_prefix("cad:") {
            let (triangles, seed, parts) = generated(rest, "cad:TRIANGLES[:SEED[:PARTS]], e.g. cad:250k")?;
            let parts = match parts {
                Some(p) => Some(p.parse().with_context(|| format!("'{arg}': bad part count '{p}'"))?),
                None => None,
            };
            return Ok(SceneSource::Cad(scene::generate::CadParams { triangles, seed, parts }));
        }
        if let Some(rest) = arg.strip_prefix("room:") {
            let (triangles, seed, lights) = generated(rest, "room:TRIANGLES[:SEED[:LIGHTS]], e.g. room:200k")?;
            let lights = match lights {
                Some(l) => l.parse().with_context(|| format!("'{arg}': bad light count '{l}'"))?,
                None => 4,
            };
            crate::error::ensure!(
                (1..=10_000).contains(&lights),
                "'{arg}': the light count must be 1 to 10000"
            );
            return Ok(SceneSource::Room(scene::generate::RoomParams {
                triangles,
                seed,
                lights,
            }));
        }
        Ok(SceneSource::File(PathBuf::from(arg)))
    }

    /// A name for messages and reports.
    pub fn name(&self) -> String {
        match self {
            SceneSource::File(p) => p.display().to_string(),
            SceneSource::Cad(p) => match p.parts {
                Some(n) => format!("cad:{}:{}:{}", p.triangles, p.seed, n),
                None => format!("cad:{}:{}", p.triangles, p.seed),
            },
            SceneSource::Room(p) => format!("room:{}:{}:{}", p.triangles, p.seed, p.lights),
        }
    }
}

/// The most triangles a generated (`cad:`, `room:`) scene may ask for: about
/// 3 GB of mesh before any stage runs.
pub const MAX_GENERATED_TRIANGLES: usize = 20_000_000;

/// Parses `250000`, `250k` or `4M` (1 to [`MAX_GENERATED_TRIANGLES`]).
pub fn parse_count(s: &str) -> Result<usize> {
    let s = s.trim();
    let (num, mul) = match s.chars().last() {
        Some('k' | 'K') => (&s[..s.len() - 1], 1_000),
        Some('m' | 'M') => (&s[..s.len() - 1], 1_000_000),
        _ => (s, 1),
    };
    let n: f64 = num.parse().with_context(|| format!("'{s}' is not a count"))?;
    crate::error::ensure!(n.is_finite() && n >= 1.0, "'{s}' must be at least 1");
    let count = n * mul as f64;
    crate::error::ensure!(
        count <= MAX_GENERATED_TRIANGLES as f64,
        "'{s}' is more than {}M triangles, the most a generated scene may have",
        MAX_GENERATED_TRIANGLES / 1_000_000
    );
    Ok(count as usize)
}

/// Stage 1 statistics.
#[derive(Debug, Serialize)]
pub struct LoadStats {
    /// The scene's name.
    pub scene: String,
    /// Unique meshes.
    pub meshes: usize,
    /// Mesh placements.
    pub instances: usize,
    /// Triangles over unique meshes.
    pub unique_triangles: usize,
    /// Triangles in the world, counting instances.
    pub instanced_triangles: usize,
    /// Materials.
    pub materials: usize,
    /// Emissive materials.
    pub emissive_materials: usize,
    /// Point, spot and directional lights.
    pub lights: usize,
    /// Whether a sky is present.
    pub sky: bool,
    /// Every warning, as text.
    pub warnings: Vec<String>,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Stage 2a statistics.
#[derive(Debug, Serialize)]
pub struct ClusterStats {
    /// Surfaces over unique meshes.
    pub surfaces: usize,
    /// Surfaces in the world, counting instances.
    pub instanced_surfaces: usize,
    /// Face-cluster nodes (internal; leaves are the triangles).
    pub nodes: usize,
    /// Deepest hierarchy.
    pub max_depth: usize,
    /// Bytes held by the hierarchies.
    pub bytes: usize,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Stage 2b statistics.
#[derive(Debug, Serialize)]
pub struct BvhStats {
    /// Items (surfaces) in the volume hierarchy.
    pub volume_items: usize,
    /// Volume-cluster nodes.
    pub volume_nodes: usize,
    /// Depth of the volume hierarchy.
    pub volume_depth: usize,
    /// Items in the light hierarchy: the point lights, which the solver
    /// clusters.
    pub light_items: usize,
    /// Light-hierarchy nodes.
    pub light_nodes: usize,
    /// Depth of the light hierarchy.
    pub light_depth: usize,
    /// Directional lights and sky, which have no position and stay outside it.
    pub distant_lights: usize,
    /// Bytes held by the two hierarchies.
    pub bytes: usize,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Ray-casting BVH statistics.
#[derive(Debug, Serialize)]
pub struct RayStats {
    /// Triangles in the ray-casting BVH.
    pub triangles: usize,
    /// Bottom-level chunks.
    pub chunks: usize,
    /// Nodes (4-wide), both levels.
    pub nodes: usize,
    /// Boxes added by the density splits (`ray_split_density`).
    pub split_boxes: usize,
    /// Bytes held.
    pub bytes: usize,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// The whole report written to `report.json`.
#[derive(Debug, Default, Serialize)]
pub struct Report {
    /// Stages run.
    pub stages: Vec<Stage>,
    /// Stage 1.
    pub load: Option<LoadStats>,
    /// Stage 2b, ray-casting BVH.
    pub rays: Option<RayStats>,
    /// Stage 2a.
    pub cluster: Option<ClusterStats>,
    /// Stage 2b.
    pub bvh: Option<BvhStats>,
    /// Stages 3–4.
    pub solve: Option<crate::solve::SolveStats>,
    /// Stage 5.
    pub output: Option<crate::output::OutputStats>,
    /// Peak resident memory after each stage, bytes: shows which stage set the peak.
    pub stage_peak_bytes: Vec<(Stage, u64)>,
    /// Peak resident memory of the process, bytes (Linux `VmHWM`).
    pub peak_memory_bytes: Option<u64>,
    /// Peak memory per instanced triangle.
    pub peak_bytes_per_triangle: Option<f64>,
    /// Wall time of the whole bake, seconds.
    pub total_seconds: f64,
    /// Worker threads used.
    pub threads: usize,
    /// Per stage, whether its result came from the cache.
    pub cache: Vec<crate::cache::CacheEvent>,
}

/// Everything the stages produce, for later stages and tests.
pub struct Baked {
    /// The scene.
    pub scene: Scene,
    /// Face clusters per unique mesh.
    pub clusters: Vec<FaceClusters>,
    /// The volume hierarchy over all surfaces, and what each item is.
    pub volumes: Option<(VolumeHierarchy, Vec<SurfaceRef>)>,
    /// The light hierarchy.
    pub lights: Option<VolumeHierarchy>,
    /// The ray-casting scene.
    pub rays: Option<RayScene>,
}

/// One surface placed in the world: an instance and a surface of its mesh.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct SurfaceRef {
    /// Instance index.
    pub instance: u32,
    /// Surface index within that mesh's [`FaceClusters::surfaces`].
    pub surface: u32,
}

/// Stage 1.
pub fn load(src: &SceneSource, progress: &dyn Progress) -> Result<(Scene, LoadStats)> {
    let t = Instant::now();
    let pb = task(progress, "loading", None, "");
    let scene = match src {
        SceneSource::File(p) => scene::load(p).context("stage 1 (load) failed")?,
        SceneSource::Cad(params) => scene::validate(scene::generate::cad_scene(params), &src.name())?,
        SceneSource::Room(params) => scene::validate(scene::generate::room_scene(params), &src.name())?,
    };
    drop(pb);
    let stats = LoadStats {
        scene: src.name(),
        meshes: scene.meshes.len(),
        instances: scene.instances.len(),
        unique_triangles: scene.unique_triangle_count(),
        instanced_triangles: scene.instanced_triangle_count(),
        materials: scene.materials.len(),
        emissive_materials: scene.materials.iter().filter(|m| m.is_emissive()).count(),
        lights: scene.lights.len(),
        sky: scene.sky.is_some(),
        warnings: scene.warnings.iter().map(|w| w.to_string()).collect(),
        seconds: t.elapsed().as_secs_f64(),
    };
    Ok((scene, stats))
}

/// Stage 2a: one face-cluster hierarchy set per unique mesh that some
/// included instance uses (meshes nobody places are not clustered).
pub fn cluster(scene: &Scene, progress: &dyn Progress) -> Result<(Vec<FaceClusters>, ClusterStats)> {
    cluster_cached(scene, progress, &crate::cache::Cache::off(), None).map(|(c, s, _)| (c, s))
}

/// The clustering weights for `settings`: the one place where the scene
/// file's weights become [`ClusterParams`], hashed as they are into each
/// mesh's cache key ([`crate::stagekeys::mesh_key`]).
pub fn cluster_params(settings: &scene::BakeSettings) -> ClusterParams {
    ClusterParams {
        compactness: settings.cluster_compactness,
        orientation: settings.cluster_orientation,
        balance: settings.cluster_balance,
    }
}

/// [`cluster`], each mesh's hierarchies read from `cache` under its key in
/// `mesh_keys` when there, stored when computed. Also returns (meshes
/// clustered, of which reused).
pub fn cluster_cached(
    scene: &Scene,
    progress: &dyn Progress,
    cache: &crate::cache::Cache,
    mesh_keys: Option<&[crate::cache::Key]>,
) -> Result<(Vec<FaceClusters>, ClusterStats, (usize, usize))> {
    let t = Instant::now();
    let params = cluster_params(&scene.settings);
    let mut used = vec![false; scene.meshes.len()];
    for inst in scene.instances.iter().filter(|i| !i.overrides.exclude) {
        used[inst.mesh as usize] = true;
    }
    let total: u64 = scene
        .meshes
        .iter()
        .zip(&used)
        .filter(|(_, u)| **u)
        .map(|(m, _)| m.triangles.len() as u64)
        .sum();
    let pb = task(progress, "clustering", Some(total), "triangles");
    let built: Vec<(FaceClusters, bool)> = scene
        .meshes
        .par_iter()
        .zip(used.par_iter())
        .enumerate()
        .map(|(m, (mesh, &used))| {
            if !used {
                return Ok((FaceClusters::default(), false));
            }
            let key = mesh_keys.map(|k| k[m]);
            if let Some(k) = &key {
                if let crate::cache::Lookup::Hit(fc) = cache.load::<FaceClusters>("cluster", k) {
                    progress.advance(mesh.triangles.len() as u64);
                    return Ok((fc, true));
                }
            }
            let fc = FaceClusters::build(&mesh.positions, &mesh.triangles, Some(&mesh.material_ids), &params)
                .with_context(|| format!("clustering mesh '{}'", mesh.name))?;
            if let Some(k) = &key {
                if let Some(w) = cache.store("cluster", k, &fc) {
                    progress.warning(&w);
                }
            }
            progress.advance(mesh.triangles.len() as u64);
            Ok((fc, false))
        })
        .collect::<Result<_>>()?;
    drop(pb);
    let reuse = (
        used.iter().filter(|u| **u).count(),
        built.iter().filter(|b| b.1).count(),
    );
    let clusters: Vec<FaceClusters> = built.into_iter().map(|b| b.0).collect();
    let surfaces = clusters.iter().map(|c| c.surfaces.len()).sum();
    let instanced_surfaces = scene
        .instances
        .iter()
        .filter(|i| !i.overrides.exclude)
        .map(|i| clusters[i.mesh as usize].surfaces.len())
        .sum();
    let stats = ClusterStats {
        surfaces,
        instanced_surfaces,
        nodes: clusters.iter().map(|c| c.nodes.len()).sum(),
        max_depth: clusters.iter().map(FaceClusters::max_depth).max().unwrap_or(0),
        bytes: clusters.iter().map(FaceClusters::memory_bytes).sum(),
        seconds: t.elapsed().as_secs_f64(),
    };
    Ok((clusters, stats, reuse))
}

/// World-space box of a surface's root cluster under an instance transform.
fn surface_world_box(scene: &Scene, clusters: &[FaceClusters], s: SurfaceRef) -> Aabb {
    let inst = &scene.instances[s.instance as usize];
    let mesh = &scene.meshes[inst.mesh as usize];
    let fc = &clusters[inst.mesh as usize];
    let root = fc.surfaces[s.surface as usize].root;
    let obb = fc.obb(root, &mesh.positions, &mesh.triangles);
    Aabb::from_points(obb.corners().map(|c| inst.world_from_object.transform_point3(c)))
}

/// Stage 2b, first half: every included instance's triangles in the
/// ray-casting BVH.
pub fn rays(scene: &Scene, progress: &dyn Progress) -> (RayScene, RayStats) {
    let t = Instant::now();
    let pb = task(progress, "ray-casting BVH", None, "");
    let meshes: Vec<MeshRef> = scene
        .meshes
        .iter()
        .map(|m| MeshRef {
            positions: &m.positions,
            triangles: &m.triangles,
        })
        .collect();
    let placed: Vec<(u32, glam::Mat4)> = scene
        .instances
        .iter()
        .filter(|i| !i.overrides.exclude)
        .map(|i| (i.mesh, i.world_from_object))
        .collect();
    let build = volbvh::RayBuild {
        chunk_triangles: scene.settings.ray_chunk_triangles,
        split_density: scene.settings.ray_split_density as f32,
    };
    let rays = RayScene::build_with(&meshes, &placed, &build);
    drop(pb);
    let stats = RayStats {
        triangles: rays.triangle_count(),
        chunks: rays.chunk_count(),
        nodes: rays.bvh_node_count(),
        split_boxes: rays.split_boxes(),
        bytes: rays.memory_bytes(),
        seconds: t.elapsed().as_secs_f64(),
    };
    (rays, stats)
}

/// The indices in `scene.lights` of the point lights, in order: the items
/// of the light hierarchy.
pub fn point_lights(scene: &Scene) -> Vec<u32> {
    (0..scene.lights.len() as u32)
        .filter(|&i| matches!(scene.lights[i as usize], scene::Light::Point { .. }))
        .collect()
}

/// Stage 2b, second half: the volume hierarchy over all surfaces and the
/// light hierarchy over the emitters and positional lights.
pub fn bvh(
    scene: &Scene,
    clusters: &[FaceClusters],
    progress: &dyn Progress,
) -> ((VolumeHierarchy, Vec<SurfaceRef>), VolumeHierarchy, BvhStats) {
    bvh_with(scene, clusters, progress, None)
}

/// [`bvh`] with the volume hierarchy given (from the cache): only the
/// light hierarchy is built.
pub fn bvh_with(
    scene: &Scene,
    clusters: &[FaceClusters],
    progress: &dyn Progress,
    cached: Option<(VolumeHierarchy, Vec<SurfaceRef>)>,
) -> ((VolumeHierarchy, Vec<SurfaceRef>), VolumeHierarchy, BvhStats) {
    let t = Instant::now();
    let pb = task(progress, "volume clusters", None, "");
    let mut refs = Vec::new();
    for (i, inst) in scene.instances.iter().enumerate() {
        if inst.overrides.exclude {
            continue;
        }
        for s in 0..clusters[inst.mesh as usize].surfaces.len() {
            refs.push(SurfaceRef {
                instance: i as u32,
                surface: s as u32,
            });
        }
    }
    let boxes: Vec<Aabb> = refs
        .par_iter()
        .map(|&r| surface_world_box(scene, clusters, r))
        .collect();
    // The light hierarchy is over the point lights, which the solver
    // clusters (its leaves, in order, are `point_lights(scene)`); emitting
    // surfaces are surfaces of the volume hierarchy, and spot and distant
    // lights are linked one by one.
    let light_boxes: Vec<Aabb> = point_lights(scene)
        .iter()
        .map(|&i| match scene.lights[i as usize] {
            scene::Light::Point { position, .. } => Aabb::from_points([position]),
            _ => unreachable!("point lights only"),
        })
        .collect();
    let distant = usize::from(scene.sky.is_some())
        + scene
            .lights
            .iter()
            .filter(|l| matches!(l, scene::Light::Directional { .. }))
            .count();
    let cached = cached.filter(|(v, r)| *r == refs && v.items.len() == boxes.len());
    let (volumes, lights) = match cached {
        Some((v, _)) => (v, VolumeHierarchy::build(&light_boxes)),
        None => rayon::join(
            || VolumeHierarchy::build(&boxes),
            || VolumeHierarchy::build(&light_boxes),
        ),
    };
    drop(pb);
    let vbytes =
        |v: &VolumeHierarchy| v.nodes.capacity() * std::mem::size_of::<volbvh::VolumeNode>() + v.items.capacity() * 24;
    let stats = BvhStats {
        volume_items: boxes.len(),
        volume_nodes: volumes.nodes.len(),
        volume_depth: volumes.depth(),
        light_items: light_boxes.len(),
        light_nodes: lights.nodes.len(),
        light_depth: lights.depth(),
        distant_lights: distant,
        bytes: vbytes(&volumes) + vbytes(&lights) + refs.capacity() * 8,
        seconds: t.elapsed().as_secs_f64(),
    };
    ((volumes, refs), lights, stats)
}

/// Peak resident set size of this process (Linux), bytes.
pub fn peak_memory() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Writes `bytes` to `path` atomically: a temporary file in the same
/// folder, then a rename, so a reader never sees a partial file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        path.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        std::process::id()
    ));
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(())
}

/// Removes the temporary files a killed bake left in `out` (and its
/// `preview/`): [`write_atomic`]'s `.NAME.PID.tmp`, never renamed into place.
/// The outputs themselves are whole files from a finished write, or absent.
pub fn remove_stale_temporaries(out: &Path) {
    for dir in [out.to_path_buf(), out.join("preview")] {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') && name.ends_with(".tmp") && e.path().is_file() {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// Runs the stages up to `until` and returns what they built plus the report.
pub fn bake(src: &SceneSource, until: Stage, ray_chunk: Option<usize>, out: &Path) -> Result<(Baked, Report)> {
    bake_observed(src, until, ray_chunk, out, None, None)
}

/// [`bake`] with every object's representation forced (`--representation`).
pub fn bake_with_representation(
    src: &SceneSource,
    until: Stage,
    ray_chunk: Option<usize>,
    out: &Path,
    representation: Option<scene::Representation>,
) -> Result<(Baked, Report)> {
    bake_observed(src, until, ray_chunk, out, None, representation)
}

/// What a running bake tells an observer (the live viewer).
pub enum Update {
    /// A stage finished.
    Stage(Stage),
    /// The solution after a solver iteration, as a baked scene.
    Solution {
        /// The partial bake.
        scene: Box<lightbake::BakedScene>,
        /// Iterations so far.
        iteration: usize,
        /// Links so far.
        links: usize,
    },
}

/// Receives a running bake's updates.
pub type Observer = dyn Fn(Update) + Sync;

/// [`bake`], telling `observer` about every finished stage and every solver
/// iteration's solution.
pub fn bake_observed(
    src: &SceneSource,
    until: Stage,
    ray_chunk: Option<usize>,
    out: &Path,
    observer: Option<&Observer>,
    representation: Option<scene::Representation>,
) -> Result<(Baked, Report)> {
    let opts = BakeOptions {
        until,
        progress: Default::default(),
        ray_chunk,
        representation,
        cache: None,
        edit: None,
        preset: None,
        cache_max_bytes: DEFAULT_CACHE_MAX_BYTES,
    };
    bake_with(src, &opts, out, observer)
}

/// How [`bake_with`] runs.
#[derive(Clone, Debug)]
pub struct BakeOptions {
    /// Last stage.
    pub until: Stage,
    /// Where progress and warnings go (default: nowhere, warnings to stderr).
    pub progress: crate::progress::Reporter,
    /// Override of `ray_chunk_triangles`.
    pub ray_chunk: Option<usize>,
    /// `--representation`.
    pub representation: Option<scene::Representation>,
    /// The stage-cache folder (`None`: no caching).
    pub cache: Option<PathBuf>,
    /// A change to the loaded scene before any stage reads it (benchmarks
    /// and tests of what a change invalidates).
    pub edit: Option<fn(&mut Scene)>,
    /// `--preset`: its accuracy settings over the scene's.
    pub preset: Option<scene::Preset>,
    /// Most bytes the cache may hold after the bake (least recently used
    /// entries go first).
    pub cache_max_bytes: u64,
}

impl Default for BakeOptions {
    fn default() -> Self {
        BakeOptions {
            until: Stage::Output,
            progress: Default::default(),
            ray_chunk: None,
            representation: None,
            cache: None,
            edit: None,
            preset: None,
            cache_max_bytes: DEFAULT_CACHE_MAX_BYTES,
        }
    }
}

/// The default cache size limit: 4 GiB.
pub const DEFAULT_CACHE_MAX_BYTES: u64 = 4 << 30;

/// The bake: every stage up to `opts.until`, each stage's result read from
/// the cache when its key ([`crate::stagekeys`]) is there and stored when
/// it is computed. A reused solution skips the ray-casting BVH, the
/// volume hierarchy and the solve; `report.cache` says what was reused.
pub fn bake_with(
    src: &SceneSource,
    opts: &BakeOptions,
    out: &Path,
    observer: Option<&Observer>,
) -> Result<(Baked, Report)> {
    use crate::cache::{Cache, Outcome};
    let report = Report {
        threads: rayon::current_num_threads(),
        ..Default::default()
    };
    let until = opts.until;
    let progress: &dyn Progress = &*opts.progress;
    let t = Instant::now();
    // The scene and every setting are read and checked before anything in
    // the output folder is touched: a bad value leaves it as it was.
    let (mut scene, load_stats) = load(src, progress)?;
    if let Some(c) = opts.ray_chunk {
        scene::check_value("ray_chunk_triangles", c as f64).context("--ray-chunk")?;
        scene.settings.ray_chunk_triangles = c;
    }
    if let Some(p) = opts.preset {
        p.apply(&mut scene.settings);
    }
    if let Some(edit) = opts.edit {
        edit(&mut scene);
    }
    scene::validate::check_settings(&scene, &src.name(), opts.representation)
        .context("the settings after the command line's changes")?;
    remove_stale_temporaries(out);
    let cache = match &opts.cache {
        // A cache folder that cannot be made (a file in its place, no
        // permission) turns caching off for this bake, with one warning.
        Some(d) if d.exists() && !d.is_dir() => {
            progress.warning(&format!(
                "cache {}: a file, not a folder; baking without a cache",
                d.display()
            ));
            Cache::off()
        }
        Some(d) => match std::fs::create_dir_all(d) {
            Err(e) => {
                progress.warning(&format!("cache {}: {e}; baking without a cache", d.display()));
                Cache::off()
            }
            Ok(()) => {
                remove_stale_temporaries(d);
                for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
                    if e.path().is_dir() {
                        remove_stale_temporaries(&e.path());
                    }
                }
                Cache::at(d)
            }
        },
        None => Cache::off(),
    };
    let mut books = crate::stages::Books::new(report, &cache, progress, observer);
    let caching = books.caching();
    books.finished(Stage::Load);
    books.report.load = Some(load_stats);
    let keys = caching.then(|| crate::stagekeys::stage_keys(&scene, opts.representation));
    // A cached solution makes the rays, volumes and solve unnecessary, so
    // it is looked up first.
    let solve_key = keys.as_ref().filter(|_| until >= Stage::Solve).map(|k| &k.solve);
    let solve_looked = books.lookup::<crate::stages::Solve>(solve_key);
    let solved = solve_looked.is_hit();
    let mut baked = Baked {
        scene,
        clusters: Vec::new(),
        volumes: None,
        lights: None,
        rays: None,
    };
    if until >= Stage::Rays {
        if solved {
            books.skipped("rays");
        } else {
            let (rays, stats) = rays(&baked.scene, progress);
            baked.rays = Some(rays);
            books.report.rays = Some(stats);
            if caching {
                books.event("rays", Outcome::Computed, 1, 0, Vec::new());
            }
        }
        books.finished(Stage::Rays);
    }
    if until >= Stage::Cluster {
        let mesh_keys = keys.as_ref().map(|k| k.meshes.as_slice());
        let (clusters, stats, (n, r)) = cluster_cached(&baked.scene, progress, &cache, mesh_keys)?;
        baked.clusters = clusters;
        if caching {
            let outcome = if r == n && n > 0 {
                Outcome::Reused
            } else {
                Outcome::Computed
            };
            books.event("cluster", outcome, n, r, Vec::new());
        }
        books.finished(Stage::Cluster);
        books.report.cluster = Some(stats);
    }
    if until >= Stage::Bvh {
        if solved {
            books.skipped("volumes");
        } else {
            let stage = crate::stages::Volumes {
                scene: &baked.scene,
                clusters: &baked.clusters,
                progress,
            };
            let (volumes, lights, stats) = books.run_cached(stage, keys.as_ref().map(|k| &k.volumes))?;
            baked.volumes = Some(volumes);
            baked.lights = Some(lights);
            books.report.bvh = Some(stats);
        }
        books.finished(Stage::Bvh);
    }
    if until >= Stage::Solve {
        let previews = (until >= Stage::Output).then(|| out.join("preview"));
        let stage = crate::stages::Solve {
            scene: &baked.scene,
            clusters: &baked.clusters,
            rays: baked.rays.as_ref(),
            volumes: baked.volumes.as_ref().map(|v| &v.0),
            lights: baked.lights.as_ref(),
            progress,
            previews: previews.as_deref(),
            observer,
        };
        let (solution, stats) = books.run(stage, solve_looked)?;
        // The rays are not needed past the solve.
        baked.rays = None;
        books.finished(Stage::Solve);
        books.report.solve = Some(stats);
        if until >= Stage::Output {
            let bar = task(progress, "charts", Some(0), "surfaces");
            let chart_cache = keys.as_ref().map(|k| (&cache, k.meshes.as_slice()));
            let mut plan = crate::lightmaps::plan_with_progress(
                &baked.scene,
                &baked.clusters,
                &solution,
                opts.representation,
                chart_cache,
                progress,
            )?;
            drop(bar);
            let pb = task(progress, "output: light maps, baked.glb, preview", None, "");
            if let (Some(p), true) = (&plan, caching) {
                let (n, r) = p.chart_reuse;
                let outcome = if r == n { Outcome::Reused } else { Outcome::Computed };
                books.event("charts", outcome, n, r, Vec::new());
            }
            // The light maps are cached only where there are some.
            let maps_key = keys.as_ref().filter(|_| plan.is_some()).map(|k| &k.light_maps);
            let stage = crate::stages::Output {
                scene: &baked.scene,
                clusters: &baked.clusters,
                solution: &solution,
                glb: out.join("baked.glb"),
                plan: plan.as_mut(),
            };
            let (stats, _maps) = books.run_cached(stage, maps_key)?;
            drop(pb);
            if caching {
                books.event("output", Outcome::Computed, 1, 0, Vec::new());
            }
            books.finished(Stage::Output);
            books.report.output = Some(stats);
        }
    }
    let mut report = books.report;
    if caching {
        let (removed, freed) = cache.prune(opts.cache_max_bytes);
        if removed > 0 {
            progress.info(&format!(
                "cache: removed {removed} least recently used entries ({:.1} MiB) to stay under {:.0} MiB",
                freed as f64 / 1048576.0,
                opts.cache_max_bytes as f64 / 1048576.0
            ));
        }
    }
    report.total_seconds = t.elapsed().as_secs_f64();
    report.peak_memory_bytes = peak_memory();
    let tris = baked.scene.instanced_triangle_count().max(1) as f64;
    report.peak_bytes_per_triangle = report.peak_memory_bytes.map(|b| b as f64 / tris);
    Ok((baked, report))
}

/// Checks every hierarchy the bake built (used by tests).
pub fn check_well_formed(b: &Baked) -> Result<()> {
    for (m, fc) in b.clusters.iter().enumerate() {
        let mesh = &b.scene.meshes[m];
        if fc.face_order.is_empty() {
            continue;
        }
        fc.check_well_formed(&mesh.positions, &mesh.triangles, Some(&mesh.material_ids))
            .map_err(|e| crate::error::BakeError::Check(format!("mesh '{}': {e}", mesh.name)))?;
    }
    if let Some((v, _)) = &b.volumes {
        v.check_well_formed()
            .map_err(|e| crate::error::BakeError::Check(format!("volume hierarchy: {e}")))?;
    }
    if let Some(l) = &b.lights {
        l.check_well_formed()
            .map_err(|e| crate::error::BakeError::Check(format!("light hierarchy: {e}")))?;
    }
    Ok(())
}
