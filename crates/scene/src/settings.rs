//! Bake settings carried by a scene file's `[settings]` table.
//!
//! Every numeric key has a valid range, checked in one place
//! ([`check_value`], from [`LIMITS`]) when a scene file is read and again
//! after the command line changes a setting ([`BakeSettings::check`]); a
//! value outside it is an error naming the key, the value and the range.
//!
//! | key | type | range | default | meaning |
//! |---|---|---|---|---|
//! | `cluster_compactness` | float | 0 to 1000 | 0.1 | k in the face-cluster cost: weight of the compactness term against planarity |
//! | `cluster_orientation` | float | 0 to 1000 | 1.0 | weight of the orientation term (how much normals may cancel inside a cluster) |
//! | `cluster_balance` | float | 0 to 1000 | 0.3 | weight of the area term that keeps the hierarchy shallow |
//! | `solver_samples` | integer | 1 to 1024 | 16 | sample pairs (and visibility rays) per link |
//! | `solver_sky_directions` | integer | 1 to 64 | 4 | sky directions each receiver sample of a sky link casts: where the sky is partly hidden, one direction per sample often misses it (`docs/vector-radiosity.md`, *Sky links cast four directions*); changing it re-solves |
//! | `solver_epsilon` | float | 1e-9 to 1 | 1e-4 | final refinement threshold: a link is refined while the power it carries exceeds this fraction of the power the scene emits |
//! | `solver_schedule` | `"interleaved"` or `"scheduled"` | | interleaved | refine every iteration while lowering ε, or converge fully at each ε before lowering it |
//! | `solver_volume_clusters` | bool | | true | start from the volume-cluster root's self-link (false: one initial link per pair of surfaces, quadratic; for comparison) |
//! | `solver_light_clusters` | bool | | false | link point lights as a tree of clusters, opened towards single lights only where a cluster may bring more than ε (`cargo xtask bench lights` measures it; false: one link per light per surface) |
//! | `solver_final_gather_samples` | integer | 0 to 1024 | 0 | rays per link for a final gather at every output vertex after the solve (0: off; 4 is a good start, costs vertices × links reaching them × samples rays) |
//! | `solver_misfit_weight` | float | 0 to 1000 | 0 | how much more a link's error bound counts where one irradiance vector fits the light at its receiver's samples poorly (curved receivers half in shade, planes under a near source's peak): the bound times 1 + weight × the fit's RMS residual over its mean; 0 turns it off; `production` takes 4 (`docs/vector-radiosity.md`, *The misfit bound*) |
//! | `solver_transport_passes` | integer | 0 to 64 | 0 | passes at the end of the solve that check the links with every surface at radiosity 1 and push the links of the leaves' ancestors down where a leaf receives more than 1 (a concave corner handed its parents' mean); 4 took the furnished room from 3.21% to 2.56% mean abs. error at 2.0 times the solve, Crytek Sponza from 3.82% to 3.79% at 2.7 times; 0 turns it off (`docs/vector-radiosity.md`, *Transport passes*) |
//! | `solver_variation_refinement` | float | 0 to 1000 | 8 | how much tighter than ε a link is held where its source's parts differ (bright at a gap's mouth, dark inside): its bound also takes the spread of the source's radiosity, times this; 8 took Crytek Sponza from 4.24% to 3.90% mean abs. error, the 2CylinderEngine from 9.79% to 9.15% and the Cornell box from 2.50% to 2.26% at 1.4–1.8 times the links; 0 or 1 turns it off (`docs/vector-radiosity.md`, *Sources whose parts differ*) |
//! | `solver_memory_budget_mib` | integer | 16 to 16777216 | 16384 | refinement stops (and the report says so) once the solver's elements and links would take more |
//! | `solver_patches` | `"bsp"`, `"regular"` or `"off"` | | bsp | refinement below the input triangles at shadow boundaries and near lights: BSP cuts across each patch's minimum-area rectangle, quadtree midpoints (for comparison), or none |
//! | `solver_patch_snap` | float | 0 to 0.5 | 0.2 | BSP cuts move onto a boundary vertex within this fraction of the patch's long side (fewer t-vertices) |
//! | `solver_patch_max_depth` | integer | 0 to 30 | 12 | most cuts below one input triangle (up to 2^depth patches) |
//! | `representation` | `"auto"`, `"vertex"` or `"lightmap"` | | auto | how surfaces carry their light: vertex colours on the refined mesh, or light maps over the input triangles; auto light-maps the surfaces whose shadow detail varies inside their triangles, then those refinement added most triangles to until fewer than `lightmap_threshold` added triangles remain |
//! | `lightmap_threshold` | integer | 0 to 1e12 | 5% of the input triangles | added triangles that may stay in vertex-lit surfaces (auto) |
//! | `lightmap_density` | float | 1e-12 to 1e12, and at most `lightmap_max_texels` texels over the scene | from the budget | light-map texels per unit of length (per-object `lightmap_density` overrides) |
//! | `lightmap_budget_texels` | integer | 1024 to 1073741824, and at most `lightmap_max_texels` | 1048576 | texels spread evenly over the light-mapped area when no density is set |
//! | `lightmap_max_texels` | integer | 1024 to 1073741824 | 67108864 | the most texels light maps may take; a density that would need more is an error saying how many |
//! | `lightmap_gutter` | integer | 0 to 64 | 4 | empty texels between charts |
//! | `lightmap_crease_deg` | float | 0 to 180 | 30 | where the mesh splits its vertices, charts join faces whose normals differ by less than this; at sharper creases the light map keeps the jump in radiosity (see `docs/atlas.md`) |
//! | `lightmap_shadow_samples` | integer | 0 to 1024 | 32 | rays for the shadow detail of each point (shared among its links by their light; the sky takes this many directions, four times as many where its link is partly visible): on surfaces refined below their input triangles, on triangles where a direct link was partly visible or where neighbours' direct links saw otherwise, the direct light is evaluated again at the corners and, for light maps, on a lattice about eight texels of the default budget apart instead of taken from the element (`docs/vector-radiosity.md`, shadow detail); 0 turns it off; changing it re-solves |
//! | `lightmap_max_page` | integer | 64 to 16384 | 2048 | largest light-map page side; more pages beyond it |
//! | `ray_chunk_triangles` | integer | 64 to 4294967296 | 262144 | most triangles per bottom-level ray-casting BVH: smaller uses less memory while building, larger gives faster rays (see `docs/benchmarks.md`) |
//! | `ray_split_density` | float | 0 to 1000000000 | 32 | where the ray-casting BVH's boxes overlap more than this (about how many boxes a ray meets; CAD fans of long thin triangles), the boxes that fit their triangles worst are split until it is down to it, at up to two more boxes per triangle: faster rays for more memory; 0 turns it off (see `docs/benchmarks.md`, *Slivers*) |
//!
//! `preset = "draft" | "preview" | "production"` first sets the accuracy
//! keys to one of the points chosen from the measured trade curves
//! (`docs/trade.md`); keys the file sets itself win over the preset:
//!
//! | preset | `solver_epsilon` | `solver_samples` | `solver_final_gather_samples` | `solver_misfit_weight` | `solver_variation_refinement` | `lightmap_budget_texels` | `lightmap_shadow_samples` |
//! |---|---|---|---|---|---|---|---|
//! | `draft` | 1e-2 | 4 | 0 | 0 | 0 | 262144 | 0 |
//! | `preview` | 1e-3 | 16 | 0 | 0 | 0 | 1048576 | 16 |
//! | `production` | 3e-5 | 16 | 0 | 4 | 0 | 4194304 | 32 |
//!
//! Unknown keys are errors that name the key.

