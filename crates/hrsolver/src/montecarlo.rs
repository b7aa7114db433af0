//! An independent reference: radiosity at points by Monte Carlo path
//! tracing, sharing no code with the hierarchical solver (no elements,
//! links, transfers or push-pull), only the definition of its lights
//! ([`LightInput::falloff`]). It is the ground truth `cargo xtask trade` measures the solver
//! against.
//!
//! At a point x with normal n, reflectance ρ and emitted exitance E,
//! radiosity is B(x) = E + ρ·H(x), with H the irradiance. Directions are
//! drawn with density cos θ / π, so one sample of H is the radiosity B(y)
//! of the surface hit (a diffuse surface's radiance is B/π), or π times the
//! sky's radiance where the ray escapes. B(y) is estimated by continuing
//! the path (Russian roulette after three bounces); point, spot and
//! directional lights, and emitting triangles the [`Tracer`] lists, are
//! sampled at every vertex of the path (next-event estimation): a path
//! cannot hit a point light, and rarely hits a small lamp. Surfaces are one-sided: a
//! path that reaches a back face ends there, as the solver's transfers
//! carry nothing to or from a back face.
//!
//! ```
//! use glam::DVec3;
//! use hrsolver::hierarchical::LightInput;
//! use hrsolver::montecarlo::{radiosity_at, McPoint, McSettings, SurfaceHit, Tracer};
//! // An infinite floor under a uniform sky of radiance 1: B = ρ π.
//! struct Open;
//! impl Tracer for Open {
//!     fn trace(&self, _: DVec3, _: DVec3) -> Option<SurfaceHit> { None }
//!     fn visible(&self, _: DVec3, _: DVec3) -> bool { true }
//! }
//! let sky = LightInput::Sky { zenith: DVec3::ONE, horizon: DVec3::ONE, up: DVec3::Z };
//! let p = McPoint { position: DVec3::ZERO, normal: DVec3::Z, reflectance: DVec3::splat(0.5), emission: DVec3::ZERO };
//! let b = radiosity_at(&[p], &[sky], &Open, &McSettings { paths: 256, ..Default::default() });
//! assert!((b[0].x - 0.5 * std::f64::consts::PI).abs() < 1e-9);
//! ```

use glam::DVec3;
use rayon::prelude::*;

use crate::hierarchical::LightInput;

/// What a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceHit {
    /// The point, world space.
    pub point: DVec3,
    /// The surface's unit front normal.
    pub normal: DVec3,
    /// Diffuse reflectance per channel.
    pub reflectance: DVec3,
    /// Emitted exitance per channel (π × emitted radiance).
    pub emission: DVec3,
}

/// An emitting triangle, for sampling area lights directly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Emitter {
    /// Corners, world space, counter-clockwise about the front normal.
    pub corners: [DVec3; 3],
    /// Emitted exitance per channel (π × radiance), from the front side.
    pub exitance: DVec3,
}

/// Ray casting for the reference.
pub trait Tracer: Sync {
    /// The nearest surface along the unit direction `dir` from `origin`
    /// (the caller has moved `origin` off its own surface).
    fn trace(&self, origin: DVec3, dir: DVec3) -> Option<SurfaceHit>;
    /// True when nothing blocks the open segment from `a` to `b`.
    fn visible(&self, a: DVec3, b: DVec3) -> bool;
    /// Every emitting triangle. With none, emitters still count where a
    /// path hits them; with them, they are sampled at every path vertex
    /// instead (next-event estimation) and hits add no emission.
    fn emitters(&self) -> &[Emitter] {
        &[]
    }
}

/// Emitters with a running sum of their power, for picking one in
/// proportion to it.
struct EmitterTable<'a> {
    emitters: &'a [Emitter],
    cdf: Vec<f64>,
}

impl<'a> EmitterTable<'a> {
    fn new(emitters: &'a [Emitter]) -> Self {
        let mut acc = 0.0;
        let cdf = emitters
            .iter()
            .map(|e| {
                let [a, b, c] = e.corners;
                acc += 0.5 * (b - a).cross(c - a).length() * e.exitance.element_sum();
                acc
            })
            .collect();
        EmitterTable { emitters, cdf }
    }

