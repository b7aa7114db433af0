//! Light maps through the pipeline: the representation choice, the files,
//! and agreement between the light-mapped and the vertex-lit output of the
//! same solution.

mod common;

use std::collections::HashMap;
use std::path::PathBuf;

use bake::pipeline::{bake, bake_with_representation, SceneSource, Stage};

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lightmaps-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn cornell(file: &str) -> SceneSource {
    SceneSource::File(common::root().join("fixtures/cornell-box").join(file))
}

#[test]
fn the_light_mapped_cornell_box_agrees_with_its_vertex_colours() {
    let mapped_dir = out_dir("auto");
    let (_, report) = bake(&cornell("scene.toml"), Stage::Output, None, &mapped_dir).unwrap();
    let stats = report
        .output
        .as_ref()
        .unwrap()
        .light_maps
        .clone()
        .expect("auto light-maps the refined box");
    assert_eq!(stats.light_mapped, stats.surfaces.min(stats.light_mapped));
    // Of the box's 10 surfaces, two are not refined and the lamp is an
    // emitter: `auto` leaves emitters vertex-lit (their light barely
    // varies, and a light-mapped lamp bleeds into its atlas neighbours at
    // coarse mip levels). The other seven carry the refinement.
    assert_eq!((stats.surfaces, stats.light_mapped), (10, 7));
    assert!(
        stats.added_remaining > 0,
        "the lamp's refinement stays in vertex colours"
    );
    for f in ["baked.glb", "lightmap-0.exr", "lightmap-0.png", "atlas.png"] {
        assert!(mapped_dir.join(f).is_file(), "{f} written");
    }
    let mapped = lightbake::read_scene_glb(&std::fs::read(mapped_dir.join("baked.glb")).unwrap()).unwrap();
    assert_eq!(mapped.light_maps.len(), stats.pages.len());
    let triangles: usize = mapped.meshes.iter().map(|m| m.indices.len() / 3).sum();
    assert_eq!(
        triangles,
        36 + stats.added_remaining,
        "light maps carry the refinement at the input's triangle count (the lamp its own)"
    );

    let vertex_dir = out_dir("vertex");
    bake(&cornell("vertex.toml"), Stage::Output, None, &vertex_dir).unwrap();
    let vertex = lightbake::read_scene_glb(&std::fs::read(vertex_dir.join("baked.glb")).unwrap()).unwrap();
    assert!(vertex.light_maps.is_empty() && !vertex_dir.join("lightmap-0.exr").exists());
    // The maps read their own mesh's vertex radiosity at its vertices
    // (measured 0.10%). They differ from the vertex-lit bake's by the
    // shadow detail's change at the corners of triangles whose corners
    // stay, which light-mapped surfaces take and vertex-lit ones leave out
    // (measured 1.14%; 0.10% when it was lost).
    let (own, rel) = map_at_vertices(&mapped_dir, &mapped, &vertex);
    assert!(own < 0.002, "the light map and its own vertices disagree by {own}");
    assert!(
        (0.005..0.03).contains(&rel),
        "the light map and the vertex colours differ by {rel}"
    );

    // Without the detail the two are the same solution drawn two ways.
    let obj = common::root().join("fixtures/cornell-box/cornell_box.obj");
    let without = |name: &str, representation: &str| {
        let dir = out_dir(name);
        let text = format!(
            "[[model]]\npath = {:?}\n\n[settings]\nlightmap_shadow_samples = 0\nrepresentation = {representation:?}\n",
            obj.display().to_string()
        );
        std::fs::write(dir.join("scene.toml"), text).unwrap();
        bake(
            &SceneSource::File(dir.join("scene.toml")),
            Stage::Output,
            None,
            &dir.join("out"),
        )
        .unwrap();
        let glb = lightbake::read_scene_glb(&std::fs::read(dir.join("out/baked.glb")).unwrap()).unwrap();
        (dir.join("out"), glb)
    };
    let (mapped_dir, mapped) = without("auto-no-detail", "auto");
    let (_, vertex) = without("vertex-no-detail", "vertex");
    assert!(!mapped.light_maps.is_empty() && vertex.light_maps.is_empty());
    let (own, rel) = map_at_vertices(&mapped_dir, &mapped, &vertex);
    assert!(own < 0.002, "the light map and its own vertices disagree by {own}");
    assert!(rel < 0.002, "light map and vertex colours disagree by {rel}");
}

