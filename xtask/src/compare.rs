//! `cargo xtask compare A.glb B.glb`: how far one bake's radiosity is from
//! another's on the same geometry (for example a fast setting against a
//! slow reference).

use std::path::Path;

use anyhow::{Context, Result};
use glam::Vec3;
use serde::Serialize;

/// The difference between two bakes, over vertex radiosity (channel mean),
/// each vertex weighted by a third of the world area of its triangles.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct Comparison {
    /// Vertices compared.
    pub vertices: usize,
    /// Area-weighted mean radiosity of the reference (B).
    pub mean_reference: f64,
    /// Area-weighted mean radiosity of A.
    pub mean: f64,
    /// Area-weighted RMS of A − B, relative to B's mean.
    pub relative_rms: f64,
    /// Area-weighted mean of |A − B|, relative to B's mean.
    pub relative_mean_abs: f64,
}

/// A vertex's identity across bakes of one scene: its position, bit for
/// bit, and its normal rounded to 1/100.
pub type VertexKey = ([u32; 3], [i32; 3]);

/// The [`VertexKey`] of vertex `v` of `m`.
pub fn vertex_key(m: &lightbake::BakedMesh, v: usize) -> VertexKey {
    let q = m.normals[v].map(|c| (c * 100.0).round() as i32);
    (m.positions[v].map(f32::to_bits), q)
}

fn read(path: &Path) -> Result<Vec<lightbake::BakedMesh>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    lightbake::read_glb(&bytes).with_context(|| format!("{}", path.display()))
}

/// Compares bake `a` against reference `b`; they must hold the same meshes
/// (bakes of one scene with different settings). Where patch refinement
/// gave them different vertices, the vertices both have are compared (the
/// input vertices at least), weighted by `a`'s triangles.
pub fn compare(a: &Path, b: &Path) -> Result<Comparison> {
    let (ma, mb) = (read(a)?, read(b)?);
    compare_meshes(&ma, &mb).with_context(|| format!("{} against {}", a.display(), b.display()))
}

/// [`compare`] on meshes in memory.
pub fn compare_meshes(ma: &[lightbake::BakedMesh], mb: &[lightbake::BakedMesh]) -> Result<Comparison> {
    anyhow::ensure!(ma.len() == mb.len(), "{} meshes against {}", ma.len(), mb.len());
    let (mut w_sum, mut sa, mut sb, mut sq, mut sabs, mut n) = (0.0f64, 0.0, 0.0, 0.0, 0.0, 0usize);
    for (x, y) in ma.iter().zip(mb) {
        anyhow::ensure!(x.name == y.name, "mesh '{}' against mesh '{}'", x.name, y.name);
        // Same layout: vertex by vertex. Different layouts (patch refinement
        // at different settings): the vertices both share, found by position
        // and (coarse) normal: every input vertex of every surface is in both.
        let same = x.positions.len() == y.positions.len() && x.indices == y.indices;
        let key = vertex_key;
        let lookup: std::collections::HashMap<_, usize> = if same {
            Default::default()
        } else {
            (0..y.positions.len()).map(|v| (key(y, v), v)).collect()
        };
        let other = |v: usize| if same { Some(v) } else { lookup.get(&key(x, v)).copied() };
        let mut w = vec![0.0f64; x.positions.len()];
        let world: Vec<Vec3> = x
            .positions
            .iter()
            .map(|p| x.world_from_object.transform_point3(Vec3::from(*p)))
            .collect();
        for t in x.indices.chunks_exact(3) {
            let [i, j, k] = [t[0], t[1], t[2]].map(|v| v as usize);
            let area = 0.5 * (world[j] - world[i]).cross(world[k] - world[i]).length() as f64;
            for v in [i, j, k] {
                w[v] += area / 3.0;
            }
        }
        let mut matched = 0usize;
        for (v, &wv) in w.iter().enumerate() {
            let Some(u) = other(v) else { continue };
            matched += 1;
            let la = x.radiosity[v].iter().map(|&c| c as f64).sum::<f64>() / 3.0;
            let lb = y.radiosity[u].iter().map(|&c| c as f64).sum::<f64>() / 3.0;
            w_sum += wv;
            sa += wv * la;
            sb += wv * lb;
            sq += wv * (la - lb) * (la - lb);
            sabs += wv * (la - lb).abs();
        }
        anyhow::ensure!(
            matched > 0 || x.positions.is_empty(),
            "mesh '{}' shares no vertex between the two bakes",
            x.name
        );
        n += matched;
    }
    let w_sum = w_sum.max(f64::MIN_POSITIVE);
    let mean_b = sb / w_sum;
    let scale = mean_b.abs().max(f64::MIN_POSITIVE);
    Ok(Comparison {
        vertices: n,
        mean_reference: mean_b,
        mean: sa / w_sum,
        relative_rms: (sq / w_sum).sqrt() / scale,
        relative_mean_abs: sabs / w_sum / scale,
    })
}
