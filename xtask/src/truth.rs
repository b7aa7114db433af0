//! `cargo xtask truth OUT --scene SCENE`: what a viewer shows of a bake,
//! against the independent reference (`crates/reference`), at points
//! sampled uniformly by area over the baked surfaces.
//!
//! The baked value at a point is what any glTF viewer displays there, in
//! linear radiosity: barycentric `_RADIOSITY` on vertex-lit primitives, a
//! bilinear sample of the linear page `OUT/lightmap-N.exr` at the
//! interpolated `TEXCOORD_1` on light-mapped ones (glTF convention: v = 0 is
//! the first row, texel centres at (i + 0.5) / size, clamped to the edge).
//! The reference radiosity comes from the scene file itself, read by the
//! scene loader and converted by the reference crate, so it shares no code
//! with the solver. Points that no surface of the reference lies under
//! (coplanar overlaps, covered faces) are dropped and counted, and so are
//! points on emitters: their emission would swell the mean that every
//! error is divided by (the Cornell box's lamp, 0.7% of its area, raised it
//! from 0.41 to 0.60 and made every relative error a third smaller than
//! `mitsuba_points.py`'s over the same bake).
//!
//! Errors are relative to the mean reference radiosity, as in
//! `../shared/tools/mitsuba_points.py`: `mae` (mean absolute), `rmse`,
//! `bias` (mean signed), and the median and 90th percentile of per-point
//! relative errors `|b − r| / max(r, 0.1 mean r)`; `noise` is the mean
//! absolute error a perfect bake would show against this reference's own
//! noise (√(2/π) × its standard error, averaged); `± pts` is the standard
//! error of `mae` from the choice of points (the spread of the points'
//! absolute errors over √points): two bakes whose figures differ by less
//! are not told apart by this many points.

use std::path::Path;

use anyhow::{Context, Result};
use glam::{DVec3, Vec3};
use serde::Serialize;

/// A point is hidden when the back of a surface lies within this share of
/// the scene's size straight above it (the Cornell box's lamp hangs 0.8 mm,
/// 0.08%, under its ceiling) ...
const HIDDEN_GAP: f64 = 2e-3;
/// ... or when all of this many directions over its hemisphere meet backs.
const HIDDEN_RAYS: usize = 64;

/// How many points, how many paths.
#[derive(Clone, Copy, Debug)]
pub struct TruthOptions {
    /// Points sampled over the baked surfaces.
    pub points: usize,
    /// Reference paths per point.
    pub paths: usize,
    /// Reflections a reference path may make (`None`: no limit).
    pub max_bounces: Option<u32>,
    /// Seed for the points and the paths.
    pub seed: u64,
}

impl Default for TruthOptions {
    fn default() -> Self {
        TruthOptions {
            points: 2000,
            paths: 1024,
            max_bounces: None,
            seed: 1,
        }
    }
}

/// A point a viewer shows, and the value it shows there.
#[derive(Clone, Debug, Serialize)]
pub struct ViewerPoint {
    /// World position.
    pub p: [f64; 3],
    /// Unit front normal.
    pub n: [f64; 3],
    /// The baked radiosity a viewer shows (linear).
    pub baked: [f64; 3],
    /// Whether it lies on a light-mapped primitive.
    pub light_mapped: bool,
    /// The baked mesh (node) it lies on.
    pub mesh: String,
}

/// Error measures against the reference, per channel R, G, B and luminance Y.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Measures {
    /// Points measured.
    pub points: usize,
    /// Mean reference radiosity (R, G, B, Y).
    pub mean_reference: [f64; 4],
    /// Mean absolute error over the mean reference.
    pub mae: [f64; 4],
    /// The standard error of `mae` from the choice of points: the spread
    /// of the points' absolute errors over √points (the errors are heavy-
    /// tailed, so at 2,000 points it can be a tenth of `mae`).
    pub mae_se: [f64; 4],
    /// Root mean square error over the mean reference.
    pub rmse: [f64; 4],
    /// Mean signed error over the mean reference.
    pub bias: [f64; 4],
    /// Median per-point relative error.
    pub median: [f64; 4],
    /// 90th percentile of per-point relative errors.
    pub p90: [f64; 4],
    /// The reference's own noise, as the mean absolute error a perfect bake would show.
    pub noise: [f64; 4],
}

