//! What each stage reads, as cache keys ([`crate::cache`]). A key lists
//! exactly the inputs and settings of its stage, so that:
//!
//! - a mesh's face clusters survive changes to transforms, materials,
//!   lights and every other mesh (they read the mesh's positions,
//!   triangles, per-triangle material ids and the clustering weights);
//! - the volume hierarchy reads the surfaces' clusters and where the
//!   instances are, not the materials or lights;
//! - the solution reads geometry, placement, reflectance and emission,
//!   lights, sky and the solver settings, not the cameras, the specular
//!   terms or the light-map settings;
//! - the light maps read the solution and the light-map settings;
//! - a mesh surface's charts read the mesh, its clusters and the chart limits.
//!
//! Cameras reach only the output assembly and the renders.

use rayon::prelude::*;
use scene::Scene;

use crate::cache::{Key, KeyBuilder};

/// Keys of one bake's stages.
#[derive(Clone, Debug)]
pub struct StageKeys {
    /// Face clusters, per mesh.
    pub meshes: Vec<Key>,
    /// The volume hierarchy.
    pub volumes: Key,
    /// The solution.
    pub solve: Key,
    /// The light maps (for a forced representation, if any).
    pub light_maps: Key,
}

/// The face-cluster key of `mesh` under the scene's clustering weights.
pub fn mesh_key(mesh: &scene::Mesh, settings: &scene::BakeSettings) -> Key {
    KeyBuilder::new("cluster")
        .f32s("positions", mesh.positions.iter().flat_map(|p| p.to_array()))
        .u32s("triangles", mesh.triangles.iter().flatten().copied())
        .u32s("material ids", mesh.material_ids.iter().copied())
        .debug("weights", &crate::pipeline::cluster_params(settings))
        .finish()
}

/// Every stage's key for `scene`; `force` is `--representation`.
pub fn stage_keys(scene: &Scene, force: Option<scene::Representation>) -> StageKeys {
    let st = &scene.settings;
    let meshes: Vec<Key> = scene.meshes.par_iter().map(|m| mesh_key(m, st)).collect();
    let mut v = KeyBuilder::new("volumes");
    for inst in &scene.instances {
        v.key("mesh", &meshes[inst.mesh as usize])
            .debug("placement", &(inst.world_from_object, inst.overrides.exclude));
    }
    let volumes = v.finish();
    let mut s = KeyBuilder::new("solve");
    s.key("volumes", &volumes);
    for inst in &scene.instances {
        s.debug("reflectance scale", &inst.overrides.reflectance_scale);
    }
    for m in &scene.materials {
        s.debug("material", &(m.diffuse, m.emission));
    }
    // The lights and settings as the solver receives them (the sky is one
    // of its lights), so that nothing it reads is left out.
    s.debug("lights", &crate::solve::light_inputs(scene)).debug(
        "solver",
        &(
            crate::solve::solver_settings(scene),
            st.ray_chunk_triangles,
            // Split boxes change which of two nearly equal hits on a
            // needle a ray reports (its f32 distance), so the solution too.
            st.ray_split_density.to_bits(),
            st.solver_final_gather_samples,
            // The shadow detail is computed with the solve (its spacing
            // does not follow the light maps' budget or density).
            st.lightmap_shadow_samples,
        ),
    );
    let solve = s.finish();
    let mut l = KeyBuilder::new("lightmaps");
    l.key("solve", &solve).debug("force", &force).debug(
        "settings",
        &(
            st.representation,
            st.lightmap_threshold,
            st.lightmap_density,
            st.lightmap_budget_texels,
            st.lightmap_gutter,
            st.lightmap_max_page,
            st.lightmap_crease_deg,
        ),
    );
    for inst in &scene.instances {
        l.debug(
            "object",
            &(inst.overrides.lightmap_density, inst.overrides.representation),
        );
    }
    StageKeys {
        meshes,
        volumes,
        solve,
        light_maps: l.finish(),
    }
}

/// The key of one mesh surface's charts under `limits`.
pub fn charts_key(mesh: &Key, surface: usize, limits: &atlas::ChartLimits) -> Key {
    KeyBuilder::new("charts")
        .key("mesh", mesh)
        .debug("surface", &surface)
        .debug("limits", limits)
        .finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Scene {
        scene::load(&crate::workspace_root().join("fixtures/cornell-box/scene.toml")).unwrap()
    }

    #[test]
    fn each_key_moves_with_its_own_inputs_only() {
        let base = scene();
        let k0 = stage_keys(&base, None);
        // A light changes the solution, not the clusters or volumes.
        let mut s = base.clone();
        s.materials.iter_mut().find(|m| m.is_emissive()).unwrap().emission *= 2.0;
        let k = stage_keys(&s, None);
        assert_eq!((k.meshes.clone(), k.volumes), (k0.meshes.clone(), k0.volumes));
        assert!(k.solve != k0.solve && k.light_maps != k0.light_maps);
        // A camera changes nothing a stage key covers.
        let mut s = base.clone();
        s.cameras.clear();
        let k = stage_keys(&s, None);
        assert!(k.solve == k0.solve && k.light_maps == k0.light_maps);
        // Light-map density: only the light maps.
        let mut s = base.clone();
        s.settings.lightmap_density = Some(33.0);
        let k = stage_keys(&s, None);
        assert!(k.solve == k0.solve && k.light_maps != k0.light_maps);
        // A transform: volumes and solution, not the clusters.
        let mut s = base.clone();
        s.instances[0].world_from_object *= glam::Mat4::from_translation(glam::Vec3::X * 1e-3);
        let k = stage_keys(&s, None);
        assert!(k.meshes == k0.meshes && k.volumes != k0.volumes && k.solve != k0.solve);
        // One vertex of one mesh: that mesh's clusters only.
        let mut s = base.clone();
        s.meshes[0].positions[0].x += 0.5;
        let k = stage_keys(&s, None);
        assert!(k.meshes[0] != k0.meshes[0]);
        assert!(k.meshes[1..] == k0.meshes[1..]);
        // Specular terms are render-time only.
        let mut s = base.clone();
        s.materials[0].specular = glam::Vec3::splat(0.5);
        assert!(stage_keys(&s, None).solve == k0.solve);
        // The solver's ε, and the misfit's weight in its error bound.
        let mut s = base.clone();
        s.settings.solver_epsilon *= 0.5;
        assert!(stage_keys(&s, None).solve != k0.solve);
        let mut s = base.clone();
        s.settings.solver_misfit_weight = 4.0;
        assert!(stage_keys(&s, None).solve != k0.solve);
        let mut s = base.clone();
        s.settings.solver_transport_passes = 4;
        assert!(stage_keys(&s, None).solve != k0.solve);
        let mut s = base;
        s.settings.solver_variation_refinement = 16.0;
        assert!(stage_keys(&s, None).solve != k0.solve);
    }
}
