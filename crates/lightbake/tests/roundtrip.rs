//! The baked glTF reads back through the gltf crate with every attribute.

use lightbake::{
    read_scene_glb, write_glb, write_scene_glb, BakeOutputError, BakedCamera, BakedLight, BakedMaterial, BakedMesh,
    BakedPrimitive, BakedScene, ToneMapping,
};

fn quad(name: &str, offset: f32) -> BakedMesh {
    BakedMesh {
        name: name.into(),
        world_from_object: glam::Mat4::from_translation(glam::Vec3::new(offset, 0.0, 0.0)),
        positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
        normals: vec![[0.0, 0.0, 1.0]; 4],
        uvs: Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
        colors: vec![[0.1, 0.2, 0.3]; 4],
        radiosity: vec![[10.0, 20.0, 30.0]; 4],
        indices: vec![0, 1, 2, 0, 2, 3],
        primitives: vec![BakedPrimitive {
            material: 0,
            first: 0,
            count: 6,
            light_map: None,
        }],
        light_map_uvs: None,
    }
}

#[test]
fn attributes_and_transforms_round_trip() {
    let glb = write_glb(&[quad("a", 0.0), quad("b", 5.0)]).unwrap();
    let (doc, buffers, _) = gltf::import_slice(&glb).unwrap();
    assert_eq!(doc.meshes().len(), 2);
    let node = doc.nodes().nth(1).unwrap();
    assert_eq!(node.transform().matrix()[3][0], 5.0);
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    assert_eq!(reader.read_positions().unwrap().count(), 4);
    let colors: Vec<[f32; 3]> = reader.read_colors(0).unwrap().into_rgb_f32().collect();
    assert_eq!(colors[0], [0.1, 0.2, 0.3]);
    let rad = prim
        .attributes()
        .find(|(s, _)| matches!(s, gltf::Semantic::Extras(n) if n == "RADIOSITY"));
    assert!(rad.is_some(), "_RADIOSITY attribute present");
    assert_eq!(
        reader.read_indices().unwrap().into_u32().collect::<Vec<_>>(),
        vec![0, 1, 2, 0, 2, 3]
    );
}

#[test]
fn bad_meshes_are_typed_errors() {
    let mut m = quad("broken", 0.0);
    m.indices.push(9);
    m.indices.extend([0, 1]);
    assert!(matches!(write_glb(&[m]), Err(BakeOutputError::InvalidMesh { .. })));
    let mut m = quad("short", 0.0);
    m.colors.pop();
    assert!(matches!(write_glb(&[m]), Err(BakeOutputError::InvalidMesh { .. })));
    let mut m = quad("nan", 0.0);
    m.radiosity[0][0] = f32::NAN;
    assert!(write_glb(&[m]).is_err());
    // An empty bake is still a valid file.
    let glb = write_glb(&[]).unwrap();
    assert!(gltf::Gltf::from_slice(&glb).is_ok());
}

#[test]
fn read_glb_returns_what_write_glb_wrote() {
    let meshes = vec![quad("a", 0.0), quad("b", 5.0)];
    let glb = write_glb(&meshes).unwrap();
    assert_eq!(lightbake::read_glb(&glb).unwrap(), meshes);
}

#[test]
fn read_glb_refuses_other_bytes_without_panicking() {
    let glb = write_glb(&[quad("a", 0.0)]).unwrap();
    for cut in [0, 3, 12, 20, 40, glb.len() / 2, glb.len() - 1] {
        assert!(lightbake::read_glb(&glb[..cut]).is_err(), "cut at {cut}");
    }
    let mut flipped = glb.clone();
    flipped[30] ^= 0xff;
    let _ = lightbake::read_glb(&flipped);
}

