//! The loaders on real scenes written by others, and every hierarchy
//! validator on each of them.

mod common;

use facecluster::{ClusterParams, FaceClusters};
use scene::{Light, Scene, WarningKind};
use volbvh::{Aabb, VolumeHierarchy};

fn load(rel: &str) -> Scene {
    let p = common::scenes_dir().join(rel);
    scene::load(&p).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// Clusters every mesh and builds the volume hierarchy, validating both.
fn validate_hierarchies(s: &Scene) -> usize {
    let mut surface_boxes = Vec::new();
    for (mi, mesh) in s.meshes.iter().enumerate() {
        let fc = FaceClusters::build(
            &mesh.positions,
            &mesh.triangles,
            Some(&mesh.material_ids),
            &ClusterParams::default(),
        )
        .unwrap();
        fc.check_well_formed(&mesh.positions, &mesh.triangles, Some(&mesh.material_ids))
            .unwrap_or_else(|e| panic!("mesh {}: {e}", mesh.name));
        for inst in s.instances.iter().filter(|i| i.mesh as usize == mi) {
            for surf in &fc.surfaces {
                let obb = fc.obb(surf.root, &mesh.positions, &mesh.triangles);
                surface_boxes.push(Aabb::from_points(
                    obb.corners().map(|c| inst.world_from_object.transform_point3(c)),
                ));
            }
        }
    }
    let vh = VolumeHierarchy::build(&surface_boxes);
    vh.check_well_formed().unwrap();
    surface_boxes.len()
}

#[test]
fn bundled_cornell_box_has_measured_materials_and_its_light() {
    let s = scene::load(&common::root().join("fixtures/cornell-box/scene.toml")).unwrap();
    assert_eq!(s.instanced_triangle_count(), 36);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let light = s.materials.iter().find(|m| m.name == "light").unwrap();
    assert_eq!(light.emission.to_array(), [18.387, 10.9873, 2.75357]);
    let red = s.materials.iter().find(|m| m.name == "red").unwrap();
    assert!((red.diffuse.x - 0.570068).abs() < 1e-6);
    assert_eq!(s.cameras.len(), 1);
    assert!(s.sky.is_none(), "the box has its own light: no default sky");
    assert_eq!(validate_hierarchies(&s), 10);
}

#[test]
fn mcguire_cornell_boxes_load_with_ke_emission() {
    for name in [
        "CornellBox-Original",
        "CornellBox-Empty-CO",
        "CornellBox-Sphere",
        "CornellBox-Water",
        "CornellBox-Glossy",
    ] {
        let s = load(&format!("cornell-box-mcguire/{name}.obj"));
        let e = s
            .materials
            .iter()
            .find(|m| m.is_emissive())
            .unwrap_or_else(|| panic!("{name}: no emitter"));
        if name == "CornellBox-Original" {
            assert_eq!(e.emission.to_array(), [17.0, 12.0, 4.0], "{name}");
        }
        validate_hierarchies(&s);
    }
}

#[test]
fn gltf_emission_strength_multiplies_the_emissive_factor() {
    let s = load("gltf-blender-io-tests/14_emission_strength/14_emission_strength.gltf");
    let emissive: Vec<_> = s.materials.iter().filter(|m| m.is_emissive()).collect();
    assert!(emissive.len() >= 15, "{} emissive materials", emissive.len());
    assert!(
        emissive.iter().any(|m| m.emission.max_element() > 1.0),
        "strength > 1 must show in the radiance"
    );
    validate_hierarchies(&s);
}

#[test]
fn gltf_punctual_lights_vertex_colours_hierarchy_and_shared_meshes() {
    let s = load("gltf-blender-io-tests/24_animation_pointer/24_animation_pointer.gltf");
    assert_eq!(s.lights.len(), 4, "{:?}", s.lights);
    assert!(s.lights.iter().any(|l| matches!(l, Light::Spot { .. })));
    for l in &s.lights {
        if let Light::Spot {
            inner_cone,
            outer_cone,
            direction,
            ..
        } = l
        {
            assert!(inner_cone <= outer_cone);
            assert!((direction.length() - 1.0).abs() < 1e-5);
        }
    }
    let s = load("gltf-blender-io-tests/01_color_attribute/01_color_attribute.gltf");
    assert!(s.meshes.iter().any(|m| m.colors.is_some()));
    let s = load("gltf-blender-io-tests/02_shared_mesh/02_shared_mesh.gltf");
    assert!(
        s.instances.len() > s.meshes.len(),
        "{} instances of {} meshes",
        s.instances.len(),
        s.meshes.len()
    );
    validate_hierarchies(&s);
    let s = load("gltf-blender-io-tests/02_node_hierarchy/02_node_hierarchy.gltf");
    assert!(s.instances.iter().any(|i| i.world_from_object != glam::Mat4::IDENTITY));
    validate_hierarchies(&s);
    let s = load("gltf-khronos-small/SimpleMeshes/SimpleMeshes.gltf");
    assert!(s.instanced_triangle_count() >= 2);
    let s = load("gltf-khronos-small/BoxVertexColors/BoxVertexColors.gltf");
    assert!(s.meshes.iter().any(|m| m.colors.is_some()));
}

#[test]
fn cad_engine_instances_every_mesh_node() {
    let s = load("cad-2cylinder-engine-gltf/2CylinderEngine.glb");
    assert_eq!(s.meshes.len(), 29);
    assert!(s.instances.len() > s.meshes.len());
    // 121,496 instanced triangles before clean-up; the file has many zero-area ones.
    let n = s.instanced_triangle_count();
    assert!((100_000..=121_496).contains(&n), "{n}");
    let dropped: usize = s
        .warnings
        .iter()
        .filter_map(|w| match w.kind {
            WarningKind::DroppedDegenerate { count } => Some(count),
            _ => None,
        })
        .sum();
    assert_eq!(s.unique_triangle_count() + dropped, 75_730 - count_duplicates(&s));
    assert!(s.warnings.iter().any(|w| w.kind == WarningKind::DefaultSky));
    validate_hierarchies(&s);
}

fn count_duplicates(s: &Scene) -> usize {
    s.warnings
        .iter()
        .filter_map(|w| match w.kind {
            WarningKind::DroppedDuplicate { count } => Some(count),
            _ => None,
        })
        .sum()
}

#[test]
fn sponza_loads_through_its_scene_file_with_texture_fallbacks() {
    let s = scene::load(&common::root().join("fixtures/sponza/scene.toml")).unwrap();
    let n = s.instanced_triangle_count();
    assert!((236_000..=236_809).contains(&n), "{n}");
    assert_eq!(
        s.materials.len(),
        28,
        "parts sharing the MTL files must share materials"
    );
    assert!(s.warnings.iter().any(|w| w.kind == WarningKind::MissingTexture));
    // Textured materials have Kd 0: the fallback must not leave them black.
    assert!(
        s.materials.iter().all(|m| m.diffuse.max_element() > 0.0),
        "a material is black"
    );
    assert!(s.sky.is_some() && s.lights.len() == 1);
    validate_hierarchies(&s);
}

#[test]
fn scanned_and_modelled_meshes_load_and_validate() {
    for (rel, tris) in [
        ("stanford-bunny/stanford-bunny.obj", 69_451),
        ("teapot/teapot.obj", 6_320),
        ("suzanne/suzanne.obj", 968),
    ] {
        let s = load(rel);
        let n = s.instanced_triangle_count();
        assert!(
            n <= tris && n + tris / 100 >= tris,
            "{rel}: {n} triangles, expected about {tris}"
        );
        validate_hierarchies(&s);
    }
}
