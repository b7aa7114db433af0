//! Stage 5, output: the solution reconstructed at the vertices (corner
//! fields, or the final gather), the tone-map fit, vertex-lit and
//! light-mapped meshes, light-map pages, material, light and camera
//! conversion, and `baked.glb` with its previews.

use std::collections::HashMap;
use std::time::Instant;

use crate::error::Result;
use facecluster::FaceClusters;
use glam::DVec3;
use hrsolver::tonemap::{luminance, Reinhard};
use scene::Scene;
use serde::Serialize;

use crate::solve::{CachedMaps, Solution};
use lightbake::vertices::VertexGroups;

/// Output statistics.
#[derive(Debug, Serialize)]
pub struct OutputStats {
    /// Vertices written.
    pub vertices: usize,
    /// Triangles written.
    pub triangles: usize,
    /// Bytes of `baked.glb`.
    pub bytes: usize,
    /// Wall time, seconds.
    pub seconds: f64,
    /// The atlas and light maps, when some surfaces are light-mapped.
    pub light_maps: Option<crate::lightmaps::LightMapStats>,
    /// What drew the previews: the adapter, or the CPU rasterizer and why.
    pub previews: String,
    /// How the exposure of `COLOR_0` and the pages was chosen.
    #[serde(default)]
    pub exposure: Option<crate::exposure::ExposureChoice>,
    /// The exported cameras' clipping ranges.
    #[serde(default)]
    pub cameras: Vec<crate::exposure::CameraClip>,
}

/// Reconstruction and output: per-vertex radiosity (the final gather's
/// value where it ran, else the area-weighted mean of the adjacent faces of
/// the same surface: with one reflectance and emission per surface this is
/// the interpolated irradiance at the vertex),
/// Reinhard tone mapping over all vertices, and `baked.glb`.
pub fn write_output(
    scene: &Scene,
    clusters: &[FaceClusters],
    sol: &Solution,
    path: &std::path::Path,
    mut plan: Option<&mut crate::lightmaps::LightMapPlan>,
    cached_maps: Option<CachedMaps>,
) -> Result<(OutputStats, Option<CachedMaps>)> {
    let t = Instant::now();
    let built = build_scene_with(scene, sol, clusters, plan.as_deref_mut(), cached_maps, true);
    let (baked, maps) = (built.scene, built.maps);
    let pages: &[lightbake::lightmap::LightMap] = maps.as_ref().map_or(&[], |m| &m.pages);
    let meshes = &baked.meshes;
    let vertices = meshes.iter().map(|m| m.positions.len()).sum();
    let triangles = meshes.iter().map(|m| m.indices.len() / 3).sum();
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    // Light maps beside the GLB: linear EXR and the tone-mapped PNG the GLB
    // embeds, and the atlas picture.
    for (p, m) in pages.iter().enumerate() {
        let exr = image::Rgb32FImage::from_raw(m.width, m.height, m.texels.iter().flatten().copied().collect())
            .expect("sizes match");
        let mut bytes = Vec::new();
        exr.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::OpenExr)?;
        crate::pipeline::write_atomic(&dir.join(format!("lightmap-{p}.exr")), &bytes)?;
        let t = &baked.light_maps[p];
        let png = image::RgbaImage::from_raw(t.width, t.height, t.rgba8.clone()).expect("sizes match");
        let mut bytes = Vec::new();
        png.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)?;
        crate::pipeline::write_atomic(&dir.join(format!("lightmap-{p}.png")), &bytes)?;
    }
    if let Some(plan) = plan.as_deref() {
        crate::lightmaps::write_atlas_picture(&plan.atlas, pages, &dir.join("atlas.png"))?;
    }
    let glb = lightbake::write_scene_glb(&baked)?;
    crate::pipeline::write_atomic(path, &glb)?;
    // Pages and the atlas picture an earlier bake here left and this one
    // did not write (fewer pages, or none): removed once the new GLB is in
    // place, so the folder never mixes two bakes.
    remove_stale_light_maps(dir, pages.len(), plan.is_some());
    // The final preview at the bake's own exposure: what glTF viewers show.
    let final_png = dir.join("preview").join("final.png");
    write_preview(scene, &baked, &final_png, crate::render::Exposure::Baked)?;
    Ok((
        OutputStats {
            vertices,
            triangles,
            bytes: glb.len(),
            seconds: t.elapsed().as_secs_f64(),
            light_maps: plan.map(|p| p.stats.clone()),
            previews: crate::render::preview_renderer(),
            exposure: built.exposure,
            cameras: built.cameras,
        },
        maps,
    ))
}

