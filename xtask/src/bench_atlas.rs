//! `cargo xtask bench atlas`: the light-map atlas of every surface of a
//! scene (as `--representation lightmap` makes it), and optionally xatlas
//! side by side on the same input (`--xatlas PYTHON`, a Python with the
//! `xatlas` package; `xtask/scripts/xatlas_pack.py` says how to set one up).
//!
//! Both layouts are measured by the same code here: page texels, and the
//! share of them that some chart's triangle touches (conservative coverage:
//! the texels a light map has to fill). xatlas's own figure (its chart
//! images, which include its padding) is reported beside it.

use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use glam::{DVec2, Vec3};

use bake::pipeline::{self, SceneSource};

use crate::bench::Row;

/// What xatlas made of one input.
struct XatlasRun {
    pages: Vec<(u32, u32)>,
    charts: u32,
    reported: f64,
    seconds: f64,
    corners: Vec<(u32, DVec2)>,
}

/// An indexed mesh for `xatlas_pack.py`.
struct XatlasInput<'a> {
    mode: &'a str,
    dims: u32,
    verts: &'a [f32],
    tris: &'a [[u32; 3]],
    /// Per triangle its chart (`pack` mode), else empty.
    groups: &'a [u32],
}

/// Writes the input for `xatlas_pack.py`, runs it and reads its layout.
fn run_xatlas(python: &Path, input: &XatlasInput, density: f64, padding: u32, dir: &Path) -> Result<XatlasRun> {
    let XatlasInput {
        mode,
        dims,
        verts,
        tris,
        groups,
    } = *input;
    let mut bytes = Vec::with_capacity(12 + verts.len() * 4 + tris.len() * 12);
    for v in [dims, verts.len() as u32 / dims, tris.len() as u32] {
        bytes.extend(v.to_le_bytes());
    }
    bytes.extend(verts.iter().flat_map(|v| v.to_le_bytes()));
    bytes.extend(tris.iter().flatten().flat_map(|v| v.to_le_bytes()));
    bytes.extend(groups.iter().flat_map(|v| v.to_le_bytes()));
    let (src, dst) = (dir.join(format!("{mode}-in.bin")), dir.join(format!("{mode}-out.bin")));
    std::fs::write(&src, bytes)?;
    let script = crate::workspace_root().join("xtask/scripts/xatlas_pack.py");
    let status = std::process::Command::new(python)
        .arg(&script)
        .args([mode])
        .arg(&src)
        .arg(&dst)
        .args([density.to_string(), padding.to_string()])
        .status()
        .with_context(|| format!("running {} {}", python.display(), script.display()))?;
    if !status.success() {
        bail!(
            "{} failed on the {mode} input: {} needs the xatlas and numpy packages (the script's header says how to set them up)",
            script.display(),
            python.display()
        );
    }
    let raw = std::fs::read(&dst)?;
    let u32_at = |o: usize| u32::from_le_bytes(raw[o..o + 4].try_into().unwrap());
    let f32_at = |o: usize| f32::from_le_bytes(raw[o..o + 4].try_into().unwrap());
    let (w, h, n, charts) = (u32_at(0), u32_at(4), u32_at(8), u32_at(12));
    let reported = f32_at(16) as f64;
    let seconds = f64::from_le_bytes(raw[20..28].try_into().unwrap());
    let corners = raw[28..]
        .chunks_exact(12)
        .map(|c| {
            let a = u32::from_le_bytes(c[0..4].try_into().unwrap());
            let u = f32::from_le_bytes(c[4..8].try_into().unwrap());
            let v = f32::from_le_bytes(c[8..12].try_into().unwrap());
            (a, DVec2::new(u as f64, v as f64))
        })
        .collect();
    Ok(XatlasRun {
        pages: vec![(w, h); n as usize],
        charts,
        reported,
        seconds,
        corners,
    })
}

