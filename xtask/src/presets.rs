//! `cargo xtask presets`: the speed/accuracy trade of the accuracy presets,
//! measured as a user meets it. Each scene is baked whole (no cache) at
//! `draft`, `preview`, the default settings and `production`, and each
//! bake is measured against the independent reference (`crate::truth`: what
//! a viewer shows, at points sampled uniformly over the surfaces). Writes
//! `OUT/presets.json`, `OUT/presets.md` (the table) and
//! `OUT/presets-error-vs-time.svg`.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::truth::TruthOptions;
use bake::pipeline::{self, BakeOptions, SceneSource};

/// One preset's bake of one scene.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PresetPoint {
    /// `draft`, `preview`, `default` or `production`.
    pub preset: String,
    /// The whole bake's wall time, seconds.
    pub seconds: f64,
    /// The solve stage's, final gather included.
    pub solve_seconds: f64,
    /// Links at the end of the solve.
    pub links: usize,
    /// The solver's own estimate of its relative error after the last
    /// iteration (`IterationStats::error_estimate`), to set beside `mae`.
    #[serde(default)]
    pub error_estimate: f64,
    /// Mean absolute error of luminance against the reference, over the
    /// mean (a fraction).
    pub mae: f64,
    /// Mean signed error over the mean.
    pub bias: f64,
    /// The reference's own noise over the mean.
    pub noise: f64,
    /// Points measured.
    pub points: usize,
}

/// Every preset of one scene.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ScenePresets {
    /// The scene as given.
    pub scene: String,
    /// In preset order.
    pub points: Vec<PresetPoint>,
}

/// The presets, cheapest first; `None` is the default settings.
const PRESETS: [(&str, Option<scene::Preset>); 4] = [
    ("draft", Some(scene::Preset::Draft)),
    ("preview", Some(scene::Preset::Preview)),
    ("default", None),
    ("production", Some(scene::Preset::Production)),
];

/// Bakes every scene at each preset named in `only` (all when empty) and
/// measures it; writes the table, JSON and plot into `out`.
pub fn run(scenes: &[String], only: &[String], truth: &TruthOptions, out: &Path) -> Result<Vec<ScenePresets>> {
    std::fs::create_dir_all(out)?;
    let mut all = Vec::new();
    for given in scenes {
        // `SCENE@draft,preview` limits one scene's presets.
        let (scene, own): (&str, Vec<String>) = match given.rsplit_once('@') {
            Some((s, list)) => (s, list.split(',').map(str::to_string).collect()),
            None => (given.as_str(), Vec::new()),
        };
        for o in &own {
            anyhow::ensure!(
                PRESETS.iter().any(|p| p.0 == o),
                "{given}: {o} is not a preset (draft, preview, default, production)"
            );
        }
        let src = SceneSource::parse(scene)?;
        let mut points = Vec::new();
        for (name, preset) in PRESETS {
            let chosen = if own.is_empty() { only } else { &own };
            if !chosen.is_empty() && !chosen.iter().any(|o| o == name) {
                continue;
            }
            let work = out.join("work");
            let _ = std::fs::remove_dir_all(&work);
            let opts = BakeOptions {
                preset,
                ..Default::default()
            };
            let t = Instant::now();
            let (_, report) = pipeline::bake_with(&src, &opts, &work, None)?;
            let seconds = t.elapsed().as_secs_f64();
            let t = crate::truth::run(&work, &src, truth)?;
            let solve = report.solve.as_ref();
            let p = PresetPoint {
                preset: name.to_string(),
                seconds,
                solve_seconds: solve.map_or(0.0, |s| s.seconds),
                links: solve.map_or(0, |s| s.links),
                error_estimate: solve.map_or(0.0, |s| s.final_error_estimate),
                mae: t.all.mae[3],
                bias: t.all.bias[3],
                noise: t.all.noise[3],
                points: t.all.points,
            };
            crate::outln!(
                "{scene} {name}: bake {:.2} s (solve {:.2} s, {} links), mean abs. error {:.2}%, bias {:+.2}%, reference noise {:.2}%",
                p.seconds,
                p.solve_seconds,
                p.links,
                100.0 * p.mae,
                100.0 * p.bias,
                100.0 * p.noise
            );
            points.push(p);
        }
        let _ = std::fs::remove_dir_all(out.join("work"));
        all.push(ScenePresets {
            scene: scene.to_string(),
            points,
        });
    }
    pipeline::write_atomic(&out.join("presets.json"), &serde_json::to_vec_pretty(&all)?)?;
    pipeline::write_atomic(&out.join("presets.md"), table(&all).as_bytes())?;
    plot(&all, &out.join("presets-error-vs-time.svg"))?;
    Ok(all)
}

