//! The Monte Carlo reference for `cargo xtask trade`: radiosity at a
//! sample of a bake's vertices by path tracing (`hrsolver::montecarlo`)
//! through the pipeline's ray-casting BVH, independent of the hierarchical
//! solver. Vertices are drawn in proportion to their area (a third of their
//! triangles'), so plain means over the sample are area-weighted means; the
//! reference's own noise is measured by a second, independently seeded run.

use std::collections::HashMap;
use std::time::Instant;

use anyhow::Result;
use glam::{DVec3, Vec3};
use hrsolver::montecarlo::{radiosity_at, Emitter, McPoint, McSettings, SurfaceHit, Tracer};
use scene::Scene;
use volbvh::{Ray, RayScene};

/// Path tracing through the scene's ray BVH.
pub struct SceneTracer<'a> {
    scene: &'a Scene,
    rays: &'a RayScene,
    /// Ray-BVH instance → scene instance.
    placed: Vec<usize>,
    /// The emitting triangles, world space.
    emitters: Vec<Emitter>,
}

impl<'a> SceneTracer<'a> {
    /// A tracer over `rays`, built from `scene`'s included instances.
    pub fn new(scene: &'a Scene, rays: &'a RayScene) -> Self {
        let placed: Vec<usize> = (0..scene.instances.len())
            .filter(|&i| !scene.instances[i].overrides.exclude)
            .collect();
        let mut emitters = Vec::new();
        for &i in &placed {
            let inst = &scene.instances[i];
            let mesh = &scene.meshes[inst.mesh as usize];
            for (t, &m) in mesh.triangles.iter().zip(&mesh.material_ids) {
                let (_, e) = bake::solve::surface_material(scene, inst, m);
                if e.max_element() > 0.0 {
                    emitters.push(Emitter {
                        corners: t.map(|v| {
                            inst.world_from_object
                                .transform_point3(mesh.positions[v as usize])
                                .as_dvec3()
                        }),
                        exitance: e,
                    });
                }
            }
        }
        SceneTracer {
            scene,
            rays,
            placed,
            emitters,
        }
    }

    /// The surface (front normal, reflectance, emission) of a ray hit.
    fn surface(&self, instance: u32, triangle: u32) -> (DVec3, DVec3, DVec3) {
        let inst = &self.scene.instances[self.placed[instance as usize]];
        let mesh = &self.scene.meshes[inst.mesh as usize];
        let t = mesh.triangles[triangle as usize];
        let w = t.map(|v| {
            inst.world_from_object
                .transform_point3(mesh.positions[v as usize])
                .as_dvec3()
        });
        let normal = (w[1] - w[0]).cross(w[2] - w[0]).normalize_or_zero();
        let (rho, emission) = bake::solve::surface_material(self.scene, inst, mesh.material_ids[triangle as usize]);
        (normal, rho, emission)
    }
}

impl Tracer for SceneTracer<'_> {
    fn trace(&self, origin: DVec3, dir: DVec3) -> Option<SurfaceHit> {
        let hit = self.rays.intersect(&Ray::new(origin.as_vec3(), dir.as_vec3()))?;
        let (normal, reflectance, emission) = self.surface(hit.instance, hit.triangle);
        Some(SurfaceHit {
            point: origin + dir * hit.t as f64,
            normal,
            reflectance,
            emission,
        })
    }

    fn visible(&self, a: DVec3, b: DVec3) -> bool {
        !self.rays.occluded(&Ray::segment(a.as_vec3(), b.as_vec3(), 1e-5))
    }

    fn emitters(&self) -> &[Emitter] {
        &self.emitters
    }
}

/// One reference vertex.
#[derive(Clone, Debug)]
pub struct RefPoint {
    /// Mesh (by index in the bake) and vertex key ([`crate::compare::vertex_key`]).
    pub mesh: usize,
    /// The vertex's key.
    pub key: crate::compare::VertexKey,
    /// Radiosity, channel mean.
    pub value: f64,
}

/// The reference: values at sampled vertices and their own noise.
#[derive(Clone, Debug)]
pub struct McReference {
    /// The samples: vertices drawn by area, so a vertex with much area
    /// may be drawn (and path-traced, with its own random stream) more
    /// than once.
    pub points: Vec<RefPoint>,
    /// Distinct vertices among them.
    pub distinct: usize,
    /// Mean radiosity over them (area-weighted by the sampling).
    pub mean: f64,
    /// RMS of the reference's own noise relative to its mean (from two
    /// independent runs: RMS of their difference over √2).
    pub noise: f64,
    /// Paths per point.
    pub paths: usize,
    /// Seconds (both runs).
    pub seconds: f64,
}

