//! `cargo xtask trade SCENE`: the speed/accuracy trade. The scene is loaded
//! and its hierarchies built once; the solve then runs for each point of a
//! sweep (ε, samples per link, final gather) and each result is compared
//! with a reference solve at a much finer ε and, unless turned off, with an
//! independent Monte Carlo path-traced reference at a sample of vertices
//! (`crate::reference`). A second sweep varies the light-map density over
//! one solution and measures how well the maps hold it. Writes tables, the
//! raw numbers and plots (error against time, memory against time, light-map
//! error against texels), and checks the solver's own error estimate
//! against the measured error.

use std::path::Path;

use anyhow::{Context, Result};
use plotters::prelude::*;
use serde::Serialize;

use bake::pipeline::{self, SceneSource, Stage};

/// One point of the sweep and what it measured.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct TradePoint {
    /// Final ε (relative).
    pub epsilon: f64,
    /// Sample pairs (and rays) per link.
    pub samples: usize,
    /// Rays per link of the final gather (0: off).
    pub final_gather: usize,
    /// Solve seconds (final gather included).
    pub seconds: f64,
    /// Bytes the solver held.
    pub solver_bytes: usize,
    /// Links at the end.
    pub links: usize,
    /// Rays cast (final gather included).
    pub rays: u64,
    /// Area-weighted relative RMS of vertex radiosity against the reference.
    pub relative_rms: f64,
    /// Area-weighted mean absolute error, relative to the reference's mean.
    pub relative_mean_abs: f64,
    /// The solver's own error estimate after its last iteration.
    pub error_estimate: f64,
    /// Relative RMS against the Monte Carlo reference.
    pub mc_relative_rms: Option<f64>,
    /// Mean absolute error against the Monte Carlo reference, relative.
    pub mc_relative_mean_abs: Option<f64>,
    /// The error estimate over the measured mean absolute error (against
    /// the Monte Carlo reference when there is one).
    pub estimate_ratio: f64,
}

/// One light-map density and how well its maps hold the solution.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct MapPoint {
    /// Texels per scene unit.
    pub density: f64,
    /// Texels in all pages.
    pub texels: u64,
    /// Pages.
    pub pages: usize,
    /// Charts.
    pub charts: usize,
    /// Atlas and map seconds.
    pub seconds: f64,
    /// Bytes of the pages on the GPU (RGBA16F).
    pub gpu_bytes: u64,
    /// Relative RMS of the maps against the refined solution they were drawn from.
    pub relative_rms: f64,
    /// Relative mean absolute error, likewise.
    pub relative_mean_abs: f64,
}

/// The Monte Carlo reference and the fine solve measured against it.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct McSummary {
    /// Paths per vertex (each of two runs).
    pub paths: usize,
    /// Samples of the vertices (by area; a vertex may be drawn more than once).
    pub points: usize,
    /// Distinct vertices among them.
    #[serde(default)]
    pub distinct_vertices: usize,
    /// The reference's own noise (relative RMS).
    pub noise: f64,
    /// Seconds.
    pub seconds: f64,
    /// The fine hierarchical reference against it: relative RMS.
    pub fine_relative_rms: f64,
    /// Likewise, mean absolute error.
    pub fine_relative_mean_abs: f64,
}

/// How the solver's error estimate follows the measured error.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct EstimateSummary {
    /// Smallest estimate / measured ratio over the sweep.
    pub min_ratio: f64,
    /// Largest.
    pub max_ratio: f64,
    /// Geometric mean.
    pub mean_ratio: f64,
    /// Spearman rank correlation of estimate and measured error over the
    /// sweep points without final gather (1: same order).
    pub rank_correlation: f64,
    /// The same against the fine hierarchical reference.
    pub rank_correlation_fine: f64,
    /// Geometric mean of estimate / mean abs. error against the fine reference.
    pub mean_ratio_fine: f64,
}

/// The sweep and its reference.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct Trade {
    /// The scene.
    pub scene: String,
    /// Reference ε.
    pub reference_epsilon: f64,
    /// Rays per link of the reference's final gather (0: none).
    pub reference_final_gather: usize,
    /// Reference solve seconds.
    pub reference_seconds: f64,
    /// The points.
    pub points: Vec<TradePoint>,
    /// The Monte Carlo reference, when it ran.
    pub monte_carlo: Option<McSummary>,
    /// The error estimate against the measured error.
    pub estimate: EstimateSummary,
    /// The light-map density sweep (empty when off).
    pub light_maps: Vec<MapPoint>,
}

