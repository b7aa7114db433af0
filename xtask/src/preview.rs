//! A CPU preview of the baked result: a z-buffered, Gouraud-shaded render
//! of the tone-mapped vertex colours, from the scene's first camera or a
//! view fitted to the scene. The wgpu renderer replaces it once it exists.

use glam::Vec3;
use lightbake::BakedMesh;

/// Renders `meshes` to an RGB image, `width` × `height`.
pub fn render(meshes: &[BakedMesh], camera: Option<&scene::Camera>, width: u32, height: u32) -> image::RgbImage {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for m in meshes {
        for p in &m.positions {
            let w = m.world_from_object.transform_point3(Vec3::from_array(*p));
            lo = lo.min(w);
            hi = hi.max(w);
        }
    }
    let centre = (lo + hi) * 0.5;
    let radius = ((hi - lo).length() * 0.5).max(1e-20);
    let (eye, target, up, fov) = match camera {
        Some(c) => (c.position, c.target, c.up, c.fov_y_deg),
        None => (
            centre + Vec3::new(0.55, 0.45, 1.0).normalize() * radius * 2.4,
            centre,
            Vec3::Y,
            45.0,
        ),
    };
    let fwd = (target - eye).normalize_or(Vec3::NEG_Z);
    let right = fwd.cross(up).normalize_or(Vec3::X);
    let upv = right.cross(fwd);
    let focal = 1.0 / (fov.to_radians() * 0.5).tan();
    let aspect = width as f32 / height as f32;
    let mut img = image::RgbImage::from_pixel(width, height, image::Rgb([20, 20, 24]));
    let mut depth = vec![f32::INFINITY; (width * height) as usize];
    let encode = |x: f32| (hrsolver::tonemap::linear_to_srgb(x as f64) * 255.0 + 0.5) as u8;
    for m in meshes {
        let screen: Vec<Vec3> = m
            .positions
            .iter()
            .map(|p| {
                let d = m.world_from_object.transform_point3(Vec3::from_array(*p)) - eye;
                let z = d.dot(fwd);
                let (x, y) = (d.dot(right) * focal / (z * aspect), d.dot(upv) * focal / z);
                Vec3::new((x * 0.5 + 0.5) * width as f32, (0.5 - y * 0.5) * height as f32, z)
            })
            .collect();
        for t in m.indices.chunks_exact(3) {
            let s = [screen[t[0] as usize], screen[t[1] as usize], screen[t[2] as usize]];
            if s.iter().any(|q| q.z <= radius * 1e-4) {
                continue; // behind or at the eye: no clipping in a preview
            }
            let c = [t[0], t[1], t[2]].map(|i| Vec3::from_array(m.colors[i as usize]));
            let area = (s[1].x - s[0].x) * (s[2].y - s[0].y) - (s[2].x - s[0].x) * (s[1].y - s[0].y);
            if area.abs() < 1e-12 {
                continue;
            }
            let minx = s.iter().map(|q| q.x).fold(f32::MAX, f32::min).max(0.0) as i32;
            let maxx = s.iter().map(|q| q.x).fold(f32::MIN, f32::max).min(width as f32 - 1.0) as i32;
            let miny = s.iter().map(|q| q.y).fold(f32::MAX, f32::min).max(0.0) as i32;
            let maxy = s.iter().map(|q| q.y).fold(f32::MIN, f32::max).min(height as f32 - 1.0) as i32;
            for y in miny..=maxy {
                for x in minx..=maxx {
                    let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                    let e = |a: Vec3, b: Vec3| ((b.x - a.x) * (py - a.y) - (px - a.x) * (b.y - a.y)) / area;
                    let (w0, w1, w2) = (e(s[1], s[2]), e(s[2], s[0]), e(s[0], s[1]));
                    if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                        continue;
                    }
                    // Perspective-correct depth and colour.
                    let iz = w0 / s[0].z + w1 / s[1].z + w2 / s[2].z;
                    let z = 1.0 / iz;
                    let i = (y as u32 * width + x as u32) as usize;
                    if z < depth[i] {
                        depth[i] = z;
                        let col = (c[0] * (w0 / s[0].z) + c[1] * (w1 / s[1].z) + c[2] * (w2 / s[2].z)) * z;
                        img.put_pixel(
                            x as u32,
                            y as u32,
                            image::Rgb([encode(col.x), encode(col.y), encode(col.z)]),
                        );
                    }
                }
            }
        }
    }
    img
}