use serde::{Deserialize, Serialize};

/// Settings for the whole bake. Each stage reads the fields it needs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BakeSettings {
    /// Face-cluster compactness weight k (see `facecluster::ClusterParams`).
    pub cluster_compactness: f64,
    /// Face-cluster orientation weight (see `facecluster::ClusterParams`).
    pub cluster_orientation: f64,
    /// Face-cluster balance weight (see `facecluster::ClusterParams`).
    pub cluster_balance: f64,
    /// Most triangles per bottom-level ray-casting BVH (see `volbvh::RayScene`).
    pub ray_chunk_triangles: usize,
    /// Box density above which sliver boxes are split (see `volbvh::RayBuild`).
    pub ray_split_density: f64,
    /// Sample pairs per link (see `hrsolver::hierarchical::SolverSettings`).
    pub solver_samples: usize,
    /// Sky directions per receiver sample of a sky link.
    pub solver_sky_directions: usize,
    /// Final refinement threshold ε, relative.
    pub solver_epsilon: f64,
    /// How refinement and iteration interleave.
    pub solver_schedule: SolverSchedule,
    /// Volume clusters as link end points above the surfaces.
    pub solver_volume_clusters: bool,
    /// Point lights as a tree of clusters.
    pub solver_light_clusters: bool,
    /// Rays per link of the final gather at the vertices; 0 turns it off.
    pub solver_final_gather_samples: usize,
    /// Weight of the normal fit's misfit in a link's error bound.
    pub solver_misfit_weight: f64,
    /// Transport passes at the end of the solve (0: off).
    pub solver_transport_passes: usize,
    /// How much tighter than ε links from sources whose parts differ are held.
    pub solver_variation_refinement: f64,
    /// The solver's memory budget, MiB.
    pub solver_memory_budget_mib: usize,
    /// Refinement below the input triangles.
    pub solver_patches: PatchRefinement,
    /// BSP snap tolerance, a fraction of the patch's long side.
    pub solver_patch_snap: f64,
    /// Most cuts below one input triangle.
    pub solver_patch_max_depth: u32,
    /// Vertex colours, light maps, or the choice by added triangles.
    pub representation: Representation,
    /// Added triangles that may stay vertex-lit (None: 5% of the input).
    pub lightmap_threshold: Option<usize>,
    /// Texels per metre (None: from `lightmap_budget_texels`).
    pub lightmap_density: Option<f64>,
    /// Texel budget spread over the light-mapped area.
    pub lightmap_budget_texels: u64,
    /// Empty texels between charts.
    pub lightmap_gutter: u32,
    /// Largest page side.
    pub lightmap_max_page: u32,
    /// Charts join faces across vertex splits below this crease angle.
    pub lightmap_crease_deg: f64,
    /// The most texels light maps may take.
    pub lightmap_max_texels: u64,
    /// Rays per link of the light maps' shadow detail; 0 turns it off.
    pub lightmap_shadow_samples: usize,
}