/// One mesh's share of the error.
#[derive(Clone, Debug, Serialize)]
pub struct MeshError {
    /// The baked mesh.
    pub mesh: String,
    /// Points on it.
    pub points: usize,
    /// Its mean signed luminance error over the whole scene's mean reference.
    pub bias: f64,
    /// Its mean absolute luminance error over the whole scene's mean reference.
    pub mae: f64,
}

/// What `cargo xtask truth` measured.
#[derive(Clone, Debug, Serialize)]
pub struct TruthReport {
    /// The bake's folder.
    pub bake: String,
    /// The scene the reference was built from.
    pub scene: String,
    /// Points sampled, and of those dropped (no single surface under them).
    pub sampled: usize,
    /// Points dropped.
    pub dropped: usize,
    /// Points on emitting surfaces, left out of every measure.
    pub on_emitters: usize,
    /// Points no viewer can see ([`reference::Reference::hidden`]: inside
    /// closed objects, or under a surface hung just above them), left out
    /// of every measure.
    #[serde(default)]
    pub hidden: usize,
    /// The mean luminance the bake gives the hidden points, over the
    /// measured points' mean reference (light the solver spends where no
    /// one looks; the reference gives them about none).
    #[serde(default)]
    pub hidden_baked: f64,
    /// Reference paths per point.
    pub paths: usize,
    /// Path-length limit of the reference (`None`: unlimited).
    pub max_bounces: Option<u32>,
    /// Every measured point.
    pub all: Measures,
    /// Points on vertex-lit primitives.
    pub vertex_lit: Measures,
    /// Points on light-mapped primitives.
    pub light_mapped: Measures,
    /// Points the reference finds lit (radiosity above zero).
    pub lit_only: Measures,
    /// The meshes that add most to the absolute error, worst first (at most 12).
    pub worst_meshes: Vec<MeshError>,
    /// Seconds the reference took.
    pub seconds: f64,
    /// Every measured point with the reference there (not in truth.json;
    /// `cargo xtask truth --points-json` writes them for
    /// `mitsuba_points.py --at-points`).
    #[serde(skip)]
    pub points: Vec<MeasuredPoint>,
}

/// One measured point: where, what the bake shows, what the reference finds.
#[derive(Clone, Debug, Serialize)]
pub struct MeasuredPoint {
    /// The baked mesh it lies on.
    pub name: String,
    /// World position.
    pub p: [f64; 3],
    /// Unit front normal.
    pub n: [f64; 3],
    /// What a viewer shows (linear radiosity).
    pub baked: [f64; 3],
    /// The reference radiosity.
    #[serde(rename = "B")]
    pub reference: [f64; 3],
    /// Its standard error.
    #[serde(rename = "B_se")]
    pub reference_se: [f64; 3],
}

/// A linear light-map page.
struct Page {
    width: u32,
    height: u32,
    texels: Vec<f32>,
}

impl Page {
    fn bilinear(&self, uv: [f64; 2]) -> DVec3 {
        let (w, h) = (self.width as f64, self.height as f64);
        let x = (uv[0] * w - 0.5).clamp(0.0, w - 1.0);
        let y = (uv[1] * h - 0.5).clamp(0.0, h - 1.0);
        let (x0, y0) = (x.floor() as u32, y.floor() as u32);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let at = |x: u32, y: u32| {
            let i = 3 * (y as usize * self.width as usize + x as usize);
            DVec3::new(
                self.texels[i] as f64,
                self.texels[i + 1] as f64,
                self.texels[i + 2] as f64,
            )
        };
        let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
        let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy
    }
}

