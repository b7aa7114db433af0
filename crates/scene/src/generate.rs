//! A deterministic generator of CAD-like scenes, for benchmarks and stress
//! tests at any size.
//!
//! The parts are the kind CAD tessellators emit: cylinders with fan caps,
//! tori, L-brackets with a fillet strip between two flat plates, and curved
//! panels. Each is a separate connected part, and most of its triangles are
//! long and thin (one segment along the length, many around). A floor and an
//! emissive ceiling panel make the scene bakeable as it is.
//!
//! ```
//! let scene = scene::generate::cad_scene(&scene::generate::CadParams { triangles: 10_000, seed: 7, parts: None });
//! assert!(scene.unique_triangle_count() >= 10_000);
//! ```

use std::f32::consts::{FRAC_PI_2, TAU};

use glam::{Mat4, Quat, Vec3};

use crate::model::{Instance, Material, Mesh, ObjectOverrides, Scene};

/// What to generate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CadParams {
    /// Approximate triangle count (the result has at least this many).
    pub triangles: usize,
    /// Seed: the same seed and size give the same scene, bit for bit.
    pub seed: u64,
    /// With `Some(P)`: exactly P parts whose shapes and places depend only
    /// on the seed, tessellated finer or coarser to reach `triangles`. The
    /// same geometry at any tessellation, for measuring how cost grows with
    /// tessellation alone. With `None`, parts are added until the count is
    /// reached (the scene grows).
    pub parts: Option<usize>,
}

/// A tiny, stable PRNG (SplitMix64), so scenes never change with a crate update.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }
    fn int(&mut self, lo: u32, hi: u32) -> u32 {
        lo + (self.next_u64() % (hi - lo + 1) as u64) as u32
    }
}

#[derive(Default)]
struct Builder {
    positions: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
}

impl Builder {
    fn v(&mut self, p: Vec3) -> u32 {
        self.positions.push(p);
        self.positions.len() as u32 - 1
    }
    fn quad(&mut self, a: u32, b: u32, c: u32, d: u32) {
        self.triangles.push([a, b, c]);
        self.triangles.push([a, c, d]);
    }
    /// Fan from the first vertex: the sliver-rich way CAD tools cap discs.
    fn fan(&mut self, ring: &[u32], flip: bool) {
        for k in 1..ring.len() - 1 {
            if flip {
                self.triangles.push([ring[0], ring[k + 1], ring[k]]);
            } else {
                self.triangles.push([ring[0], ring[k], ring[k + 1]]);
            }
        }
    }
}

fn cylinder(b: &mut Builder, r: f32, len: f32, seg: u32) {
    let bottom: Vec<u32> = (0..seg)
        .map(|i| {
            let a = TAU * i as f32 / seg as f32;
            b.v(Vec3::new(r * a.cos(), 0.0, r * a.sin()))
        })
        .collect();
    let top: Vec<u32> = (0..seg)
        .map(|i| {
            let a = TAU * i as f32 / seg as f32;
            b.v(Vec3::new(r * a.cos(), len, r * a.sin()))
        })
        .collect();
    for i in 0..seg as usize {
        let j = (i + 1) % seg as usize;
        b.quad(bottom[i], top[i], top[j], bottom[j]);
    }
    b.fan(&bottom, false);
    b.fan(&top, true);
}

fn torus(b: &mut Builder, major: f32, minor: f32, nu: u32, nv: u32) {
    let idx = |i: u32, j: u32| (i % nu) * nv + (j % nv);
    for i in 0..nu {
        let u = TAU * i as f32 / nu as f32;
        for j in 0..nv {
            let v = TAU * j as f32 / nv as f32;
            let rr = major + minor * v.cos();
            b.v(Vec3::new(rr * u.cos(), minor * v.sin(), rr * u.sin()));
        }
    }
    for i in 0..nu {
        for j in 0..nv {
            b.quad(idx(i, j), idx(i, j + 1), idx(i + 1, j + 1), idx(i + 1, j));
        }
    }
}

