//! Stage 5 of the light baker: the baked output.
//!
//! [`write_glb`] turns plain per-vertex data into a binary glTF 2.0 file:
//! - `COLOR_0` (VEC3 float): the tone-mapped colour, display-linear, so any
//!   glTF viewer shows the lighting (viewers apply the sRGB transfer when
//!   they write the framebuffer). Materials are `KHR_materials_unlit` with
//!   a white base colour, so nothing else changes the colour.
//! - `_RADIOSITY` (VEC3 float): linear radiosity per RGB channel before tone
//!   mapping, π × outgoing radiance, in the scene's units. Emitters carry
//!   their own emission plus what they reflect.
//! - `POSITION`, `NORMAL` and `TEXCOORD_0` (when present), and u32 indices.
//!
//! Each [`BakedMesh`] becomes one mesh and one node with its transform.
//! The crate knows nothing of the solver: it takes arrays.
//!
//! ```
//! use lightbake::{write_glb, BakedMesh};
//! let mesh = BakedMesh {
//!     name: "quad".into(),
//!     world_from_object: glam::Mat4::IDENTITY,
//!     positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
//!     normals: vec![[0.0, 0.0, 1.0]; 4],
//!     uvs: None,
//!     colors: vec![[0.5, 0.5, 0.5]; 4],
//!     radiosity: vec![[1.0, 1.0, 1.0]; 4],
//!     indices: vec![0, 1, 2, 0, 2, 3],
//! };
//! let glb = write_glb(&[mesh]).unwrap();
//! assert_eq!(&glb[0..4], b"glTF");
//! ```
#![deny(missing_docs)]

use serde_json::{json, Value};

/// One output mesh: vertex arrays of equal length and a triangle list.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedMesh {
    /// Node and mesh name.
    pub name: String,
    /// The node's transform.
    pub world_from_object: glam::Mat4,
    /// Object-space positions.
    pub positions: Vec<[f32; 3]>,
    /// Unit normals.
    pub normals: Vec<[f32; 3]>,
    /// Optional `TEXCOORD_0`.
    pub uvs: Option<Vec<[f32; 2]>>,
    /// Tone-mapped, display-linear colours in [0, 1].
    pub colors: Vec<[f32; 3]>,
    /// Linear radiosity per channel.
    pub radiosity: Vec<[f32; 3]>,
    /// Triangles, three indices each.
    pub indices: Vec<u32>,
}

/// Why a mesh could not be written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BakeOutputError {
    /// Vertex arrays differ in length, or an index is out of range.
    #[error("mesh '{mesh}': {problem}")]
    InvalidMesh {
        /// The mesh.
        mesh: String,
        /// What is wrong.
        problem: String,
    },
    /// Bytes that are not a GLB this crate wrote.
    #[error("not a baked GLB: {0}")]
    InvalidFile(String),
}

fn check(m: &BakedMesh) -> Result<(), BakeOutputError> {
    let n = m.positions.len();
    let bad = |problem: String| BakeOutputError::InvalidMesh {
        mesh: m.name.clone(),
        problem,
    };
    if m.normals.len() != n
        || m.colors.len() != n
        || m.radiosity.len() != n
        || m.uvs.as_ref().is_some_and(|u| u.len() != n)
    {
        return Err(bad("vertex arrays have different lengths".into()));
    }
    if !m.indices.len().is_multiple_of(3) {
        return Err(bad("index count is not a multiple of 3".into()));
    }
    if let Some(&i) = m.indices.iter().find(|&&i| i as usize >= n) {
        return Err(bad(format!("index {i} out of range for {n} vertices")));
    }
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    if !m.positions.iter().all(|p| finite(p))
        || !m.radiosity.iter().all(|p| finite(p))
        || !m.colors.iter().all(|p| finite(p))
    {
        return Err(bad("non-finite vertex data".into()));
    }
    Ok(())
}

struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Builder {
    fn push_view(&mut self, bytes: &[u8], target: u32) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.views
            .push(json!({"buffer": 0, "byteOffset": offset, "byteLength": bytes.len(), "target": target}));
        self.views.len() - 1
    }

    fn vec_accessor<const N: usize>(&mut self, data: &[[f32; N]], with_bounds: bool) -> usize {
        let bytes: Vec<u8> = data
            .iter()
            .flat_map(|v| v.iter().flat_map(|x| x.to_le_bytes()))
            .collect();
        let view = self.push_view(&bytes, 34962);
        let kind = match N {
            2 => "VEC2",
            3 => "VEC3",
            _ => "VEC4",
        };
        let mut acc = json!({"bufferView": view, "componentType": 5126, "count": data.len(), "type": kind});
        if with_bounds {
            let mut lo = [f32::INFINITY; N];
            let mut hi = [f32::NEG_INFINITY; N];
            for v in data {
                for k in 0..N {
                    lo[k] = lo[k].min(v[k]);
                    hi[k] = hi[k].max(v[k]);
                }
            }
            acc["min"] = json!(lo.to_vec());
            acc["max"] = json!(hi.to_vec());
        }
        self.accessors.push(acc);
        self.accessors.len() - 1
    }
}

/// Writes the meshes as a binary glTF (`.glb`) file's bytes.
pub fn write_glb(meshes: &[BakedMesh]) -> Result<Vec<u8>, BakeOutputError> {
    let mut b = Builder {
        bin: Vec::new(),
        views: Vec::new(),
        accessors: Vec::new(),
    };
    let mut gl_meshes = Vec::new();
    let mut nodes = Vec::new();
    for m in meshes {
        check(m)?;
        if m.indices.is_empty() {
            continue;
        }
        let pos = b.vec_accessor(&m.positions, true);
        let nrm = b.vec_accessor(&m.normals, false);
        let col = b.vec_accessor(&m.colors, false);
        let rad = b.vec_accessor(&m.radiosity, false);
        let uv = m.uvs.as_ref().map(|u| b.vec_accessor(u, false));
        let ibytes: Vec<u8> = m.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        let iview = b.push_view(&ibytes, 34963);
        b.accessors
            .push(json!({"bufferView": iview, "componentType": 5125, "count": m.indices.len(), "type": "SCALAR"}));
        let idx = b.accessors.len() - 1;
        let mut attributes = json!({"POSITION": pos, "NORMAL": nrm, "COLOR_0": col, "_RADIOSITY": rad});
        if let Some(uv) = uv {
            attributes["TEXCOORD_0"] = json!(uv);
        }
        gl_meshes.push(json!({"name": m.name, "primitives": [{"attributes": attributes, "indices": idx, "material": 0, "mode": 4}]}));
        let matrix: Vec<f32> = m.world_from_object.to_cols_array().to_vec();
        let mut node = json!({"name": m.name, "mesh": gl_meshes.len() - 1});
        if m.world_from_object != glam::Mat4::IDENTITY {
            node["matrix"] = json!(matrix);
        }
        nodes.push(node);
    }
    while !b.bin.len().is_multiple_of(4) {
        b.bin.push(0);
    }
    let node_ids: Vec<usize> = (0..nodes.len()).collect();
    let mut doc = json!({
        "asset": {"version": "2.0", "generator": "radiosity light baker (lightbake)"},
        "extensionsUsed": ["KHR_materials_unlit"],
        "scene": 0,
        "scenes": [{"nodes": node_ids}],
        "nodes": nodes,
        "meshes": gl_meshes,
        "materials": [{
            "name": "baked",
            "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0},
            "extensions": {"KHR_materials_unlit": {}}
        }],
        "accessors": b.accessors,
        "bufferViews": b.views,
        "buffers": [{"byteLength": b.bin.len()}],
    });
    if gl_meshes_is_empty(&doc) {
        // A valid, empty scene.
        let obj = doc.as_object_mut().expect("object");
        for key in [
            "meshes",
            "accessors",
            "bufferViews",
            "buffers",
            "materials",
            "extensionsUsed",
        ] {
            obj.remove(key);
        }
    }
    let mut json_bytes = serde_json::to_vec(&doc).expect("serialisable");
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let has_bin = !b.bin.is_empty();
    let total = 12 + 8 + json_bytes.len() + if has_bin { 8 + b.bin.len() } else { 0 };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json_bytes);
    if has_bin {
        out.extend_from_slice(&(b.bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&b.bin);
    }
    Ok(out)
}

fn gl_meshes_is_empty(doc: &Value) -> bool {
    doc["meshes"].as_array().is_none_or(|m| m.is_empty())
}

