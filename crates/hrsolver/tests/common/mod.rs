//! Meshes shared by the solver tests.
#![allow(dead_code)]

use glam::Vec3;

/// A closed box `size`, each wall a k×k grid, inward-facing; material = wall.
pub fn box_mesh(size: Vec3, k: usize) -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<u32>) {
    let faces = [
        (Vec3::ZERO, Vec3::X, Vec3::Y),
        (Vec3::Z, Vec3::X, Vec3::Y),
        (Vec3::ZERO, Vec3::X, Vec3::Z),
        (Vec3::Y, Vec3::X, Vec3::Z),
        (Vec3::ZERO, Vec3::Y, Vec3::Z),
        (Vec3::X, Vec3::Y, Vec3::Z),
    ];
    let (mut p, mut t, mut m) = (Vec::new(), Vec::new(), Vec::new());
    for (w, (o, u, v)) in faces.into_iter().enumerate() {
        let inward = u.cross(v).dot(Vec3::splat(0.5) - o) > 0.0;
        let base = p.len() as u32;
        for j in 0..=k {
            for i in 0..=k {
                p.push((o + u * (i as f32 / k as f32) + v * (j as f32 / k as f32)) * size);
            }
        }
        let id = |i: usize, j: usize| base + (j * (k + 1) + i) as u32;
        for j in 0..k {
            for i in 0..k {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                let tris = if inward {
                    [[a, b, c], [a, c, d]]
                } else {
                    [[a, c, b], [a, d, c]]
                };
                t.extend(tris);
                m.extend([w as u32; 2]);
            }
        }
    }
    (p, t, m)
}

/// An upward-facing unit square made of a k×k grid (one surface).
pub fn floor(k: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let (mut p, mut t) = (Vec::new(), Vec::new());
    for j in 0..=k {
        for i in 0..=k {
            p.push(Vec3::new(i as f32 / k as f32, j as f32 / k as f32, 0.0));
        }
    }
    let id = |i: usize, j: usize| (j * (k + 1) + i) as u32;
    for j in 0..k {
        for i in 0..k {
            t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    (p, t)
}
