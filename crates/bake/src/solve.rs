//! Stages 3–4 (solve), wired from the scene, the face clusters and the
//! ray-casting BVH: the scene-to-solver adapters (materials, lights,
//! visibility, placed surfaces, the volume tree), the solve with its
//! previews, and the [`Solution`] the output stage reads.

use std::collections::HashMap;
use std::time::Instant;

use crate::error::{Context, Result};
use facecluster::FaceClusters;
use glam::{DMat4, DVec3};
use hrsolver::hierarchical::{
    IterationStats, LightInput, MeshInput, RefinedSurface, Solver, SolverSettings, SurfaceInput, VolumeChild,
    VolumeTree,
};
use hrsolver::transfer::Visibility;
use scene::{Light, Scene, Sky};
use serde::{Deserialize, Serialize};
use volbvh::{Ray, RayScene};

use crate::output::{build_scene, build_scene_with, write_preview};

/// Visibility for the solver, by ray casting. Segments are shortened by a
/// fraction of their length at both ends so their own surfaces do not count.
pub struct RayVisibility<'a>(pub &'a RayScene);

impl Visibility for RayVisibility<'_> {
    fn visible(&self, a: DVec3, b: DVec3) -> bool {
        !self.0.occluded(&Ray::segment(a.as_vec3(), b.as_vec3(), 1e-4))
    }

    fn first_hit_is_back(&self, origin: DVec3, dir: DVec3, max: f64) -> Option<bool> {
        let ray = Ray {
            origin: origin.as_vec3(),
            direction: dir.as_vec3(),
            t_min: (max * 1e-6) as f32,
            t_max: max as f32,
        };
        self.0.intersect(&ray).map(|h| h.normal.dot(dir.as_vec3()) > 0.0)
    }
}

/// One iteration, as recorded in `report.json`: the solver's own record.
pub type IterationRecord = hrsolver::hierarchical::IterationStats;

/// Rays the energy audit's escape estimate casts: its noise is about
/// 1/√65536 ≈ 0.4% of the escaping share.
const AUDIT_RAYS: usize = 1 << 16;
/// Points the solve's error estimate measures its residual at, and rays
/// per partly visible link there (`Solver::residual_estimate`). Sponza
/// takes 0.4 s for 256 points and 1.5 s for 1,024, whose estimate is
/// within 3% of 256's (the Cornell box within 1%, the 2CylinderEngine 5%).
const RESIDUAL_POINTS: usize = 512;
const RESIDUAL_SAMPLES: usize = 4;

/// Solve statistics.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SolveStats {
    /// Surfaces placed in the solver.
    pub surfaces: usize,
    /// Non-geometric lights (point, spot, directional, sky).
    pub lights: usize,
    /// Links at the end.
    pub links: usize,
    /// Elements created.
    pub elements: usize,
    /// Rays cast.
    pub rays: u64,
    /// Iterations run.
    pub iterations: usize,
    /// Relative change of total power in the last iteration (the residual).
    pub final_residual: f64,
    /// The solver's estimate of the mean absolute error over the mean
    /// radiosity, from the solution's residual at uniform surface points
    /// (`residual.estimate`).
    pub final_error_estimate: f64,
    /// Every link's error bound summed, over the total power, after the
    /// last iteration (`IterationStats::error_estimate`): a worst case, not
    /// an estimate of what a viewer sees.
    #[serde(default)]
    pub final_error_bound: f64,
    /// The residual behind `final_error_estimate`.
    #[serde(default)]
    pub residual: hrsolver::hierarchical::ResidualEstimate,
    /// Whether the link budget stopped refinement.
    pub budget_hit: bool,
    /// Refined links proven fully visible by a shaft test (their children cast no rays).
    pub shafts_proven: u64,
    /// Bytes the solver held at the end (elements, links, sampling tables).
    pub solver_bytes: usize,
    /// Stopped early on request (Ctrl-C): the solution is the best so far.
    pub interrupted: bool,
    /// Rays cast by the final gather (0 when it is off).
    pub final_gather_rays: u64,
    /// Seconds of the final gather.
    pub final_gather_seconds: f64,
    /// Lattice points of the light maps' shadow detail ([`crate::shadow`]).
    #[serde(default)]
    pub shadow_detail_points: u64,
    /// Rays its links cast.
    #[serde(default)]
    pub shadow_detail_rays: u64,
    /// Seconds it took.
    #[serde(default)]
    pub shadow_detail_seconds: f64,
    /// Per-iteration convergence record.
    pub convergence: Vec<IterationRecord>,
    /// Where the solution's light goes: emitted against absorbed, escaped
    /// and lost to back faces (`hrsolver::hierarchical::EnergyAudit`).
    #[serde(default)]
    pub energy: hrsolver::hierarchical::EnergyAudit,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Placed surfaces in solver order: (instance, surface index in its mesh).