/// How a surface carries its light.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Representation {
    /// Light maps where refinement added the most triangles.
    #[default]
    Auto,
    /// Vertex colours on the refined mesh.
    Vertex,
    /// Light maps over the input triangles.
    Lightmap,
}

/// Refinement below the input triangles (see `patchmesh::SplitRule`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PatchRefinement {
    /// BSP cuts across the minimum-area enclosing rectangle, with snapping.
    #[default]
    Bsp,
    /// Quadtree midpoints (keeps the input triangles' shapes).
    Regular,
    /// Input triangles are the finest elements.
    Off,
}

/// The solver's schedule (see `hrsolver::hierarchical::Schedule`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SolverSchedule {
    /// Refine, gather and push-pull once per iteration, lowering ε each time.
    #[default]
    Interleaved,
    /// Converge at each ε before lowering it.
    Scheduled,
}

impl Default for BakeSettings {
    fn default() -> Self {
        Self {
            cluster_compactness: 0.1,
            cluster_orientation: 1.0,
            cluster_balance: 0.3,
            ray_chunk_triangles: 1 << 18,
            ray_split_density: 32.0,
            solver_samples: 16,
            solver_sky_directions: 4,
            solver_epsilon: 1e-4,
            solver_schedule: SolverSchedule::Interleaved,
            solver_volume_clusters: true,
            solver_light_clusters: false,
            solver_final_gather_samples: 0,
            solver_misfit_weight: 0.0,
            solver_transport_passes: 0,
            solver_variation_refinement: 8.0,
            solver_memory_budget_mib: 16 << 10,
            solver_patches: PatchRefinement::Bsp,
            solver_patch_snap: 0.2,
            solver_patch_max_depth: 12,
            representation: Representation::Auto,
            lightmap_threshold: None,
            lightmap_density: None,
            lightmap_budget_texels: 1 << 20,
            lightmap_gutter: 4,
            lightmap_max_page: 2048,
            lightmap_crease_deg: 30.0,
            lightmap_max_texels: 1 << 26,
            lightmap_shadow_samples: 32,
        }
    }
}

/// A numeric setting's valid values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limit {
    /// The `[settings]` key.
    pub key: &'static str,
    /// Smallest valid value.
    pub min: f64,
    /// Largest valid value.
    pub max: f64,
    /// Whole numbers only.
    pub integer: bool,
}

impl Limit {
    const fn float(key: &'static str, min: f64, max: f64) -> Self {
        Limit {
            key,
            min,
            max,
            integer: false,
        }
    }