/// Removes `lightmap-N.exr` / `.png` for N ≥ `pages`, and `atlas.png`
/// when there is no atlas.
fn remove_stale_light_maps(dir: &std::path::Path, pages: usize, atlas: bool) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let stale = match name.strip_prefix("lightmap-").and_then(|r| r.rsplit_once('.')) {
            Some((n, "exr" | "png")) => n.parse::<usize>().is_ok_and(|n| n >= pages),
            _ => name == "atlas.png" && !atlas,
        };
        if stale && e.path().is_file() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Renders a preview of `baked` to a PNG at `path`: through `render-gl11`
/// where an adapter renders, at `exposure` (`Auto` for the solve's
/// previews, whose exposure is not yet chosen), with the CPU rasterizer
/// (exposed over the pixels in view) otherwise.
pub fn write_preview(
    scene: &Scene,
    baked: &lightbake::BakedScene,
    path: &std::path::Path,
    exposure: crate::render::Exposure,
) -> Result<()> {
    if let Ok(r) = crate::render::renderer() {
        let gpu = r.upload(baked)?;
        let camera = baked
            .cameras
            .first()
            .cloned()
            .unwrap_or_else(|| render_gl11::default_camera(baked));
        let opts = crate::render::RenderOptions {
            width: 640,
            height: 480,
            exposure,
            ..Default::default()
        };
        crate::render::render_to(r, &gpu, &camera, &opts, &path.with_extension(""))?;
        return Ok(());
    }
    let img = crate::preview::render(&baked.meshes, scene.cameras.first(), 640, 480);
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
    crate::pipeline::write_atomic(path, &png)
}

/// Triangles meeting at a vertex share its value (its colour, its normal
/// where the mesh has none, the light maps' corner value) only where their
/// normals are closer than this, the cosine of about 45° (an octagon's
/// faces still share): across sharper creases each side keeps its own
/// light. A box's wall lit by a lamp inside it, its floor beside it and
/// the wall's foot take different light; averaged, the corners of a box
/// around an emitting cylinder came out 10% off, one too bright and the
/// other too dark.
pub const SMOOTH_COS: f64 = 0.7;

/// The output meshes: one per placed instance, vertices split per surface
/// and across creases ([`SMOOTH_COS`]).
pub fn build_meshes(scene: &Scene, sol: &Solution) -> Vec<lightbake::BakedMesh> {
    build_scene(scene, sol, &[]).meshes
}

/// The baked scene: meshes with one primitive per material run, the
/// scene's materials (Ks/Ns for render-time specular), lights and cameras,
/// and the tone mapping used for `COLOR_0`. `clusters` gives each placed
/// surface's material; without it (previews) every run uses material 0.
pub fn build_scene(scene: &Scene, sol: &Solution, clusters: &[FaceClusters]) -> lightbake::BakedScene {
    build_scene_with(scene, sol, clusters, None, None, false).scene
}

/// The `level²` pieces of a triangle with shadow detail
/// ([`crate::shadow`]): each corner the triangle's interpolated radiosity
/// plus the change at its lattice point, never below zero.
fn push_detailed(
    out: &mut Vec<lightbake::lightmap::MapTriangle>,
    d: &crate::shadow::TriangleDetail,
    page: u32,
    chart: u32,
    uv: [[f32; 2]; 3],
    b: [DVec3; 3],
) {
    let k = d.level;
    let at = |(i, j): (u32, u32)| {
        let w = crate::shadow::weights(k, i, j);
        let mut p = [0.0f32; 2];
        for c in 0..2 {
            p[c] = (uv[0][c] as f64 * w[0] + uv[1][c] as f64 * w[1] + uv[2][c] as f64 * w[2]) as f32;
        }
        let delta = d
            .delta
            .get(crate::shadow::index(k, i, j))
            .map_or(DVec3::ZERO, |v| glam::Vec3::from(*v).as_dvec3());
        let value = (b[0] * w[0] + b[1] * w[1] + b[2] * w[2] + delta).max(DVec3::ZERO);
        (p, value.as_vec3().to_array())
    };
    for piece in crate::shadow::pieces(k) {
        let c = piece.map(at);
        out.push(lightbake::lightmap::MapTriangle {
            page,
            uv: c.map(|x| x.0),
            radiosity: c.map(|x| x.1),
            chart,
        });
    }
}