pub fn placed_surfaces(scene: &Scene, clusters: &[FaceClusters]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (i, inst) in scene.instances.iter().enumerate() {
        if inst.overrides.exclude {
            continue;
        }
        for s in 0..clusters[inst.mesh as usize].surfaces.len() {
            out.push((i, s));
        }
    }
    out
}

/// What the solver (and the Monte Carlo reference) takes from material
/// `material` on instance `inst`: diffuse reflectance times the object's
/// reflectance scale, at most [`scene::MAX_REFLECTANCE`], and emitted
/// exitance (π × emitted radiance).
pub fn surface_material(scene: &Scene, inst: &scene::Instance, material: u32) -> (DVec3, DVec3) {
    let m = &scene.materials[material as usize];
    let rho = (m.diffuse.as_dvec3() * inst.overrides.reflectance_scale as f64)
        .min(DVec3::splat(scene::MAX_REFLECTANCE as f64));
    (rho, m.emission.as_dvec3() * std::f64::consts::PI)
}

/// The scene's point, spot and directional lights and sky as the solver's
/// (and the Monte Carlo reference's) light inputs.
pub fn light_inputs(scene: &Scene) -> Vec<LightInput> {
    let v = |x: glam::Vec3| x.as_dvec3();
    let mut out: Vec<LightInput> = scene
        .lights
        .iter()
        .map(|l| match l {
            Light::Point {
                position, intensity, ..
            } => LightInput::Point {
                position: v(*position),
                intensity: v(*intensity),
            },
            Light::Spot {
                position,
                direction,
                intensity,
                inner_cone,
                outer_cone,
                ..
            } => LightInput::Spot {
                position: v(*position),
                direction: v(*direction),
                intensity: v(*intensity),
                inner_cone: *inner_cone as f64,
                outer_cone: *outer_cone as f64,
            },
            Light::Directional {
                direction, irradiance, ..
            } => LightInput::Directional {
                direction: v(*direction),
                irradiance: v(*irradiance),
            },
        })
        .collect();
    match &scene.sky {
        Some(Sky::Uniform { radiance }) => out.push(LightInput::Sky {
            zenith: v(*radiance),
            horizon: v(*radiance),
            up: DVec3::Y,
        }),
        Some(Sky::Gradient { zenith, horizon, up }) => out.push(LightInput::Sky {
            zenith: v(*zenith),
            horizon: v(*horizon),
            up: v(*up).normalize_or(DVec3::Y),
        }),
        None => {}
    }
    out
}

/// The solved scene: per placed surface, per face `(face, area normal, radiosity)`.
pub struct Solution {
    /// `(instance, surface)` per solver surface.
    pub placed: Vec<(usize, usize)>,
    /// Face radiosities per solver surface.
    pub faces: Vec<Vec<(u32, DVec3, DVec3)>>,
    /// The radiosity at each face's corners and its open share, parallel
    /// to `faces` ([`Solver::face_corners`]).
    pub face_corners: Vec<Vec<([DVec3; 3], f64)>>,
    /// Per solver surface refined below its input triangles: the output
    /// mesh that replaces its faces.
    pub refined: Vec<Option<RefinedSurface>>,
    /// Final-gathered radiosity per `(instance, surface, input vertex)`,
    /// when the final gather ran; it replaces the face average there.
    pub gathered: Option<HashMap<(usize, usize, u32), DVec3>>,
    /// Per solver surface: shadow detail for the light maps, on the output
    /// triangles that take direct light through partly visible links
    /// ([`crate::shadow`]).
    pub detail: Vec<Vec<crate::shadow::TriangleDetail>>,
}

