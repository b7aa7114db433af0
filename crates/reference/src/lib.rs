//! An independent reference for the light baker: radiosity at surface
//! points by Monte Carlo path tracing, in f64.
//!
//! It shares nothing with the solver but the scene loader (`scene`): the
//! conversion of materials, emission, lights and sky into radiometric
//! quantities is written here from `docs/units.md`, the ray casting is a BVH
//! of its own ([`bvh`], Möller–Trumbore in f64, not `volbvh`/obvhs), and so
//! is the sampling (PCG random numbers, not the solver's Halton points). A
//! bug in the solver's inputs or visibility cannot hide in both.
//!
//! At a point x with front normal n, reflectance ρ and emitted exitance M
//! (π × emitted radiance), B(x) = M + ρ·H(x), H the irradiance. H is
//! estimated by paths: at every vertex the point, spot and directional
//! lights and the emitting triangles are sampled directly (next-event
//! estimation, so a path that hits an emitter adds nothing more), and a
//! direction drawn with density cos θ / π either escapes to the sky (which
//! adds π L_sky) or continues at the surface it hits, weighted by that
//! surface's ρ. Surfaces are one-sided, as in the baker: a path that
//! reaches a back face ends there. Russian roulette from the fourth vertex
//! on keeps it unbiased; [`Settings::max_bounces`] cuts paths instead, so
//! that an error can be split by bounce (0: direct light only).
//!
//! Main types: [`Reference`] (the scene as the path tracer sees it),
//! [`Settings`], [`Point`] and [`Estimate`].
//!
//! ```
//! use glam::{DVec3, Vec3};
//! // A unit quad under a uniform sky of radiance 1: B = ρ π.
//! let mut s = scene::Scene::default();
//! s.meshes.push(scene::Mesh {
//!     name: "quad".into(),
//!     positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 0.0, 1.0), Vec3::Z],
//!     normals: None,
//!     uvs: None,
//!     colors: None,
//!     triangles: vec![[0, 2, 1], [0, 3, 2]],
//!     material_ids: vec![0, 0],
//! });
//! let mut m = scene::Material::default_grey("grey");
//! m.diffuse = Vec3::splat(0.5);
//! s.materials.push(m);
//! s.instances.push(scene::Instance {
//!     name: "quad".into(),
//!     mesh: 0,
//!     world_from_object: glam::Mat4::IDENTITY,
//!     overrides: Default::default(),
//! });
//! s.sky = Some(scene::Sky::Uniform { radiance: Vec3::ONE });
//! let r = reference::Reference::new(&s);
//! let p = reference::Point { position: DVec3::new(0.5, 0.0, 0.5), normal: DVec3::Y };
//! let b = r.radiosity(&[p], &reference::Settings { paths: 64, ..Default::default() });
//! let b = b[0].unwrap().radiosity;
//! assert!((b.x - 0.5 * std::f64::consts::PI).abs() < 1e-9);
//! ```
#![deny(missing_docs)]

mod bvh;
pub mod sampling;

use glam::{DMat4, DVec3};
use rayon::prelude::*;

use bvh::{Bvh, Tri};
use sampling::Rng;

/// The most reflectance a surface may have (`docs/units.md`: ρ ≥ 1 cannot
/// converge, so it is clamped).
pub const MAX_REFLECTANCE: f64 = 0.99;

/// A point on a surface, with the unit normal of its front side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// World position.
    pub position: DVec3,
    /// Unit normal of the side a viewer sees.
    pub normal: DVec3,
}

/// The reference radiosity at a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Radiosity (exitance, W/m² per channel): M + ρ H.
    pub radiosity: DVec3,
    /// Standard error of `radiosity` (per channel), from the spread of the
    /// paths' samples.
    pub std_error: DVec3,
    /// The triangle the point lies on (index into the reference's triangles).
    pub triangle: u32,
}

/// How many paths, how long, which random numbers.
///
/// | field | default | meaning |
/// |---|---|---|
/// | `paths` | 256 | paths per point |
/// | `max_bounces` | `None` | reflections a path may make before it reaches the point (`Some(0)`: direct light only; `None`: unlimited, with Russian roulette) |
/// | `seed` | 1 | the random stream; points get sub-streams by index, so results do not depend on the thread count |
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Paths per point.
    pub paths: usize,
    /// Reflections a path may make (`None`: no limit).
    pub max_bounces: Option<u32>,
    /// Random seed.
    pub seed: u64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            paths: 256,
            max_bounces: None,
            seed: 1,
        }
    }
}

