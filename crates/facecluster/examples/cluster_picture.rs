//! Clusters an OBJ and writes a picture of the clusters at a chosen level.
//!
//! ```sh
//! cargo run --release -p facecluster --example cluster_picture -- MODEL.obj [LEVEL] [OUT.png]
//! ```
//!
//! LEVEL counts down from each surface's root (default 8): level 0 shows
//! one colour per surface, deeper levels show finer clusters. The picture is
//! a flat-shaded z-buffer render from a view fitted to the model.

use facecluster::{ClusterParams, FaceClusters};
use glam::Vec3;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 2 {
        eprintln!("usage: cluster_picture MODEL.obj [LEVEL] [OUT.png]");
        std::process::exit(2);
    }
    let level: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(8);
    let out = args.get(3).cloned().unwrap_or_else(|| "clusters.png".into());
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj(&args[1], &opts).unwrap_or_else(|e| {
        eprintln!("error: {}: {e}", args[1]);
        std::process::exit(2);
    });
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    for m in &models {
        let base = positions.len() as u32;
        positions.extend(m.mesh.positions.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])));
        triangles.extend(
            m.mesh
                .indices
                .chunks_exact(3)
                .map(|c| [c[0] + base, c[1] + base, c[2] + base]),
        );
    }
    let t = std::time::Instant::now();
    let fc = FaceClusters::build(&positions, &triangles, None, &ClusterParams::default()).unwrap_or_else(|e| {
        eprintln!("error: {}: {e}", args[1]);
        std::process::exit(2);
    });
    println!(
        "{} triangles, {} surfaces, {} nodes, depth {}, built in {:.3} s",
        triangles.len(),
        fc.surfaces.len(),
        fc.nodes.len(),
        fc.max_depth(),
        t.elapsed().as_secs_f64()
    );
    let cut = fc.cut_at_level(level);
    println!("level {level}: {} clusters", cut.len());
    let mut colour = vec![[0u8; 3]; triangles.len()];
    for (i, r) in cut.iter().enumerate() {
        let mut h = (i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        h ^= h >> 29;
        let c = [(h & 0xFF) as u8, ((h >> 8) & 0xFF) as u8, ((h >> 16) & 0xFF) as u8];
        let c = c.map(|x| 64 + x / 2 + x / 4);
        for &f in fc.faces(*r) {
            colour[f as usize] = c;
        }
    }
    let img = render(&positions, &triangles, &colour, 1024, 1024);
    img.save(&out).unwrap_or_else(|e| {
        eprintln!("error: {out}: {e}");
        std::process::exit(2);
    });
    println!("wrote {out}");
}

/// A minimal z-buffer rasterizer: flat shading, view fitted to the bounds.
fn render(p: &[Vec3], tris: &[[u32; 3]], colour: &[[u8; 3]], w: u32, h: u32) -> image::RgbImage {
    let (lo, hi) = p
        .iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(l, u), &v| {
            (l.min(v), u.max(v))
        });
    let centre = (lo + hi) * 0.5;
    let radius = (hi - lo).length() * 0.5;
    let eye = centre + Vec3::new(0.6, 0.45, 1.0).normalize() * radius * 2.6;
    let fwd = (centre - eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let focal = 1.0 / 20f32.to_radians().tan();
    let light = (eye - centre).normalize();
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([245, 245, 245]));
    let mut depth = vec![f32::INFINITY; (w * h) as usize];
    for (f, t) in tris.iter().enumerate() {
        let v = t.map(|i| p[i as usize]);
        let n = (v[1] - v[0]).cross(v[2] - v[0]).normalize_or_zero();
        let shade = 0.35 + 0.65 * n.dot(light).abs();
        let c = colour[f].map(|x| (x as f32 * shade) as u8);
        let s = v.map(|q| {
            let d = q - eye;
            let z = d.dot(fwd).max(1e-6);
            let (x, y) = (d.dot(right) * focal / z, d.dot(up) * focal / z);
            Vec3::new((x * 0.5 + 0.5) * w as f32, (0.5 - y * 0.5) * h as f32, z)
        });
        let minx = s.iter().map(|q| q.x).fold(f32::MAX, f32::min).max(0.0) as i32;
        let maxx = s.iter().map(|q| q.x).fold(f32::MIN, f32::max).min(w as f32 - 1.0) as i32;
        let miny = s.iter().map(|q| q.y).fold(f32::MAX, f32::min).max(0.0) as i32;
        let maxy = s.iter().map(|q| q.y).fold(f32::MIN, f32::max).min(h as f32 - 1.0) as i32;
        let area = (s[1].x - s[0].x) * (s[2].y - s[0].y) - (s[2].x - s[0].x) * (s[1].y - s[0].y);
        if area.abs() < 1e-12 {
            continue;
        }
        for y in miny..=maxy {
            for x in minx..=maxx {
                let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                let e = |a: Vec3, b: Vec3| ((b.x - a.x) * (py - a.y) - (px - a.x) * (b.y - a.y)) / area;
                let (w0, w1, w2) = (e(s[1], s[2]), e(s[2], s[0]), e(s[0], s[1]));
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * s[0].z + w1 * s[1].z + w2 * s[2].z;
                let i = (y as u32 * w + x as u32) as usize;
                if z < depth[i] {
                    depth[i] = z;
                    img.put_pixel(x as u32, y as u32, image::Rgb(c));
                }
            }
        }
    }
    img
}