/// `count` points uniform by area over the baked surfaces (seeded), with
/// the value a viewer shows at each. `pages` are the linear light maps.
fn viewer_points(
    bake: &lightbake::BakedScene,
    pages: &[Option<Page>],
    count: usize,
    seed: u64,
) -> Result<Vec<ViewerPoint>> {
    // Every triangle, world space, with its mesh, its primitive and its area.
    let mut tris: Vec<(usize, usize, [DVec3; 3], f64)> = Vec::new();
    for (mi, m) in bake.meshes.iter().enumerate() {
        let world: Vec<DVec3> = m
            .positions
            .iter()
            .map(|p| m.world_from_object.transform_point3(Vec3::from(*p)).as_dvec3())
            .collect();
        for t in 0..m.indices.len() / 3 {
            let c = [0, 1, 2].map(|k| world[m.indices[3 * t + k] as usize]);
            let area = 0.5 * (c[1] - c[0]).cross(c[2] - c[0]).length();
            if area > 0.0 {
                tris.push((mi, t, c, area));
            }
        }
    }
    anyhow::ensure!(!tris.is_empty(), "the bake has no triangles");
    let mut cdf = Vec::with_capacity(tris.len());
    let mut acc = 0.0;
    for t in &tris {
        acc += t.3;
        cdf.push(acc);
    }
    let mut rng = reference::sampling::Rng::new(seed, 0xba4e);
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        let x = rng.f64() * acc;
        let k = cdf.partition_point(|&c| c <= x).min(tris.len() - 1);
        let (mi, t, c, _) = tris[k];
        let (u, v) = reference::sampling::triangle(rng.f64(), rng.f64());
        let w = [1.0 - u - v, u, v];
        let p = c[0] * w[0] + c[1] * w[1] + c[2] * w[2];
        let n = (c[1] - c[0]).cross(c[2] - c[0]).normalize();
        let m = &bake.meshes[mi];
        let idx = [0, 1, 2].map(|j| m.indices[3 * t + j] as usize);
        let page = m
            .primitives
            .iter()
            .find(|pr| (pr.first as usize..(pr.first + pr.count) as usize).contains(&(3 * t)))
            .and_then(|pr| pr.light_map);
        let (baked, light_mapped) = match (&m.light_map_uvs, page) {
            (Some(uvs), Some(page)) => {
                let uv = [0, 1].map(|a| (0..3).map(|j| uvs[idx[j]][a] as f64 * w[j]).sum::<f64>());
                let pg = pages
                    .get(page as usize)
                    .and_then(Option::as_ref)
                    .with_context(|| format!("mesh '{}' uses light-map page {page}, which is missing", m.name))?;
                (pg.bilinear(uv), true)
            }
            _ => {
                let b: DVec3 = (0..3).map(|j| Vec3::from(m.radiosity[idx[j]]).as_dvec3() * w[j]).sum();
                (b, false)
            }
        };
        out.push(ViewerPoint {
            p: p.to_array(),
            n: n.to_array(),
            baked: baked.to_array(),
            light_mapped,
            mesh: m.name.clone(),
        });
    }
    Ok(out)
}

fn lum(v: DVec3) -> f64 {
    0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z
}

fn rgby(v: DVec3) -> [f64; 4] {
    [v.x, v.y, v.z, lum(v)]
}

/// The measures over `pairs` of (baked, reference, reference standard error).
fn measures(pairs: &[(DVec3, DVec3, DVec3)]) -> Measures {
    let n = pairs.len();
    if n == 0 {
        return Measures::default();
    }
    let mut m = Measures {
        points: n,
        ..Default::default()
    };
    for c in 0..4 {
        let pick = |v: DVec3| rgby(v)[c];
        // The standard error of Y from the channels' (taken independent).
        let se = |s: DVec3| match c {
            3 => ((0.2126 * s.x).powi(2) + (0.7152 * s.y).powi(2) + (0.0722 * s.z).powi(2)).sqrt(),
            _ => pick(s),
        };
        let mean_ref = pairs.iter().map(|p| pick(p.1)).sum::<f64>() / n as f64;
        let norm = mean_ref.abs().max(f64::MIN_POSITIVE);
        let diffs: Vec<f64> = pairs.iter().map(|p| pick(p.0) - pick(p.1)).collect();
        m.mean_reference[c] = mean_ref;
        m.mae[c] = diffs.iter().map(|d| d.abs()).sum::<f64>() / n as f64 / norm;
        if n > 1 {
            let mean_abs = m.mae[c] * norm;
            let var = diffs.iter().map(|d| (d.abs() - mean_abs).powi(2)).sum::<f64>() / (n - 1) as f64;
            m.mae_se[c] = (var / n as f64).sqrt() / norm;
        }
        m.rmse[c] = (diffs.iter().map(|d| d * d).sum::<f64>() / n as f64).sqrt() / norm;
        m.bias[c] = diffs.iter().sum::<f64>() / n as f64 / norm;
        m.noise[c] = pairs.iter().map(|p| se(p.2)).sum::<f64>() / n as f64 * (2.0 / std::f64::consts::PI).sqrt() / norm;
        let mut rel: Vec<f64> = pairs
            .iter()
            .zip(&diffs)
            .map(|(p, d)| d.abs() / pick(p.1).max(0.1 * mean_ref).max(f64::MIN_POSITIVE))
            .collect();
        rel.sort_by(f64::total_cmp);
        m.median[c] = rel[n / 2];
        m.p90[c] = rel[((n - 1) as f64 * 0.9) as usize];
    }
    m
}