/// A final-gathered vertex value: `((instance, surface, vertex), radiosity)`.
type GatheredValue = ((usize, usize, u32), DVec3);

/// A finished solve as the cache stores it: the solution (the final
/// gather's values sorted by key) and the statistics of the run that made it.
#[derive(Clone, Serialize, Deserialize)]
pub struct CachedSolve {
    placed: Vec<(usize, usize)>,
    faces: Vec<Vec<(u32, DVec3, DVec3)>>,
    face_corners: Vec<Vec<([DVec3; 3], f64)>>,
    refined: Vec<Option<RefinedSurface>>,
    gathered: Option<Vec<GatheredValue>>,
    detail: Vec<Vec<crate::shadow::TriangleDetail>>,
    /// The statistics of the solve that computed it.
    pub stats: SolveStats,
}

impl CachedSolve {
    /// The cached form of `sol` and its statistics.
    pub fn new(sol: &Solution, stats: &SolveStats) -> Self {
        CachedSolve {
            placed: sol.placed.clone(),
            faces: sol.faces.clone(),
            face_corners: sol.face_corners.clone(),
            refined: sol.refined.clone(),
            gathered: sol.gathered.as_ref().map(|g| {
                let mut v: Vec<_> = g.iter().map(|(k, b)| (*k, *b)).collect();
                v.sort_unstable_by_key(|(k, _)| *k);
                v
            }),
            detail: sol.detail.clone(),
            stats: stats.clone(),
        }
    }

    /// Back to the solution and its statistics.
    pub fn into_parts(self) -> (Solution, SolveStats) {
        (
            Solution {
                placed: self.placed,
                faces: self.faces,
                face_corners: self.face_corners,
                refined: self.refined,
                gathered: self.gathered.map(|v| v.into_iter().collect()),
                detail: self.detail,
            },
            self.stats,
        )
    }
}

/// Light-map pages after drawing, filling and stitching (linear), with
/// their seam errors and the time they took: what the light-map cache holds.
#[derive(Clone, Serialize, Deserialize)]
pub struct CachedMaps {
    /// The pages.
    pub pages: Vec<lightbake::lightmap::LightMap>,
    /// Seam error (mean, max) before and after stitching.
    pub seams: ((f64, f64), (f64, f64)),
    /// Seconds it took.
    pub seconds: f64,
}

/// The solver's current solution (faces, and patches where refined).
fn solution_of(solver: &Solver, placed: &[(usize, usize)]) -> Solution {
    Solution {
        placed: placed.to_vec(),
        faces: (0..placed.len()).map(|s| solver.face_radiosity(s)).collect(),
        face_corners: (0..placed.len())
            .map(|s| {
                solver
                    .face_corners(s)
                    .into_iter()
                    .map(|c| (c.corners, c.live))
                    .collect()
            })
            .collect(),
        refined: (0..placed.len()).map(|s| solver.refined_surface(s)).collect(),
        gathered: None,
        detail: vec![Vec::new(); placed.len()],
    }
}

/// One output triangle: its input face, vertices (mesh indices; from the
/// mesh's vertex count on, the refined surface's new vertices), S, the
/// radiosity at its corners, and the share of it light can reach.
type OutTriangle = (u32, [u32; 3], DVec3, [DVec3; 3], f64);

impl Solution {
    /// The output triangles of solver surface `si`.
    pub(crate) fn triangles(&self, si: usize, mesh: &scene::Mesh) -> Vec<OutTriangle> {
        match &self.refined[si] {
            Some(r) => r
                .triangles
                .iter()
                .map(|t| (t.face, t.vertices, t.sum_normal, t.corners, t.live))
                .collect(),
            None => self.faces[si]
                .iter()
                .zip(&self.face_corners[si])
                .map(|(&(f, sn, _), &(c, live))| (f, mesh.triangles[f as usize], sn, c, live))
                .collect(),
        }
    }