    const fn int(key: &'static str, min: f64, max: f64) -> Self {
        Limit {
            key,
            min,
            max,
            integer: true,
        }
    }

    /// The range as the module docs give it ("1 to 1024").
    pub fn range_text(&self) -> String {
        format!("{} to {}", number(self.min), number(self.max))
    }
}

/// A number as people write it: whole numbers in full, others plainly or
/// in exponent form when very small or large.
fn number(x: f64) -> String {
    if x.fract() == 0.0 && x.abs() < 1e12 {
        format!("{}", x as i64)
    } else if x.is_finite() && (1e-4..1e6).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// Every numeric setting's range (the module docs' table gives the same).
pub const LIMITS: &[Limit] = &[
    Limit::float("cluster_compactness", 0.0, 1000.0),
    Limit::float("cluster_orientation", 0.0, 1000.0),
    Limit::float("cluster_balance", 0.0, 1000.0),
    Limit::int("ray_chunk_triangles", 64.0, 4294967296.0),
    Limit::float("ray_split_density", 0.0, 1e9),
    Limit::int("solver_samples", 1.0, 1024.0),
    Limit::int("solver_sky_directions", 1.0, 64.0),
    Limit::float("solver_epsilon", 1e-9, 1.0),
    Limit::int("solver_final_gather_samples", 0.0, 1024.0),
    Limit::float("solver_misfit_weight", 0.0, 1000.0),
    Limit::int("solver_transport_passes", 0.0, 64.0),
    Limit::float("solver_variation_refinement", 0.0, 1000.0),
    Limit::int("solver_memory_budget_mib", 16.0, 16777216.0),
    Limit::float("solver_patch_snap", 0.0, 0.5),
    Limit::int("solver_patch_max_depth", 0.0, 30.0),
    Limit::int("lightmap_threshold", 0.0, 1e12),
    Limit::float("lightmap_density", 1e-12, 1e12),
    Limit::int("lightmap_budget_texels", 1024.0, 1073741824.0),
    Limit::int("lightmap_max_texels", 1024.0, 1073741824.0),
    Limit::int("lightmap_gutter", 0.0, 64.0),
    Limit::int("lightmap_max_page", 64.0, 16384.0),
    Limit::float("lightmap_crease_deg", 0.0, 180.0),
    Limit::int("lightmap_shadow_samples", 0.0, 1024.0),
];

/// A setting outside its range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{key} = {value}: {problem}")]
pub struct SettingError {
    /// The key (or, for a per-object override, `object 'NAME': KEY`).
    pub key: String,
    /// The value as given.
    pub value: String,
    /// What is wrong and what the range is.
    pub problem: String,
}

/// Checks one value of a numeric key against [`LIMITS`]. Keys without a
/// limit pass.
pub fn check_value(key: &str, value: f64) -> Result<(), SettingError> {
    let Some(limit) = LIMITS.iter().find(|l| l.key == key) else {
        return Ok(());
    };
    let what = if limit.integer { "an integer" } else { "a number" };
    let problem = if value.is_nan() {
        Some("not a number")
    } else if value.is_infinite() {
        Some("infinite")
    } else if limit.integer && value.fract() != 0.0 {
        Some("not a whole number")
    } else if value < limit.min {
        Some("too small")
    } else if value > limit.max {
        Some("too large")
    } else {
        None
    };
    match problem {
        None => Ok(()),
        Some(p) => Err(SettingError {
            key: key.to_string(),
            value: number(value),
            problem: format!("{p}: must be {what} from {}", limit.range_text()),
        }),
    }
}

impl BakeSettings {
    /// The numeric settings as (key, value) pairs, in [`LIMITS`] order.
    fn numeric(&self) -> Vec<(&'static str, Option<f64>)> {
        vec![
            ("cluster_compactness", Some(self.cluster_compactness)),
            ("cluster_orientation", Some(self.cluster_orientation)),
            ("cluster_balance", Some(self.cluster_balance)),
            ("ray_chunk_triangles", Some(self.ray_chunk_triangles as f64)),
            ("ray_split_density", Some(self.ray_split_density)),
            ("solver_samples", Some(self.solver_samples as f64)),
            ("solver_sky_directions", Some(self.solver_sky_directions as f64)),
            ("solver_epsilon", Some(self.solver_epsilon)),
            (
                "solver_final_gather_samples",
                Some(self.solver_final_gather_samples as f64),
            ),
            ("solver_misfit_weight", Some(self.solver_misfit_weight)),
            ("solver_transport_passes", Some(self.solver_transport_passes as f64)),
            ("solver_variation_refinement", Some(self.solver_variation_refinement)),
            ("solver_memory_budget_mib", Some(self.solver_memory_budget_mib as f64)),
            ("solver_patch_snap", Some(self.solver_patch_snap)),
            ("solver_patch_max_depth", Some(self.solver_patch_max_depth as f64)),
            ("lightmap_threshold", self.lightmap_threshold.map(|t| t as f64)),
            ("lightmap_density", self.lightmap_density),
            ("lightmap_budget_texels", Some(self.lightmap_budget_texels as f64)),
            ("lightmap_max_texels", Some(self.lightmap_max_texels as f64)),
            ("lightmap_gutter", Some(self.lightmap_gutter as f64)),
            ("lightmap_max_page", Some(self.lightmap_max_page as f64)),
            ("lightmap_crease_deg", Some(self.lightmap_crease_deg)),
            ("lightmap_shadow_samples", Some(self.lightmap_shadow_samples as f64)),
        ]
    }

    /// Checks every numeric setting against its range, and the light-map
    /// budget against `lightmap_max_texels`. (The texels a density needs
    /// depend on the scene: [`check_light_map_texels`].)
    pub fn check(&self) -> Result<(), SettingError> {
        for (key, value) in self.numeric() {
            if let Some(v) = value {
                check_value(key, v)?;
            }
        }
        if self.lightmap_budget_texels > self.lightmap_max_texels {
            return Err(SettingError {
                key: "lightmap_budget_texels".into(),
                value: self.lightmap_budget_texels.to_string(),
                problem: format!(
                    "more than lightmap_max_texels = {}: raise lightmap_max_texels, or lower the budget",
                    self.lightmap_max_texels
                ),
            });
        }
        Ok(())
    }
}

/// Checks that the light-map densities of `scene` (the global one and the
/// per-object overrides) stay within `lightmap_max_texels`. A chart takes
/// its world area times its density squared, but no more than a page
/// (`lightmap_max_page`², the atlas scales larger charts down), and charts
/// are unions of triangles, so Σ over the triangles of
/// min(area × density², page²) bounds what any charting allocates; objects
/// without a density share `lightmap_budget_texels`.
/// Objects that keep vertex colours (by `representation`, their own
/// override, or `forced` over everything) need none.
pub fn check_light_map_texels(scene: &crate::Scene, forced: Option<Representation>) -> Result<(), SettingError> {
    let st = &scene.settings;
    let mut texels = 0.0f64;
    let mut budgeted = false;
    let mut worst: Option<(f64, &str)> = None;
    let mut area_total = 0.0;
    for inst in scene.instances.iter().filter(|i| !i.overrides.exclude) {
        let representation = forced.or(inst.overrides.representation).unwrap_or(st.representation);
        if representation == Representation::Vertex {
            continue;
        }
        let density = inst.overrides.lightmap_density.map(f64::from).or(st.lightmap_density);
        let Some(d) = density else {
            budgeted = true;
            continue;
        };
        let mesh = &scene.meshes[inst.mesh as usize];
        area_total += mesh.world_area(inst.world_from_object);
        let page = (st.lightmap_max_page as f64).powi(2);
        let need: f64 = mesh
            .world_triangle_areas(inst.world_from_object)
            .map(|a| (a * d * d).min(page))
            .sum();
        texels += need;
        if inst.overrides.lightmap_density.is_some() && worst.is_none_or(|(w, _)| need > w) {
            worst = Some((need, inst.name.as_str()));
        }
    }
    if budgeted {
        texels += st.lightmap_budget_texels as f64;
    }
    let max = st.lightmap_max_texels as f64;
    if texels <= max {
        return Ok(());
    }
    let (key, value) = match (worst, st.lightmap_density) {
        (Some((w, name)), _) if st.lightmap_density.is_none() || w * 2.0 > texels => {
            let d = scene
                .instances
                .iter()
                .find(|i| i.name == name)
                .and_then(|i| i.overrides.lightmap_density)
                .map_or(0.0, f64::from);
            (format!("object '{name}': lightmap_density"), d)
        }
        (_, Some(d)) => ("lightmap_density".to_string(), d),
        _ => ("lightmap_density".to_string(), 0.0),
    };
    let fits = (max / area_total.max(1e-300)).sqrt();
    Err(SettingError {
        key,
        value: number(value),
        problem: format!(
            "light maps over {area_total:.4e} square units would need up to {texels:.3e} texels, more than lightmap_max_texels = {}; lower the density (about {} fits) or raise lightmap_max_texels",
            st.lightmap_max_texels,
            number((fits * 1e3).round() / 1e3)
        ),
    })
}

/// A named point on the speed/accuracy curve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Seconds on big scenes: a first look (ε 1e-2, 4 samples per link).
    Draft,
    /// ε 1e-3, 16 samples per link: where the curves bend.
    Preview,
    /// ε 3e-5, 16 samples, misfit weight 4, 4M light-map texels. (A final gather at the
    /// vertices bought nothing once vertices took their corner fields:
    /// what is left lies between the vertices, which a finer ε resolves.)
    Production,
}