    /// One sample of the irradiance at `p` (normal `n`) from the emitters.
    fn sample(&self, p: DVec3, n: DVec3, tracer: &impl Tracer, s: &McSettings, r: &mut Pcg) -> DVec3 {
        let total = self.cdf.last().copied().unwrap_or(0.0);
        if !(total > 0.0) {
            return DVec3::ZERO;
        }
        let x = r.f() * total;
        let i = self.cdf.partition_point(|&c| c <= x).min(self.emitters.len() - 1);
        let e = &self.emitters[i];
        let [a, b, c] = e.corners;
        let cross = (b - a).cross(c - a);
        let area = 0.5 * cross.length();
        let power = area * e.exitance.element_sum();
        let (mut u, mut v) = (r.f(), r.f());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        let q = a + (b - a) * u + (c - a) * v;
        let d = q - p;
        let d2 = d.length_squared();
        if !(d2 > 0.0) {
            return DVec3::ZERO;
        }
        let dir = d / d2.sqrt();
        let cos_p = n.dot(dir);
        let cos_q = -(cross / (2.0 * area)).dot(dir);
        if cos_p <= 0.0 || cos_q <= 0.0 || !tracer.visible(p + n * s.offset, q) {
            return DVec3::ZERO;
        }
        // Radiance E/π over the solid angle cos_q dA / d², picked with
        // probability power / total and uniform over its area.
        e.exitance / std::f64::consts::PI * (cos_p * cos_q / d2) * area * (total / power)
    }
}

/// A point to estimate radiosity at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct McPoint {
    /// World position, on its surface.
    pub position: DVec3,
    /// Unit front normal.
    pub normal: DVec3,
    /// Reflectance per channel.
    pub reflectance: DVec3,
    /// Emitted exitance per channel.
    pub emission: DVec3,
}

/// How hard to work.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct McSettings {
    /// Paths per point.
    pub paths: usize,
    /// Longest path (bounces).
    pub max_bounces: usize,
    /// Offset off a surface before tracing, world units.
    pub offset: f64,
    /// Distance standing for "infinitely far" (directional lights).
    pub far: f64,
    /// Seed of the per-point random streams.
    pub seed: u64,
}

impl Default for McSettings {
    fn default() -> Self {
        McSettings {
            paths: 1024,
            max_bounces: 64,
            offset: 1e-4,
            far: 1e7,
            seed: 0x5eed,
        }
    }
}

/// A small PCG-XSH-RR generator: one stream per point, so results do not
/// depend on the thread count.
struct Pcg(u64);

