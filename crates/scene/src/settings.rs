//! Bake settings carried by a scene file's `[settings]` table.
//!
//! | key | type | default | meaning |
//! |---|---|---|---|
//! | `cluster_compactness` | float ≥ 0 | 0.1 | k in the face-cluster cost: weight of the compactness term against planarity |
//! | `cluster_orientation` | float ≥ 0 | 1.0 | weight of the orientation term (how much normals may cancel inside a cluster) |
//! | `cluster_balance` | float ≥ 0 | 0.3 | weight of the area term that keeps the hierarchy shallow |
//! | `solver_samples` | integer ≥ 1 | 16 | sample pairs (and visibility rays) per link |
//! | `solver_epsilon` | float > 0 | 1e-4 | final refinement threshold, as a fraction of the power the scene receives |
//! | `solver_schedule` | `"interleaved"` or `"scheduled"` | interleaved | refine every iteration while lowering ε, or converge fully at each ε before lowering it |
//! | `solver_volume_clusters` | bool | true | start from the volume-cluster root's self-link (false: one initial link per pair of surfaces, quadratic; for comparison) |
//! | `solver_final_gather_samples` | integer | 0 | rays per link for a final gather at every output vertex after the solve (0: off; 4 is a good start, costs vertices × links reaching them × samples rays) |
//! | `solver_memory_budget_mib` | integer ≥ 1 | 16384 | refinement stops (and the report says so) once the solver's elements and links would take more |
//! | `solver_patches` | `"bsp"`, `"regular"` or `"off"` | bsp | refinement below the input triangles at shadow boundaries and near lights: BSP cuts across each patch's minimum-area rectangle, quadtree midpoints (for comparison), or none |
//! | `solver_patch_snap` | float in [0, 0.5] | 0.2 | BSP cuts move onto a boundary vertex within this fraction of the patch's long side (fewer t-vertices) |
//! | `solver_patch_max_depth` | integer | 12 | most cuts below one input triangle (up to 2^depth patches) |
//! | `representation` | `"auto"`, `"vertex"` or `"lightmap"` | auto | how surfaces carry their light: vertex colours on the refined mesh, or light maps over the input triangles; auto turns the surfaces refinement added most triangles to into light maps until fewer than `lightmap_threshold` added triangles remain |
//! | `lightmap_threshold` | integer | 5% of the input triangles | added triangles that may stay in vertex-lit surfaces (auto) |
//! | `lightmap_density` | float > 0 | from the budget | light-map texels per metre (per-object `lightmap_density` overrides) |
//! | `lightmap_budget_texels` | integer ≥ 1024 | 1048576 | texels spread evenly over the light-mapped area when no density is set |
//! | `lightmap_gutter` | integer ≤ 64 | 4 | empty texels between charts |
//! | `lightmap_crease_deg` | float in [0, 180] | 89 | where the mesh splits its vertices, charts join faces whose normals differ by less than this; at sharper creases the light map keeps the jump in radiosity (see `docs/atlas.md`) |
//! | `lightmap_max_page` | integer in 64..=16384 | 2048 | largest light-map page side; more pages beyond it |
//! | `ray_chunk_triangles` | integer ≥ 1 | 262144 | most triangles per bottom-level ray-casting BVH: smaller uses less memory while building, larger gives faster rays (see `docs/benchmarks.md`) |
//!
//! `preset = "draft" | "preview" | "production"` first sets the accuracy
//! keys to one of the points chosen from the measured trade curves
//! (`docs/trade.md`); keys the file sets itself win over the preset:
//!
//! | preset | `solver_epsilon` | `solver_samples` | `solver_final_gather_samples` | `lightmap_budget_texels` |
//! |---|---|---|---|---|
//! | `draft` | 1e-2 | 4 | 0 | 262144 |
//! | `preview` | 1e-3 | 16 | 0 | 1048576 |
//! | `production` | 1e-4 | 16 | 4 | 4194304 |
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
    /// Sample pairs per link (see `hrsolver::hierarchical::SolverSettings`).
    pub solver_samples: usize,
    /// Final refinement threshold ε, relative.
    pub solver_epsilon: f64,
    /// How refinement and iteration interleave.
    pub solver_schedule: SolverSchedule,
    /// Volume clusters as link end points above the surfaces.
    pub solver_volume_clusters: bool,
    /// Rays per link of the final gather at the vertices; 0 turns it off.
    pub solver_final_gather_samples: usize,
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
            solver_samples: 16,
            solver_epsilon: 1e-4,
            solver_schedule: SolverSchedule::Interleaved,
            solver_volume_clusters: true,
            solver_final_gather_samples: 0,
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
            lightmap_crease_deg: 89.0,
        }
    }
}

/// A named point on the speed/accuracy curve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Seconds on big scenes: a first look (ε 1e-2, 4 samples per link).
    Draft,
    /// ε 1e-3, 16 samples per link: where the curves bend.
    Preview,
    /// ε 1e-4, 16 samples, a final gather at the vertices, 4M light-map texels.
    Production,
}

impl Preset {
    /// Sets the accuracy settings of `s` to this preset's.
    pub fn apply(self, s: &mut BakeSettings) {
        let (eps, samples, gather, texels) = match self {
            Preset::Draft => (1e-2, 4, 0, 1 << 18),
            Preset::Preview => (1e-3, 16, 0, 1 << 20),
            Preset::Production => (1e-4, 16, 4, 1 << 22),
        };
        s.solver_epsilon = eps;
        s.solver_samples = samples;
        s.solver_final_gather_samples = gather;
        s.lightmap_budget_texels = texels;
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
        let mut base = BakeSettings::default();
        if let Some(p) = table.remove("preset") {
            Preset::deserialize(p)
                .map_err(|e| D::Error::custom(format!("preset: {e}")))?
                .apply(&mut base);
        }
        let mut merged = toml::Table::try_from(&base).map_err(D::Error::custom)?;
        merged.extend(table);
        BakeSettings::deserialize(toml::Value::Table(merged))
            .map(SettingsTable)
            .map_err(D::Error::custom)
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