impl Preset {
    /// Sets the accuracy settings of `s` to this preset's.
    pub fn apply(self, s: &mut BakeSettings) {
        let (eps, samples, gather, misfit, variation, texels, shadow) = match self {
            Preset::Draft => (1e-2, 4, 0, 0.0, 0.0, 1 << 18, 0),
            Preset::Preview => (1e-3, 16, 0, 0.0, 0.0, 1 << 20, 16),
            Preset::Production => (3e-5, 16, 0, 4.0, 0.0, 1 << 22, 32),
        };
        s.solver_epsilon = eps;
        s.solver_samples = samples;
        s.solver_final_gather_samples = gather;
        s.solver_misfit_weight = misfit;
        s.solver_variation_refinement = variation;
        s.lightmap_budget_texels = texels;
        s.lightmap_shadow_samples = shadow;
    }
}

/// A scene file's `[settings]` table: its `preset` (if any) applied to the
/// defaults first, then its own keys over them.
#[derive(Default)]
pub(crate) struct SettingsTable(pub(crate) BakeSettings);

impl<'de> Deserialize<'de> for SettingsTable {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut table = toml::Table::deserialize(d)?;
        // Ranges first, on the values as written: a negative or fractional
        // value for an integer key gets the range, not a type error.
        for (key, value) in &table {
            let v = match value {
                toml::Value::Integer(i) => *i as f64,
                toml::Value::Float(f) => *f,
                _ => continue,
            };
            check_value(key, v).map_err(D::Error::custom)?;
        }
        let mut base = BakeSettings::default();
        if let Some(p) = table.remove("preset") {
            Preset::deserialize(p)
                .map_err(|e| D::Error::custom(format!("preset: {e}")))?
                .apply(&mut base);
        }
        let mut merged = toml::Table::try_from(&base).map_err(D::Error::custom)?;
        merged.extend(table);
        let settings = BakeSettings::deserialize(toml::Value::Table(merged)).map_err(D::Error::custom)?;
        settings.check().map_err(D::Error::custom)?;
        Ok(SettingsTable(settings))
    }
}

