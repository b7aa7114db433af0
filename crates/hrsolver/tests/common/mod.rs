//! Meshes shared by the solver tests.
#![allow(dead_code)]

use facecluster::FaceClusters;
use glam::{DMat4, DVec3, Vec3};
use hrsolver::hierarchical::{MeshInput, SurfaceInput};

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

/// View factor from a point to a parallel rectangle at distance `c` that
/// has a corner straight opposite it (sides `a`, `b`), in closed form.
pub fn corner_factor(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let (sx, sy) = ((1.0 + x * x).sqrt(), (1.0 + y * y).sqrt());
    (x / sx * (y / sx).atan() + y / sy * (x / sy).atan()) / (2.0 * std::f64::consts::PI)
}

/// View factor from the point (x, y, 0), facing +z, to the square
/// |x|, |y| ≤ `half` at height `height` facing it (the corner rule on
/// [`corner_factor`]).
pub fn square_factor(x: f64, y: f64, half: f64, height: f64) -> f64 {
    let f = |u: f64, v: f64| corner_factor(u.abs(), v.abs(), height) * u.signum() * v.signum();
    let h = half;
    f(h - x, h - y) - f(-h - x, h - y) - f(h - x, -h - y) + f(-h - x, -h - y)
}

/// A k × k grid of two triangles per cell over the rectangle [x0, x1] ×
/// [y0, y1] at height z, facing +z (`up`) or −z.
pub fn rect_grid(x: [f64; 2], y: [f64; 2], z: f64, k: usize, up: bool) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let (mut p, mut t) = (Vec::new(), Vec::new());
    for j in 0..=k {
        for i in 0..=k {
            let (u, v) = (i as f64 / k as f64, j as f64 / k as f64);
            p.push(Vec3::new(
                (x[0] + (x[1] - x[0]) * u) as f32,
                (y[0] + (y[1] - y[0]) * v) as f32,
                z as f32,
            ));
        }
    }
    let id = |i: usize, j: usize| (j * (k + 1) + i) as u32;
    for j in 0..k {
        for i in 0..k {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if up {
                t.extend([[a, b, c], [a, c, d]]);
            } else {
                t.extend([[a, c, b], [a, d, c]]);
            }
        }
    }
    (p, t)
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

/// The inside of a unit icosphere subdivided `levels` times, faces turned
/// to the centre; material 0 for the cap of faces whose centres lie above
/// z = `cap_z`, 1 for the rest.
pub fn sphere_interior(levels: u32, cap_z: f64) -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<u32>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let unit = |p: [f64; 3]| {
        let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        [p[0] / l, p[1] / l, p[2] / l]
    };
    let mut v: Vec<[f64; 3]> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .map(unit)
    .to_vec();
    let mut f: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut next = Vec::with_capacity(f.len() * 4);
        for [a, b, c] in f {
            let mut m = |i: usize, j: usize| {
                *mid.entry((i.min(j), i.max(j))).or_insert_with(|| {
                    v.push(unit([0, 1, 2].map(|k| (v[i][k] + v[j][k]) / 2.0)));
                    v.len() - 1
                })
            };
            let (ab, bc, ca) = (m(a, b), m(b, c), m(c, a));
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = next;
    }
    let p = v
        .iter()
        .map(|q| Vec3::new(q[0] as f32, q[1] as f32, q[2] as f32))
        .collect();
    let tris = f.iter().map(|t| [t[0] as u32, t[2] as u32, t[1] as u32]).collect();
    let mat = f
        .iter()
        .map(|t| u32::from(t.iter().map(|&i| v[i][2]).sum::<f64>() / 3.0 <= cap_z))
        .collect();
    (p, tris, mat)
}

/// One untransformed grey surface per surface of `fc` (mesh 0): reflectance
/// `rho`, and emission 1 on the surfaces of material `emitter`.
pub fn grey_surfaces(fc: &FaceClusters, rho: f64, emitter: u32) -> Vec<SurfaceInput> {
    (0..fc.surfaces.len())
        .map(|i| SurfaceInput {
            mesh: 0,
            surface: i as u32,
            world_from_object: DMat4::IDENTITY,
            reflectance: DVec3::splat(rho),
            emission: DVec3::splat(if fc.surfaces[i].material == emitter { 1.0 } else { 0.0 }),
        })
        .collect()
}

/// Mesh `mesh`'s only surface, untransformed, grey `rho` and emitting
/// `emission`.
pub fn surface(mesh: u32, rho: f64, emission: f64) -> SurfaceInput {
    SurfaceInput {
        mesh,
        surface: 0,
        world_from_object: DMat4::IDENTITY,
        reflectance: DVec3::splat(rho),
        emission: DVec3::splat(emission),
    }
}

/// A grey receiver (mesh 0, reflectance `rho`) and a black emitter (mesh
/// 1, emission `emission`), each one untransformed surface.
pub fn receiver_and_emitter<'a>(
    receiver: (&'a [Vec3], &'a [[u32; 3]], &'a FaceClusters),
    emitter: (&'a [Vec3], &'a [[u32; 3]], &'a FaceClusters),
    rho: f64,
    emission: f64,
) -> (Vec<MeshInput<'a>>, Vec<SurfaceInput>) {
    let mesh = |(positions, triangles, clusters): (&'a [Vec3], &'a [[u32; 3]], &'a FaceClusters)| MeshInput {
        positions,
        triangles,
        clusters,
    };
    (
        vec![mesh(receiver), mesh(emitter)],
        vec![surface(0, rho, 0.0), surface(1, 0.0, emission)],
    )
}

/// Visibility blocked behind the plane x = 0: the inside of a box whose
/// side is the wall there (a segment with an end behind it crosses the box).
pub struct BoxBehindWall;

impl hrsolver::transfer::Visibility for BoxBehindWall {
    fn visible(&self, a: DVec3, b: DVec3) -> bool {
        a.x >= -1e-9 && b.x >= -1e-9
    }
}