/// What `trade` runs besides the solve sweep.
#[derive(Clone, Copy, Debug)]
pub struct TradeOptions {
    /// ε of the fine reference.
    pub reference_epsilon: f64,
    /// Rays per link of the fine reference's final gather (0: none).
    pub reference_final_gather: usize,
    /// Sweep points with a final gather.
    pub final_gather: bool,
    /// Paths per vertex of the Monte Carlo reference (0: none).
    pub mc_paths: usize,
    /// Vertices it samples.
    pub mc_points: usize,
    /// The light-map density sweep.
    pub light_maps: bool,
}

fn solve_once(
    baked: &mut pipeline::Baked,
    epsilon: f64,
    samples: usize,
    final_gather: usize,
) -> Result<(Vec<lightbake::BakedMesh>, bake::solve::SolveStats)> {
    solve_keep(baked, epsilon, samples, final_gather).map(|(m, s, _)| (m, s))
}

fn solve_keep(
    baked: &mut pipeline::Baked,
    epsilon: f64,
    samples: usize,
    final_gather: usize,
) -> Result<(
    Vec<lightbake::BakedMesh>,
    bake::solve::SolveStats,
    bake::solve::Solution,
)> {
    baked.scene.settings.solver_epsilon = epsilon;
    baked.scene.settings.solver_samples = samples;
    baked.scene.settings.solver_final_gather_samples = final_gather;
    let rays = baked.rays.as_ref().expect("the ray stage ran");
    let volumes = baked.volumes.as_ref().map(|v| &v.0);
    let (sol, stats) = bake::solve::solve(
        &baked.scene,
        &baked.clusters,
        rays,
        volumes,
        baked.lights.as_ref(),
        &bake::progress::Silent,
        None,
        None,
    )?;
    Ok((
        bake::output::build_scene(&baked.scene, &sol, &baked.clusters).meshes,
        stats,
        sol,
    ))
}