/// The linear page sampled at each light-mapped vertex of `mapped` (baked
/// into `dir`), against that vertex's own radiosity and against the same
/// vertex's in the vertex-lit bake `vertex`: the mean absolute
/// differences in luminance over the mean.
fn map_at_vertices(
    dir: &std::path::Path,
    mapped: &lightbake::BakedScene,
    vertex: &lightbake::BakedScene,
) -> (f64, f64) {
    // Vertex radiosity by (mesh name, position, normal) from the vertex-lit
    // bake (the blocks split their vertices per face: the normal tells them apart).
    type Key = (String, [u32; 3], [u32; 3]);
    let key = |name: &str, p: &[f32; 3], n: &[f32; 3]| -> Key {
        (name.to_string(), p.map(f32::to_bits), n.map(f32::to_bits))
    };
    let mut at: HashMap<Key, [f32; 3]> = HashMap::new();
    for m in &vertex.meshes {
        for ((p, n), b) in m.positions.iter().zip(&m.normals).zip(&m.radiosity) {
            at.insert(key(&m.name, p, n), *b);
        }
    }
    // The linear page, sampled at each light-mapped vertex. Charts do not
    // cross the blocks' creases (vertices split per face), so even corner
    // vertices read their own face's value.
    let exr = image::open(dir.join("lightmap-0.exr")).unwrap().into_rgb32f();
    let map = lightbake::lightmap::LightMap {
        width: exr.width(),
        height: exr.height(),
        texels: exr.pixels().map(|p| p.0).collect(),
        owner: vec![0; (exr.width() * exr.height()) as usize],
        covered: 0,
    };
    let lum = |b: [f32; 3]| 0.2126 * b[0] + 0.7152 * b[1] + 0.0722 * b[2];
    let (mut err, mut own_err, mut sum, mut n) = (0.0f64, 0.0f64, 0.0f64, 0);
    for m in mapped.meshes.iter().filter(|m| m.light_map_uvs.is_some()) {
        let name = m.name.trim_end_matches(" (light-mapped)").to_string();
        let uvs = m.light_map_uvs.as_ref().unwrap();
        for (k, p) in m.positions.iter().enumerate() {
            let want = at[&key(&name, p, &m.normals[k])];
            let got = map.sample(uvs[k]).to_array();
            err += (lum(got) - lum(want)).abs() as f64;
            own_err += (lum(got) - lum(m.radiosity[k])).abs() as f64;
            sum += lum(want) as f64;
            n += 1;
        }
    }
    assert!(n > 0, "no light-mapped vertices");
    let (own, rel) = (own_err / sum, err / sum);
    println!(
        "{n} light-mapped vertices: mean |map − own vertex| / mean = {own:.4}, |map − vertex-lit| / mean = {rel:.4}"
    );
    (own, rel)
}

#[test]
fn representation_vertex_everywhere_writes_no_light_maps_and_the_refined_mesh() {
    let dir = out_dir("forced");
    bake(&cornell("scene.toml"), Stage::Output, None, &dir).unwrap();
    assert!(dir.join("lightmap-0.exr").is_file() && dir.join("atlas.png").is_file());
    let (_, report) = bake_with_representation(
        &cornell("scene.toml"),
        Stage::Output,
        None,
        &dir,
        Some(scene::Representation::Vertex),
    )
    .unwrap();
    assert!(report.output.as_ref().unwrap().light_maps.is_none());
    // A light-mapped bake's pages in the same folder are gone: the folder
    // holds one bake.
    for f in ["lightmap-0.exr", "lightmap-0.png", "atlas.png"] {
        assert!(!dir.join(f).exists(), "{f} left from the earlier bake");
    }
    let baked = lightbake::read_scene_glb(&std::fs::read(dir.join("baked.glb")).unwrap()).unwrap();
    assert!(baked.light_maps.is_empty());
    let triangles: usize = baked.meshes.iter().map(|m| m.indices.len() / 3).sum();
    assert!(triangles > 36, "the refined mesh: {triangles} triangles");
}

/// `auto` light-maps the surfaces whose shadow detail found light varying
/// inside their triangles, however few triangles refinement added to them:
/// vertex colours would show the detail's corners only.
#[test]
fn auto_light_maps_the_surfaces_the_shadow_detail_resolves_inside_their_triangles() {
    let dir = out_dir("detail-choice");
    let obj = common::root().join("fixtures/cornell-box/cornell_box.obj");
    let scene_with = |name: &str, samples: u32| {
        let path = dir.join(name);
        // A threshold no refinement reaches: only the detail can choose.
        let text = format!(
            "[[model]]\npath = {:?}\n\n[settings]\nlightmap_threshold = 1000000000\nlightmap_shadow_samples = {samples}\n",
            obj.display().to_string()
        );
        std::fs::write(&path, text).unwrap();
        SceneSource::File(path)
    };
    let (_, with) = bake(&scene_with("with.toml", 8), Stage::Output, None, &dir.join("with")).unwrap();
    let solve = with.solve.as_ref().unwrap();
    assert!(solve.shadow_detail_points > 0, "{solve:?}");
    let stats = with
        .output
        .as_ref()
        .unwrap()
        .light_maps
        .clone()
        .expect("the detailed surfaces are light-mapped");
    assert!(
        stats.for_detail > 0 && stats.for_detail == stats.light_mapped,
        "{stats:?}"
    );
    assert!(stats.light_mapped < stats.surfaces, "{stats:?}");
    let (_, without) = bake(
        &scene_with("without.toml", 0),
        Stage::Output,
        None,
        &dir.join("without"),
    )
    .unwrap();
    assert!(
        without.output.as_ref().unwrap().light_maps.is_none(),
        "without the detail the threshold keeps every surface vertex-lit"
    );
}