/// What a surface does to light, per channel.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Surface {
    /// Diffuse reflectance in [0, 0.99].
    rho: DVec3,
    /// Emitted exitance, π × emitted radiance, from the front.
    exitance: DVec3,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Light {
    /// Radiant intensity `intensity` (W/sr) times the glTF cone fall-off.
    Punctual {
        position: DVec3,
        intensity: DVec3,
        /// Spot axis and the cosines of the inner and outer half-angles.
        cone: Option<(DVec3, f64, f64)>,
    },
    /// Irradiance on a surface facing the light, travelling along `direction`.
    Directional { direction: DVec3, irradiance: DVec3 },
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Sky {
    Uniform(DVec3),
    /// Horizon to zenith by the sine of the elevation; the horizon's below it.
    Gradient {
        zenith: DVec3,
        horizon: DVec3,
        up: DVec3,
    },
}

impl Sky {
    fn radiance(&self, dir: DVec3) -> DVec3 {
        match *self {
            Sky::Uniform(l) => l,
            Sky::Gradient { zenith, horizon, up } => {
                let s = dir.dot(up).clamp(0.0, 1.0);
                horizon + (zenith - horizon) * s
            }
        }
    }
}

/// The scene as the path tracer sees it: world-space triangles with their
/// surfaces, a BVH over them, the lights, the sky and the emitters.
pub struct Reference {
    tris: Vec<Tri>,
    /// Unit front normal per triangle.
    normals: Vec<DVec3>,
    /// Surface per triangle.
    surface_of: Vec<u32>,
    surfaces: Vec<Surface>,
    bvh: Bvh,
    lights: Vec<Light>,
    sky: Option<Sky>,
    /// Emitting triangles and the running sum of their power (area × Σ M).
    emitters: Vec<u32>,
    emitter_cdf: Vec<f64>,
    /// Bounding-box diagonal: the length ray offsets are fractions of.
    scale: f64,
}

fn dvec(v: glam::Vec3) -> DVec3 {
    v.as_dvec3()
}

impl Reference {
    /// The scene's instances (excluded ones left out), materials, lights and sky.
    pub fn new(scene: &scene::Scene) -> Self {
        let mut tris = Vec::new();
        let mut normals = Vec::new();
        let mut surface_of = Vec::new();
        let mut surfaces: Vec<Surface> = Vec::new();
        let mut surface_index = std::collections::HashMap::new();
        for (i, inst) in scene.instances.iter().enumerate() {
            if inst.overrides.exclude {
                continue;
            }
            let Some(mesh) = scene.meshes.get(inst.mesh as usize) else {
                continue;
            };
            let m = DMat4::from_cols_array(&inst.world_from_object.to_cols_array().map(f64::from));
            let world: Vec<DVec3> = mesh.positions.iter().map(|&p| m.transform_point3(dvec(p))).collect();
            for (t, tri) in mesh.triangles.iter().enumerate() {
                let Some([a, b, c]) = tri
                    .iter()
                    .map(|&v| world.get(v as usize).copied())
                    .collect::<Option<Vec<_>>>()
                    .map(|v| [v[0], v[1], v[2]])
                else {
                    continue;
                };
                let n = (b - a).cross(c - a);
                if !(n.length() > 0.0) || !n.is_finite() {
                    continue;
                }
                let material = mesh.material_ids.get(t).copied().unwrap_or(0);
                let key = (i, material);
                let s = *surface_index.entry(key).or_insert_with(|| {
                    let mat = scene.materials.get(material as usize);
                    let scale = f64::from(inst.overrides.reflectance_scale);
                    let rho = mat.map_or(DVec3::splat(0.5), |m| dvec(m.diffuse) * scale);
                    let radiance = mat.map_or(DVec3::ZERO, |m| dvec(m.emission));
                    surfaces.push(Surface {
                        rho: rho.clamp(DVec3::ZERO, DVec3::splat(MAX_REFLECTANCE)),
                        exitance: radiance.max(DVec3::ZERO) * std::f64::consts::PI,
                    });
                    surfaces.len() as u32 - 1
                });
                tris.push(Tri::new(a, b, c));
                normals.push(n.normalize());
                surface_of.push(s);
            }
        }
        let lights = scene
            .lights
            .iter()
            .map(|l| match *l {
                scene::Light::Point {
                    position, intensity, ..
                } => Light::Punctual {
                    position: dvec(position),
                    intensity: dvec(intensity),
                    cone: None,
                },
                scene::Light::Spot {
                    position,
                    direction,
                    intensity,
                    inner_cone,
                    outer_cone,
                    ..
                } => Light::Punctual {
                    position: dvec(position),
                    intensity: dvec(intensity),
                    cone: Some((
                        dvec(direction).normalize_or(DVec3::NEG_Y),
                        f64::from(inner_cone).cos(),
                        f64::from(outer_cone).cos(),
                    )),
                },
                scene::Light::Directional {
                    direction, irradiance, ..
                } => Light::Directional {
                    direction: dvec(direction).normalize_or(DVec3::NEG_Y),
                    irradiance: dvec(irradiance),
                },
            })
            .collect();
        let sky = scene.sky.as_ref().map(|s| match *s {
            scene::Sky::Uniform { radiance } => Sky::Uniform(dvec(radiance)),
            scene::Sky::Gradient { zenith, horizon, up } => Sky::Gradient {
                zenith: dvec(zenith),
                horizon: dvec(horizon),
                up: dvec(up).normalize_or(DVec3::Y),
            },
        });
        let mut emitters = Vec::new();
        let mut emitter_cdf = Vec::new();
        let mut acc = 0.0;
        for (t, &s) in surface_of.iter().enumerate() {
            let power = surfaces[s as usize].exitance.element_sum() * 0.5 * tris[t].e1.cross(tris[t].e2).length();
            if power > 0.0 {
                acc += power;
                emitters.push(t as u32);
                emitter_cdf.push(acc);
            }
        }
        let (lo, hi) = tris.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), t| {
                let (b, c) = (t.a + t.e1, t.a + t.e2);
                (lo.min(t.a).min(b).min(c), hi.max(t.a).max(b).max(c))
            },
        );
        let scale = if lo.is_finite() && hi.is_finite() {
            (hi - lo).length().max(f64::MIN_POSITIVE)
        } else {
            1.0
        };
        let bvh = Bvh::build(&tris);
        Reference {
            tris,
            normals,
            surface_of,
            surfaces,
            bvh,
            lights,
            sky,
            emitters,
            emitter_cdf,
            scale,
        }
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// Triangle `t`'s corners.
    pub fn triangle(&self, t: u32) -> [DVec3; 3] {
        let x = &self.tris[t as usize];
        [x.a, x.a + x.e1, x.a + x.e2]
    }

    /// The reflectance and emitted exitance of triangle `t`'s surface.
    pub fn surface(&self, t: u32) -> (DVec3, DVec3) {
        let s = self.surfaces[self.surface_of[t as usize] as usize];
        (s.rho, s.exitance)
    }

    /// The length ray offsets are fractions of (the bounding-box diagonal).
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// `n` points uniform by area over every triangle's front, from `seed`.
    pub fn sample_points(&self, n: usize, seed: u64) -> Vec<Point> {
        let mut cdf = Vec::with_capacity(self.tris.len());
        let mut acc = 0.0;
        for t in &self.tris {
            acc += 0.5 * t.e1.cross(t.e2).length();
            cdf.push(acc);
        }
        let mut r = Rng::new(seed, 0x5a11);
        (0..n)
            .filter_map(|_| {
                let x = r.f64() * acc;
                let t = cdf.partition_point(|&c| c <= x).min(self.tris.len().checked_sub(1)?);
                let (u, v) = sampling::triangle(r.f64(), r.f64());
                let tri = &self.tris[t];
                Some(Point {
                    position: tri.a + tri.e1 * u + tri.e2 * v,
                    normal: self.normals[t],
                })
            })
            .collect()
    }

    /// The triangle under `p`: a short ray from just above it, along −n,
    /// must meet the front of one triangle, and no other surface at the
    /// same place. `None` where another surface covers the point, a
    /// coplanar one overlaps it, or there is no surface at all.
    pub fn locate(&self, p: &Point) -> Option<u32> {
        let eps = 1e-6 * self.scale;
        let n = p.normal.normalize_or_zero();
        if n == DVec3::ZERO || !p.position.is_finite() {
            return None;
        }
        let origin = p.position + n * eps;
        let (t, d) = self.bvh.closest(&self.tris, origin, -n, 0.0, 3.0 * eps, u32::MAX)?;
        if self.normals[t as usize].dot(n) <= 0.5 {
            return None; // a back face above the point: covered
        }
        // A coincident surface (another material, or a face behind a
        // coplanar one) leaves the point ambiguous; a neighbour of the same
        // surface, facing the same way, only means the point is on an edge.
        let tol = 1e-3 * eps;
        let (surface, normal) = (self.surface_of[t as usize], self.normals[t as usize]);
        let other =
            |u: u32| u != t && (self.surface_of[u as usize] != surface || self.normals[u as usize].dot(normal) < 0.999);
        if self
            .bvh
            .any_where(&self.tris, origin - n * (d - tol), -n, 0.0, 2.0 * tol, other)
        {
            return None;
        }
        Some(t)
    }

    /// Whether no viewer can see the point on triangle `t` at `p`: the
    /// back of another surface lies within `gap` straight above it (a lamp
    /// hung just under a ceiling covers the ceiling there), or every one of
    /// `rays` directions spread over its hemisphere meets the back of a
    /// surface (it lies inside a closed object). Such points are on no
    /// picture, so a measure of what viewers show leaves them out.
    pub fn hidden(&self, t: u32, p: DVec3, rays: usize, gap: f64) -> bool {
        let n = self.normals[t as usize];
        let back = |dir: DVec3, t_max: f64| {
            self.bvh
                .closest(&self.tris, p, dir, 1e-6 * self.scale, t_max, t)
                .map(|(h, _)| self.normals[h as usize].dot(dir) > 0.0)
        };
        if back(n, gap) == Some(true) {
            return true;
        }
        // Directions spread evenly (a Fibonacci spiral) over the hemisphere
        // around n, by projected solid angle.
        let (u, v) = {
            let u = n.any_orthonormal_vector();
            (u, n.cross(u))
        };
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..rays.max(1)).all(|k| {
            let r2 = (k as f64 + 0.5) / rays.max(1) as f64;
            let (r, phi) = (r2.sqrt(), golden * k as f64);
            let dir = u * (r * phi.cos()) + v * (r * phi.sin()) + n * (1.0 - r2).max(0.0).sqrt();
            back(dir, f64::INFINITY) == Some(true)
        })
    }

    /// The reference radiosity at each point (`None` where [`Reference::locate`]
    /// finds no surface), in parallel, independent of the thread count.
    pub fn radiosity(&self, points: &[Point], settings: &Settings) -> Vec<Option<Estimate>> {
        points
            .par_iter()
            .enumerate()
            .map(|(i, p)| {
                let t = self.locate(p)?;
                Some(self.estimate_on(t, p.position, settings, i as u64))
            })
            .collect()
    }

    /// The radiosity at `x` on triangle `t`, with `settings.paths` paths
    /// drawn from random stream `stream`.
    pub fn estimate_on(&self, t: u32, x: DVec3, settings: &Settings, stream: u64) -> Estimate {
        let mut rng = Rng::new(settings.seed, stream);
        let s = self.surfaces[self.surface_of[t as usize] as usize];
        let n = settings.paths.max(1);
        let (mut sum, mut sum2) = (DVec3::ZERO, DVec3::ZERO);
        // Project onto the triangle's plane: the path starts on it.
        let nt = self.normals[t as usize];
        let x = x - nt * (x - self.tris[t as usize].a).dot(nt);
        for _ in 0..n {
            let h = self.irradiance_sample(t, x, settings.max_bounces, &mut rng);
            sum += h;
            sum2 += h * h;
        }
        let mean = sum / n as f64;
        let var = ((sum2 / n as f64) - mean * mean).max(DVec3::ZERO) / (n.max(2) - 1) as f64;
        Estimate {
            radiosity: s.exitance + s.rho * mean,
            std_error: s.rho * var.map(f64::sqrt),
            triangle: t,
        }
    }

    /// One path's sample of the irradiance at `x` on the front of triangle `t`.
    fn irradiance_sample(&self, mut t: u32, mut x: DVec3, max_bounces: Option<u32>, rng: &mut Rng) -> DVec3 {
        let mut weight = DVec3::ONE;
        let mut total = DVec3::ZERO;
        let mut bounces = 0u32;
        loop {
            let n = self.normals[t as usize];
            total += weight * self.direct(t, x, n, rng);
            let dir = sampling::cosine_hemisphere(n, rng.f64(), rng.f64());
            let origin = x + n * (1e-9 * self.scale);
            match self.bvh.closest(&self.tris, origin, dir, 0.0, f64::INFINITY, t) {
                None => {
                    if let Some(sky) = &self.sky {
                        total += weight * sky.radiance(dir) * std::f64::consts::PI;
                    }
                    return total;
                }
                Some((hit, d)) => {
                    // One-sided: a back face absorbs everything.
                    if self.normals[hit as usize].dot(dir) >= 0.0 {
                        return total;
                    }
                    if max_bounces.is_some_and(|m| bounces >= m) {
                        return total;
                    }
                    let rho = self.surfaces[self.surface_of[hit as usize] as usize].rho;
                    weight *= rho;
                    bounces += 1;
                    if bounces >= 3 {
                        let survive = weight.max_element().min(0.95);
                        if !(survive > 0.0) || rng.f64() >= survive {
                            return total;
                        }
                        weight /= survive;
                    }
                    x = origin + dir * d;
                    t = hit;
                }
            }
        }
    }

    /// The irradiance at `x` (normal `n`, on triangle `t`) straight from the
    /// lights and one sampled emitting triangle, shadowed.
    fn direct(&self, t: u32, x: DVec3, n: DVec3, rng: &mut Rng) -> DVec3 {
        let origin = x + n * (1e-9 * self.scale);
        let mut e = DVec3::ZERO;
        for l in &self.lights {
            match *l {
                Light::Punctual {
                    position,
                    intensity,
                    cone,
                } => {
                    let d = position - origin;
                    let dist = d.length();
                    if !(dist > 0.0) {
                        continue;
                    }
                    let w = d / dist;
                    let cos = n.dot(w);
                    if cos <= 0.0 {
                        continue;
                    }
                    let falloff = match cone {
                        None => 1.0,
                        Some((axis, cos_inner, cos_outer)) => {
                            // glTF KHR_lights_punctual: a smooth step between
                            // the cones, squared.
                            let cd = axis.dot(-w);
                            if cos_inner > cos_outer {
                                ((cd - cos_outer) / (cos_inner - cos_outer)).clamp(0.0, 1.0).powi(2)
                            } else if cd >= cos_outer {
                                1.0
                            } else {
                                0.0
                            }
                        }
                    };
                    if falloff == 0.0 {
                        continue;
                    }
                    if self.bvh.any(&self.tris, origin, w, 0.0, dist, [t, u32::MAX]) {
                        continue;
                    }
                    e += intensity * (falloff * cos / (dist * dist));
                }
                Light::Directional { direction, irradiance } => {
                    let w = -direction;
                    let cos = n.dot(w);
                    if cos <= 0.0 || self.bvh.any(&self.tris, origin, w, 0.0, f64::INFINITY, [t, u32::MAX]) {
                        continue;
                    }
                    e += irradiance * cos;
                }
            }
        }
        let total = self.emitter_cdf.last().copied().unwrap_or(0.0);
        if total > 0.0 {
            let pick = rng.f64() * total;
            let i = self
                .emitter_cdf
                .partition_point(|&c| c <= pick)
                .min(self.emitters.len() - 1);
            let q_tri = self.emitters[i];
            let tri = &self.tris[q_tri as usize];
            let (u, v) = sampling::triangle(rng.f64(), rng.f64());
            let q = tri.a + tri.e1 * u + tri.e2 * v;
            let nq = self.normals[q_tri as usize];
            let d = q - origin;
            let d2 = d.length_squared();
            if q_tri != t && d2 > 0.0 {
                let dist = d2.sqrt();
                let w = d / dist;
                let (cos_x, cos_q) = (n.dot(w), -nq.dot(w));
                if cos_x > 0.0 && cos_q > 0.0 && !self.bvh.any(&self.tris, origin, w, 0.0, dist, [t, q_tri]) {
                    let s = self.surfaces[self.surface_of[q_tri as usize] as usize];
                    let area = 0.5 * tri.e1.cross(tri.e2).length();
                    let p_tri = s.exitance.element_sum() * area / total;
                    // L_e cos_x cos_q / d² over the pdf (p_tri / area) of q.
                    e += s.exitance / std::f64::consts::PI * (cos_x * cos_q / d2) * (area / p_tri);
                }
            }
        }
        e
    }
}