/// Runs the sweep on `scene` against a reference at `reference_epsilon`
/// with 16 samples per link and, when `reference_final_gather` > 0, a final
/// gather of that many rays per link: the best estimate of the radiosity at
/// the vertices themselves, which face averages only approximate on coarse
/// meshes. With `mc_paths` > 0 every point is also measured against the
/// Monte Carlo reference.
pub fn run(scene: &str, o: &TradeOptions, out: &Path) -> Result<Trade> {
    anyhow::ensure!(
        o.mc_paths == 0 || o.mc_points > 0,
        "--monte-carlo-points must be at least 1 (or --monte-carlo-paths 0 for no Monte Carlo reference)"
    );
    let src = SceneSource::parse(scene)?;
    let (mut baked, _) = pipeline::bake(&src, Stage::Bvh, None, &out.join("work"))?;
    let (reference, ref_stats) = solve_once(&mut baked, o.reference_epsilon, 16, o.reference_final_gather)?;
    crate::outln!(
        "fine reference: ε = {:e}, final gather {} rays per link, {:.2} s, {} links",
        o.reference_epsilon,
        o.reference_final_gather,
        ref_stats.seconds,
        ref_stats.links
    );
    let mc = if o.mc_paths > 0 {
        // The sample points: input vertices only (a bake without patches).
        let patches = baked.scene.settings.solver_patches;
        baked.scene.settings.solver_patches = scene::PatchRefinement::Off;
        let (inputs, _) = solve_once(&mut baked, 1e-2, 4, 0)?;
        baked.scene.settings.solver_patches = patches;
        let rays = baked.rays.as_ref().expect("the ray stage ran");
        let r = crate::reference::build(&baked.scene, rays, &inputs, o.mc_points, o.mc_paths)?;
        let (rms, mean_abs) = crate::reference::compare(&reference, &r)?;
        crate::outln!(
            "Monte Carlo reference: {} samples ({} distinct vertices) × {} paths × 2 runs, {:.1} s, own noise {:.2}% RMS; the fine solve against it: {:.2}% RMS, {:.2}% mean abs.",
            r.points.len(),
            r.distinct,
            r.paths,
            r.seconds,
            r.noise * 100.0,
            rms * 100.0,
            mean_abs * 100.0
        );
        Some((r, rms, mean_abs))
    } else {
        None
    };
    let mut points = Vec::new();
    let mut sweep = Vec::new();
    for samples in [4, 16] {
        for epsilon in [1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5] {
            sweep.push((epsilon, samples, 0));
        }
    }
    if o.final_gather {
        for epsilon in [1e-3, 1e-4] {
            sweep.push((epsilon, 16, 4));
        }
    }
    crate::outln!(
        "\n| ε | samples | final gather | solve s | solver MiB | links | rays | RMS vs fine | mean abs. vs fine | RMS vs MC | mean abs. vs MC | estimate | estimate / measured |"
    );
    crate::outln!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (epsilon, samples, fg) in sweep {
        let (meshes, st) = solve_once(&mut baked, epsilon, samples, fg)?;
        let c = crate::compare::compare_meshes(&meshes, &reference)?;
        let vs_mc = mc
            .as_ref()
            .map(|(r, _, _)| crate::reference::compare(&meshes, r))
            .transpose()?;
        let measured = vs_mc.map_or(c.relative_mean_abs, |m| m.1);
        let p = TradePoint {
            epsilon,
            samples,
            final_gather: fg,
            seconds: st.seconds,
            solver_bytes: st.solver_bytes,
            links: st.links,
            rays: st.rays + st.final_gather_rays,
            relative_rms: c.relative_rms,
            relative_mean_abs: c.relative_mean_abs,
            error_estimate: st.final_error_estimate,
            mc_relative_rms: vs_mc.map(|m| m.0),
            mc_relative_mean_abs: vs_mc.map(|m| m.1),
            estimate_ratio: st.final_error_estimate / measured.max(f64::MIN_POSITIVE),
        };
        let pct = |x: Option<f64>| x.map_or("–".to_string(), |x| format!("{:.2}%", x * 100.0));
        crate::outln!(
            "| {:e} | {} | {} | {:.3} | {:.1} | {} | {} | {:.2}% | {:.3}% | {} | {} | {:.3} | {:.1} |",
            p.epsilon,
            p.samples,
            if fg > 0 { format!("{fg} rays") } else { "off".into() },
            p.seconds,
            p.solver_bytes as f64 / 1048576.0,
            p.links,
            p.rays,
            p.relative_rms * 100.0,
            p.relative_mean_abs * 100.0,
            pct(p.mc_relative_rms),
            pct(p.mc_relative_mean_abs),
            p.error_estimate,
            p.estimate_ratio
        );
        points.push(p);
    }
    let estimate = estimate_summary(&points);
    crate::outln!(
        "\nerror estimate / measured mean abs. error: {:.2} to {:.2} (geometric mean {:.2}); rank correlation {:.2}; against the fine reference: geometric mean {:.2}, rank correlation {:.2}",
        estimate.min_ratio,
        estimate.max_ratio,
        estimate.mean_ratio,
        estimate.rank_correlation,
        estimate.mean_ratio_fine,
        estimate.rank_correlation_fine
    );
    let light_maps = if o.light_maps {
        map_sweep(&mut baked)?
    } else {
        Vec::new()
    };
    let trade = Trade {
        scene: scene.to_string(),
        reference_epsilon: o.reference_epsilon,
        reference_final_gather: o.reference_final_gather,
        reference_seconds: ref_stats.seconds,
        points,
        monte_carlo: mc.map(|(r, rms, mean_abs)| McSummary {
            paths: r.paths,
            points: r.points.len(),
            distinct_vertices: r.distinct,
            noise: r.noise,
            seconds: r.seconds,
            fine_relative_rms: rms,
            fine_relative_mean_abs: mean_abs,
        }),
        estimate,
        light_maps,
    };
    std::fs::create_dir_all(out)?;
    pipeline::write_atomic(&out.join("trade.json"), &serde_json::to_vec_pretty(&trade)?)?;
    for (file, what) in [
        ("error-vs-time.svg", Plot::Error),
        ("memory-vs-time.svg", Plot::Memory),
        ("estimate-vs-error.svg", Plot::Estimate),
    ] {
        let path = out.join(file);
        plot(&trade, what, &path)?;
        crate::outln!("wrote {}", path.display());
    }
    if !trade.light_maps.is_empty() {
        let path = out.join("lightmap-error-vs-texels.svg");
        plot_maps(&trade, &path)?;
        crate::outln!("wrote {}", path.display());
    }
    let _ = std::fs::remove_dir_all(out.join("work"));
    Ok(trade)
}