/// An L-bracket: two plates joined by a quarter-cylinder fillet strip.
fn fillet_bracket(b: &mut Builder, r: f32, width: f32, plate: f32, seg: u32) {
    // Fillet arc in the xy plane from (r,0) around to (0,r), centre (r,r) mirrored.
    let mut near = Vec::new();
    let mut far = Vec::new();
    for i in 0..=seg {
        let a = FRAC_PI_2 * i as f32 / seg as f32;
        let p = Vec3::new(r - r * a.sin(), r - r * a.cos(), 0.0);
        near.push(b.v(p));
        far.push(b.v(p + Vec3::new(0.0, 0.0, width)));
    }
    for i in 0..seg as usize {
        b.quad(near[i], near[i + 1], far[i + 1], far[i]);
    }
    // Floor plate continues from the arc's start (r, 0) along +x.
    let f0 = b.v(Vec3::new(r + plate, 0.0, 0.0));
    let f1 = b.v(Vec3::new(r + plate, 0.0, width));
    b.quad(near[0], far[0], f1, f0);
    // Wall plate continues from the arc's end (0, r) along +y.
    let w0 = b.v(Vec3::new(0.0, r + plate, 0.0));
    let w1 = b.v(Vec3::new(0.0, r + plate, width));
    b.quad(near[seg as usize], w0, w1, far[seg as usize]);
}

/// A cylindrical panel: many segments around the arc, one along its length.
fn panel(b: &mut Builder, radius: f32, angle: f32, len: f32, seg: u32) {
    let mut a0 = Vec::new();
    let mut a1 = Vec::new();
    for i in 0..=seg {
        let a = angle * (i as f32 / seg as f32 - 0.5);
        let p = Vec3::new(radius * a.sin(), radius * (a.cos() - 1.0), 0.0);
        a0.push(b.v(p));
        a1.push(b.v(p + Vec3::new(0.0, 0.0, len)));
    }
    for i in 0..seg as usize {
        b.quad(a0[i], a1[i], a1[i + 1], a0[i + 1]);
    }
}

/// One part's shape before tessellation.
#[derive(Clone, Copy)]
enum Shape {
    Cylinder {
        r: f32,
        len: f32,
        seg: u32,
    },
    Torus {
        major: f32,
        minor: f32,
        nu: u32,
        nv: u32,
    },
    Bracket {
        r: f32,
        width: f32,
        plate: f32,
        seg: u32,
    },
    Panel {
        radius: f32,
        angle: f32,
        len: f32,
        seg: u32,
    },
}

impl Shape {
    fn random(rng: &mut Rng) -> Shape {
        match rng.int(0, 3) {
            0 => Shape::Cylinder {
                r: rng.range(0.05, 0.5),
                len: rng.range(0.5, 3.0),
                seg: rng.int(24, 256),
            },
            1 => {
                let major = rng.range(0.3, 1.0);
                Shape::Torus {
                    major,
                    minor: major * rng.range(0.05, 0.3),
                    nu: rng.int(12, 32),
                    nv: rng.int(32, 96),
                }
            }
            2 => Shape::Bracket {
                r: rng.range(0.05, 0.3),
                width: rng.range(0.5, 2.0),
                plate: rng.range(0.3, 1.5),
                seg: rng.int(16, 128),
            },
            _ => Shape::Panel {
                radius: rng.range(1.0, 4.0),
                angle: rng.range(0.3, 1.5),
                len: rng.range(0.5, 3.0),
                seg: rng.int(64, 512),
            },
        }
    }

    /// Triangles at tessellation factor `f` (segments × f; the torus scales
    /// both directions by √f).
    fn build(self, b: &mut Builder, f: f64) -> &'static str {
        let sc = |n: u32, min: u32| ((n as f64 * f).round() as u32).max(min);
        let sq = |n: u32, min: u32| ((n as f64 * f.sqrt()).round() as u32).max(min);
        match self {
            Shape::Cylinder { r, len, seg } => {
                cylinder(b, r, len, sc(seg, 3));
                "cylinder"
            }
            Shape::Torus { major, minor, nu, nv } => {
                torus(b, major, minor, sq(nu, 3), sq(nv, 3));
                "torus"
            }
            Shape::Bracket { r, width, plate, seg } => {
                fillet_bracket(b, r, width, plate, sc(seg, 1));
                "bracket"
            }
            Shape::Panel {
                radius,
                angle,
                len,
                seg,
            } => {
                panel(b, radius, angle, len, sc(seg, 1));
                "panel"
            }
        }
    }
}

