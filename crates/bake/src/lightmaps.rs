//! The representation choice and the atlas stage (thesis §5.3): which
//! surfaces get light maps, their charts (from each surface's face-cluster
//! hierarchy, shared by the instances of a mesh) and the packed atlas.
//! Rasterizing the maps happens with the output (`output::build_scene`),
//! where the vertex radiosity is known.

use std::collections::HashMap;
use std::time::Instant;

use crate::error::{Context, Result};
use facecluster::FaceClusters;
use scene::{Representation, Scene};
use serde::Serialize;

use crate::solve::Solution;

/// Per solver surface: face → (chart index in the atlas, corner UVs).
pub type FaceUvs = Vec<HashMap<u32, (u32, [[f32; 2]; 3])>>;

/// The light-mapped surfaces and their atlas.
pub struct LightMapPlan {
    /// Per solver surface: light-mapped?
    pub chosen: Vec<bool>,
    /// The atlas over all light-mapped surfaces.
    pub atlas: atlas::Atlas,
    /// Per solver surface: face → (chart index in the atlas, corner UVs).
    pub face_uv: FaceUvs,
    /// What was chosen and measured.
    pub stats: LightMapStats,
    /// Mesh surfaces charted, and of those how many came from the cache.
    pub chart_reuse: (usize, usize),
}

/// Where [`plan`] keeps the charts of each mesh surface: a cache and the
/// meshes' cluster keys.
pub type ChartCache<'a> = (&'a crate::cache::Cache, &'a [crate::cache::Key]);

/// The atlas stage's numbers, in `report.json`.
#[derive(Clone, Debug, Default, Serialize)]
pub struct LightMapStats {
    /// The representation asked for.
    pub representation: String,
    /// Solver surfaces.
    pub surfaces: usize,
    /// Of which light-mapped.
    pub light_mapped: usize,
    /// Triangles refinement added over the input, all surfaces.
    pub added_triangles: usize,
    /// Added triangles left in vertex-lit surfaces.
    pub added_remaining: usize,
    /// Of the light-mapped surfaces, those `auto` chose for their shadow
    /// detail's lattice (light varying inside their triangles).
    pub for_detail: usize,
    /// The threshold for `auto`.
    pub threshold: usize,
    /// Texels per metre (before per-object overrides).
    pub density: f64,
    /// Page sizes.
    pub pages: Vec<(u32, u32)>,
    /// The atlas's own numbers (charts, texels, utilization, stretch),
    /// at the top level of `report.json`'s entry.
    #[serde(flatten)]
    pub atlas: atlas::AtlasStats,
    /// Segmentation and packing time, seconds.
    pub atlas_seconds: f64,
    /// Seam error (mean, max; relative) before stitching.
    pub seam_before: (f64, f64),
    /// Seam error after stitching.
    pub seam_after: (f64, f64),
    /// Rasterizing, filling and stitching time, seconds.
    pub raster_seconds: f64,
}

/// Scale of an instance's transform, for areas: |det|^(1/3).
fn linear_scale(m: glam::Mat4) -> f64 {
    (glam::DMat3::from_mat4(m.as_dmat4()).determinant().abs())
        .cbrt()
        .max(1e-30)
}

/// Chooses the representation of every solver surface and builds the atlas
/// of the light-mapped ones. `None` when nothing is light-mapped.
pub fn plan(
    scene: &Scene,
    clusters: &[FaceClusters],
    sol: &Solution,
    force: Option<Representation>,
    chart_cache: Option<ChartCache>,
) -> Result<Option<LightMapPlan>> {
    plan_with_progress(scene, clusters, sol, force, chart_cache, &crate::progress::Silent)
}

