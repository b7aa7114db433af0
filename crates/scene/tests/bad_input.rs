//! Each kind of bad input gets its own clear error or a counted warning.

use std::path::PathBuf;

use scene::{SceneError, WarningKind};

struct Dir(PathBuf);
impl Dir {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("scene-bad-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Dir(d)
    }
    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}
impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

const QUAD: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n";

#[test]
fn nan_coordinates_are_rejected_naming_file_object_and_vertex() {
    let d = Dir::new("nan");
    let p = d.file("nan.obj", "o panel\nv 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n");
    let e = scene::load(&p).unwrap_err();
    assert!(matches!(e, SceneError::NonFiniteCoordinate { vertex: 1, .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("nan.obj") && msg.contains("panel") && msg.contains("vertex 1"),
        "{msg}"
    );
    let p = d.file("inf.obj", "o panel\nv 0 0 0\nv 1 inf 0\nv 0 1 0\nf 1 2 3\n");
    assert!(matches!(scene::load(&p), Err(SceneError::NonFiniteCoordinate { .. })));
}

#[test]
fn out_of_range_indices_are_rejected() {
    let d = Dir::new("oob");
    let p = d.file("oob.obj", &format!("o a\n{QUAD}f 1 2 9\n"));
    let e = scene::load(&p).unwrap_err();
    assert!(e.to_string().contains("oob.obj"), "{e}");
    assert!(
        matches!(e, SceneError::IndexOutOfRange { .. } | SceneError::Malformed { .. }),
        "{e:?}"
    );
}

#[test]
fn negative_emission_is_rejected_naming_the_material() {
    let d = Dir::new("neg");
    d.file("m.mtl", "newmtl hot\nKd 0.5 0.5 0.5\nKe 1 -2 1\n");
    let p = d.file("neg.obj", &format!("mtllib m.mtl\no a\nusemtl hot\n{QUAD}f 1 2 3 4\n"));
    let e = scene::load(&p).unwrap_err();
    assert!(matches!(e, SceneError::NegativeEmission { .. }), "{e}");
    assert!(e.to_string().contains("hot"), "{e}");
    // A scene-file light with negative intensity too.
    let t = d.file(
        "s.toml",
        "[[model]]\npath = \"neg2.obj\"\n[[light]]\nkind = \"point\"\nname = \"bulb\"\nposition = [0,1,0]\nintensity = [1,-1,1]\n",
    );
    d.file("neg2.obj", &format!("o a\n{QUAD}f 1 2 3 4\n"));
    let e = scene::load(&t).unwrap_err();
    assert!(
        matches!(e, SceneError::NegativeEmission { .. }) && e.to_string().contains("bulb"),
        "{e}"
    );
}

#[test]
fn degenerate_and_duplicate_triangles_are_dropped_and_counted() {
    let d = Dir::new("degen");
    // Triangle 2 repeats vertex 1, triangle 3 is collinear, 4 and 5 duplicate 1 (5 with other winding).
    let p = d.file(
        "d.obj",
        "o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 1 3\nf 1 2 4\nf 1 2 3\nf 3 2 1\n",
    );
    let s = scene::load(&p).unwrap();
    assert_eq!(s.instanced_triangle_count(), 1);
    let kinds: Vec<_> = s.warnings.iter().map(|w| w.kind.clone()).collect();
    assert!(
        kinds.contains(&WarningKind::DroppedDegenerate { count: 2 }),
        "{kinds:?}"
    );
    assert!(kinds.contains(&WarningKind::DroppedDuplicate { count: 2 }), "{kinds:?}");
    // Slivers are kept: aspect ratio 1e6 is valid geometry.
    let p = d.file("s.obj", "o a\nv 0 0 0\nv 1 0 0\nv 0.5 0.000001 0\nf 1 2 3\n");
    assert_eq!(scene::load(&p).unwrap().instanced_triangle_count(), 1);
}

#[test]
fn reflectance_of_one_or_more_is_clamped_with_a_warning() {
    let d = Dir::new("refl");
    d.file("m.mtl", "newmtl white\nKd 1 1.2 0.5\n");
    let p = d.file("r.obj", &format!("mtllib m.mtl\no a\nusemtl white\n{QUAD}f 1 2 3 4\n"));
    let s = scene::load(&p).unwrap();
    let m = s.materials.iter().find(|m| m.name == "white").unwrap();
    assert_eq!(m.diffuse.to_array(), [0.99, 0.99, 0.5]);
    let w = s
        .warnings
        .iter()
        .find(|w| w.kind == WarningKind::ClampedReflectance)
        .unwrap();
    assert!(w.message.contains("cannot converge") && w.object == "white", "{w}");
}

#[test]
fn a_scene_without_light_gets_a_default_sky_and_a_warning() {
    let d = Dir::new("sky");
    let p = d.file("dark.obj", &format!("o a\n{QUAD}f 1 2 3 4\n"));
    let s = scene::load(&p).unwrap();
    assert!(s.sky.is_some());
    assert!(s.warnings.iter().any(|w| w.kind == WarningKind::DefaultSky));
}

#[test]
fn missing_mtl_and_texture_fall_back_with_warnings() {
    let d = Dir::new("miss");
    let p = d.file(
        "m.obj",
        &format!("mtllib nowhere.mtl\no a\nusemtl x\n{QUAD}f 1 2 3 4\n"),
    );
    let s = scene::load(&p).unwrap();
    let w = s
        .warnings
        .iter()
        .find(|w| w.kind == WarningKind::MissingMaterialLibrary)
        .unwrap();
    assert!(w.message.contains("nowhere.mtl"), "{w}");
    assert!((s.materials[0].diffuse.x - scene::DEFAULT_ALBEDO).abs() < 1e-6);

    d.file("t.mtl", "newmtl tex\nKd 0 0 0\nmap_Kd gone.png\n");
    let p = d.file("t.obj", &format!("mtllib t.mtl\no a\nusemtl tex\n{QUAD}f 1 2 3 4\n"));
    let s = scene::load(&p).unwrap();
    assert!(s
        .warnings
        .iter()
        .any(|w| w.kind == WarningKind::MissingTexture && w.message.contains("gone.png")));
    assert_eq!(
        s.materials[0].diffuse.x,
        scene::DEFAULT_ALBEDO,
        "Kd 0 with a missing map falls back to grey"
    );
}

#[test]
fn texture_mean_becomes_the_reflectance() {
    let d = Dir::new("tex");
    let img = image::RgbaImage::from_fn(4, 4, |x, _| {
        if x < 2 {
            image::Rgba([255, 255, 255, 255])
        } else {
            image::Rgba([0, 0, 0, 255])
        }
    });
    img.save(d.0.join("half.png")).unwrap();
    d.file("t.mtl", "newmtl tex\nKd 0.8 0.8 0.8\nmap_Kd half.png\n");
    let p = d.file("t.obj", &format!("mtllib t.mtl\no a\nusemtl tex\n{QUAD}f 1 2 3 4\n"));
    let s = scene::load(&p).unwrap();
    let m = &s.materials[0];
    assert!((m.diffuse.x - 0.4).abs() < 1e-5, "{}", m.diffuse);
    assert!(m.base_color_texture.is_some());
    assert_eq!(s.textures[0].width, 4);
}

#[test]
fn scene_file_errors_name_the_key_and_overrides_apply() {
    let d = Dir::new("toml");
    d.file(
        "a.obj",
        &format!("o floor\n{QUAD}f 1 2 3 4\no wall\nv 0 0 1\nv 1 0 1\nv 1 1 1\nf 5 6 7\n"),
    );
    let p = d.file("bad.toml", "[[model]]\npath = \"a.obj\"\nscael = 2\n");
    let e = scene::load(&p).unwrap_err();
    assert!(
        e.to_string().contains("scael") && e.to_string().contains("bad.toml"),
        "{e}"
    );
    let p = d.file(
        "ok.toml",
        "[[model]]\npath = \"a.obj\"\ntransform = { scale = 2.0, translate = [0, 0, 10] }\n[sky]\nkind = \"uniform\"\nradiance = [1, 1, 1]\n\
         [[object]]\nname = \"wall\"\nexclude = true\n[[object]]\nname = \"fl*\"\nreflectance_scale = 0.5\nlightmap_density = 40\n[[object]]\nname = \"nothing\"\nexclude = true\n",
    );
    let s = scene::load(&p).unwrap();
    let floor = s.instances.iter().find(|i| i.name == "floor").unwrap();
    assert_eq!(floor.overrides.reflectance_scale, 0.5);
    assert_eq!(floor.overrides.lightmap_density, Some(40.0));
    assert!(s.instances.iter().find(|i| i.name == "wall").unwrap().overrides.exclude);
    assert_eq!(s.instanced_triangle_count(), 2);
    let (lo, hi) = s.world_bounds().unwrap();
    assert_eq!((lo.z, hi.x), (10.0, 2.0));
    assert!(s
        .warnings
        .iter()
        .any(|w| w.kind == WarningKind::UnmatchedOverride && w.object == "nothing"));
}

#[test]
fn huge_and_tiny_scales_load_unchanged() {
    let d = Dir::new("scale");
    for (name, k) in [("tiny.obj", 1e-6f32), ("huge.obj", 1e6)] {
        let text = format!("o a\nv 0 0 0\nv {k} 0 0\nv 0 {k} 0\nf 1 2 3\n");
        let s = scene::load(&d.file(name, &text)).unwrap();
        assert_eq!(s.instanced_triangle_count(), 1, "{name}");
        assert_eq!(s.meshes[0].positions[1].x, k);
    }
}

#[test]
fn unsupported_files_and_missing_files_are_clear_errors() {
    let d = Dir::new("fmt");
    let p = d.file("model.fbx", "binary");
    assert!(matches!(scene::load(&p), Err(SceneError::UnsupportedFormat { .. })));
    let e = scene::load(&d.0.join("absent.obj")).unwrap_err();
    assert!(
        matches!(e, SceneError::Io { .. }) && e.to_string().contains("absent.obj"),
        "{e}"
    );
}

#[test]
fn gltf_indices_of_a_float_type_are_an_error_not_a_panic() {
    // Regression (fuzzing): the gltf crate's reader hits `unreachable!` on
    // index accessors that are not unsigned integers.
    let d = Dir::new("gltfidx");
    let bin: Vec<u8> = [0f32, 0., 0., 1., 0., 0., 0., 1., 0.]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .chain([0f32, 1., 2.].iter().flat_map(|x| x.to_le_bytes()))
        .collect();
    std::fs::write(d.0.join("b.bin"), &bin).unwrap();
    let gltf = r#"{"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],
      "meshes":[{"primitives":[{"attributes":{"POSITION":0},"indices":1}]}],
      "buffers":[{"uri":"b.bin","byteLength":48}],
      "bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":12}],
      "accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]},
                   {"bufferView":1,"componentType":5126,"count":3,"type":"SCALAR"}]}"#;
    let p = d.file("idx.gltf", gltf);
    let e = scene::load(&p).unwrap_err();
    assert!(matches!(e, SceneError::Malformed { .. }), "{e:?}");
    assert!(e.to_string().contains("indices"), "{e}");
}