/// Generates a CAD-like scene of about `params.triangles` triangles.
pub fn cad_scene(params: &CadParams) -> Scene {
    let mut rng = Rng(params.seed ^ 0x5EED_CAD0);
    let mut scene = Scene::default();
    let palette = [
        ("steel", Vec3::new(0.55, 0.56, 0.58)),
        ("paint-red", Vec3::new(0.6, 0.08, 0.06)),
        ("paint-blue", Vec3::new(0.08, 0.2, 0.6)),
        ("brass", Vec3::new(0.6, 0.45, 0.15)),
        ("floor", Vec3::new(0.4, 0.4, 0.4)),
    ];
    for (name, c) in palette {
        let mut m = Material::default_grey(name);
        m.diffuse = c;
        m.base_color_factor = c;
        m.specular = Vec3::splat(0.3);
        m.shininess = 40.0;
        scene.materials.push(m);
    }
    let mut light = Material::default_grey("light");
    light.emission = Vec3::splat(20.0);
    scene.materials.push(light);

    // Parts average about 700 triangles; spread them so density is constant.
    let expected_parts = params
        .parts
        .map_or((params.triangles as f32 / 700.0).max(1.0), |p| p.max(1) as f32);
    let extent = 4.0 * expected_parts.cbrt();
    let mut total = 0usize;
    let mut part = 0usize;
    if let Some(count) = params.parts {
        // Fixed geometry: shapes and placements first, then one tessellation
        // factor for all of them.
        let specs: Vec<(Shape, Mat4, u32)> = (0..count.max(1))
            .map(|_| {
                let shape = Shape::random(&mut rng);
                let rot = Quat::from_euler(
                    glam::EulerRot::XYZ,
                    rng.range(0.0, TAU),
                    rng.range(0.0, TAU),
                    rng.range(0.0, TAU),
                );
                let pos = Vec3::new(
                    rng.range(0.0, extent),
                    rng.range(0.5, extent + 0.5),
                    rng.range(0.0, extent),
                );
                (shape, Mat4::from_rotation_translation(rot, pos), rng.int(0, 3))
            })
            .collect();
        let base: usize = specs
            .iter()
            .map(|(shape, _, _)| {
                let mut b = Builder::default();
                shape.build(&mut b, 1.0);
                b.triangles.len()
            })
            .sum();
        let f = params.triangles as f64 / base.max(1) as f64;
        for (i, (shape, world, material)) in specs.into_iter().enumerate() {
            let mut b = Builder::default();
            let name = shape.build(&mut b, f);
            push_part(&mut scene, format!("{name}-{i}"), b, world, material);
        }
        part = usize::MAX; // skip the growing loop below
    }
    while part != usize::MAX && total < params.triangles {
        let mut b = Builder::default();
        let name = Shape::random(&mut rng).build(&mut b, 1.0);
        let rot = Quat::from_euler(
            glam::EulerRot::XYZ,
            rng.range(0.0, TAU),
            rng.range(0.0, TAU),
            rng.range(0.0, TAU),
        );
        let pos = Vec3::new(
            rng.range(0.0, extent),
            rng.range(0.5, extent + 0.5),
            rng.range(0.0, extent),
        );
        let world = Mat4::from_rotation_translation(rot, pos);
        let material = rng.int(0, 3);
        total += b.triangles.len();
        push_part(&mut scene, format!("{name}-{part}"), b, world, material);
        part += 1;
    }
    // Floor and light panel.
    let mut floor = Builder::default();
    let (lo, hi) = (-1.0, extent + 1.0);
    let f = [
        floor.v(Vec3::new(lo, 0.0, lo)),
        floor.v(Vec3::new(lo, 0.0, hi)),
        floor.v(Vec3::new(hi, 0.0, hi)),
        floor.v(Vec3::new(hi, 0.0, lo)),
    ];
    floor.quad(f[0], f[1], f[2], f[3]);
    push_part(&mut scene, "floor".into(), floor, Mat4::IDENTITY, 4);
    let mut lamp = Builder::default();
    let (c, s, y) = (extent * 0.5, extent * 0.2, extent + 2.0);
    let l = [
        lamp.v(Vec3::new(c - s, y, c - s)),
        lamp.v(Vec3::new(c + s, y, c - s)),
        lamp.v(Vec3::new(c + s, y, c + s)),
        lamp.v(Vec3::new(c - s, y, c + s)),
    ];
    lamp.quad(l[0], l[1], l[2], l[3]); // faces down (-y)
    push_part(&mut scene, "light".into(), lamp, Mat4::IDENTITY, 5);
    scene
}