impl Pcg {
    fn new(seed: u64, stream: u64) -> Self {
        let mut p = Pcg(seed ^ stream.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        p.next();
        p.next();
        p
    }

    fn next(&mut self) -> u32 {
        let old = self.0;
        self.0 = old
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }

    /// Uniform in [0, 1).
    fn f(&mut self) -> f64 {
        self.next() as f64 / 4_294_967_296.0
    }
}

/// A cosine-distributed direction about `n`.
fn cosine_direction(n: DVec3, r: &mut Pcg) -> DVec3 {
    let (u1, u2) = (r.f(), r.f());
    let radius = u1.sqrt();
    let phi = std::f64::consts::TAU * u2;
    let u = n.any_orthonormal_vector();
    let v = n.cross(u);
    (u * (radius * phi.cos()) + v * (radius * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()).normalize()
}

/// Irradiance at `p` (normal `n`) from the point, spot and directional
/// lights, each checked for visibility.
fn direct(p: DVec3, n: DVec3, lights: &[LightInput], tracer: &impl Tracer, s: &McSettings) -> DVec3 {
    let from = p + n * s.offset;
    let mut e = DVec3::ZERO;
    for l in lights {
        match *l {
            LightInput::Point { position, intensity }
            | LightInput::Spot {
                position, intensity, ..
            } => {
                let d = position - p;
                let d2 = d.length_squared();
                let dir = d / d2.sqrt();
                let cos = n.dot(dir);
                if cos <= 0.0 || d2 <= 0.0 {
                    continue;
                }
                let falloff = l.falloff(dir);
                if falloff > 0.0 && tracer.visible(from, position) {
                    e += intensity * (falloff * cos / d2);
                }
            }
            LightInput::Directional { direction, irradiance } => {
                let dir = -direction.normalize_or_zero();
                let cos = n.dot(dir);
                if cos > 0.0 && tracer.visible(from, from + dir * s.far) {
                    e += irradiance * cos;
                }
            }
            LightInput::Sky { .. } => {}
        }
    }
    e
}

/// π × the sky's radiance along `dir` (what an escaping cosine-weighted
/// sample adds to irradiance).
fn sky(dir: DVec3, lights: &[LightInput]) -> DVec3 {
    let mut b = DVec3::ZERO;
    for l in lights {
        if let LightInput::Sky { zenith, horizon, up } = *l {
            let elevation = dir.dot(up).clamp(0.0, 1.0);
            b += horizon.lerp(zenith, elevation) * std::f64::consts::PI;
        }
    }
    b
}

/// One path's estimate of the irradiance H at `p`.
fn irradiance_sample(
    p: DVec3,
    n: DVec3,
    lights: &[LightInput],
    emitters: &EmitterTable,
    tracer: &impl Tracer,
    s: &McSettings,
    r: &mut Pcg,
) -> DVec3 {
    let sampled = !emitters.emitters.is_empty();
    let mut total = if sampled {
        emitters.sample(p, n, tracer, s, r)
    } else {
        DVec3::ZERO
    };
    let mut weight = DVec3::ONE;
    let (mut pos, mut normal) = (p, n);
    for bounce in 0..s.max_bounces {
        let dir = cosine_direction(normal, r);
        let Some(h) = tracer.trace(pos + normal * s.offset, dir) else {
            total += weight * sky(dir, lights);
            break;
        };
        if h.normal.dot(dir) >= 0.0 {
            break; // a back face: black, as in the solver
        }
        let mut at_hit = direct(h.point, h.normal, lights, tracer, s);
        if sampled {
            at_hit += emitters.sample(h.point, h.normal, tracer, s, r);
        } else {
            total += weight * h.emission;
        }
        total += weight * h.reflectance * at_hit;
        weight *= h.reflectance;
        if bounce >= 3 {
            let q = weight.max_element().min(0.95);
            if q <= 0.0 || r.f() >= q {
                break;
            }
            weight /= q;
        }
        if weight.max_element() <= 0.0 {
            break;
        }
        pos = h.point;
        normal = h.normal;
    }
    total
}

/// The radiosity at each point: its emission plus its reflectance times
/// the irradiance from `paths` paths and the lights' direct light.
/// Deterministic for a seed, whatever the thread count.
pub fn radiosity_at(points: &[McPoint], lights: &[LightInput], tracer: &impl Tracer, s: &McSettings) -> Vec<DVec3> {
    let emitters = EmitterTable::new(tracer.emitters());
    points
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let mut r = Pcg::new(s.seed, i as u64);
            let mut h = DVec3::ZERO;
            for _ in 0..s.paths.max(1) {
                h += irradiance_sample(p.position, p.normal, lights, &emitters, tracer, s, &mut r);
            }
            h /= s.paths.max(1) as f64;
            h += direct(p.position, p.normal, lights, tracer, s);
            p.emission + p.reflectance * h
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inside of an axis-aligned closed box [-1, 1]³ with every wall
    /// of reflectance ρ and emission e: B = e / (1 − ρ) everywhere.
    struct Furnace {
        rho: f64,
        e: f64,
    }

    impl Tracer for Furnace {
        fn trace(&self, o: DVec3, d: DVec3) -> Option<SurfaceHit> {
            let mut best: Option<(f64, DVec3)> = None;
            for axis in 0..3 {
                for sign in [-1.0, 1.0] {
                    let dc = d[axis];
                    if dc * sign <= 0.0 {
                        continue;
                    }
                    let t = (sign - o[axis]) / dc;
                    if t > 0.0 && best.is_none_or(|b| t < b.0) {
                        let mut n = DVec3::ZERO;
                        n[axis] = -sign;
                        best = Some((t, n));
                    }
                }
            }
            best.map(|(t, n)| SurfaceHit {
                point: o + d * t,
                normal: n,
                reflectance: DVec3::splat(self.rho),
                emission: DVec3::splat(self.e),
            })
        }
        fn visible(&self, _: DVec3, _: DVec3) -> bool {
            true
        }
    }

    #[test]
    fn the_furnace_gives_e_over_one_minus_rho() {
        for rho in [0.0, 0.5, 0.9] {
            let f = Furnace { rho, e: 1.0 };
            let p = McPoint {
                position: DVec3::new(0.3, -1.0, 0.2),
                normal: DVec3::Y,
                reflectance: DVec3::splat(rho),
                emission: DVec3::ONE,
            };
            let b = radiosity_at(
                &[p],
                &[],
                &f,
                &McSettings {
                    paths: 4000,
                    ..Default::default()
                },
            )[0];
            let exact = 1.0 / (1.0 - rho);
            assert!((b.x - exact).abs() < 0.02 * exact, "ρ {rho}: {} against {exact}", b.x);
        }
    }

    #[test]
    fn a_point_light_over_a_floor_gives_the_inverse_square_law() {
        struct Floor;
        impl Tracer for Floor {
            fn trace(&self, _: DVec3, _: DVec3) -> Option<SurfaceHit> {
                None
            }
            fn visible(&self, _: DVec3, _: DVec3) -> bool {
                true
            }
        }
        let light = LightInput::Point {
            position: DVec3::new(0.0, 0.0, 2.0),
            intensity: DVec3::splat(4.0),
        };
        let p = McPoint {
            position: DVec3::new(1.0, 0.0, 0.0),
            normal: DVec3::Z,
            reflectance: DVec3::splat(0.5),
            emission: DVec3::ZERO,
        };
        let b = radiosity_at(
            &[p],
            &[light],
            &Floor,
            &McSettings {
                paths: 4,
                ..Default::default()
            },
        )[0];
        // E = I cos θ / r² = 4 · (2/√5) / 5.
        let exact = 0.5 * 4.0 * (2.0 / 5f64.sqrt()) / 5.0;
        assert!((b.x - exact).abs() < 1e-12, "{} against {exact}", b.x);
    }

    /// A unit-square lamp (exitance π, facing down) one unit above a point
    /// on an open floor: irradiance = the exact form factor × π.
    #[test]
    fn sampled_and_hit_emitters_agree_with_the_form_factor() {
        struct Lamp(Vec<Emitter>, bool);
        let quad = [
            DVec3::new(-0.5, -0.5, 1.0),
            DVec3::new(0.5, -0.5, 1.0),
            DVec3::new(0.5, 0.5, 1.0),
            DVec3::new(-0.5, 0.5, 1.0),
        ];
        // Wound to face down (−z).
        let tris = vec![
            Emitter {
                corners: [quad[0], quad[2], quad[1]],
                exitance: DVec3::splat(std::f64::consts::PI),
            },
            Emitter {
                corners: [quad[0], quad[3], quad[2]],
                exitance: DVec3::splat(std::f64::consts::PI),
            },
        ];
        impl Tracer for Lamp {
            fn trace(&self, o: DVec3, d: DVec3) -> Option<SurfaceHit> {
                if d.z <= 0.0 {
                    return None;
                }
                let t = (1.0 - o.z) / d.z;
                let p = o + d * t;
                (p.x.abs() < 0.5 && p.y.abs() < 0.5).then_some(SurfaceHit {
                    point: p,
                    normal: -DVec3::Z,
                    reflectance: DVec3::ZERO,
                    emission: DVec3::splat(std::f64::consts::PI),
                })
            }
            fn visible(&self, _: DVec3, _: DVec3) -> bool {
                true
            }
            fn emitters(&self) -> &[Emitter] {
                if self.1 {
                    &self.0
                } else {
                    &[]
                }
            }
        }
        let p = McPoint {
            position: DVec3::ZERO,
            normal: DVec3::Z,
            reflectance: DVec3::ONE,
            emission: DVec3::ZERO,
        };
        // Point-to-square form factor (unit square at height 1, centred):
        // four corner rectangles, each (1/2π) · 2 · k · atan(k) with k = a/√(1+a²), a = 1/2.
        let a: f64 = 0.5;
        let k = a / (1.0 + a * a).sqrt();
        let f = 4.0 / (2.0 * std::f64::consts::PI) * 2.0 * k * k.atan();
        let exact = f * std::f64::consts::PI;
        let s = McSettings {
            paths: 20000,
            ..Default::default()
        };
        let nee = radiosity_at(&[p], &[], &Lamp(tris.clone(), true), &s)[0].x;
        let hit = radiosity_at(&[p], &[], &Lamp(tris, false), &s)[0].x;
        assert!((nee - exact).abs() < 0.01 * exact, "sampled {nee} against {exact}");
        assert!((hit - exact).abs() < 0.03 * exact, "hit {hit} against {exact}");
    }

    #[test]
    fn results_do_not_depend_on_the_thread_count() {
        let f = Furnace { rho: 0.7, e: 0.3 };
        let points: Vec<McPoint> = (0..64)
            .map(|i| McPoint {
                position: DVec3::new(-1.0, (i as f64 / 64.0) * 1.8 - 0.9, 0.1),
                normal: DVec3::X,
                reflectance: DVec3::splat(0.7),
                emission: DVec3::splat(0.3),
            })
            .collect();
        let s = McSettings {
            paths: 64,
            ..Default::default()
        };
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| radiosity_at(&points, &[], &f, &s));
        let many = radiosity_at(&points, &[], &f, &s);
        assert_eq!(one, many);
    }
}
