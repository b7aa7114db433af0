//! `cargo xtask patches`: the patch-refinement study of `docs/patchmesh.md`
//! (thesis fig. 4.8 and 4.9). A CAD-like panel of long, thin fan triangles
//! lies under a point light, half of it in the sharp shadow of an edge that
//! crosses the triangles at an angle. Each refinement mode (BSP with and
//! without snapping, regular quadtree, none) is solved over a ladder of ε;
//! every output is compared with the exact radiosity (direct light only: a
//! flat panel does not see itself, and the blocker is analytic), and its
//! triangles' shape and t-vertices counted. Writes `patches.json`, an SVG
//! of error against output triangles, and top views of the meshes.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use facecluster::{ClusterParams, FaceClusters};
use glam::{DMat4, DVec2, DVec3, Vec3};
use hrsolver::hierarchical::{LightInput, MeshInput, Solver, SolverSettings, SurfaceInput};
use hrsolver::transfer::Visibility;
use patchmesh::SplitRule;
use plotters::prelude::*;
use serde::Serialize;

const LIGHT: DVec3 = DVec3::new(0.45, 0.5, 1.0);
const RHO: f64 = 0.6;
/// The blocker's edge direction on the panel (the shadow's too): 25° off x.
const EDGE_DEG: f64 = 25.0;

fn edge_normal() -> DVec2 {
    let a = EDGE_DEG.to_radians();
    DVec2::new(-a.sin(), a.cos())
}

/// A half-plane blocker at z = 0.5 whose edge passes under the light, on
/// the side `n · (p − light) < 0`.
struct EdgeBlocker;

impl Visibility for EdgeBlocker {
    fn visible(&self, a: DVec3, b: DVec3) -> bool {
        let (za, zb) = (a.z - 0.5, b.z - 0.5);
        if za * zb >= 0.0 {
            return true;
        }
        let p = a + (b - a) * (za / (za - zb));
        edge_normal().dot(p.truncate() - LIGHT.truncate()) >= 0.0
    }
}

/// Exact radiosity of the panel at `x`.
fn exact(x: DVec3) -> f64 {
    if edge_normal().dot(x.truncate() - LIGHT.truncate()) < 0.0 {
        return 0.0;
    }
    let d = LIGHT - x;
    let r2 = d.length_squared();
    RHO * (d.z / r2.sqrt()) / r2
}

/// The panel: the unit square as one fan from the corner (0, 0) to `n`
/// points along each of the far sides, so its triangles are slivers of
/// aspect up to about `n` (a CAD tessellation of a flat face).
pub fn panel(n: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = vec![Vec3::ZERO];
    for k in 0..=n {
        p.push(Vec3::new(1.0, k as f32 / n as f32, 0.0));
    }
    for k in 1..=n {
        p.push(Vec3::new(1.0 - k as f32 / n as f32, 1.0, 0.0));
    }
    let t = (1..p.len() as u32 - 1).map(|i| [0, i, i + 1]).collect();
    (p, t)
}

/// One solve and what it measured.
#[derive(Clone, Debug, Serialize)]
pub struct PatchRun {
    /// "bsp", "bsp-no-snap", "regular" or "off".
    pub mode: String,
    /// Final ε.
    pub epsilon: f64,
    /// Output triangles.
    pub triangles: usize,
    /// Patch leaves (0 without patches).
    pub leaves: usize,
    /// Distinct t-vertices before triangulation.
    pub t_vertices: usize,
    /// Patch elements made.
    pub patches: usize,
    /// Area-weighted mean |B − exact| over the panel, relative to the mean exact B.
    pub error: f64,
    /// Minimum-angle distribution of the output triangles (degrees): 5th, 25th, 50th percentile.
    pub min_angle_p5: f64,
    /// 25th percentile.
    pub min_angle_p25: f64,
    /// Median.
    pub min_angle_p50: f64,
    /// Share of output triangles with a minimum angle under 5°.
    pub below_5deg: f64,
    /// Solve seconds.
    pub seconds: f64,
    /// Solver bytes (patch meshes included).
    pub solver_bytes: usize,
}

