//! A CPU preview of the baked result: a z-buffered, Gouraud-shaded render
//! of the vertex radiosity, from the scene's first camera or a view fitted
//! to the scene, tone mapped (Reinhard) over the pixels in view, so the
//! exposure suits what the camera sees rather than the whole scene. The wgpu
//! renderer replaces it once it exists.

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
    let mut img: Vec<Option<Vec3>> = vec![None; (width * height) as usize];
    let mut depth = vec![f32::INFINITY; (width * height) as usize];
    let near = radius * 1e-3;
    let project = |q: Vec3| {
        let (x, y) = (q.x * focal / (q.z * aspect), q.y * focal / q.z);
        Vec3::new((x * 0.5 + 0.5) * width as f32, (0.5 - y * 0.5) * height as f32, q.z)
    };
    for m in meshes {
        // Camera space: (right, up, forward) coordinates.
        let cam: Vec<Vec3> = m
            .positions
            .iter()
            .map(|p| {
                let d = m.world_from_object.transform_point3(Vec3::from_array(*p)) - eye;
                Vec3::new(d.dot(right), d.dot(upv), d.dot(fwd))
            })
            .collect();
        for t in m.indices.chunks_exact(3) {
            // Clip against the near plane, carrying colours along.
            let vin: Vec<(Vec3, Vec3)> = t
                .iter()
                .map(|&i| (cam[i as usize], Vec3::from_array(m.radiosity[i as usize])))
                .collect();
            let mut poly: Vec<(Vec3, Vec3)> = Vec::with_capacity(4);
            for k in 0..3 {
                let (a, b) = (vin[k], vin[(k + 1) % 3]);
                let (da, db) = (a.0.z - near, b.0.z - near);
                if da >= 0.0 {
                    poly.push(a);
                }
                if (da >= 0.0) != (db >= 0.0) {
                    let f = da / (da - db);
                    poly.push((a.0.lerp(b.0, f), a.1.lerp(b.1, f)));
                }
            }
            for k in 1..poly.len().saturating_sub(1) {
                let tri = [poly[0], poly[k], poly[k + 1]];
                let s = tri.map(|v| project(v.0));
                let c = tri.map(|v| v.1);
                raster(&mut img, &mut depth, s, c, width, height);
            }
        }
    }
    // Exposure from the pixels in view.
    let lit: Vec<glam::DVec3> = img.iter().flatten().map(|c| c.as_dvec3()).collect();
    let mapped = hrsolver::tonemap::Reinhard::default().map_srgb8(&lit, None);
    let mut k = 0;
    let mut out = image::RgbImage::from_pixel(width, height, image::Rgb([20, 20, 24]));
    for (i, px) in img.iter().enumerate() {
        if px.is_some() {
            out.put_pixel(i as u32 % width, i as u32 / width, image::Rgb(mapped[k]));
            k += 1;
        }
    }
    out
}

/// Fills one projected triangle with perspective-correct values.
fn raster(img: &mut [Option<Vec3>], depth: &mut [f32], s: [Vec3; 3], c: [Vec3; 3], width: u32, height: u32) {
    let area = (s[1].x - s[0].x) * (s[2].y - s[0].y) - (s[2].x - s[0].x) * (s[1].y - s[0].y);
    if !(area.abs() > 1e-12) {
        return;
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
            let iz = w0 / s[0].z + w1 / s[1].z + w2 / s[2].z;
            let z = 1.0 / iz;
            let i = (y as u32 * width + x as u32) as usize;
            if z.is_finite() && z < depth[i] {
                depth[i] = z;
                let col = (c[0] * (w0 / s[0].z) + c[1] * (w1 / s[1].z) + c[2] * (w2 / s[2].z)) * z;
                img[i] = Some(col.max(Vec3::ZERO));
            }
        }
    }
}