#[cfg(test)]
mod preset_tests {
    use super::*;

    #[test]
    fn a_preset_sets_its_keys_and_the_file_keys_win() {
        let t: SettingsTable = toml::from_str("preset = \"draft\"\nsolver_samples = 9\n").unwrap();
        assert_eq!(t.0.solver_epsilon, 1e-2);
        assert_eq!(t.0.solver_samples, 9, "the file's own key wins");
        assert_eq!(t.0.lightmap_budget_texels, 1 << 18);
        assert_eq!(t.0.solver_misfit_weight, 0.0);
        assert_eq!(t.0.solver_variation_refinement, 0.0);
        let t: SettingsTable = toml::from_str("preset = \"production\"\n").unwrap();
        assert_eq!((t.0.solver_epsilon, t.0.solver_misfit_weight), (3e-5, 4.0));
        let t: SettingsTable = toml::from_str("lightmap_gutter = 6\n").unwrap();
        assert_eq!(t.0.solver_epsilon, BakeSettings::default().solver_epsilon);
        assert_eq!(t.0.lightmap_gutter, 6);
        let e = toml::from_str::<SettingsTable>("preset = \"fastest\"\n").err().unwrap();
        assert!(
            e.to_string().contains("preset") && e.to_string().contains("fastest"),
            "{e}"
        );
        let e = toml::from_str::<SettingsTable>("preset = \"draft\"\nbogus = 1\n")
            .err()
            .unwrap();
        assert!(e.to_string().contains("bogus"), "{e}");
    }
}