    /// Object-space position of output vertex `v` of solver surface `si`.
    pub(crate) fn position(&self, si: usize, mesh: &scene::Mesh, v: u32) -> DVec3 {
        match (&self.refined[si], (v as usize).checked_sub(mesh.positions.len())) {
            (Some(r), Some(k)) => r.new_positions[k],
            _ => mesh.positions[v as usize].as_dvec3(),
        }
    }
}

/// Final gather at every output vertex: one point per (surface, vertex),
/// on the first face that holds it, with the area-weighted normal of its
/// faces on that surface.
fn gather_vertices(
    scene: &Scene,
    placed: &[(usize, usize)],
    sol: &Solution,
    solver: &Solver,
    samples: usize,
    vis: &RayVisibility,
) -> (HashMap<(usize, usize, u32), DVec3>, u64) {
    use hrsolver::hierarchical::GatherPoint;
    let mut keys = Vec::new();
    let mut points: Vec<GatherPoint> = Vec::new();
    for (si, &(inst, surf)) in placed.iter().enumerate() {
        let instance = &scene.instances[inst];
        let mesh = &scene.meshes[instance.mesh as usize];
        let xf = DMat4::from_cols_array(&instance.world_from_object.to_cols_array().map(|x| x as f64));
        let mut index: HashMap<u32, usize> = HashMap::new();
        for (f, vs, sn, _, _) in sol.triangles(si, mesh) {
            for v in vs {
                let i = *index.entry(v).or_insert_with(|| {
                    keys.push((inst, surf, v));
                    points.push(GatherPoint {
                        surface: si as u32,
                        face: f,
                        position: xf.transform_point3(sol.position(si, mesh, v)),
                        normal: DVec3::ZERO,
                    });
                    points.len() - 1
                });
                points[i].normal += sn;
            }
        }
    }
    // Rays only for links whose own rays disagreed (see final_gather_with):
    // the same answer on the Cornell box at a third of the time.
    let (b, rays) = solver.final_gather_with(&points, samples, vis, true);
    (keys.into_iter().zip(b).collect(), rays)
}

/// The pipeline's volume hierarchy (over the placed surfaces, in solver
/// order) as the solver's volume tree.
fn volume_tree(h: &volbvh::VolumeHierarchy) -> VolumeTree {
    let child = |r: volbvh::VolumeRef| match r {
        volbvh::VolumeRef::Cluster(i) => VolumeChild::Volume(i),
        volbvh::VolumeRef::Item(i) => VolumeChild::Surface(i),
    };
    VolumeTree {
        nodes: h.nodes.iter().map(|n| n.children.map(child)).collect(),
        root: h.root.map(child),
    }
}

/// The solver's settings for `scene`: the one place where the scene file's
/// solver settings become [`SolverSettings`]. The solve's cache key hashes
/// this value ([`crate::stagekeys`]), so a setting the solver receives
/// cannot be left out of the key.
pub fn solver_settings(scene: &Scene) -> SolverSettings {
    SolverSettings {
        samples: scene.settings.solver_samples,
        sky_directions: scene.settings.solver_sky_directions,
        epsilon: scene.settings.solver_epsilon,
        schedule: match scene.settings.solver_schedule {
            scene::SolverSchedule::Interleaved => hrsolver::hierarchical::Schedule::Interleaved,
            scene::SolverSchedule::Scheduled => hrsolver::hierarchical::Schedule::Scheduled,
        },
        volume_clusters: scene.settings.solver_volume_clusters,
        light_clusters: scene.settings.solver_light_clusters,
        max_bytes: scene.settings.solver_memory_budget_mib.max(1).saturating_mul(1 << 20),
        patches: match scene.settings.solver_patches {
            scene::PatchRefinement::Bsp => Some(patchmesh::SplitRule::Bsp {
                snap: scene.settings.solver_patch_snap,
            }),
            scene::PatchRefinement::Regular => Some(patchmesh::SplitRule::Regular),
            scene::PatchRefinement::Off => None,
        },
        patch_max_depth: scene.settings.solver_patch_max_depth,
        misfit_weight: scene.settings.solver_misfit_weight,
        transport_passes: scene.settings.solver_transport_passes,
        variation_refinement: scene.settings.solver_variation_refinement,
        ..Default::default()
    }
}

