//! `cargo xtask trade SCENE`: the speed/accuracy trade. The scene is loaded
//! and its hierarchies built once; the solve then runs for each point of a
//! sweep (ε, samples per link, final gather) and each result is compared
//! with a reference solve at a much finer ε. Writes a table, the raw
//! numbers and two plots (error against time, memory against time).

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;
use serde::Serialize;

use crate::pipeline::{self, SceneSource, Stage};

/// One point of the sweep and what it measured.
#[derive(Clone, Debug, Serialize)]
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
}

/// The sweep and its reference.
#[derive(Clone, Debug, Serialize)]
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
}

fn solve_once(
    baked: &mut pipeline::Baked,
    epsilon: f64,
    samples: usize,
    final_gather: usize,
) -> Result<(Vec<lightbake::BakedMesh>, crate::solve::SolveStats)> {
    baked.scene.settings.solver_epsilon = epsilon;
    baked.scene.settings.solver_samples = samples;
    baked.scene.settings.solver_final_gather_samples = final_gather;
    let rays = baked.rays.as_ref().expect("the ray stage ran");
    let volumes = baked.volumes.as_ref().map(|v| &v.0);
    let (sol, stats) = crate::solve::solve(&baked.scene, &baked.clusters, rays, volumes, true, None, None)?;
    Ok((
        crate::solve::build_scene(&baked.scene, &sol, &baked.clusters).meshes,
        stats,
    ))
}

/// Runs the sweep on `scene` against a reference at `reference_epsilon`
/// with 16 samples per link and, when `reference_final_gather` > 0, a final
/// gather of that many rays per link: the best estimate of the radiosity at
/// the vertices themselves, which face averages only approximate on coarse
/// meshes. `final_gather` adds sweep points with a final gather.
pub fn run(
    scene: &str,
    reference_epsilon: f64,
    reference_final_gather: usize,
    final_gather: bool,
    out: &Path,
) -> Result<Trade> {
    let src = SceneSource::parse(scene)?;
    let (mut baked, _) = pipeline::bake(&src, Stage::Bvh, true, None, &out.join("work"))?;
    let (reference, ref_stats) = solve_once(&mut baked, reference_epsilon, 16, reference_final_gather)?;
    crate::outln!(
        "reference: ε = {reference_epsilon:e}, final gather {reference_final_gather} rays per link, {:.2} s, {} links",
        ref_stats.seconds,
        ref_stats.links
    );
    let mut points = Vec::new();
    let mut sweep = Vec::new();
    for samples in [4, 16] {
        for epsilon in [1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5] {
            sweep.push((epsilon, samples, 0));
        }
    }
    if final_gather {
        for epsilon in [1e-3, 1e-4] {
            sweep.push((epsilon, 16, 4));
        }
    }
    crate::outln!(
        "| ε | samples | final gather | solve s | solver MiB | links | rays | relative RMS | mean abs. error |"
    );
    crate::outln!("|---|---|---|---|---|---|---|---|---|");
    for (epsilon, samples, fg) in sweep {
        let (meshes, st) = solve_once(&mut baked, epsilon, samples, fg)?;
        let c = crate::compare::compare_meshes(&meshes, &reference)?;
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
        };
        crate::outln!(
            "| {:e} | {} | {} | {:.3} | {:.1} | {} | {} | {:.2}% | {:.3}% |",
            p.epsilon,
            p.samples,
            if fg > 0 { format!("{fg} rays") } else { "off".into() },
            p.seconds,
            p.solver_bytes as f64 / 1048576.0,
            p.links,
            p.rays,
            p.relative_rms * 100.0,
            p.relative_mean_abs * 100.0
        );
        points.push(p);
    }
    let trade = Trade {
        scene: scene.to_string(),
        reference_epsilon,
        reference_final_gather,
        reference_seconds: ref_stats.seconds,
        points,
    };
    std::fs::create_dir_all(out)?;
    pipeline::write_atomic(&out.join("trade.json"), &serde_json::to_vec_pretty(&trade)?)?;
    for (file, what) in [("error-vs-time.svg", Plot::Error), ("memory-vs-time.svg", Plot::Memory)] {
        let path = out.join(file);
        plot(&trade, what, &path)?;
        crate::outln!("wrote {}", path.display());
    }
    let _ = std::fs::remove_dir_all(out.join("work"));
    Ok(trade)
}

#[derive(Clone, Copy)]
enum Plot {
    Error,
    Memory,
}

/// A log-log plot, one series per (samples, final gather).
fn plot(trade: &Trade, what: Plot, path: &Path) -> Result<()> {
    let svg = {
        let mut s = String::new();
        {
            let root = SVGBackend::with_string(&mut s, (720, 480)).into_drawing_area();
            root.fill(&WHITE)?;
            let y = |p: &TradePoint| match what {
                Plot::Error => p.relative_rms.max(1e-6) * 100.0,
                Plot::Memory => (p.solver_bytes as f64 / 1048576.0).max(1e-3),
            };
            let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, 0f64, f64::INFINITY, 0f64);
            for p in &trade.points {
                x0 = x0.min(p.seconds.max(1e-4));
                x1 = x1.max(p.seconds.max(1e-4));
                y0 = y0.min(y(p));
                y1 = y1.max(y(p));
            }
            let (title, ylabel) = match what {
                Plot::Error => ("error against solve time", "relative RMS vs reference (%)"),
                Plot::Memory => ("solver memory against solve time", "solver memory (MiB)"),
            };
            let mut chart = ChartBuilder::on(&root)
                .caption(format!("{}: {title}", trade.scene), ("sans-serif", 18))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d((x0 * 0.8..x1 * 1.25).log_scale(), (y0 * 0.8..y1 * 1.25).log_scale())?;
            chart.configure_mesh().x_desc("solve time (s)").y_desc(ylabel).draw()?;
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
                    .map(|p| (p.seconds.max(1e-4), y(p)))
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
    pipeline::write_atomic(path, svg.as_bytes())
}