/// Values 1, 2, 5 × 10ᵏ in [a, b] (1 to 9 × 10ᵏ within a single decade).
fn nice_ticks(a: f64, b: f64) -> Vec<f64> {
    let (ka, kb) = (a.log10().floor() as i32, b.log10().floor() as i32);
    let steps: &[f64] = if ka == kb {
        &[1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]
    } else {
        &[1.0, 2.0, 5.0]
    };
    let mut out = Vec::new();
    for k in ka..=kb {
        for m in steps {
            let v = m * 10f64.powi(k);
            if v >= a && v <= b {
                out.push(v);
            }
        }
    }
    out
}

/// The charts `trade` draws: log-log, to SVG.
pub(crate) type LogLogChart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<LogCoord<f64>, LogCoord<f64>>>;

/// A log-log chart over the data range (x0..x1, y0..y1), padded, with its
/// mesh, labels and (where plotters draws too few) hand ticks.
pub(crate) fn log_log_chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    caption: String,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    (xdesc, ydesc): (&str, &str),
) -> Result<LogLogChart<'a, 'b>> {
    let (xs, ys) = ((x0 * 0.8, x1 * 1.25), (y0 * 0.8, y1 * 1.25));
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((xs.0..xs.1).log_scale(), (ys.0..ys.1).log_scale())?;
    chart
        .configure_mesh()
        .x_desc(xdesc)
        .y_desc(ydesc)
        .y_labels(8)
        .y_label_formatter(&|v| short(*v))
        .x_label_formatter(&|v| short(*v))
        .draw()?;
    hand_ticks(&mut chart, xs, ys)?;
    Ok(chart)
}