/// Measures the bake in `out` (its `baked.glb` and `lightmap-N.exr`)
/// against the reference built from `source` (the scene the bake was made
/// from: a file, or a generated `cad:` or `room:` scene).
pub fn run(out: &Path, source: &bake::pipeline::SceneSource, opts: &TruthOptions) -> Result<TruthReport> {
    let glb = out.join("baked.glb");
    let bake = bake::render::read_bake(&glb)?;
    let pages: Vec<Option<Page>> = (0..bake.light_maps.len())
        .map(|i| {
            let path = out.join(format!("lightmap-{i}.exr"));
            let img = image::open(&path).ok()?.into_rgb32f();
            Some(Page {
                width: img.width(),
                height: img.height(),
                texels: img.into_raw(),
            })
        })
        .collect();
    let (scene, _) = bake::pipeline::load(source, &bake::progress::Silent)
        .with_context(|| format!("loading {} for the reference", source.name()))?;
    let reference = reference::Reference::new(&scene);
    let pts = viewer_points(&bake, &pages, opts.points, opts.seed)?;
    let t = std::time::Instant::now();
    let query: Vec<reference::Point> = pts
        .iter()
        .map(|p| reference::Point {
            position: DVec3::from(p.p),
            normal: DVec3::from(p.n),
        })
        .collect();
    let settings = reference::Settings {
        paths: opts.paths,
        max_bounces: opts.max_bounces,
        seed: opts.seed,
    };
    let refs = reference.radiosity(&query, &settings);
    let seconds = t.elapsed().as_secs_f64();
    let mut all = Vec::new();
    let (mut vertex, mut mapped, mut lit) = (Vec::new(), Vec::new(), Vec::new());
    let mut per_mesh: std::collections::BTreeMap<&str, (usize, f64, f64)> = Default::default();
    let mut points = Vec::with_capacity(pts.len());
    let mut on_emitters = 0usize;
    let (mut hidden, mut hidden_sum) = (0usize, 0.0);
    let gap = HIDDEN_GAP * reference.scale();
    for (p, r) in pts.iter().zip(&refs) {
        let Some(r) = r else { continue };
        if reference.surface(r.triangle).1.max_element() > 0.0 {
            on_emitters += 1;
            continue;
        }
        if reference.hidden(r.triangle, DVec3::from(p.p), HIDDEN_RAYS, gap) {
            hidden += 1;
            hidden_sum += lum(DVec3::from(p.baked));
            continue;
        }
        points.push(MeasuredPoint {
            name: p.mesh.clone(),
            p: p.p,
            n: p.n,
            baked: p.baked,
            reference: r.radiosity.to_array(),
            reference_se: r.std_error.to_array(),
        });
        let pair = (DVec3::from(p.baked), r.radiosity, r.std_error);
        all.push(pair);
        if p.light_mapped {
            mapped.push(pair);
        } else {
            vertex.push(pair);
        }
        if r.radiosity.max_element() > 0.0 {
            lit.push(pair);
        }
        let e = per_mesh.entry(p.mesh.as_str()).or_default();
        let d = lum(pair.0) - lum(pair.1);
        e.0 += 1;
        e.1 += d;
        e.2 += d.abs();
    }
    let all_m = measures(&all);
    let norm = all_m.mean_reference[3].max(f64::MIN_POSITIVE) * all.len().max(1) as f64;
    let mut worst: Vec<MeshError> = per_mesh
        .into_iter()
        .map(|(mesh, (n, s, a))| MeshError {
            mesh: mesh.to_string(),
            points: n,
            bias: s / norm,
            mae: a / norm,
        })
        .collect();
    worst.sort_by(|a, b| b.mae.total_cmp(&a.mae));
    worst.truncate(12);
    Ok(TruthReport {
        bake: out.display().to_string(),
        scene: source.name(),
        sampled: pts.len(),
        dropped: pts.len() - all.len() - on_emitters - hidden,
        on_emitters,
        hidden,
        hidden_baked: if hidden > 0 {
            hidden_sum / hidden as f64 / all_m.mean_reference[3].max(f64::MIN_POSITIVE)
        } else {
            0.0
        },
        paths: opts.paths,
        max_bounces: opts.max_bounces,
        all: all_m,
        vertex_lit: measures(&vertex),
        light_mapped: measures(&mapped),
        lit_only: measures(&lit),
        worst_meshes: worst,
        seconds,
        points,
    })
}