/// Reads a GLB written by [`write_glb`] back into meshes (for comparing
/// bakes and for tests). Other glTF files are refused with a reason: this
/// is not a general glTF reader.
pub fn read_glb(bytes: &[u8]) -> Result<Vec<BakedMesh>, BakeOutputError> {
    let bad = |why: &str| BakeOutputError::InvalidFile(why.to_string());
    let u32_at = |o: usize| -> Result<u32, BakeOutputError> {
        bytes
            .get(o..o + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| bad("truncated"))
    };
    if bytes.get(0..4) != Some(b"glTF") || u32_at(4)? != 2 {
        return Err(bad("no glTF 2 header"));
    }
    let json_len = u32_at(12)? as usize;
    if bytes.get(16..20) != Some(b"JSON") {
        return Err(bad("first chunk is not JSON"));
    }
    let json_bytes = bytes
        .get(20..20 + json_len)
        .ok_or_else(|| bad("truncated JSON chunk"))?;
    let doc: Value = serde_json::from_slice(json_bytes).map_err(|e| bad(&format!("JSON: {e}")))?;
    let bin_at = 20 + json_len;
    let bin: &[u8] = if bytes.len() > bin_at {
        let n = u32_at(bin_at)? as usize;
        bytes
            .get(bin_at + 8..bin_at + 8 + n)
            .ok_or_else(|| bad("truncated BIN chunk"))?
    } else {
        &[]
    };
    let floats = |acc: &Value, comps: usize| -> Result<Vec<f32>, BakeOutputError> {
        let i = acc.as_u64().ok_or_else(|| bad("accessor index"))? as usize;
        let a = &doc["accessors"][i];
        if a["componentType"].as_u64() != Some(5126) {
            return Err(bad("attribute is not float"));
        }
        let count = a["count"].as_u64().ok_or_else(|| bad("accessor count"))? as usize;
        let v = &doc["bufferViews"][a["bufferView"].as_u64().ok_or_else(|| bad("buffer view"))? as usize];
        let off = v["byteOffset"].as_u64().unwrap_or(0) as usize + a["byteOffset"].as_u64().unwrap_or(0) as usize;
        let data = bin
            .get(off..off + count * comps * 4)
            .ok_or_else(|| bad("accessor out of the buffer"))?;
        Ok(data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    };
    let vec3 = |acc: &Value| -> Result<Vec<[f32; 3]>, BakeOutputError> {
        Ok(floats(acc, 3)?.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
    };
    let mut out = Vec::new();
    for node in doc["nodes"].as_array().map(Vec::as_slice).unwrap_or(&[]) {
        let Some(mi) = node["mesh"].as_u64() else { continue };
        let mesh = &doc["meshes"][mi as usize];
        let prim = &mesh["primitives"][0];
        let attrs = &prim["attributes"];
        let ia = &doc["accessors"][prim["indices"].as_u64().ok_or_else(|| bad("no indices"))? as usize];
        if ia["componentType"].as_u64() != Some(5125) {
            return Err(bad("indices are not u32"));
        }
        let count = ia["count"].as_u64().ok_or_else(|| bad("index count"))? as usize;
        let v = &doc["bufferViews"][ia["bufferView"].as_u64().ok_or_else(|| bad("index view"))? as usize];
        let off = v["byteOffset"].as_u64().unwrap_or(0) as usize;
        let indices = bin
            .get(off..off + count * 4)
            .ok_or_else(|| bad("indices out of the buffer"))?
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let matrix = match node["matrix"].as_array() {
            Some(m) if m.len() == 16 => {
                let a: Vec<f32> = m.iter().map(|x| x.as_f64().unwrap_or(0.0) as f32).collect();
                glam::Mat4::from_cols_slice(&a)
            }
            Some(_) => return Err(bad("node matrix")),
            None => glam::Mat4::IDENTITY,
        };
        let uvs = match attrs.get("TEXCOORD_0") {
            Some(a) => Some(floats(a, 2)?.chunks_exact(2).map(|c| [c[0], c[1]]).collect()),
            None => None,
        };
        let m = BakedMesh {
            name: node["name"].as_str().unwrap_or("").to_string(),
            world_from_object: matrix,
            positions: vec3(&attrs["POSITION"])?,
            normals: vec3(&attrs["NORMAL"])?,
            uvs,
            colors: vec3(&attrs["COLOR_0"])?,
            radiosity: vec3(&attrs["_RADIOSITY"])?,
            indices,
        };
        check(&m).map_err(|e| bad(&e.to_string()))?;
        out.push(m);
    }
    Ok(out)
}