/// Rewrites the table and the plot of an earlier run from its
/// `presets.json` in `out`.
pub fn replot(out: &Path) -> Result<()> {
    let all: Vec<ScenePresets> = serde_json::from_slice(&std::fs::read(out.join("presets.json"))?)?;
    pipeline::write_atomic(&out.join("presets.md"), table(&all).as_bytes())?;
    plot(&all, &out.join("presets-error-vs-time.svg"))
}

/// The Markdown table of every scene and preset.
pub fn table(all: &[ScenePresets]) -> String {
    let mut s = String::from(
        "| scene | preset | bake s | solve s | links | mean abs. error | bias | reference noise | solver's estimate / error less noise |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for sc in all {
        for p in &sc.points {
            s += &format!(
                "| {} | {} | {:.2} | {:.2} | {} | {:.2}% | {:+.2}% | {:.2}% | {} |\n",
                sc.scene,
                p.preset,
                p.seconds,
                p.solve_seconds,
                p.links,
                100.0 * p.mae,
                100.0 * p.bias,
                100.0 * p.noise,
                if p.mae > p.noise && p.error_estimate > 0.0 {
                    format!("{:.2}", p.error_estimate / without_noise(p.mae, p.noise))
                } else {
                    "–".to_string()
                }
            );
        }
    }
    s
}

/// The measured error with the reference's own noise taken out in
/// quadrature (the two are independent): what the solver's estimate is to
/// be set against.
pub fn without_noise(mae: f64, noise: f64) -> f64 {
    (mae * mae - noise * noise).max(0.0).sqrt()
}

/// Mean abs. error against bake time, log-log, one line per scene.
fn plot(all: &[ScenePresets], path: &Path) -> Result<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (760, 500)).into_drawing_area();
        root.fill(&WHITE)?;
        let pts = || all.iter().flat_map(|s| s.points.iter());
        let (x0, x1) = pts().fold((f64::INFINITY, 0f64), |(a, b), p| (a.min(p.seconds), b.max(p.seconds)));
        let (y0, y1) = pts().fold((f64::INFINITY, 0f64), |(a, b), p| {
            let y = (100.0 * p.mae).max(1e-3);
            (a.min(y), b.max(y))
        });
        if !x0.is_finite() {
            return Ok(());
        }
        let mut chart = crate::trade::log_log_chart(
            &root,
            "presets: error against the independent reference vs bake time".into(),
            (x0.max(1e-3), x1.max(x0 * 1.01)),
            (y0, y1.max(y0 * 1.01)),
            ("whole bake (s)", "mean abs. error at surface points (%)"),
        )?;
        let colours = [
            RGBColor(200, 80, 30),
            RGBColor(30, 90, 200),
            RGBColor(30, 150, 60),
            RGBColor(150, 60, 170),
            RGBColor(90, 90, 90),
            RGBColor(210, 160, 20),
        ];
        for (i, sc) in all.iter().enumerate() {
            let colour = colours[i % colours.len()];
            let line: Vec<(f64, f64)> = sc
                .points
                .iter()
                .map(|p| (p.seconds, (100.0 * p.mae).max(1e-3)))
                .collect();
            // The file and its folder: several scenes are called scene.toml.
            let parts: Vec<&str> = sc.scene.rsplit('/').take(2).collect();
            let label = parts.into_iter().rev().collect::<Vec<_>>().join("/");
            chart
                .draw_series(LineSeries::new(line.clone(), colour.stroke_width(2)))?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            chart.draw_series(line.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
            chart.draw_series(
                sc.points
                    .iter()
                    .zip(&line)
                    .map(|(p, &xy)| Text::new(p.preset.clone(), xy, ("sans-serif", 11))),
            )?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    Ok(pipeline::write_atomic(path, svg.as_bytes())?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_preset_is_refused_before_anything_is_baked() {
        let out = std::env::temp_dir().join(format!("presets-refused-{}", std::process::id()));
        let err = run(&["cad:100@draft,fastest".into()], &[], &TruthOptions::default(), &out)
            .unwrap_err()
            .to_string();
        assert!(err.contains("fastest") && err.contains("not a preset"), "{err}");
        assert!(!out.join("work").exists());
        let _ = std::fs::remove_dir_all(&out);
    }

    #[test]
    fn the_table_has_a_row_per_bake() {
        let p = |preset: &str, mae: f64| PresetPoint {
            preset: preset.into(),
            seconds: 1.5,
            solve_seconds: 1.0,
            links: 10,
            error_estimate: 0.05,
            mae,
            bias: -0.01,
            noise: 0.005,
            points: 100,
        };
        let t = table(&[ScenePresets {
            scene: "a".into(),
            points: vec![p("draft", 0.1), p("default", 0.02)],
        }]);
        assert_eq!(t.lines().count(), 4);
        assert!(
            t.contains("| a | draft | 1.50 | 1.00 | 10 | 10.00% | -1.00% | 0.50% |"),
            "{t}"
        );
    }
}