fn scene() -> BakedScene {
    let mut a = quad("a", 0.0);
    a.primitives = vec![
        BakedPrimitive {
            material: 0,
            first: 0,
            count: 3,
            light_map: None,
        },
        BakedPrimitive {
            material: 1,
            first: 3,
            count: 3,
            light_map: None,
        },
    ];
    BakedScene {
        meshes: vec![a, quad("b", 5.0)],
        materials: vec![
            BakedMaterial {
                name: "matte".into(),
                specular: [0.0; 3],
                shininess: 1.0,
                diffuse: [0.5; 3],
                base_texture: None,
                base_mean: [1.0; 3],
            },
            BakedMaterial {
                name: "glossy".into(),
                specular: [0.5, 0.4, 0.3],
                shininess: 64.0,
                diffuse: [0.2, 0.3, 0.4],
                base_texture: None,
                base_mean: [1.0; 3],
            },
        ],
        lights: vec![
            BakedLight::Point {
                position: [1.0, 2.0, 3.0],
                intensity: [10.0, 5.0, 2.5],
            },
            BakedLight::Spot {
                position: [0.0, 4.0, 0.0],
                direction: [0.0, -1.0, 0.0],
                intensity: [3.0, 3.0, 3.0],
                inner_cone: 0.2,
                outer_cone: 0.5,
            },
            BakedLight::Directional {
                direction: [0.0, 0.0, -1.0],
                irradiance: [2.0, 2.0, 1.0],
            },
        ],
        cameras: vec![BakedCamera {
            name: "front".into(),
            position: [0.0, 1.0, 5.0],
            target: [0.0, 1.0, 0.0],
            up: [0.0, 1.0, 0.0],
            fov_y: 0.8,
            znear: Some(0.5),
            zfar: Some(40.0),
        }],
        tone_mapping: Some(ToneMapping {
            scale: 0.25,
            white: 3.0,
        }),
        textures: vec![],
        light_maps: vec![],
    }
}

fn close(a: [f32; 3], b: [f32; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
}

#[test]
fn a_whole_scene_round_trips_and_other_readers_see_it() {
    let s = scene();
    let glb = write_scene_glb(&s).unwrap();
    let back = read_scene_glb(&glb).unwrap();
    assert_eq!(back.meshes, s.meshes);
    assert_eq!(back.materials, s.materials);
    assert_eq!(back.cameras.len(), 1);
    let (c, d) = (&back.cameras[0], &s.cameras[0]);
    assert!(c.name == d.name && c.position == d.position && c.target == d.target && c.fov_y == d.fov_y);
    assert!(close(c.up, d.up), "{:?}", c.up);
    assert_eq!((c.znear, c.zfar), (Some(0.5), Some(40.0)));
    assert_eq!(back.tone_mapping, s.tone_mapping);
    assert_eq!(back.lights.len(), 3);
    for (x, y) in back.lights.iter().zip(&s.lights) {
        match (x, y) {
            (
                BakedLight::Spot {
                    direction: d1,
                    intensity: i1,
                    ..
                },
                BakedLight::Spot {
                    direction: d2,
                    intensity: i2,
                    ..
                },
            )
            | (
                BakedLight::Directional {
                    direction: d1,
                    irradiance: i1,
                },
                BakedLight::Directional {
                    direction: d2,
                    irradiance: i2,
                },
            ) => assert!(close(*d1, *d2) && close(*i1, *i2), "{x:?} against {y:?}"),
            _ => assert_eq!(x, y),
        }
    }
    // The gltf crate sees two primitives, their materials, the lights and the camera.
    let (doc, _, _) = gltf::import_slice(&glb).unwrap();
    let prims: Vec<_> = doc.meshes().next().unwrap().primitives().collect();
    assert_eq!(prims.len(), 2);
    assert_eq!(prims[1].material().index(), Some(1));
    assert_eq!(doc.lights().map(|l| l.count()), Some(3));
    assert_eq!(doc.cameras().count(), 1);
}

#[test]
fn primitives_must_be_whole_triangles_with_known_materials() {
    let mut s = scene();
    s.meshes[0].primitives[1].count = 4;
    assert!(matches!(write_scene_glb(&s), Err(BakeOutputError::InvalidMesh { .. })));
    let mut s = scene();
    s.meshes[0].primitives[1].material = 7;
    assert!(matches!(write_scene_glb(&s), Err(BakeOutputError::InvalidMesh { .. })));
}