/// Hand-drawn ticks on a log y axis that holds fewer than two powers of
/// ten (plotters labels only those): grey lines and labels at the left.
fn hand_ticks<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<LogCoord<f64>, LogCoord<f64>>>,
    (xa, xb): (f64, f64),
    (ya, yb): (f64, f64),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let decades = (ya.log10().ceil() as i32..=yb.log10().floor() as i32).count();
    if decades >= 2 {
        return Ok(());
    }
    let ticks = nice_ticks(ya, yb);
    let grey = RGBColor(210, 210, 210);
    chart
        .draw_series(
            ticks
                .iter()
                .map(|&v| PathElement::new(vec![(xa, v), (xb, v)], grey.stroke_width(1))),
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    chart
        .draw_series(
            ticks
                .iter()
                .map(|&v| Text::new(short(v), (xa, v), ("sans-serif", 13).into_font().color(&BLACK))),
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}

/// A plot label: three significant digits, no trailing zeros.
fn short(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (2 - v.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Rewrites the plots of an earlier run from its `trade.json` in `out`.
pub fn replot(out: &Path) -> Result<()> {
    let path = out.join("trade.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let trade: Trade = serde_json::from_str(&text).with_context(|| path.display().to_string())?;
    for (file, what) in [
        ("error-vs-time.svg", Plot::Error),
        ("memory-vs-time.svg", Plot::Memory),
        ("estimate-vs-error.svg", Plot::Estimate),
    ] {
        plot(&trade, what, &out.join(file))?;
    }
    if !trade.light_maps.is_empty() {
        plot_maps(&trade, &out.join("lightmap-error-vs-texels.svg"))?;
    }
    Ok(())
}

/// Ratios and rank correlation of estimate against measured error.
fn estimate_summary(points: &[TradePoint]) -> EstimateSummary {
    let ratios: Vec<f64> = points
        .iter()
        .map(|p| p.estimate_ratio)
        .filter(|r| r.is_finite() && *r > 0.0)
        .collect();
    let min_ratio = ratios.iter().copied().fold(f64::INFINITY, f64::min);
    let max_ratio = ratios.iter().copied().fold(0.0, f64::max);
    let mean_ratio = (ratios.iter().map(|r| r.ln()).sum::<f64>() / ratios.len().max(1) as f64).exp();
    let plain: Vec<&TradePoint> = points.iter().filter(|p| p.final_gather == 0).collect();
    let measured = |p: &TradePoint| p.mc_relative_mean_abs.unwrap_or(p.relative_mean_abs);
    let rank = |v: Vec<f64>| {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        let mut r = vec![0.0; v.len()];
        for (k, &i) in idx.iter().enumerate() {
            r[i] = k as f64;
        }
        r
    };
    let spearman = |x: Vec<f64>, y: Vec<f64>| {
        let (ra, rb) = (rank(x), rank(y));
        let n = ra.len() as f64;
        let d2: f64 = ra.iter().zip(&rb).map(|(a, b)| (a - b).powi(2)).sum();
        if n > 1.0 {
            1.0 - 6.0 * d2 / (n * (n * n - 1.0))
        } else {
            0.0
        }
    };
    let estimates = || plain.iter().map(|p| p.error_estimate).collect::<Vec<f64>>();
    let rank_correlation = spearman(estimates(), plain.iter().map(|p| measured(p)).collect());
    let rank_correlation_fine = spearman(estimates(), plain.iter().map(|p| p.relative_mean_abs).collect());
    let fine: Vec<f64> = points
        .iter()
        .map(|p| p.error_estimate / p.relative_mean_abs)
        .filter(|r| r.is_finite() && *r > 0.0)
        .collect();
    let mean_ratio_fine = (fine.iter().map(|r| r.ln()).sum::<f64>() / fine.len().max(1) as f64).exp();
    EstimateSummary {
        min_ratio,
        max_ratio,
        mean_ratio,
        rank_correlation,
        rank_correlation_fine,
        mean_ratio_fine,
    }
}

/// Light maps at ¼ to 4× the budget's density over the default solve
/// (ε 1e-4, 16 samples), every surface light-mapped.
fn map_sweep(baked: &mut pipeline::Baked) -> Result<Vec<MapPoint>> {
    let (_, _, sol) = solve_keep(baked, 1e-4, 16, 0)?;
    let scene = &mut baked.scene;
    scene.settings.lightmap_density = None;
    let base = bake::lightmaps::plan(
        scene,
        &baked.clusters,
        &sol,
        Some(scene::Representation::Lightmap),
        None,
    )?
    .map_or(1.0, |p| p.stats.density);
    crate::outln!(
        "\n| density (texels/unit) | texels | pages | charts | atlas + maps s | GPU MiB | map RMS | map mean abs. |"
    );
    crate::outln!("|---|---|---|---|---|---|---|---|");
    let mut out = Vec::new();
    for f in [0.25, 0.5, 1.0, 2.0, 4.0] {
        scene.settings.lightmap_density = Some(base * f);
        let t = std::time::Instant::now();
        let Some(mut plan) = bake::lightmaps::plan(
            scene,
            &baked.clusters,
            &sol,
            Some(scene::Representation::Lightmap),
            None,
        )?
        else {
            break;
        };
        let built = bake::output::build_scene_with(scene, &sol, &baked.clusters, Some(&mut plan), None, false);
        let (maps, tris) = (built.maps, built.map_triangles);
        let seconds = t.elapsed().as_secs_f64();
        let pages = maps.map(|m| m.pages).unwrap_or_default();
        let (rms, mean_abs) = lightbake::lightmap::fidelity(&pages, &tris);
        let p = MapPoint {
            density: base * f,
            texels: plan.stats.atlas.texels,
            pages: pages.len(),
            charts: plan.stats.atlas.charts,
            seconds,
            gpu_bytes: pages.iter().map(|m| m.width as u64 * m.height as u64 * 8).sum::<u64>() * 4 / 3,
            relative_rms: rms,
            relative_mean_abs: mean_abs,
        };
        crate::outln!(
            "| {:.3} | {} | {} | {} | {:.2} | {:.1} | {:.2}% | {:.2}% |",
            p.density,
            p.texels,
            p.pages,
            p.charts,
            p.seconds,
            p.gpu_bytes as f64 / 1048576.0,
            p.relative_rms * 100.0,
            p.relative_mean_abs * 100.0
        );
        out.push(p);
    }
    scene.settings.lightmap_density = None;
    Ok(out)
}

/// Light-map error against texels, log-log.
fn plot_maps(trade: &Trade, path: &Path) -> Result<()> {
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (720, 480)).into_drawing_area();
        root.fill(&WHITE)?;
        let pts: Vec<(f64, f64)> = trade
            .light_maps
            .iter()
            .map(|p| (p.texels.max(1) as f64, (p.relative_rms * 100.0).max(1e-4)))
            .collect();
        let (x0, x1) = pts
            .iter()
            .fold((f64::INFINITY, 0f64), |(a, b), p| (a.min(p.0), b.max(p.0)));
        let (y0, y1) = pts
            .iter()
            .fold((f64::INFINITY, 0f64), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let mut chart = log_log_chart(
            &root,
            format!("{}: light-map error against texels", trade.scene),
            (x0, x1),
            (y0, y1),
            ("texels (all pages)", "relative RMS of the maps vs the solution (%)"),
        )?;
        let c = RGBColor(120, 60, 170);
        chart.draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))?;
        chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 4, c.filled())))?;
        root.present()?;
    }
    Ok(pipeline::write_atomic(path, s.as_bytes())?)
}