#[cfg(test)]
mod limit_tests {
    use super::*;

    /// A scene file with one triangle and `[settings]` line `setting`.
    fn load_with(dir: &std::path::Path, setting: &str) -> Result<crate::Scene, crate::SceneError> {
        std::fs::write(dir.join("t.obj"), "o tri\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        let path = dir.join("s.toml");
        std::fs::write(&path, format!("[[model]]\npath = \"t.obj\"\n[settings]\n{setting}\n")).unwrap();
        crate::load(&path)
    }

    #[test]
    fn every_setting_refuses_zero_negative_nan_infinite_and_huge_values_quickly() {
        let dir = std::env::temp_dir().join(format!("limits-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let values = [
            ("0", 0.0),
            ("-1", -1.0),
            ("-0.5", -0.5),
            ("nan", f64::NAN),
            ("inf", f64::INFINITY),
            ("-inf", f64::NEG_INFINITY),
            ("1e300", 1e300),
            ("9223372036854775807", 9.223372036854776e18),
            ("0.5", 0.5),
        ];
        let mut refused = 0;
        for limit in LIMITS {
            for (text, v) in values {
                let t = std::time::Instant::now();
                let r = load_with(&dir, &format!("{} = {text}", limit.key));
                let elapsed = t.elapsed();
                assert!(elapsed.as_secs_f64() < 1.0, "{} = {text}: {elapsed:?}", limit.key);
                let valid = v >= limit.min && v <= limit.max && (!limit.integer || v.fract() == 0.0);
                // The budget is also held to lightmap_max_texels (64M by default).
                let valid = valid && !(limit.key == "lightmap_budget_texels" && v > (1u64 << 26) as f64);
                match r {
                    Ok(_) => assert!(valid, "{} = {text} was accepted", limit.key),
                    Err(e) => {
                        assert!(!valid, "{} = {text} was refused: {e}", limit.key);
                        let m = e.to_string();
                        assert!(m.contains("s.toml"), "{m}");
                        assert!(m.contains(limit.key), "{m}");
                        if limit.key != "lightmap_budget_texels" || !(v > (1u64 << 26) as f64) || v > limit.max {
                            assert!(m.contains(&limit.range_text()), "{} = {text}: {m}", limit.key);
                        }
                        refused += 1;
                    }
                }
            }
        }
        // Most of the grid is outside the ranges.
        assert!(refused > LIMITS.len() * 5, "{refused}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_density_that_would_need_too_many_texels_says_how_many() {
        let dir = std::env::temp_dir().join(format!("texels-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // The triangle's area is 0.5: density d needs about d² / 2 texels,
        // up to one page. A one-triangle scene: at most one 2048² page.
        assert!(load_with(&dir, "lightmap_density = 1e6").is_ok());
        let e = load_with(&dir, "lightmap_density = 1e6\nlightmap_max_texels = 1048576")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("lightmap_density = 1000000") && e.contains("4.194e6 texels"),
            "{e}"
        );
        assert!(e.contains("lightmap_max_texels = 1048576"), "{e}");
        // Below the page size, area × density²: 0.5 × 1400² ≈ 980k fits.
        load_with(&dir, "lightmap_density = 1400\nlightmap_max_texels = 1048576").unwrap();
        load_with(&dir, "lightmap_density = 1500\nlightmap_max_texels = 1048576").unwrap_err();
        // Vertex colours need none.
        load_with(
            &dir,
            "lightmap_density = 1e6\nlightmap_max_texels = 1048576\nrepresentation = \"vertex\"",
        )
        .unwrap();
        let e = load_with(&dir, "lightmap_budget_texels = 100000000")
            .unwrap_err()
            .to_string();
        assert!(e.contains("lightmap_max_texels"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_module_docs_give_every_range() {
        let doc = include_str!("settings.rs");
        for l in LIMITS {
            let row = doc
                .lines()
                .find(|line| line.starts_with(&format!("//! | `{}` |", l.key)))
                .unwrap_or_else(|| panic!("{} has no row in the docs' table", l.key));
            assert!(
                row.contains(&l.range_text()),
                "{}: the docs' row lacks {}: {row}",
                l.key,
                l.range_text()
            );
        }
    }
}