/// Picks `n` vertices of `meshes` in proportion to their area (systematic
/// sampling over the running sum: deterministic) and path-traces each with
/// `paths` paths, twice. `meshes` should be a bake without patch
/// refinement, so that every vertex is an input vertex, which every bake
/// of the scene has.
pub fn build(
    scene: &Scene,
    rays: &RayScene,
    meshes: &[lightbake::BakedMesh],
    n: usize,
    paths: usize,
) -> Result<McReference> {
    let t0 = Instant::now();
    let diag = scene
        .world_bounds()
        .map_or(1.0, |(lo, hi)| (hi - lo).length() as f64)
        .max(1e-12);
    // (mesh, vertex, weight, world position, the face normal and centroid of its largest triangle)
    let mut cands: Vec<(usize, usize, f64, DVec3, DVec3, DVec3)> = Vec::new();
    for (mi, m) in meshes.iter().enumerate() {
        let world: Vec<DVec3> = m
            .positions
            .iter()
            .map(|p| m.world_from_object.transform_point3(Vec3::from(*p)).as_dvec3())
            .collect();
        let mut w = vec![0.0f64; world.len()];
        let mut best: Vec<(f64, DVec3, DVec3)> = vec![(0.0, DVec3::ZERO, DVec3::ZERO); world.len()];
        for t in m.indices.chunks_exact(3) {
            let [i, j, k] = [t[0], t[1], t[2]].map(|v| v as usize);
            let c = (world[j] - world[i]).cross(world[k] - world[i]);
            let area = 0.5 * c.length();
            let centroid = (world[i] + world[j] + world[k]) / 3.0;
            for v in [i, j, k] {
                w[v] += area / 3.0;
                if area > best[v].0 {
                    best[v] = (area, c.normalize_or_zero(), centroid);
                }
            }
        }
        for v in 0..world.len() {
            if w[v] > 0.0 {
                cands.push((mi, v, w[v], world[v], best[v].1, best[v].2));
            }
        }
    }
    let total: f64 = cands.iter().map(|c| c.2).sum();
    anyhow::ensure!(n > 0, "the Monte Carlo reference needs at least one point");
    anyhow::ensure!(total > 0.0, "no vertex with area to sample");
    let step = total / n as f64;
    let mut picked = Vec::with_capacity(n);
    let (mut acc, mut next) = (0.0, step * 0.5);
    for c in &cands {
        acc += c.2;
        while next < acc && picked.len() < n {
            picked.push(*c);
            next += step;
        }
    }
    let tracer = SceneTracer::new(scene, rays);
    // Each point sits a thousandth of the way from its vertex to its
    // largest triangle's centroid (so corner rays do not start on an edge),
    // and takes its surface's material from a probe ray.
    let mut points = Vec::new();
    let mut keep = Vec::new();
    for &(mi, v, _, p, n, c) in &picked {
        let q = p + (c - p) * 1e-3;
        let probe = tracer.trace(q + n * diag * 1e-5, -n);
        let Some(h) = probe else { continue };
        points.push(McPoint {
            position: q,
            normal: n,
            reflectance: h.reflectance,
            emission: h.emission,
        });
        keep.push((mi, v));
    }
    let settings = |seed| McSettings {
        paths,
        offset: diag * 1e-6,
        far: diag * 10.0,
        seed,
        ..Default::default()
    };
    let lights = bake::solve::light_inputs(scene);
    let a = radiosity_at(&points, &lights, &tracer, &settings(1));
    let b = radiosity_at(&points, &lights, &tracer, &settings(2));
    let mean_of = |x: &DVec3| x.element_sum() / 3.0;
    let values: Vec<f64> = a.iter().zip(&b).map(|(x, y)| 0.5 * (mean_of(x) + mean_of(y))).collect();
    let mean = values.iter().sum::<f64>() / values.len().max(1) as f64;
    let diff2 = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (mean_of(x) - mean_of(y)).powi(2))
        .sum::<f64>()
        / values.len().max(1) as f64;
    // The averaged reference's noise is half the variance of one run's
    // difference: σ²(mean of two) = σ²(one)/2 = E[(a − b)²]/4.
    let noise = (diff2 / 4.0).sqrt() / mean.abs().max(f64::MIN_POSITIVE);
    let points: Vec<RefPoint> = keep
        .into_iter()
        .zip(values)
        .map(|((mi, v), value)| RefPoint {
            mesh: mi,
            key: crate::compare::vertex_key(&meshes[mi], v),
            value,
        })
        .collect();
    let distinct = points
        .iter()
        .map(|p| (p.mesh, p.key))
        .collect::<std::collections::HashSet<_>>()
        .len();
    Ok(McReference {
        points,
        distinct,
        mean,
        noise,
        paths,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// A bake's error against the reference at its sampled vertices: (relative
/// RMS, relative mean absolute error), over the vertices the bake has.
pub fn compare(meshes: &[lightbake::BakedMesh], r: &McReference) -> Result<(f64, f64)> {
    let lookup: Vec<HashMap<crate::compare::VertexKey, usize>> = meshes
        .iter()
        .map(|m| {
            (0..m.positions.len())
                .map(|v| (crate::compare::vertex_key(m, v), v))
                .collect()
        })
        .collect();
    let (mut sq, mut abs, mut n) = (0.0, 0.0, 0usize);
    for p in &r.points {
        let Some(&v) = lookup.get(p.mesh).and_then(|l| l.get(&p.key)) else {
            continue;
        };
        let a = meshes[p.mesh].radiosity[v].iter().map(|&c| c as f64).sum::<f64>() / 3.0;
        sq += (a - p.value).powi(2);
        abs += (a - p.value).abs();
        n += 1;
    }
    anyhow::ensure!(
        n * 2 >= r.points.len(),
        "the bake shares only {n} of {} reference vertices",
        r.points.len()
    );
    let scale = r.mean.abs().max(f64::MIN_POSITIVE);
    Ok(((sq / n as f64).sqrt() / scale, abs / n as f64 / scale))
}