/// [`plan`], counting the charted mesh surfaces on `progress`.
pub fn plan_with_progress(
    scene: &Scene,
    clusters: &[FaceClusters],
    sol: &Solution,
    force: Option<Representation>,
    chart_cache: Option<ChartCache>,
    progress: &dyn crate::progress::Progress,
) -> Result<Option<LightMapPlan>> {
    let st = &scene.settings;
    let global = force.unwrap_or(st.representation);
    let n = sol.placed.len();
    // Added triangles per surface.
    let added: Vec<usize> = (0..n)
        .map(|si| {
            let inputs = sol.faces[si].len();
            sol.refined[si]
                .as_ref()
                .map_or(0, |r| r.triangles.len().saturating_sub(inputs))
        })
        .collect();
    let total_added: usize = added.iter().sum();
    let input_triangles: usize = sol.faces.iter().map(Vec::len).sum();
    let threshold = st.lightmap_threshold.unwrap_or(input_triangles / 20);
    let candidates: Vec<lightbake::representation::Candidate> = sol
        .placed
        .iter()
        .enumerate()
        .map(|(si, &(inst, surf))| {
            let i = &scene.instances[inst];
            // --representation forces all objects; otherwise the object's
            // own choice, then the scene's.
            let r = if force.is_some() {
                global
            } else {
                i.overrides.representation.unwrap_or(global)
            };
            let material = clusters[i.mesh as usize].surfaces[surf].material;
            lightbake::representation::Candidate {
                forced: match r {
                    Representation::Vertex => Some(false),
                    Representation::Lightmap => Some(true),
                    Representation::Auto => None,
                },
                added: added[si],
                emits: crate::solve::surface_material(scene, i, material).1.max_element() > 0.0,
                // A lattice, not only corners: light varying inside the
                // triangles, which vertex colours cannot show (Crytek
                // Sponza 5.1% → 4.6% mean abs. error at 20,000 points
                // light-mapped; vertex-lit, the detail bought nothing
                // there; docs/atlas.md).
                lattice: sol.detail.get(si).is_some_and(|d| {
                    d.iter()
                        .any(|t| t.level > 1 && t.delta.iter().any(|v| v.iter().any(|&c| c != 0.0)))
                }),
            }
        })
        .collect();
    let lightbake::representation::Choice {
        chosen,
        remaining,
        for_detail,
    } = lightbake::representation::choose(&candidates, threshold);
    let light_mapped = chosen.iter().filter(|&&c| c).count();
    if light_mapped == 0 {
        return Ok(None);
    }
    let t = Instant::now();
    let set = charts(scene, clusters, &sol.placed, &chosen, chart_cache, progress);
    let (chart_reuse, owner, settings, density) = (set.reuse, set.owner, set.settings, set.density);
    let atlas = atlas::pack(set.charts, &settings)?;
    // The page validators on every bake: UVs inside their pages, no two
    // triangles overlapping (exactly), gutters kept.
    atlas
        .check(&settings)
        .context("the light-map atlas failed its checks")?;
    let mut face_uv: FaceUvs = vec![HashMap::new(); n];
    for (ci, c) in atlas.charts.iter().enumerate() {
        for (k, &f) in c.faces.iter().enumerate() {
            face_uv[owner[ci]].insert(f, (ci as u32, c.uvs[k]));
        }
    }
    let a = atlas.stats();
    let stats = LightMapStats {
        representation: format!("{global:?}").to_lowercase(),
        surfaces: n,
        light_mapped,
        added_triangles: total_added,
        added_remaining: remaining,
        for_detail,
        threshold,
        density,
        pages: atlas.pages.iter().map(|p| (p.width, p.height)).collect(),
        atlas: a,
        atlas_seconds: t.elapsed().as_secs_f64(),
        ..Default::default()
    };
    Ok(Some(LightMapPlan {
        chosen,
        atlas,
        face_uv,
        stats,
        chart_reuse,
    }))
}

/// The light-mapped surfaces' charts, ready for [`atlas::pack`].
pub struct ChartSet {
    /// Every chart, scaled for its instance (world units at the atlas density).
    pub charts: Vec<atlas::Chart>,
    /// Per chart, its solver surface (index into `placed`).
    pub owner: Vec<usize>,
    /// The packing settings the scene asks for.
    pub settings: atlas::AtlasSettings,
    /// Texels per metre (before per-object overrides).
    pub density: f64,
    /// Mesh surfaces charted, and of those how many came from the cache.
    pub reuse: (usize, usize),
}