#[derive(Clone, Copy)]
enum Plot {
    Error,
    Memory,
    Estimate,
}

/// A log-log plot, one series per (samples, final gather).
fn plot(trade: &Trade, what: Plot, path: &Path) -> Result<()> {
    let svg = {
        let mut s = String::new();
        {
            let root = SVGBackend::with_string(&mut s, (720, 480)).into_drawing_area();
            root.fill(&WHITE)?;
            let y = |p: &TradePoint| match what {
                Plot::Error => p.mc_relative_rms.unwrap_or(p.relative_rms).max(1e-6) * 100.0,
                Plot::Memory => (p.solver_bytes as f64 / 1048576.0).max(1e-3),
                Plot::Estimate => p.error_estimate.max(1e-9),
            };
            let x = |p: &TradePoint| match what {
                Plot::Estimate => p.mc_relative_mean_abs.unwrap_or(p.relative_mean_abs).max(1e-6) * 100.0,
                _ => p.seconds.max(1e-4),
            };
            let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, 0f64, f64::INFINITY, 0f64);
            for p in &trade.points {
                x0 = x0.min(x(p));
                x1 = x1.max(x(p));
                y0 = y0.min(y(p));
                y1 = y1.max(y(p));
            }
            let vs = if trade.monte_carlo.is_some() {
                "the Monte Carlo reference"
            } else {
                "the fine reference"
            };
            let ylabel_err = format!("relative RMS vs {vs} (%)");
            let xlabel_est = format!("measured mean abs. error vs {vs} (%)");
            let (title, ylabel, xlabel) = match what {
                Plot::Error => ("error against solve time", ylabel_err.as_str(), "solve time (s)"),
                Plot::Memory => (
                    "solver memory against solve time",
                    "solver memory (MiB)",
                    "solve time (s)",
                ),
                Plot::Estimate => (
                    "the solver's error estimate against the measured error",
                    "error estimate (relative)",
                    xlabel_est.as_str(),
                ),
            };
            let mut chart = log_log_chart(
                &root,
                format!("{}: {title}", trade.scene),
                (x0, x1),
                (y0, y1),
                (xlabel, ylabel),
            )?;
            let series: [(usize, usize, RGBColor, &str); 3] = [
                (4, 0, RGBColor(200, 80, 30), "4 samples per link"),
                (16, 0, RGBColor(30, 90, 200), "16 samples per link"),
                (16, 4, RGBColor(30, 150, 60), "16 samples + final gather (4 rays)"),
            ];
            for (samples, fg, colour, label) in series {
                let pts: Vec<(f64, f64)> = trade
                    .points
                    .iter()
                    .filter(|p| p.samples == samples && p.final_gather == fg)
                    .map(|p| (x(p), y(p)))
                    .collect();
                if pts.is_empty() {
                    continue;
                }
                chart
                    .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
                chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 4, colour.filled())))?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
            root.present()?;
        }
        s
    };
    Ok(pipeline::write_atomic(path, svg.as_bytes())?)
}
