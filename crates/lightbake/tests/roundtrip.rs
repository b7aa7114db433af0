//! The baked glTF reads back through the gltf crate with every attribute.

use lightbake::{write_glb, BakeOutputError, BakedMesh};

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