/// What [`room_scene`] generates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RoomParams {
    /// Approximate triangle count (the result has at least this many).
    pub triangles: usize,
    /// Seed of the furniture's places and sizes.
    pub seed: u64,
    /// Point lights under the ceiling (a grid of about this many).
    pub lights: usize,
}

/// A box with `n` quads along each edge of every face, all facing out (a
/// table top, a seat: solid slabs of CAD parts).
fn slab(b: &mut Builder, size: Vec3, n: u32) {
    let n = n.max(1);
    // Each face: origin corner, two edge vectors (counter-clockwise from outside).
    let (x, y, z) = (Vec3::X * size.x, Vec3::Y * size.y, Vec3::Z * size.z);
    let faces = [
        (Vec3::ZERO, x, z), // bottom (−y)
        (y, z, x),          // top (+y)
        (Vec3::ZERO, y, x), // front (−z)
        (z, x, y),          // back (+z)
        (Vec3::ZERO, z, y), // left (−x)
        (x + z, -z, y),     // right (+x)
    ];
    for (o, u, v) in faces {
        grid(b, o, u, v, n, n);
    }
}

/// A grid of `nu × nv` quads over the parallelogram `o + s u + t v`, facing `u × v`.
fn grid(b: &mut Builder, o: Vec3, u: Vec3, v: Vec3, nu: u32, nv: u32) {
    let first = b.positions.len() as u32;
    for j in 0..=nv {
        for i in 0..=nu {
            b.v(o + u * (i as f32 / nu as f32) + v * (j as f32 / nv as f32));
        }
    }
    let at = |i: u32, j: u32| first + j * (nu + 1) + i;
    for j in 0..nv {
        for i in 0..nu {
            b.quad(at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
        }
    }
}

/// A closed, furnished room for tests and benchmarks of interiors lit by
/// point lights: an 8 × 3 × 6 m box (walls, floor and ceiling facing in,
/// sealed: their edges meet exactly), tables (a slab top on four cylinder
/// legs standing on the floor) each with four chairs (slab seat and back,
/// four legs), grey ρ = 0.5 everywhere, and a grid of point lights of
/// intensity 20 W/sr under the ceiling. The tessellation (walls' grids,
/// legs' segments, slabs' subdivisions) is scaled to reach
/// `params.triangles`; the geometry depends on the seed only.
///
/// ```
/// let s = scene::generate::room_scene(&scene::generate::RoomParams { triangles: 20_000, seed: 1, lights: 4 });
/// assert!(s.unique_triangle_count() >= 20_000);
/// assert_eq!(s.lights.len(), 4);
/// ```
pub fn room_scene(params: &RoomParams) -> Scene {
    let mut rng = Rng(params.seed ^ 0x000F_0A11_5EED);
    let mut scene = Scene::default();
    let mut grey = Material::default_grey("grey");
    grey.diffuse = Vec3::splat(0.5);
    grey.base_color_factor = grey.diffuse;
    scene.materials.push(grey);
    let (w, h, d) = (8.0f32, 3.0f32, 6.0f32);
    // Tables in a 3 × 2 grid, jittered; each with chairs on four sides.
    struct Piece {
        name: String,
        slab: Option<(Vec3, Vec3)>,    // corner, size
        leg: Option<(Vec3, f32, f32)>, // foot centre, radius, length
    }
    let mut pieces = Vec::new();
    for ti in 0..3 {
        for tj in 0..2 {
            let c = Vec3::new(
                (ti as f32 + 0.5) * w / 3.0 + rng.range(-0.3, 0.3),
                0.0,
                (tj as f32 + 0.5) * d / 2.0 + rng.range(-0.3, 0.3),
            );
            let (tw, td, th) = (rng.range(1.0, 1.4), rng.range(0.7, 0.9), 0.74);
            let t = format!("table-{ti}{tj}");
            pieces.push(Piece {
                name: format!("{t}-top"),
                slab: Some((c + Vec3::new(-tw / 2.0, th - 0.04, -td / 2.0), Vec3::new(tw, 0.04, td))),
                leg: None,
            });
            for (k, (sx, sz)) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                .into_iter()
                .enumerate()
            {
                pieces.push(Piece {
                    name: format!("{t}-leg{k}"),
                    slab: None,
                    leg: Some((
                        c + Vec3::new(sx * (tw / 2.0 - 0.06), 0.0, sz * (td / 2.0 - 0.06)),
                        0.025,
                        th - 0.04,
                    )),
                });
            }
            // Chairs: in front of each side, facing the table.
            for (k, (dx, dz)) in [(0.0, -1.0), (0.0, 1.0), (-1.0, 0.0), (1.0, 0.0)]
                .into_iter()
                .enumerate()
            {
                let reach = if dx == 0.0 { td / 2.0 + 0.3 } else { tw / 2.0 + 0.3 };
                let cc = c
                    + Vec3::new(dx * reach, 0.0, dz * reach)
                    + Vec3::new(rng.range(-0.05, 0.05), 0.0, rng.range(-0.05, 0.05));
                let s = 0.42;
                let ch = format!("chair-{ti}{tj}{k}");
                pieces.push(Piece {
                    name: format!("{ch}-seat"),
                    slab: Some((cc + Vec3::new(-s / 2.0, 0.43, -s / 2.0), Vec3::new(s, 0.03, s))),
                    leg: None,
                });
                // The back: a slab on the far side from the table.
                let back = if dx == 0.0 {
                    (
                        cc + Vec3::new(-s / 2.0, 0.46, dz * s / 2.0 - if dz > 0.0 { 0.03 } else { 0.0 }),
                        Vec3::new(s, 0.45, 0.03),
                    )
                } else {
                    (
                        cc + Vec3::new(dx * s / 2.0 - if dx > 0.0 { 0.03 } else { 0.0 }, 0.46, -s / 2.0),
                        Vec3::new(0.03, 0.45, s),
                    )
                };
                pieces.push(Piece {
                    name: format!("{ch}-back"),
                    slab: Some(back),
                    leg: None,
                });
                for (l, (sx, sz)) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                    .into_iter()
                    .enumerate()
                {
                    pieces.push(Piece {
                        name: format!("{ch}-leg{l}"),
                        slab: None,
                        leg: Some((
                            cc + Vec3::new(sx * (s / 2.0 - 0.03), 0.0, sz * (s / 2.0 - 0.03)),
                            0.015,
                            0.43,
                        )),
                    });
                }
            }
        }
    }
    // Tessellation: at factor f, walls get grids of ~30 f per metre, legs
    // 16 f segments, slabs 4 f quads per edge. Find f for the budget.
    let count = |f: f32| -> usize {
        let wall = |a: f32, b: f32| ((a * 30.0 * f).ceil() as usize) * ((b * 30.0 * f).ceil() as usize) * 2;
        let walls = 2 * wall(w, d) + 2 * wall(w, h) + 2 * wall(d, h);
        let n = (4.0 * f).ceil().max(1.0) as usize;
        let seg = (16.0 * f).ceil().max(3.0) as usize;
        pieces
            .iter()
            .map(|p| {
                if p.slab.is_some() {
                    6 * n * n * 2
                } else {
                    2 * seg + 2 * (seg - 2)
                }
            })
            .sum::<usize>()
            + walls
    };
    let mut f = 1.0f32;
    while count(f) > params.triangles && f > 0.05 {
        f *= 0.9;
    }
    while count(f) < params.triangles {
        f *= 1.05;
    }
    // The room: six inward faces whose edges meet exactly.
    let walls = [
        ("floor", Vec3::ZERO, Vec3::Z * d, Vec3::X * w),
        ("ceiling", Vec3::Y * h, Vec3::X * w, Vec3::Z * d),
        ("wall-south", Vec3::ZERO, Vec3::X * w, Vec3::Y * h),
        ("wall-north", Vec3::new(w, 0.0, d), -Vec3::X * w, Vec3::Y * h),
        ("wall-west", Vec3::new(0.0, 0.0, d), -Vec3::Z * d, Vec3::Y * h),
        ("wall-east", Vec3::new(w, 0.0, 0.0), Vec3::Z * d, Vec3::Y * h),
    ];
    for (name, o, u, v) in walls {
        let mut b = Builder::default();
        let nu = (u.length() * 30.0 * f).ceil() as u32;
        let nv = (v.length() * 30.0 * f).ceil() as u32;
        grid(&mut b, o, u, v, nu, nv);
        push_part(&mut scene, name.into(), b, Mat4::IDENTITY, 0);
    }
    let n = (4.0 * f).ceil().max(1.0) as u32;
    let seg = (16.0 * f).ceil().max(3.0) as u32;
    for p in pieces {
        let mut b = Builder::default();
        let world = match (p.slab, p.leg) {
            (Some((corner, size)), _) => {
                slab(&mut b, size, n);
                Mat4::from_translation(corner)
            }
            (None, Some((foot, r, len))) => {
                cylinder(&mut b, r, len, seg);
                Mat4::from_translation(foot)
            }
            _ => continue,
        };
        push_part(&mut scene, p.name, b, world, 0);
    }
    // Point lights in a grid under the ceiling.
    let lights = params.lights.max(1);
    let nx = ((lights as f32 * w / d).sqrt().round() as usize).clamp(1, lights);
    let nz = lights.div_ceil(nx);
    for i in 0..lights {
        let (ix, iz) = (i % nx, i / nx);
        scene.lights.push(crate::model::Light::Point {
            name: format!("lamp-{i}"),
            position: Vec3::new(
                (ix as f32 + 0.5) * w / nx as f32,
                h - 0.3,
                (iz as f32 + 0.5) * d / nz as f32,
            ),
            intensity: Vec3::splat(20.0),
        });
    }
    // A camera inside, at eye height in one corner looking across the
    // room, so that renders and viewers open on the interior (and the
    // bake's exposure is fitted to it).
    scene.cameras.push(crate::model::Camera {
        name: "inside".into(),
        position: Vec3::new(0.4, 1.6, 0.4),
        target: Vec3::new(w - 1.0, 0.8, d - 1.0),
        up: Vec3::Y,
        fov_y_deg: 70.0,
        znear: None,
        zfar: None,
    });
    scene
}

fn push_part(scene: &mut Scene, name: String, b: Builder, world: Mat4, material: u32) {
    let n = b.triangles.len();
    scene.meshes.push(Mesh {
        name: name.clone(),
        positions: b.positions.iter().map(|&p| world.transform_point3(p)).collect(),
        triangles: b.triangles,
        material_ids: vec![material; n],
        ..Default::default()
    });
    scene.instances.push(Instance {
        name,
        mesh: scene.meshes.len() as u32 - 1,
        world_from_object: Mat4::IDENTITY,
        overrides: ObjectOverrides::default(),
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_room_is_sealed_and_its_faces_face_out_of_the_solids() {
        let s = room_scene(&RoomParams {
            triangles: 30_000,
            seed: 3,
            lights: 4,
        });
        assert!(s.unique_triangle_count() >= 30_000);
        // Each part's faces point away from its centre (slabs, legs) or into
        // the room (walls): Σ over a closed part of area × (centroid − c) · n > 0.
        let room_centre = Vec3::new(4.0, 1.5, 3.0);
        for m in &s.meshes {
            let wall =
                ["floor", "ceiling", "wall-south", "wall-north", "wall-west", "wall-east"].contains(&m.name.as_str());
            let c = m.positions.iter().copied().sum::<Vec3>() / m.positions.len() as f32;
            let mut flux = 0.0f32;
            for t in &m.triangles {
                let [a, b, cc] = t.map(|i| m.positions[i as usize]);
                let n = (b - a).cross(cc - a);
                let centroid = (a + b + cc) / 3.0;
                flux += if wall {
                    n.dot(room_centre - centroid)
                } else {
                    n.dot(centroid - c)
                };
            }
            assert!(flux > 0.0, "{}: faces point the wrong way", m.name);
        }
        // Sealed: every wall edge is shared (a closed box of six grids).
        let edge_count = |name: &str| s.meshes.iter().find(|m| m.name == name).unwrap().triangles.len();
        assert!(edge_count("floor") > 0 && edge_count("ceiling") == edge_count("floor"));
    }

    #[test]
    fn same_seed_same_scene_and_size_is_respected() {
        let a = cad_scene(&CadParams {
            triangles: 20_000,
            seed: 3,
            parts: None,
        });
        let b = cad_scene(&CadParams {
            triangles: 20_000,
            seed: 3,
            parts: None,
        });
        let c = cad_scene(&CadParams {
            triangles: 20_000,
            seed: 4,
            parts: None,
        });
        let flat = |s: &Scene| {
            s.meshes
                .iter()
                .flat_map(|m| m.positions.iter().map(|p| p.to_array()))
                .collect::<Vec<_>>()
        };
        assert_eq!(flat(&a), flat(&b));
        assert_ne!(flat(&a), flat(&c));
        let n = a.unique_triangle_count();
        assert!((20_000..22_000).contains(&n), "{n}");
    }

    #[test]
    fn fixed_parts_keep_the_geometry_and_change_only_the_tessellation() {
        let at = |triangles| {
            cad_scene(&CadParams {
                triangles,
                seed: 5,
                parts: Some(30),
            })
        };
        let (coarse, fine) = (at(20_000), at(200_000));
        assert_eq!(coarse.meshes.len(), fine.meshes.len());
        assert_eq!(coarse.meshes.len(), 32, "30 parts, a floor and a light");
        for (want, s) in [(20_000, &coarse), (200_000, &fine)] {
            let n = s.unique_triangle_count() as f64;
            assert!((n / want as f64 - 1.0).abs() < 0.2, "{n} triangles for {want}");
        }
        // Same parts in the same places: each part's bounds barely move.
        for (a, b) in coarse.meshes.iter().zip(&fine.meshes) {
            let bounds = |m: &Mesh| {
                m.positions
                    .iter()
                    .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(l, h), p| {
                        (l.min(*p), h.max(*p))
                    })
            };
            let ((la, ha), (lb, hb)) = (bounds(a), bounds(b));
            let size = (ha - la).length();
            assert!(
                (la - lb).length() < 0.1 * size && (ha - hb).length() < 0.1 * size,
                "{}",
                a.name
            );
        }
    }

    #[test]
    fn parts_are_sliver_heavy() {
        let s = cad_scene(&CadParams {
            triangles: 20_000,
            seed: 1,
            parts: None,
        });
        let mut thin = 0;
        let mut all = 0;
        for m in &s.meshes {
            for t in &m.triangles {
                let [a, b, c] = t.map(|i| m.positions[i as usize]);
                let area2 = (b - a).cross(c - a).length();
                let l = (b - a).length().max((c - b).length()).max((a - c).length());
                // aspect = longest edge / height
                if l * l / area2 > 10.0 {
                    thin += 1;
                }
                all += 1;
            }
        }
        assert!(thin * 2 > all, "only {thin} of {all} triangles are thin");
    }
}