/// The bench.
pub fn atlas(scenes: &[String], xatlas: Option<&Path>) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    outln!(
        "machine: {} threads; every surface light-mapped at the scene's settings",
        rayon::current_num_threads()
    );
    outln!("coverage: texels some chart's triangle touches, over page texels (both layouts measured here)\n");
    outln!("| scene | packer | charts | 1-triangle | pages | page texels | coverage | coverage + half gutter | packer's own figure | chart s | pack s |");
    outln!("|---|---|---|---|---|---|---|---|---|---|---|");
    let tmp = std::env::temp_dir().join(format!("xtask-bench-atlas-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    for s in scenes {
        let src = SceneSource::parse(s)?;
        let (scene, _) = pipeline::load(&src, &bake::progress::Silent)?;
        let (clusters, _) = pipeline::cluster(&scene, &bake::progress::Silent)?;
        let placed = bake::solve::placed_surfaces(&scene, &clusters);
        let chosen = vec![true; placed.len()];
        let t = Instant::now();
        let set = bake::lightmaps::charts(&scene, &clusters, &placed, &chosen, None, &bake::progress::Silent);
        let chart_s = t.elapsed().as_secs_f64();
        let settings = set.settings;
        // The charts for xatlas's packer: world units, one connected piece
        // per chart (corners welded on equal UVs within a chart).
        let mut uv_verts: Vec<f32> = Vec::new();
        let mut uv_tris: Vec<[u32; 3]> = Vec::new();
        let mut uv_chart: Vec<u32> = Vec::new();
        for (ci, c) in set.charts.iter().enumerate() {
            let mut ids: std::collections::HashMap<[u64; 2], u32> = std::collections::HashMap::new();
            for t in &c.uvs {
                let tri = t.map(|p| {
                    *ids.entry([p.x.to_bits(), p.y.to_bits()]).or_insert_with(|| {
                        uv_verts.extend([p.x as f32, p.y as f32]);
                        (uv_verts.len() / 2 - 1) as u32
                    })
                });
                uv_tris.push(tri);
                uv_chart.push(ci as u32);
            }
        }
        let n_charts = set.charts.len();
        let singles = set.charts.iter().filter(|c| c.faces.len() == 1).count();
        let t = Instant::now();
        let packed = atlas::pack(set.charts, &settings)?;
        let pack_s = t.elapsed().as_secs_f64();
        packed
            .check(&settings)
            .map_err(|e| anyhow::anyhow!("{s}: the atlas failed its checks: {e}"))?;
        let pages: Vec<(u32, u32)> = packed.pages.iter().map(|p| (p.width, p.height)).collect();
        let grow = settings.gutter.div_ceil(2);
        let (texels, covered, grown) = atlas::coverage(
            &pages,
            (0..packed.charts.len()).flat_map(|ci| {
                let page = packed.charts[ci].page as usize;
                packed.texel_triangles(ci).into_iter().map(move |t| (page, t))
            }),
            grow,
        );
        let name = src.name();
        outln!(
            "| {name} | this project | {n_charts} | {singles} | {} | {texels} | {:.1}% | {:.1}% | | {chart_s:.2} | {pack_s:.2} |",
            pages.len(),
            100.0 * covered as f64 / texels as f64,
            100.0 * grown as f64 / texels as f64
        );
        rows.push(Row {
            scene: name.clone(),
            values: serde_json::json!({"packer": "this project", "charts": n_charts, "single_triangle_charts": singles,
                "pages": pages, "texels": texels, "coverage": covered as f64 / texels as f64,
                "coverage_padded": grown as f64 / texels as f64, "chart_seconds": chart_s, "pack_seconds": pack_s, "density": set.density, "gutter": settings.gutter}),
        });
        let Some(python) = xatlas else { continue };
        // The light-mapped meshes in world space, for xatlas's own charts.
        let mut verts: Vec<f32> = Vec::new();
        let mut tris: Vec<[u32; 3]> = Vec::new();
        for inst in &scene.instances {
            if inst.overrides.exclude {
                continue;
            }
            let m = &scene.meshes[inst.mesh as usize];
            let base = (verts.len() / 3) as u32;
            for p in &m.positions {
                let w: Vec3 = inst.world_from_object.transform_point3(*p);
                verts.extend(w.to_array());
            }
            tris.extend(m.triangles.iter().map(|t| t.map(|v| v + base)));
        }
        // xatlas pads each chart's image by `padding` texels; two padded
        // images may not overlap, so padding p keeps 2p texels between
        // charts: the bake's gutter.
        let padding = settings.gutter.div_ceil(2);
        let no_groups = Vec::new();
        for (mode, dims, v, t, g, label) in [
            ("full", 3, &verts, &tris, &no_groups, "xatlas, its own charts"),
            ("pack", 2, &uv_verts, &uv_tris, &uv_chart, "xatlas, these charts"),
        ] {
            let input = XatlasInput {
                mode,
                dims,
                verts: v,
                tris: t,
                groups: g,
            };
            let run = run_xatlas(python, &input, set.density, padding, &tmp)?;
            let (texels, covered, grown) = atlas::coverage(
                &run.pages,
                run.corners
                    .chunks_exact(3)
                    .map(|c| (c[0].0 as usize, [c[0].1, c[1].1, c[2].1])),
                padding,
            );
            let singles = if mode == "pack" {
                singles.to_string()
            } else {
                String::new()
            };
            // On this project's charts, the page checks this project's
            // layouts pass (UVs inside, no overlaps, the gutter kept), run
            // on xatlas's layout.
            let checked = (mode == "pack").then(|| {
                let mut charts: Vec<atlas::PlacedChart> = (0..n_charts)
                    .map(|_| atlas::PlacedChart {
                        page: 0,
                        faces: Vec::new(),
                        uvs: Vec::new(),
                        rotation: 0.0,
                        distortion: Default::default(),
                    })
                    .collect();
                for (t, c) in run.corners.chunks_exact(3).enumerate() {
                    let ch = &mut charts[uv_chart[t] as usize];
                    let Some(&(w, h)) = run.pages.get(c[0].0 as usize) else {
                        continue;
                    };
                    ch.page = c[0].0;
                    ch.faces.push(t as u32);
                    // xatlas turns a chart by swapping u and v, a mirror:
                    // its triangles are put back in counter-clockwise order
                    // for the overlap test.
                    let mut tri = [0, 1, 2].map(|k| [(c[k].1.x / w as f64) as f32, (c[k].1.y / h as f64) as f32]);
                    if (c[1].1 - c[0].1).perp_dot(c[2].1 - c[0].1) < 0.0 {
                        tri.swap(1, 2);
                    }
                    ch.uvs.push(tri);
                }
                let laid = atlas::Atlas {
                    pages: run
                        .pages
                        .iter()
                        .map(|&(width, height)| atlas::Page { width, height })
                        .collect(),
                    charts,
                    texels_per_unit: set.density,
                    gutter: settings.gutter,
                };
                match laid.check(&settings) {
                    Ok(()) => "passes".to_string(),
                    Err(e) => format!("fails: {e}"),
                }
            });
            if let Some(c) = &checked {
                outln!("  (xatlas's layout of these charts against this project's page checks: {c})");
            }
            outln!(
                "| {name} | {label} | {} | {singles} | {} | {texels} | {:.1}% | {:.1}% | {:.1}% | | {:.2} |",
                run.charts,
                run.pages.len(),
                100.0 * covered as f64 / texels as f64,
                100.0 * grown as f64 / texels as f64,
                100.0 * run.reported,
                run.seconds
            );
            rows.push(Row {
                scene: name.clone(),
                values: serde_json::json!({"packer": label, "charts": run.charts, "pages": run.pages, "texels": texels,
                    "coverage": covered as f64 / texels as f64,
                    "coverage_padded": grown as f64 / texels as f64, "reported": run.reported, "seconds": run.seconds,
                    "padding": padding, "page_checks": checked}),
            });
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(rows)
}