/// Charts of the `chosen` placed surfaces (`placed` as in
/// [`crate::solve::Solution::placed`]; [`crate::solve::placed_surfaces`]
/// without a solve), at the density the scene's light-map settings give.
pub fn charts(
    scene: &Scene,
    clusters: &[FaceClusters],
    placed: &[(usize, usize)],
    chosen: &[bool],
    chart_cache: Option<ChartCache>,
    progress: &dyn crate::progress::Progress,
) -> ChartSet {
    let st = &scene.settings;
    // World area of the light-mapped surfaces, for the budget density.
    let mut area = 0.0;
    for (si, &(inst, surf)) in placed.iter().enumerate() {
        if chosen[si] {
            let i = &scene.instances[inst];
            let s = linear_scale(i.world_from_object);
            area += clusters[i.mesh as usize].surfaces[surf].area as f64 * s * s;
        }
    }
    let density = st
        .lightmap_density
        .unwrap_or_else(|| atlas::density_for_budget(area, st.lightmap_budget_texels, 0.6));
    // Charts do not cross vertex splits at creases (normals
    // `lightmap_crease_deg` apart or more): the solution's vertex radiosity
    // is per vertex index and jumps there, and a chart across the jump
    // would blur it over a texel.
    let limits = atlas::ChartLimits {
        max_extent: (st.lightmap_max_page as f64 - 2.0 * st.lightmap_gutter as f64 - 4.0) / density,
        weld_crease_deg: st.lightmap_crease_deg,
        ..Default::default()
    };
    // Charts per (mesh, surface), shared by the mesh's instances; the
    // extent limit is in object units scaled by the largest instance.
    // An instance's charts are its mesh's, scaled by its transform and by
    // its own density against the atlas density.
    let chart_scale = |i: &scene::Instance| {
        let d = i.overrides.lightmap_density.map_or(density, |d| d as f64);
        linear_scale(i.world_from_object) * d / density
    };
    let mut keys: Vec<(u32, usize)> = Vec::new();
    let mut scale_of: HashMap<(u32, usize), f64> = HashMap::new();
    for (si, &(inst, surf)) in placed.iter().enumerate() {
        if chosen[si] {
            let i = &scene.instances[inst];
            let s = chart_scale(i);
            let e = scale_of.entry((i.mesh, surf)).or_insert(0.0);
            if *e == 0.0 {
                keys.push((i.mesh, surf));
            }
            *e = e.max(s);
        }
    }
    use rayon::prelude::*;
    progress.set_total(keys.len() as u64);
    let charted: Vec<(Vec<atlas::Chart>, bool)> = keys
        .par_iter()
        .map(|&(m, surf)| {
            let _tick = Tick(progress);
            let mesh = &scene.meshes[m as usize];
            let fc = &clusters[m as usize];
            let l = atlas::ChartLimits {
                max_extent: limits.max_extent / scale_of[&(m, surf)],
                ..limits
            };
            let segment = || atlas::segment_nodes(&mesh.positions, &mesh.triangles, fc, &[fc.surfaces[surf].root], &l);
            let Some((cache, mesh_keys)) = chart_cache else {
                return (segment(), false);
            };
            let key = crate::stagekeys::charts_key(&mesh_keys[m as usize], surf, &l);
            if let crate::cache::Lookup::Hit(c) = cache.load("charts", &key) {
                return (c, true);
            }
            let c = segment();
            if let Some(w) = cache.store("charts", &key, &c) {
                progress.warning(&w);
            }
            (c, false)
        })
        .collect();
    let chart_reuse = (charted.len(), charted.iter().filter(|c| c.1).count());
    let charts_of: Vec<Vec<atlas::Chart>> = charted.into_iter().map(|c| c.0).collect();
    let index_of: HashMap<(u32, usize), usize> = keys.iter().enumerate().map(|(k, &key)| (key, k)).collect();
    let mut all = Vec::new();
    let mut owner = Vec::new();
    for (si, &(inst, surf)) in placed.iter().enumerate() {
        if !chosen[si] {
            continue;
        }
        let i = &scene.instances[inst];
        let s = chart_scale(i);
        for c in &charts_of[index_of[&(i.mesh, surf)]] {
            all.push(c.scaled(s));
            owner.push(si);
        }
    }
    let settings = atlas::AtlasSettings {
        texels_per_unit: density,
        gutter: st.lightmap_gutter,
        max_page_size: st.lightmap_max_page,
        packing: atlas::Packing::Shapes,
    };
    ChartSet {
        charts: all,
        owner,
        settings,
        density,
        reuse: chart_reuse,
    }
}

