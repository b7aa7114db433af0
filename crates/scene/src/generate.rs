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
//! let scene = scene::generate::cad_scene(&scene::generate::CadParams { triangles: 10_000, seed: 7 });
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
    let expected_parts = (params.triangles as f32 / 700.0).max(1.0);
    let extent = 4.0 * expected_parts.cbrt();
    let mut total = 0usize;
    let mut part = 0usize;
    while total < params.triangles {
        let mut b = Builder::default();
        let kind = rng.int(0, 3);
        let name = match kind {
            0 => {
                cylinder(&mut b, rng.range(0.05, 0.5), rng.range(0.5, 3.0), rng.int(24, 256));
                "cylinder"
            }
            1 => {
                let major = rng.range(0.3, 1.0);
                torus(
                    &mut b,
                    major,
                    major * rng.range(0.05, 0.3),
                    rng.int(12, 32),
                    rng.int(32, 96),
                );
                "torus"
            }
            2 => {
                fillet_bracket(
                    &mut b,
                    rng.range(0.05, 0.3),
                    rng.range(0.5, 2.0),
                    rng.range(0.3, 1.5),
                    rng.int(16, 128),
                );
                "bracket"
            }
            _ => {
                panel(
                    &mut b,
                    rng.range(1.0, 4.0),
                    rng.range(0.3, 1.5),
                    rng.range(0.5, 3.0),
                    rng.int(64, 512),
                );
                "panel"
            }
        };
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
    fn same_seed_same_scene_and_size_is_respected() {
        let a = cad_scene(&CadParams {
            triangles: 20_000,
            seed: 3,
        });
        let b = cad_scene(&CadParams {
            triangles: 20_000,
            seed: 3,
        });
        let c = cad_scene(&CadParams {
            triangles: 20_000,
            seed: 4,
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
    fn parts_are_sliver_heavy() {
        let s = cad_scene(&CadParams {
            triangles: 20_000,
            seed: 1,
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