/// What [`build_scene_with`] makes.
pub struct Built {
    /// The baked scene.
    pub scene: lightbake::BakedScene,
    /// The linear light-map pages (for the EXR files and the cache).
    pub maps: Option<CachedMaps>,
    /// The refined triangles drawn into the pages (for measuring the maps).
    pub map_triangles: Vec<lightbake::lightmap::MapTriangle>,
    /// How the exposure was chosen (`None`: nothing is lit).
    pub exposure: Option<crate::exposure::ExposureChoice>,
    /// The cameras' clipping ranges.
    pub cameras: Vec<crate::exposure::CameraClip>,
}

/// [`build_scene`] with light maps for the surfaces `plan` chose: those
/// surfaces are written over their input triangles, vertices split per
/// chart, with `TEXCOORD_1`; their refined radiosity mesh is drawn into the
/// atlas pages, borders extrapolated, the rest pull-pushed, seams stitched.
/// Returns the linear pages too (for the EXR files and the cache), and the
/// refined triangles drawn into them (for measuring the maps); with
/// `cached` (the same plan's pages from the cache) nothing is drawn again.
/// With `viewed`, the exposure and the cameras' clipping range are fitted
/// to what the cameras (or lights) see ([`crate::exposure`]); without
/// (previews), the exposure is the area-weighted fit over every surface.
pub fn build_scene_with(
    scene: &Scene,
    sol: &Solution,
    clusters: &[FaceClusters],
    plan: Option<&mut crate::lightmaps::LightMapPlan>,
    cached: Option<CachedMaps>,
    viewed: bool,
) -> Built {
    let surface_materials: Vec<u32> = sol
        .placed
        .iter()
        .map(|&(inst, surf)| {
            clusters
                .get(scene.instances[inst].mesh as usize)
                .map_or(0, |fc| fc.surfaces[surf].material)
        })
        .collect();
    /// Per instance: its output vertices, the smoothing groups of its
    /// input vertices by (surface, input vertex), each from (solver
    /// surface, a face holding it: the attributes of vertices refinement
    /// made); and the output indices.
    struct InstanceOut {
        groups: VertexGroups<(usize, u32), (usize, u32)>,
        indices: Vec<u32>,
        /// Light-mapped surfaces' refined triangles: (surface, face, vertex
        /// ids, index in the surface's output triangles).
        mapped: Vec<(usize, u32, [u32; 3], u32)>,
        /// Light-mapped input faces' world unit normals, by (surface, face).
        face_normals: HashMap<(usize, u32), DVec3>,
    }
    impl Default for InstanceOut {
        fn default() -> Self {
            InstanceOut {
                groups: VertexGroups::new(SMOOTH_COS),
                indices: Vec::new(),
                mapped: Vec::new(),
                face_normals: HashMap::new(),
            }
        }
    }
    let chosen = |si: usize| plan.as_ref().is_some_and(|p| p.chosen[si]);
    let mut per_instance: HashMap<usize, InstanceOut> = HashMap::new();
    let mut runs: HashMap<usize, Vec<lightbake::BakedPrimitive>> = HashMap::new();
    for (si, &(inst, surf)) in sol.placed.iter().enumerate() {
        let mesh = &scene.meshes[scene.instances[inst].mesh as usize];
        let entry = per_instance.entry(inst).or_default();
        let material = surface_materials[si];
        let first = entry.indices.len() as u32;
        let tris = sol.triangles(si, mesh);
        let mapped = chosen(si);
        if !mapped {
            let count = tris.len() as u32 * 3;
            let r = runs.entry(inst).or_default();
            match r.last_mut() {
                Some(last) if last.material == material && last.first + last.count == first => last.count += count,
                _ => r.push(lightbake::BakedPrimitive {
                    material,
                    first,
                    count,
                    light_map: None,
                }),
            }
        }
        // Light-mapped, a detailed triangle whose corners stayed takes the
        // change at them here (`TriangleDetail::corner_change`): its lattice
        // holds only what their interpolation misses, and without it the
        // maps showed the element's field where the detail's light was
        // several times darker (the Cornell box's walls under direct light).
        let details = sol.detail.get(si).filter(|_| mapped).map_or(&[][..], Vec::as_slice);
        for (t, (f, vs, sn, mut b, live)) in tris.into_iter().enumerate() {
            if let Some(change) = details
                .binary_search_by_key(&(t as u32), |d| d.triangle)
                .ok()
                .and_then(|i| details[i].corner_change)
            {
                for (b, c) in b.iter_mut().zip(change) {
                    *b = (*b + glam::Vec3::from(c).as_dvec3()).max(DVec3::ZERO);
                }
            }
            // Covered parts (under a box standing on the floor) are dark:
            // they must not darken the open floor that shares their vertices.
            let area = sn.length() * live;
            let mut ids = [0u32; 3];
            let n = sn.normalize_or_zero();
            if mapped {
                entry.face_normals.entry((si, f)).or_insert(n);
            }
            for (k, v) in vs.into_iter().enumerate() {
                // A new smoothing group of this vertex when it is the
                // first, or across a crease from those before.
                let id = entry.groups.group_of((surf, v), n, || (si, f));
                entry.groups.add(id, b[k], area, sn);
                ids[k] = id;
                if !mapped {
                    entry.indices.push(id);
                }
            }
            if mapped {
                entry.mapped.push((si, f, ids, t as u32));
            }
        }
    }
    // Tone map all vertices together, weighted by their area share.
    let mut order: Vec<usize> = per_instance.keys().copied().collect();
    order.sort_unstable();
    let mut all_b = Vec::new();
    let mut all_w = Vec::new();
    for i in &order {
        let o = &per_instance[i];
        for id in 0..o.groups.len() as u32 {
            let (surf, v) = o.groups.key(id);
            // The final gather took one point per input vertex, with the
            // normal of all its faces: a vertex split across a crease keeps
            // its groups' own means instead.
            let gathered = sol
                .gathered
                .as_ref()
                .filter(|_| o.groups.is_single(id))
                .and_then(|g| g.get(&(*i, surf, v)));
            all_b.push(match gathered {
                Some(b) => *b,
                None => o.groups.mean(id).unwrap_or(DVec3::ZERO),
            });
            all_w.push(o.groups.group(id).area / 3.0);
        }
    }
    let (fitted, exposure, clips) = if viewed {
        // The output triangles in world space, each corner's value.
        let mut geo = crate::exposure::FitGeometry::default();
        let mut k = 0u32;
        for i in &order {
            let o = &per_instance[i];
            let inst = &scene.instances[*i];
            let mesh = &scene.meshes[inst.mesh as usize];
            let xf = inst.world_from_object;
            let world: Vec<glam::Vec3> = o
                .groups
                .iter()
                .map(|((_, v), g)| xf.transform_point3(sol.position(g.origin.0, mesh, v).as_vec3()))
                .collect();
            let vertex_lit = o.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]);
            for ids in vertex_lit.chain(o.mapped.iter().map(|m| m.2)) {
                let m = surface_materials[o.groups.group(ids[0]).origin.0];
                let e = scene
                    .materials
                    .get(m as usize)
                    .map_or(0.0, |m| luminance(m.emission.as_dvec3()) as f32);
                geo.triangles.push(ids.map(|id| world[id as usize]));
                geo.corners.push(ids.map(|id| k + id));
                geo.emission.push(e);
            }
            k += o.groups.len() as u32;
        }
        let chosen = crate::exposure::choose(scene, &geo, &all_b, &all_w);
        let clips = crate::exposure::clip_ranges(scene, &geo);
        (chosen.as_ref().map(|c| c.0), chosen.map(|c| c.1), clips)
    } else {
        (Reinhard::default().fit(&all_b, Some(&all_w)), None, Vec::new())
    };
    let mapped: Vec<DVec3> = all_b
        .iter()
        .map(|&b| fitted.map_or(DVec3::ZERO, |f| f.apply(b)))
        .collect();
    let mut k = 0;
    let mut meshes = Vec::new();
    let mut map_triangles: Vec<lightbake::lightmap::MapTriangle> = Vec::new();
    for i in &order {
        let o = &per_instance[i];
        let (groups, indices) = (&o.groups, &o.indices);
        let inst = &scene.instances[*i];
        let mesh = &scene.meshes[inst.mesh as usize];
        let n = groups.len();
        // The accumulated face normals are world-space (S transforms by the
        // cofactor); back to object space: n_obj ∝ sign(det) Mᵀ n_world.
        let m3 = glam::DMat3::from_mat4(inst.world_from_object.as_dmat4());
        let to_object = m3.transpose() * m3.determinant().signum();
        // Input vertices keep their attributes; those refinement made take
        // their face's, interpolated.
        let n_in = mesh.positions.len();
        let interp = |id: usize, attr: &dyn Fn(u32) -> DVec3| -> DVec3 {
            let ((_, v), (si, face)) = (groups.key(id as u32), groups.group(id as u32).origin);
            if (v as usize) < n_in {
                return attr(v);
            }
            let t = mesh.triangles[face as usize];
            let w = hrsolver::sampling::barycentric(
                sol.position(si, mesh, v),
                t.map(|i| mesh.positions[i as usize].as_dvec3()),
            );
            attr(t[0]) * w.x + attr(t[1]) * w.y + attr(t[2]) * w.z
        };
        let position_of = |id: usize| {
            let g = groups.group(id as u32);
            sol.position(g.origin.0, mesh, groups.key(id as u32).1)
                .as_vec3()
                .to_array()
        };
        let normal_of = |id: usize| {
            let a = groups.group(id as u32);
            let own = mesh.normals.as_ref().map(|nrm| {
                interp(id, &|i| nrm[i as usize].normalize_or_zero().as_dvec3())
                    .as_vec3()
                    .normalize_or_zero()
            });
            own.filter(|n| *n != glam::Vec3::ZERO)
                .unwrap_or_else(|| (to_object * a.normal).normalize_or(DVec3::Z).as_vec3())
                .to_array()
        };
        let uv_of = |id: usize| {
            mesh.uvs.as_ref().map(|uv| {
                let x = interp(id, &|i| uv[i as usize].as_dvec2().extend(0.0));
                [x.x as f32, x.y as f32]
            })
        };
        // Vertex-lit part: the vertices its indices use, in first-use order.
        let mut remap = vec![u32::MAX; n];
        let mut used: Vec<usize> = Vec::new();
        let local: Vec<u32> = indices
            .iter()
            .map(|&id| {
                let r = &mut remap[id as usize];
                if *r == u32::MAX {
                    *r = used.len() as u32;
                    used.push(id as usize);
                }
                *r
            })
            .collect();
        if !local.is_empty() || o.mapped.is_empty() {
            meshes.push(lightbake::BakedMesh {
                name: inst.name.clone(),
                world_from_object: inst.world_from_object,
                positions: used.iter().map(|&id| position_of(id)).collect(),
                normals: used.iter().map(|&id| normal_of(id)).collect(),
                uvs: mesh
                    .uvs
                    .as_ref()
                    .map(|_| used.iter().map(|&id| uv_of(id).unwrap_or([0.0; 2])).collect()),
                colors: used.iter().map(|&id| mapped[k + id].as_vec3().to_array()).collect(),
                radiosity: used.iter().map(|&id| all_b[k + id].as_vec3().to_array()).collect(),
                indices: local,
                primitives: runs.remove(i).unwrap_or_default(),
                light_map_uvs: None,
            });
        }
        // Light-mapped part: the input faces, vertices split per chart, and
        // the refined triangles drawn into the pages.
        if let (Some(plan), false) = (plan.as_deref(), o.mapped.is_empty()) {
            let mut faces: Vec<(u32, u32, usize, u32)> = Vec::new(); // (material, page, si, face)
            let mut seen: std::collections::HashSet<(usize, u32)> = std::collections::HashSet::new();
            for &(si, f, ids, tri) in &o.mapped {
                let Some(&(chart, uv)) = plan.face_uv[si].get(&f) else {
                    continue;
                };
                if seen.insert((si, f)) {
                    faces.push((surface_materials[si], plan.atlas.charts[chart as usize].page, si, f));
                }
                let t = mesh.triangles[f as usize].map(|v| mesh.positions[v as usize].as_dvec3());
                let corner = |id: u32| {
                    let w = hrsolver::sampling::barycentric(sol.position(si, mesh, groups.key(id).1), t);
                    let mut p = [0.0f32; 2];
                    for c in 0..2 {
                        p[c] = (uv[0][c] as f64 * w.x + uv[1][c] as f64 * w.y + uv[2][c] as f64 * w.z) as f32;
                    }
                    p
                };
                let page = plan.atlas.charts[chart as usize].page;
                let uvs = ids.map(corner);
                let bs = ids.map(|id| all_b[k + id as usize]);
                let detail = sol
                    .detail
                    .get(si)
                    .and_then(|d| d.binary_search_by_key(&tri, |x| x.triangle).ok().map(|i| &d[i]));
                match detail {
                    Some(d) => push_detailed(&mut map_triangles, d, page, chart, uvs, bs),
                    None => map_triangles.push(lightbake::lightmap::MapTriangle {
                        page,
                        uv: uvs,
                        radiosity: bs.map(|b| b.as_vec3().to_array()),
                        chart,
                    }),
                }
            }
            faces.sort_unstable();
            let mut split: HashMap<(usize, u32, u32), u32> = HashMap::new(); // (surf, vertex, chart)
            let mut src: Vec<(usize, [f32; 2])> = Vec::new(); // (key id, uv1)
            let mut idx = Vec::new();
            let mut prims: Vec<lightbake::BakedPrimitive> = Vec::new();
            for &(material, page, si, f) in &faces {
                let (chart, uv) = plan.face_uv[si][&f];
                let surf = sol.placed[si].1;
                let first = idx.len() as u32;
                for (c, &v) in mesh.triangles[f as usize].iter().enumerate() {
                    let n = o.face_normals.get(&(si, f)).copied().unwrap_or(DVec3::ZERO);
                    let id = groups
                        .find((surf, v), n)
                        .or_else(|| groups.newest((surf, v)))
                        .expect("input vertices are output vertices");
                    let next = src.len() as u32;
                    let out = *split.entry((surf, v, chart)).or_insert_with(|| {
                        src.push((id as usize, uv[c]));
                        next
                    });
                    idx.push(out);
                }
                match prims.last_mut() {
                    Some(p) if p.material == material && p.light_map == Some(page) && p.first + p.count == first => {
                        p.count += 3
                    }
                    _ => prims.push(lightbake::BakedPrimitive {
                        material,
                        first,
                        count: 3,
                        light_map: Some(page),
                    }),
                }
            }
            meshes.push(lightbake::BakedMesh {
                name: format!("{} (light-mapped)", inst.name),
                world_from_object: inst.world_from_object,
                positions: src.iter().map(|&(id, _)| position_of(id)).collect(),
                normals: src.iter().map(|&(id, _)| normal_of(id)).collect(),
                uvs: mesh
                    .uvs
                    .as_ref()
                    .map(|_| src.iter().map(|&(id, _)| uv_of(id).unwrap_or([0.0; 2])).collect()),
                colors: vec![[0.0; 3]; src.len()],
                radiosity: src.iter().map(|&(id, _)| all_b[k + id].as_vec3().to_array()).collect(),
                indices: idx,
                primitives: prims,
                light_map_uvs: Some(src.iter().map(|&(_, uv)| uv).collect()),
            });
        }
        k += n;
    }
    // The pages: drawn, grown, filled, stitched, tone mapped.
    let mut pages_linear = None;
    let mut light_maps = Vec::new();
    if let Some(plan) = plan {
        let t = Instant::now();
        let sizes: Vec<(u32, u32)> = plan.atlas.pages.iter().map(|p| (p.width, p.height)).collect();
        let cached = cached.filter(|c| c.pages.iter().map(|m| (m.width, m.height)).eq(sizes.iter().copied()));
        let made = match cached {
            Some(c) => c,
            None => {
                let mut maps = lightbake::lightmap::rasterize(&sizes, &map_triangles);
                let rings = (scene.settings.lightmap_gutter / 2).max(1);
                for m in &mut maps {
                    m.extrapolate(rings);
                    m.pull_push();
                }
                let seams = crate::lightmaps::seams(scene, sol, plan);
                let before = lightbake::lightmap::seam_error(&maps, &seams);
                let after = lightbake::lightmap::stitch_seams(&mut maps, &seams, 0.05, 100);
                CachedMaps {
                    pages: maps,
                    seams: ((before.mean, before.max), (after.mean, after.max)),
                    seconds: t.elapsed().as_secs_f64(),
                }
            }
        };
        plan.stats.seam_before = made.seams.0;
        plan.stats.seam_after = made.seams.1;
        plan.stats.raster_seconds = made.seconds;
        let maps = &made.pages;
        let tone = |c: [f32; 3]| {
            let b = DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64);
            fitted.map_or(DVec3::ZERO, |f| f.apply(b)).as_vec3().to_array()
        };
        for (p, m) in maps.iter().enumerate() {
            light_maps.push(lightbake::BakedTexture {
                name: format!("lightmap-{p}"),
                width: m.width,
                height: m.height,
                rgba8: m.to_rgba8(tone),
            });
        }
        pages_linear = Some(made);
    }
    let v3 = |v: glam::Vec3| v.to_array();
    // The base textures the materials use, in first-use order.
    let mut textures: Vec<lightbake::BakedTexture> = Vec::new();
    let mut texture_index: HashMap<u32, u32> = HashMap::new();
    let materials = scene
        .materials
        .iter()
        .map(|m| {
            let base = m.base_color_texture.and_then(|t| {
                let tex = scene.textures.get(t as usize)?;
                let i = *texture_index.entry(t).or_insert_with(|| {
                    textures.push(lightbake::BakedTexture {
                        name: tex.source.clone(),
                        width: tex.width,
                        height: tex.height,
                        rgba8: tex.rgba8.clone(),
                    });
                    textures.len() as u32 - 1
                });
                Some((i, v3(tex.mean_linear.max(glam::Vec3::splat(1e-4)))))
            });
            lightbake::BakedMaterial {
                name: m.name.clone(),
                specular: v3(m.specular),
                shininess: m.shininess.max(1.0),
                diffuse: v3(m.diffuse),
                base_texture: base.map(|b| b.0),
                base_mean: base.map_or([1.0; 3], |b| b.1),
            }
        })
        .collect();
    let lights = scene
        .lights
        .iter()
        .map(|l| match *l {
            scene::Light::Point {
                position, intensity, ..
            } => lightbake::BakedLight::Point {
                position: v3(position),
                intensity: v3(intensity),
            },
            scene::Light::Spot {
                position,
                direction,
                intensity,
                inner_cone,
                outer_cone,
                ..
            } => lightbake::BakedLight::Spot {
                position: v3(position),
                direction: v3(direction),
                intensity: v3(intensity),
                inner_cone,
                outer_cone,
            },
            scene::Light::Directional {
                direction, irradiance, ..
            } => lightbake::BakedLight::Directional {
                direction: v3(direction),
                irradiance: v3(irradiance),
            },
        })
        .collect();
    let cameras = scene
        .cameras
        .iter()
        .map(|c| lightbake::BakedCamera {
            name: c.name.clone(),
            position: v3(c.position),
            target: v3(c.target),
            up: v3(c.up),
            fov_y: c.fov_y_deg.to_radians(),
            znear: clips.iter().find(|k| k.name == c.name).map(|k| k.znear).or(c.znear),
            zfar: clips.iter().find(|k| k.name == c.name).map(|k| k.zfar).or(c.zfar),
        })
        .collect();
    let baked = lightbake::BakedScene {
        meshes,
        materials: if clusters.is_empty() { Vec::new() } else { materials },
        lights,
        cameras,
        tone_mapping: fitted.map(|f| lightbake::ToneMapping {
            scale: f.scale as f32,
            white: f.white as f32,
        }),
        textures: if clusters.is_empty() { Vec::new() } else { textures },
        light_maps,
    };
    Built {
        scene: baked,
        maps: pages_linear,
        map_triangles,
        exposure,
        cameras: clips,
    }
}