/// Advances a progress bar by one when dropped (on every return path).
struct Tick<'a>(&'a dyn crate::progress::Progress);

impl Drop for Tick<'_> {
    fn drop(&mut self) {
        self.0.advance(1);
    }
}

/// The unit normal of triangle `t` (object space) in world space.
fn world_normal(xf: glam::DMat4, t: [glam::Vec3; 3]) -> glam::DVec3 {
    let [a, b, c] = t.map(|p| xf.transform_point3(p.as_dvec3()));
    (b - a).cross(c - a).normalize_or_zero()
}

/// Seams of the light-mapped surfaces: every edge shared by two faces of
/// one solver surface (by vertex index: radiosity is continuous across it)
/// that lie in different charts. Edges where the mesh splits its vertices
/// (creases with their own normals), or where the output does
/// ([`crate::output::SMOOTH_COS`]: faces turned by more than about 45°),
/// carry a real discontinuity in the solution and are not seams: stitched,
/// a room's floor and walls took each other's light along their edges.
pub fn seams(scene: &Scene, sol: &Solution, plan: &LightMapPlan) -> Vec<lightbake::lightmap::Seam> {
    let mut out = Vec::new();
    for (si, &(inst, _)) in sol.placed.iter().enumerate() {
        if !plan.chosen[si] {
            continue;
        }
        let mesh = &scene.meshes[scene.instances[inst].mesh as usize];
        let key = |v: u32| v;
        // Edge (sorted vertex indices) → (face, corner k)
        let mut edges: HashMap<(u32, u32), Vec<(u32, usize)>> = HashMap::new();
        let mut faces: Vec<u32> = plan.face_uv[si].keys().copied().collect();
        faces.sort_unstable();
        for &f in &faces {
            let t = mesh.triangles[f as usize];
            for k in 0..3 {
                let (a, b) = (key(t[k]), key(t[(k + 1) % 3]));
                edges.entry((a.min(b), a.max(b))).or_default().push((f, k));
            }
        }
        let mut list: Vec<_> = edges.into_iter().filter(|(_, v)| v.len() == 2).collect();
        list.sort_unstable_by_key(|(k, _)| *k);
        for (_, sides) in list {
            let (fa, ka) = sides[0];
            let (fb, kb) = sides[1];
            let (ca, uva) = plan.face_uv[si][&fa];
            let (cb, uvb) = plan.face_uv[si][&fb];
            if ca == cb {
                continue;
            }
            let ta = mesh.triangles[fa as usize];
            let tb = mesh.triangles[fb as usize];
            // World normals, as the output's smoothing groups take them: a
            // scale that sharpens a bend splits its vertices there.
            let xf = scene.instances[inst].world_from_object.as_dmat4();
            let normal = |t: [u32; 3]| world_normal(xf, t.map(|v| mesh.positions[v as usize]));
            if normal(ta).dot(normal(tb)) < crate::output::SMOOTH_COS {
                continue;
            }
            let a0 = key(ta[ka]);
            // Side B's end points in the order of side A's.
            let (b0, b1) = if key(tb[kb]) == a0 {
                (uvb[kb], uvb[(kb + 1) % 3])
            } else {
                (uvb[(kb + 1) % 3], uvb[kb])
            };
            let page = |c: u32| plan.atlas.charts[c as usize].page;
            out.push(lightbake::lightmap::Seam {
                a: (page(ca), [uva[ka], uva[(ka + 1) % 3]]),
                b: (page(cb), [b0, b1]),
            });
        }
    }
    out
}