/// Stages 3–4: the hierarchical solve, over the pipeline's volume and
/// light hierarchies when given (else the solver builds its own).
/// `preview_dir`, when given, receives `iter-NNN.png` previews while solving:
/// after the first iteration and then at most every two seconds, or less
/// often where drawing one takes more than a tenth of that.
#[allow(clippy::too_many_arguments)]
pub fn solve(
    scene: &Scene,
    clusters: &[FaceClusters],
    rays: &RayScene,
    volumes: Option<&volbvh::VolumeHierarchy>,
    light_tree: Option<&volbvh::VolumeHierarchy>,
    progress: &dyn crate::progress::Progress,
    preview_dir: Option<&std::path::Path>,
    observer: Option<&crate::pipeline::Observer>,
) -> Result<(Solution, SolveStats)> {
    let t = Instant::now();
    let placed = placed_surfaces(scene, clusters);
    let meshes: Vec<MeshInput> = scene
        .meshes
        .iter()
        .zip(clusters)
        .map(|(m, c)| MeshInput {
            positions: &m.positions,
            triangles: &m.triangles,
            clusters: c,
        })
        .collect();
    let surfaces: Vec<SurfaceInput> = placed
        .iter()
        .map(|&(i, s)| {
            let inst = &scene.instances[i];
            let fc = &clusters[inst.mesh as usize];
            let (reflectance, emission) = surface_material(scene, inst, fc.surfaces[s].material);
            SurfaceInput {
                mesh: inst.mesh,
                surface: s as u32,
                world_from_object: DMat4::from_cols_array(&inst.world_from_object.to_cols_array().map(|x| x as f64)),
                reflectance,
                emission,
            }
        })
        .collect();
    let emits: Vec<bool> = surfaces.iter().map(|s| s.emission.max_element() > 0.0).collect();
    let lights = light_inputs(scene);
    let radius = scene
        .world_bounds()
        .map_or(1.0, |(lo, hi)| ((hi - lo).length() as f64 * 0.5).max(1e-30));
    let settings = solver_settings(scene);
    let vis = RayVisibility(rays);
    let n_lights = lights.len();
    let point_lights = crate::pipeline::point_lights(scene);
    let light_tree = light_tree
        .filter(|t| t.items.len() == point_lights.len())
        .map(|t| volume_tree(t).relabel(|k| point_lights[k as usize]));
    let mut solver = Solver::with_trees(
        meshes,
        surfaces,
        volumes.map(volume_tree),
        lights,
        light_tree,
        radius,
        settings,
        &vis,
    )
    .context("the volume or light hierarchy does not match the scene")?;
    let steps = ((settings.epsilon_start / settings.epsilon).ln() / (1.0 / settings.epsilon_factor).ln())
        .ceil()
        .max(0.0) as u64
        + 3;
    let pb = crate::progress::task(progress, "solving", Some(steps), "iterations");
    let (mut done, mut total) = (0u64, steps);
    // When the last preview ended, and how long to wait after it: two
    // seconds, or nine times what it took to draw, so that previews take at
    // most a tenth of the solve (one of Sponza takes 0.45 s: every two
    // seconds, they were 13% of its solve).
    let mut last_preview: Option<(Instant, f64)> = None;
    let mut interrupted = false;
    while let Some(it) = solver.step(&vis) {
        let it: IterationStats = it;
        if done + 1 >= total {
            total += 1;
            progress.set_total(total);
        }
        done += 1;
        progress.advance(1);
        progress.note(&format!("{} links, change {:.1e}", it.links, it.change));
        if let Some(o) = observer {
            let partial = solution_of(&solver, &placed);
            o(crate::pipeline::Update::Solution {
                // The viewer shows it at the exposure the bake will choose.
                scene: Box::new(build_scene_with(scene, &partial, clusters, None, None, true).scene),
                iteration: solver.stats.iterations.len(),
                links: it.links,
            });
        }
        if let Some(dir) = preview_dir {
            if last_preview.is_none_or(|(t, wait)| t.elapsed().as_secs_f64() >= wait) {
                let drawn = Instant::now();
                let partial = solution_of(&solver, &placed);
                let name = format!("iter-{:03}.png", solver.stats.iterations.len());
                let partial = build_scene(scene, &partial, clusters);
                write_preview(scene, &partial, &dir.join(name), crate::render::Exposure::Auto)?;
                last_preview = Some((Instant::now(), (9.0 * drawn.elapsed().as_secs_f64()).max(2.0)));
            }
        }
        if crate::stop_requested() {
            interrupted = true;
            break;
        }
    }
    drop(pb);
    let mut solution = solution_of(&solver, &placed);
    let fg_samples = scene.settings.solver_final_gather_samples;
    let fg_start = Instant::now();
    let (gathered, fg_rays) = if fg_samples > 0 {
        let pb = crate::progress::task(progress, "final gather at the vertices", None, "");
        let (g, rays) = gather_vertices(scene, &placed, &solution, &solver, fg_samples, &vis);
        drop(pb);
        (Some(g), rays)
    } else {
        (None, 0)
    };
    let fg_seconds = fg_start.elapsed().as_secs_f64();
    let sd_start = Instant::now();
    let sd_samples = scene.settings.lightmap_shadow_samples;
    let (detail, sd_rays) = if sd_samples > 0 && !interrupted {
        let pb = crate::progress::task(progress, "shadow detail for the light maps", None, "");
        let d = crate::shadow::compute(scene, &mut solution, &solver, &emits, sd_samples, &vis);
        drop(pb);
        d
    } else {
        (vec![Vec::new(); placed.len()], 0)
    };
    solution.detail = detail;
    let sd_seconds = sd_start.elapsed().as_secs_f64();
    let st = &solver.stats;
    let energy = solver.energy_audit(&vis, AUDIT_RAYS);
    let residual = solver.residual_estimate(RESIDUAL_POINTS, RESIDUAL_SAMPLES, &vis);
    let stats = SolveStats {
        surfaces: placed.len(),
        lights: n_lights,
        links: solver.link_count(),
        elements: solver.element_count(),
        rays: st.rays,
        iterations: st.iterations.len(),
        final_residual: st.iterations.last().map_or(0.0, |i| i.change),
        final_error_estimate: residual.estimate,
        final_error_bound: st.iterations.last().map_or(0.0, |i| i.error_estimate),
        residual,
        budget_hit: st.budget_hit,
        shafts_proven: st.shafts_proven,
        solver_bytes: solver.memory_bytes(),
        interrupted,
        final_gather_rays: fg_rays,
        final_gather_seconds: fg_seconds,
        shadow_detail_points: solution.detail.iter().flatten().map(|d| d.delta.len() as u64).sum(),
        shadow_detail_rays: sd_rays,
        shadow_detail_seconds: sd_seconds,
        energy,
        convergence: st.iterations.clone(),
        seconds: t.elapsed().as_secs_f64(),
    };
    Ok((
        {
            solution.gathered = gathered;
            solution
        },
        stats,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scene file's defaults and the solver's are written in two
    /// crates (`scene` may not depend on the solver): a scene with every
    /// setting left out solves with exactly `SolverSettings::default()`.
    #[test]
    fn the_scene_files_solver_defaults_are_the_solvers() {
        let mut scene = Scene::default();
        assert_eq!(solver_settings(&scene), SolverSettings::default());
        // And a setting that differs is seen.
        scene.settings.solver_epsilon *= 2.0;
        assert_ne!(solver_settings(&scene), SolverSettings::default());
    }
}