/// The report as the command prints it.
pub fn summary(r: &TruthReport) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let pct = |x: f64| format!("{:5.1}%", 100.0 * x);
    let _ = writeln!(
        o,
        "{} points ({} dropped: no single surface under them; left out: {} on emitters, {} that no viewer sees), {} reference paths each{}, {:.1} s",
        r.sampled - r.dropped - r.on_emitters - r.hidden,
        r.dropped,
        r.on_emitters,
        r.hidden,
        r.paths,
        r.max_bounces
            .map_or(String::new(), |b| format!(", at most {b} bounces")),
        r.seconds
    );
    let _ = writeln!(
        o,
        "{:14} {:>6} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7}",
        "luminance Y", "points", "mae", "± pts", "rmse", "bias", "median", "p90", "noise"
    );
    for (name, m) in [
        ("all", &r.all),
        ("vertex-lit", &r.vertex_lit),
        ("light-mapped", &r.light_mapped),
        ("lit only", &r.lit_only),
    ] {
        if m.points == 0 {
            continue;
        }
        // Errors are relative to the row's own mean: where the reference
        // finds (next to) no light, there is nothing to divide by.
        if m.mean_reference[3] <= 1e-6 * r.all.mean_reference[3].abs() {
            let _ = writeln!(
                o,
                "{name:14} {:>6}   (the reference finds no light at these points: no relative error)",
                m.points
            );
            continue;
        }
        let _ = writeln!(
            o,
            "{name:14} {:>6} {} {} {} {} {} {} {}",
            m.points,
            pct(m.mae[3]),
            pct(m.mae_se[3]),
            pct(m.rmse[3]),
            pct(m.bias[3]),
            pct(m.median[3]),
            pct(m.p90[3]),
            pct(m.noise[3])
        );
    }
    if !r.worst_meshes.is_empty() {
        let _ = writeln!(o, "largest shares of the error (luminance, over the scene's mean):");
        for m in r.worst_meshes.iter().take(6) {
            let _ = writeln!(
                o,
                "  {:32} {:5} points  mae {}  bias {}",
                m.mesh,
                m.points,
                pct(m.mae),
                pct(m.bias)
            );
        }
    }
    if r.hidden > 0 {
        let _ = writeln!(
            o,
            "hidden points: the bake gives them {} of the measured mean on average (light spent where no one looks)",
            pct(r.hidden_baked).trim()
        );
    }
    let _ = write!(
        o,
        "summary: mae {} (± {} from the choice of points) bias {} (Y) against the independent reference, its noise {}",
        pct(r.all.mae[3]).trim(),
        pct(r.all.mae_se[3]).trim(),
        pct(r.all.bias[3]).trim(),
        pct(r.all.noise[3]).trim()
    );
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mean_abs_errors_standard_error_is_the_points_spread_over_their_root() {
        let r = DVec3::splat(1.0);
        let se = DVec3::ZERO;
        // Absolute errors 0 and 0.2 alternating: mean 0.1, sample standard
        // deviation 0.1·√(n/(n−1)), standard error that over √n.
        let n = 400;
        let pairs: Vec<(DVec3, DVec3, DVec3)> = (0..n).map(|i| (if i % 2 == 0 { r } else { r * 1.2 }, r, se)).collect();
        let m = measures(&pairs);
        let want = 0.1 * (n as f64 / (n - 1) as f64).sqrt() / (n as f64).sqrt();
        assert!((m.mae[3] - 0.1).abs() < 1e-12, "{}", m.mae[3]);
        assert!((m.mae_se[3] - want).abs() < 1e-12, "{} against {want}", m.mae_se[3]);
        // Equal errors everywhere: the points cannot move the mean.
        let same: Vec<(DVec3, DVec3, DVec3)> = (0..n).map(|_| (r * 1.1, r, se)).collect();
        assert!(measures(&same).mae_se[3] < 1e-12);
    }
}