/// The atlas as a picture: each page's light map (exposed to its own mean),
/// dimmed outside the charts, with every chart outlined in its own colour;
/// pages side by side.
pub fn write_atlas_picture(
    atlas: &atlas::Atlas,
    maps: &[lightbake::lightmap::LightMap],
    path: &std::path::Path,
) -> Result<()> {
    let owners = atlas.owners()?;
    let pages = atlas.pages.len().min(4);
    let width: u32 = atlas.pages[..pages].iter().map(|p| p.width + 8).sum();
    let height = atlas.pages[..pages].iter().map(|p| p.height).max().unwrap_or(1);
    let mut img = image::RgbImage::from_pixel(width.max(1), height.max(1), image::Rgb([40, 40, 48]));
    let mut x0 = 0;
    for p in 0..pages {
        let (w, h) = (atlas.pages[p].width, atlas.pages[p].height);
        let m = &maps[p];
        let own = &owners[p];
        let lum = |t: [f32; 3]| 0.2126 * t[0] + 0.7152 * t[1] + 0.0722 * t[2];
        let mean = {
            let (s, n) = own
                .iter()
                .zip(&m.texels)
                .filter(|(o, _)| **o != u32::MAX)
                .fold((0.0f64, 0usize), |(s, n), (_, t)| (s + lum(*t) as f64, n + 1));
            (s / n.max(1) as f64).max(1e-12) as f32
        };
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) as usize;
                let o = own[i];
                let edge = o != u32::MAX
                    && [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)].iter().any(|&(dx, dy)| {
                        let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                        xx < 0 || yy < 0 || xx >= w as i64 || yy >= h as i64 || own[(yy * w as i64 + xx) as usize] != o
                    });
                let c = if edge {
                    let hue = (o as usize * 137 % 360) as f32;
                    hsv(hue, 0.8, 1.0)
                } else {
                    let v = m.texels[i].map(|c| {
                        let e = c / mean * 0.4;
                        let d = e / (1.0 + e);
                        (d.powf(1.0 / 2.2) * 255.0) as u8
                    });
                    if o == u32::MAX {
                        v.map(|c| c / 3)
                    } else {
                        v
                    }
                };
                img.put_pixel(x0 + x, y, image::Rgb(c));
            }
        }
        x0 += w + 8;
    }
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)?;
    crate::pipeline::write_atomic(path, &bytes)
}

fn hsv(h: f32, s: f32, v: f32) -> [u8; 3] {
    let c = v * s;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r, g, b].map(|u| ((u + m) * 255.0) as u8)
}

#[cfg(test)]
mod tests {
    use glam::{DMat4, DVec3, Vec3};

    /// A bend of 40° in object space is smooth (its normals' cosine 0.77
    /// over `SMOOTH_COS`); stretched threefold along y it turns by about
    /// 68°, a crease where the output splits its vertices, so it is no seam.
    #[test]
    fn seams_take_the_world_bend() {
        let (s, c) = 40f32.to_radians().sin_cos();
        let flat = [Vec3::ZERO, Vec3::X, Vec3::new(0.0, 0.0, -1.0)];
        let bent = [Vec3::ZERO, Vec3::new(0.0, 0.0, -1.0), Vec3::new(-c, s, 0.0)];
        let cos = |xf: DMat4| super::world_normal(xf, flat).dot(super::world_normal(xf, bent));
        let smooth = crate::output::SMOOTH_COS;
        assert!(cos(DMat4::IDENTITY) > smooth, "{}", cos(DMat4::IDENTITY));
        let stretched = DMat4::from_scale(DVec3::new(1.0, 3.0, 1.0));
        assert!(cos(stretched) < smooth, "{}", cos(stretched));
    }
}