struct Output {
    tris: Vec<[DVec3; 3]>,
    b: Vec<[f64; 3]>,
    run: PatchRun,
}

fn solve(p: &[Vec3], t: &[[u32; 3]], mode: &str, epsilon: f64) -> Output {
    let rule = match mode {
        "bsp" => Some(SplitRule::default()),
        "bsp-no-snap" => Some(SplitRule::Bsp { snap: 0.0 }),
        "regular" => Some(SplitRule::Regular),
        _ => None,
    };
    let fc = FaceClusters::build(p, t, None, &ClusterParams::default()).expect("the panel clusters");
    let mesh = MeshInput {
        positions: p,
        triangles: t,
        clusters: &fc,
    };
    let surfaces: Vec<SurfaceInput> = (0..fc.surfaces.len() as u32)
        .map(|s| SurfaceInput {
            mesh: 0,
            surface: s,
            world_from_object: DMat4::IDENTITY,
            reflectance: DVec3::splat(RHO),
            emission: DVec3::ZERO,
        })
        .collect();
    let light = LightInput::Point {
        position: LIGHT,
        intensity: DVec3::ONE,
    };
    let settings = SolverSettings {
        epsilon,
        patches: rule,
        patch_max_depth: 16,
        patch_min_size: 1e-4,
        ..Default::default()
    };
    let t0 = Instant::now();
    let mut solver = Solver::new(vec![mesh], surfaces, vec![light], 1.0, settings, &EdgeBlocker);
    solver.solve(&EdgeBlocker, |_| true);
    let seconds = t0.elapsed().as_secs_f64();
    // Output triangles with vertex radiosity (area-weighted means, as the baker).
    let mut tris: Vec<([u32; 3], DVec3, f64)> = Vec::new();
    let mut new_pos: HashMap<u32, DVec3> = HashMap::new();
    let (mut leaves, mut t_vertices) = (0, 0);
    for s in 0..fc.surfaces.len() {
        match solver.refined_surface(s) {
            Some(r) => {
                leaves += r.leaves;
                t_vertices += r.t_vertices;
                for (k, x) in r.new_positions.iter().enumerate() {
                    new_pos.insert(r.first_new_vertex + k as u32 + (s as u32) * 1_000_000, *x);
                }
                let off = |v: u32| {
                    if v >= r.first_new_vertex {
                        v + (s as u32) * 1_000_000
                    } else {
                        v
                    }
                };
                tris.extend(
                    r.triangles
                        .iter()
                        .map(|x| (x.vertices.map(off), x.sum_normal, x.radiosity.x)),
                );
            }
            None => tris.extend(
                solver
                    .face_radiosity(s)
                    .into_iter()
                    .map(|(f, sn, b)| (t[f as usize], sn, b.x)),
            ),
        }
    }
    let pos = |v: u32| new_pos.get(&v).copied().unwrap_or_else(|| p[v as usize].as_dvec3());
    let mut acc: HashMap<u32, (f64, f64)> = HashMap::new();
    for (vs, sn, b) in &tris {
        for &v in vs {
            let e = acc.entry(v).or_default();
            e.0 += b * sn.length();
            e.1 += sn.length();
        }
    }
    let out_tris: Vec<[DVec3; 3]> = tris.iter().map(|x| x.0.map(pos)).collect();
    let out_b: Vec<[f64; 3]> = tris
        .iter()
        .map(|x| x.0.map(|v| acc[&v].0 / acc[&v].1.max(1e-300)))
        .collect();
    // Error on a fine grid inside every output triangle.
    let (mut err, mut ex) = (0.0, 0.0);
    for (x, b) in out_tris.iter().zip(&out_b) {
        let a = (x[1] - x[0]).cross(x[2] - x[0]).length() * 0.5;
        let n = 8;
        let w_each = a / (n * (n + 1) / 2) as f64;
        for i in 0..n {
            for j in 0..n - i {
                let (u, v) = ((i as f64 + 1.0 / 3.0) / n as f64, (j as f64 + 1.0 / 3.0) / n as f64);
                let w = 1.0 - u - v;
                let y = x[0] * w + x[1] * u + x[2] * v;
                let want = exact(y);
                err += (b[0] * w + b[1] * u + b[2] * v - want).abs() * w_each;
                ex += want * w_each;
            }
        }
    }
    let mut angles: Vec<f64> = out_tris
        .iter()
        .map(|x| {
            (0..3)
                .map(|k| {
                    (x[(k + 1) % 3] - x[k])
                        .angle_between(x[(k + 2) % 3] - x[k])
                        .to_degrees()
                })
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    angles.sort_by(f64::total_cmp);
    let pct = |q: f64| angles[((angles.len() - 1) as f64 * q) as usize];
    let run = PatchRun {
        mode: mode.to_string(),
        epsilon,
        triangles: out_tris.len(),
        leaves,
        t_vertices,
        patches: solver.stats.patches,
        error: err / ex.max(1e-300),
        min_angle_p5: pct(0.05),
        min_angle_p25: pct(0.25),
        min_angle_p50: pct(0.5),
        below_5deg: angles.iter().filter(|&&a| a < 5.0).count() as f64 / angles.len() as f64,
        seconds,
        solver_bytes: solver.memory_bytes(),
    };
    Output {
        tris: out_tris,
        b: out_b,
        run,
    }
}

/// Top view of an output over the square `[lo, lo + span]²` of the panel:
/// Gouraud radiosity, with the edges drawn over it when `edges`.
fn picture(o: &Output, size: u32, lo: DVec2, span: f64, edges: bool, path: &Path) -> Result<()> {
    let mut img = image::RgbImage::new(size, size);
    let max = o.b.iter().flatten().fold(0.0f64, |a, &b| a.max(b)).max(1e-12);
    let k = (size - 1) as f64 / span;
    let to_px = |x: DVec3| DVec2::new((x.x - lo.x) * k, (lo.y + span - x.y) * k);
    for (t, b) in o.tris.iter().zip(&o.b) {
        let q = t.map(to_px);
        let lo = q
            .iter()
            .fold(DVec2::splat(f64::INFINITY), |a, p| a.min(*p))
            .max(DVec2::ZERO);
        let hi = q
            .iter()
            .fold(DVec2::splat(f64::NEG_INFINITY), |a, p| a.max(*p))
            .min(DVec2::splat((size - 1) as f64));
        let den = (q[1] - q[0]).perp_dot(q[2] - q[0]);
        if den.abs() < 1e-12 {
            continue;
        }
        for y in lo.y.floor() as u32..=hi.y.ceil() as u32 {
            for x in lo.x.floor() as u32..=hi.x.ceil() as u32 {
                let c = DVec2::new(x as f64, y as f64);
                let u = (c - q[0]).perp_dot(q[2] - q[0]) / den;
                let v = (q[1] - q[0]).perp_dot(c - q[0]) / den;
                if u < -1e-9 || v < -1e-9 || u + v > 1.0 + 1e-9 || x >= size || y >= size {
                    continue;
                }
                let r = (b[0] * (1.0 - u - v) + b[1] * u + b[2] * v) / max;
                let g = (r.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0) as u8;
                img.put_pixel(x, y, image::Rgb([g, g, (g as f64 * 0.9) as u8]));
            }
        }
    }
    // Edges.
    for t in o.tris.iter().filter(|_| edges) {
        for k in 0..3 {
            let (a, b) = (to_px(t[k]), to_px(t[(k + 1) % 3]));
            let steps = ((b - a).length().ceil() as usize).max(1);
            for s in 0..=steps {
                let p = a + (b - a) * (s as f64 / steps as f64);
                let (x, y) = (p.x.round() as u32, p.y.round() as u32);
                if p.x >= 0.0 && p.y >= 0.0 && x < size && y < size {
                    img.put_pixel(x, y, image::Rgb([200, 40, 40]));
                }
            }
        }
    }
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
    Ok(bake::pipeline::write_atomic(path, &png)?)
}

/// Runs the study and writes its files under `out`.
pub fn run(out: &Path, fan: u32) -> Result<Vec<PatchRun>> {
    std::fs::create_dir_all(out)?;
    let (p, t) = panel(fan);
    let ladder = [3e-3, 1e-3, 3e-4, 1e-4, 3e-5];
    let mut runs = Vec::new();
    let mut pictures: Vec<(String, Output)> = Vec::new();
    for mode in ["bsp", "bsp-no-snap", "regular"] {
        for &eps in &ladder {
            let o = solve(&p, &t, mode, eps);
            crate::outln!(
                "{mode:12} ε {eps:7.0e}: {:6} triangles, {:6} t-vertices, error {:6.2}%, min angle p5 {:5.1}° p50 {:5.1}°, {:5.1}% under 5°, {:.3} s, {:.1} MiB",
                o.run.triangles,
                o.run.t_vertices,
                o.run.error * 100.0,
                o.run.min_angle_p5,
                o.run.min_angle_p50,
                o.run.below_5deg * 100.0,
                o.run.seconds,
                o.run.solver_bytes as f64 / 1048576.0
            );
            runs.push(o.run.clone());
            if eps == 1e-4 {
                pictures.push((mode.to_string(), o));
            }
        }
    }
    let off = solve(&p, &t, "off", 1e-4);
    crate::outln!(
        "{:12} ε {:7.0e}: {:6} triangles, error {:6.2}%, {:.3} s, {:.1} MiB",
        "off",
        1e-4,
        off.run.triangles,
        off.run.error * 100.0,
        off.run.seconds,
        off.run.solver_bytes as f64 / 1048576.0
    );
    runs.push(off.run.clone());
    pictures.push(("off".into(), off));
    for (name, o) in &pictures {
        picture(
            o,
            512,
            DVec2::ZERO,
            1.0,
            false,
            &out.join(format!("patches-{name}.png")),
        )?;
        // The shadow's edge near the panel's middle, with the mesh.
        picture(
            o,
            512,
            DVec2::new(0.55, 0.45),
            0.2,
            true,
            &out.join(format!("patches-{name}-wire.png")),
        )?;
    }
    bake::pipeline::write_atomic(
        &out.join("patches.json"),
        serde_json::to_string_pretty(&runs)?.as_bytes(),
    )?;
    // Error against output triangles.
    let svg = out.join("patches-error.svg");
    {
        let root = SVGBackend::new(&svg, (720, 480)).into_drawing_area();
        root.fill(&WHITE)?;
        let xs: Vec<f64> = runs.iter().map(|r| r.triangles as f64).collect();
        let ys: Vec<f64> = runs.iter().map(|r| r.error * 100.0).collect();
        let (x0, x1) = (
            xs.iter().cloned().fold(f64::INFINITY, f64::min),
            xs.iter().cloned().fold(0.0, f64::max),
        );
        let (y0, y1) = (
            ys.iter().cloned().fold(f64::INFINITY, f64::min),
            ys.iter().cloned().fold(0.0, f64::max),
        );
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Sliver panel under a sharp shadow: error against output triangles",
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d((x0 * 0.8..x1 * 1.25).log_scale(), (y0 * 0.8..y1 * 1.25).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("output triangles")
            .y_desc("mean |B − exact| (% of mean B)")
            .draw()?;
        for (mode, colour) in [
            ("bsp", RED),
            ("bsp-no-snap", MAGENTA),
            ("regular", BLUE),
            ("off", BLACK),
        ] {
            let pts: Vec<(f64, f64)> = runs
                .iter()
                .filter(|r| r.mode == mode)
                .map(|r| (r.triangles as f64, r.error * 100.0))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))?
                .label(mode)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))?;
        }
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE)
            .draw()?;
        root.present()?;
    }
    Ok(runs)
}
