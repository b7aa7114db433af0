//! Unwraps an OBJ: face clusters, charts, packing, checks, and an SVG of the
//! first page with the charts outlined.
//!
//! ```text
//! cargo run --release -p atlas --example unwrap -- ../shared/scenes/stanford-bunny/stanford-bunny.obj target/bunny-atlas.svg
//! ```
//!
//! The OBJ reader here is the smallest that serves (`v` and `f` lines,
//! polygons fanned); the baker's own loader is the `scene` crate.

use std::fmt::Write as _;
use std::time::Instant;

use atlas::{pack, segment, AtlasSettings, ChartLimits};
use glam::Vec3;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let input = args
        .next()
        .ok_or("usage: unwrap MESH.obj [OUT.svg] [TEXELS_PER_UNIT]")?;
    let out = args.next().unwrap_or_else(|| "atlas.svg".into());
    let text = std::fs::read_to_string(&input).map_err(|e| format!("{input}: {e}"))?;
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut w = line.split_whitespace();
        match w.next() {
            Some("v") => {
                let c: Vec<f32> = w
                    .take(3)
                    .map(str::parse)
                    .collect::<Result<_, _>>()
                    .map_err(|e| format!("{input}:{}: {e}", n + 1))?;
                positions.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let idx: Vec<u32> = w
                    .map(|s| s.split('/').next().unwrap_or("").parse::<i64>())
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|e| format!("{input}:{}: {e}", n + 1))?
                    .into_iter()
                    .map(|i| if i < 0 { positions.len() as i64 + i } else { i - 1 } as u32)
                    .collect();
                for k in 1..idx.len().saturating_sub(1) {
                    triangles.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    // Drop degenerate faces (an unwrapper has no use for them).
    triangles.retain(|t: &[u32; 3]| {
        t.iter().all(|&i| (i as usize) < positions.len()) && {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            (b - a).cross(c - a).length_squared() > 0.0
        }
    });
    let (lo, hi) = positions
        .iter()
        .fold((Vec3::MAX, Vec3::MIN), |(l, h), p| (l.min(*p), h.max(*p)));
    let size = (hi - lo).max_element() as f64;
    let density = args
        .next()
        .map(|s| s.parse::<f64>())
        .transpose()?
        .unwrap_or(512.0 / size);
    let t0 = Instant::now();
    let clusters = facecluster::FaceClusters::build(&positions, &triangles, None, &Default::default())?;
    let t1 = Instant::now();
    let charts = segment(&positions, &triangles, &clusters, &ChartLimits::default());
    let t2 = Instant::now();
    let settings = AtlasSettings {
        texels_per_unit: density,
        ..Default::default()
    };
    let atlas = pack(charts, &settings)?;
    let t3 = Instant::now();
    atlas.check(&settings)?;
    let s = atlas.stats();
    println!(
        "{input}: {} triangles → {} charts ({} single triangles), {} page(s), {} texels, utilization {:.1}%, stretch L2 {:.3} L∞ {:.2}, angle {:.3}",
        triangles.len(),
        s.charts,
        s.single_triangle_charts,
        s.pages,
        s.texels,
        100.0 * s.utilization,
        s.stretch_l2,
        s.stretch_inf,
        s.angle
    );
    println!(
        "clusters {:.2} s, charts {:.2} s, packing {:.2} s, checks {:.2} s",
        (t1 - t0).as_secs_f64(),
        (t2 - t1).as_secs_f64(),
        (t3 - t2).as_secs_f64(),
        t3.elapsed().as_secs_f64()
    );
    let page = atlas.pages[0];
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {} {}" width="1024"><rect width="100%" height="100%" fill="white"/>"#,
        page.width, page.height
    );
    for (ci, _) in atlas.charts.iter().enumerate().filter(|(_, c)| c.page == 0) {
        let hue = (ci * 137) % 360;
        let mut d = String::new();
        for t in atlas.texel_triangles(ci) {
            let _ = write!(
                d,
                "M{:.2} {:.2}L{:.2} {:.2}L{:.2} {:.2}Z",
                t[0].x, t[0].y, t[1].x, t[1].y, t[2].x, t[2].y
            );
        }
        let _ = writeln!(
            svg,
            r#"<path d="{d}" fill="hsl({hue},60%,70%)" stroke="hsl({hue},60%,35%)" stroke-width="0.3"/>"#
        );
    }
    svg.push_str("</svg>\n");
    std::fs::write(&out, svg)?;
    println!("wrote {out}");
    Ok(())
}
