//! Ray casting: watertightness in closed rooms, agreement with brute force,
//! instances, and no self-hits.

use glam::{Mat4, Vec3};
use rayon::prelude::*;
use volbvh::{MeshRef, Ray, RayBuild, RayScene};

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn dir(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(self.f() * 2.0 - 1.0, self.f() * 2.0 - 1.0, self.f() * 2.0 - 1.0);
            let l = v.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return v / l.sqrt();
            }
        }
    }
}

/// A closed axis-aligned room `[0, size]³` with each wall split into an
/// `n × n` grid of quads: many shared edges and vertices to leak through.
fn closed_room(size: Vec3, n: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    let mut t = Vec::new();
    let faces: [(Vec3, Vec3, Vec3); 6] = [
        (Vec3::ZERO, Vec3::X, Vec3::Y),
        (Vec3::Z, Vec3::Y, Vec3::X),
        (Vec3::ZERO, Vec3::Z, Vec3::X),
        (Vec3::Y, Vec3::X, Vec3::Z),
        (Vec3::ZERO, Vec3::Y, Vec3::Z),
        (Vec3::X, Vec3::Z, Vec3::Y),
    ];
    for (o, u, v) in faces {
        let base = p.len() as u32;
        for j in 0..=n {
            for i in 0..=n {
                let q = o + u * (i as f32 / n as f32) + v * (j as f32 / n as f32);
                p.push(q * size);
            }
        }
        let id = |i: usize, j: usize| base + (j * (n + 1) + i) as u32;
        for j in 0..n {
            for i in 0..n {
                t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
    }
    (p, t)
}

#[test]
fn ten_million_rays_never_escape_a_closed_room() {
    let size = Vec3::new(5.528, 5.488, 5.592);
    let (p, t) = closed_room(size, 12);
    let scene = RayScene::build(
        &[MeshRef {
            positions: &p,
            triangles: &t,
        }],
        &[(0, Mat4::IDENTITY)],
    );
    let total: u64 = 10_000_000;
    let chunks = 1000u64;
    let escaped: u64 = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let mut rng = Rng(c * 7919 + 1);
            let mut esc = 0;
            for k in 0..total / chunks {
                let o = Vec3::new(rng.f(), rng.f(), rng.f()) * size * 0.98 + size * 0.01;
                // Half the rays aim exactly at mesh vertices or edge midpoints,
                // where a non-watertight test leaks.
                let d = if k % 2 == 0 {
                    let v = (rng.f() * p.len() as f32) as usize % p.len();
                    let w = (rng.f() * p.len() as f32) as usize % p.len();
                    let target = if k % 4 == 0 { p[v] } else { (p[v] + p[w]) * 0.5 };
                    target - o
                } else {
                    rng.dir()
                };
                if d.length_squared() == 0.0 {
                    continue;
                }
                if !scene.occluded(&Ray::new(o, d)) {
                    esc += 1;
                }
            }
            esc
        })
        .sum();
    assert_eq!(escaped, 0, "{escaped} of {total} any-hit rays escaped");
}

#[test]
fn closest_hits_never_escape_and_land_on_the_walls() {
    let size = Vec3::splat(1.0);
    let (p, t) = closed_room(size, 7);
    let scene = RayScene::build(
        &[MeshRef {
            positions: &p,
            triangles: &t,
        }],
        &[(0, Mat4::IDENTITY)],
    );
    let mut rng = Rng(5);
    for k in 0..1_000_000 {
        let o = Vec3::new(rng.f(), rng.f(), rng.f()) * 0.9 + Vec3::splat(0.05);
        let d = if k % 2 == 0 { p[k % p.len()] - o } else { rng.dir() };
        let hit = scene
            .intersect(&Ray::new(o, d))
            .unwrap_or_else(|| panic!("ray {k} from {o} along {d} escaped"));
        let x = o + d * hit.t;
        let on_wall = x.min_element().abs() < 1e-4 || (x.max_element() - 1.0).abs() < 1e-4;
        assert!(on_wall, "hit point {x} is not on a wall");
    }
}

fn brute_force(tris: &[[Vec3; 3]], ray: &Ray) -> Option<(f32, usize)> {
    let mut best: Option<(f32, usize)> = None;
    for (i, t) in tris.iter().enumerate() {
        // Double-precision Möller–Trumbore as an independent reference.
        let (o, d) = (ray.origin.as_dvec3(), ray.direction.as_dvec3());
        let (a, b, c) = (t[0].as_dvec3(), t[1].as_dvec3(), t[2].as_dvec3());
        let (e1, e2) = (b - a, c - a);
        let pv = d.cross(e2);
        let det = e1.dot(pv);
        if det.abs() < 1e-18 {
            continue;
        }
        let tv = o - a;
        let u = tv.dot(pv) / det;
        let qv = tv.cross(e1);
        let v = d.dot(qv) / det;
        let tt = e2.dot(qv) / det;
        if u >= 0.0
            && v >= 0.0
            && u + v <= 1.0
            && tt > ray.t_min as f64
            && tt < ray.t_max as f64
            && best.is_none_or(|(bt, _)| tt < bt as f64)
        {
            best = Some((tt as f32, i));
        }
    }
    best
}

/// `n` triangles of size about 1, their corners within 0.5 of a centre
/// uniform in `[0, side]³`.
fn soup(rng: &mut Rng, n: usize, side: f32) -> Vec<[Vec3; 3]> {
    (0..n)
        .map(|_| {
            let c = Vec3::new(rng.f(), rng.f(), rng.f()) * side;
            [c + rng.dir() * 0.5, c + rng.dir() * 0.5, c + rng.dir() * 0.5]
        })
        .collect()
}

#[test]
fn closest_hit_agrees_with_brute_force_on_a_triangle_soup() {
    let mut rng = Rng(11);
    let tris = soup(&mut rng, 2000, 10.0);
    // 2000 triangles in chunks of 97: the two-level path with many chunks.
    for chunk in [volbvh::CHUNK_TRIANGLES, 97] {
        check_soup(&tris, chunk, &mut rng);
    }
}

fn check_soup(tris: &[[Vec3; 3]], chunk: usize, rng: &mut Rng) {
    let scene = RayScene::from_triangles_chunked(tris.to_vec(), chunk);
    let rays: Vec<Ray> = (0..3000)
        .map(|_| Ray::new(Vec3::new(rng.f(), rng.f(), rng.f()) * 10.0, rng.dir()))
        .collect();
    let batch = scene.intersect_batch(&rays);
    let occl = scene.occluded_batch(&rays);
    let mut hits = 0;
    for (k, ray) in rays.iter().enumerate() {
        let want = brute_force(tris, ray);
        let got = batch[k];
        assert_eq!(got.is_some(), occl[k]);
        match (want, got) {
            (Some((t, i)), Some(h)) => {
                hits += 1;
                assert!((h.t - t).abs() <= 1e-4 * t.max(1.0), "ray {k}: t {} vs {t}", h.t);
                if h.triangle as usize != i {
                    // Only acceptable for a (near) tie.
                    let other = brute_force(&tris[h.triangle as usize..h.triangle as usize + 1], ray).unwrap();
                    assert!((other.0 - t).abs() < 1e-4 * t.max(1.0));
                }
            }
            (None, None) => {}
            (w, g) => panic!("ray {k}: brute force {w:?}, bvh {g:?}"),
        }
    }
    assert!(hits > 300, "only {hits} hits: test rays do not exercise the BVH");
}

#[test]
fn instances_map_back_to_their_mesh_triangles() {
    let quad = [
        Vec3::new(0., 0., 0.),
        Vec3::new(1., 0., 0.),
        Vec3::new(1., 1., 0.),
        Vec3::new(0., 1., 0.),
    ];
    let tri = [Vec3::new(0., 0., 0.), Vec3::new(1., 0., 0.), Vec3::new(0., 1., 0.)];
    let meshes = [
        MeshRef {
            positions: &quad,
            triangles: &[[0, 1, 2], [0, 2, 3]],
        },
        MeshRef {
            positions: &tri,
            triangles: &[[0, 1, 2]],
        },
    ];
    let instances = [
        (0, Mat4::IDENTITY),
        (1, Mat4::from_translation(Vec3::new(5.0, 0.0, 0.0))),
        (
            0,
            Mat4::from_translation(Vec3::new(10.0, 0.0, 0.0)) * Mat4::from_scale(Vec3::splat(2.0)),
        ),
    ];
    let scene = RayScene::build(&meshes, &instances);
    assert_eq!(scene.triangle_count(), 5);
    let down = |x: f32, y: f32| {
        scene
            .intersect(&Ray::new(Vec3::new(x, y, 1.0), Vec3::NEG_Z))
            .map(|h| (h.instance, h.triangle))
    };
    assert_eq!(down(0.2, 0.7), Some((0, 1)));
    assert_eq!(down(0.7, 0.2), Some((0, 0)));
    assert_eq!(down(5.2, 0.2), Some((1, 0)));
    assert_eq!(down(11.8, 0.5), Some((2, 0)));
    assert_eq!(down(5.9, 0.9), None);
}

#[test]
fn segments_between_surface_points_do_not_hit_their_own_triangles() {
    let (p, t) = closed_room(Vec3::splat(1.0), 4);
    let scene = RayScene::build(
        &[MeshRef {
            positions: &p,
            triangles: &t,
        }],
        &[(0, Mat4::IDENTITY)],
    );
    let mut rng = Rng(3);
    let point_on = |rng: &mut Rng, tri: [u32; 3]| {
        let (mut u, mut v) = (rng.f(), rng.f());
        if u + v > 1.0 {
            u = 1.0 - u;
            v = 1.0 - v;
        }
        let [a, b, c] = tri.map(|i| p[i as usize]);
        a + (b - a) * u + (c - a) * v
    };
    let mut blocked = 0;
    for _ in 0..20_000 {
        let ta = t[(rng.f() * t.len() as f32) as usize % t.len()];
        let tb = t[(rng.f() * t.len() as f32) as usize % t.len()];
        let (a, b) = (point_on(&mut rng, ta), point_on(&mut rng, tb));
        if (a - b).length() < 1e-3 {
            continue;
        }
        // Inside a convex room every pair of wall points sees each other.
        if scene.occluded(&Ray::segment(a, b, 1e-4)) {
            blocked += 1;
        }
    }
    assert_eq!(blocked, 0);
}

#[test]
fn degenerate_rays_and_empty_scenes_are_misses() {
    let scene = RayScene::from_triangles(Vec::new());
    assert!(scene.intersect(&Ray::new(Vec3::ZERO, Vec3::X)).is_none());
    let scene = RayScene::from_triangles(vec![[
        Vec3::new(1., -1., -1.),
        Vec3::new(1., 1., -1.),
        Vec3::new(1., 0., 1.),
    ]]);
    assert!(scene.intersect(&Ray::new(Vec3::ZERO, Vec3::ZERO)).is_none());
    assert!(scene.intersect(&Ray::new(Vec3::splat(f32::NAN), Vec3::X)).is_none());
    assert!(scene.intersect(&Ray::new(Vec3::ZERO, Vec3::X)).is_some());
}

#[test]
fn bvh_quality_holds_on_a_closed_axis_aligned_room() {
    // Triangle centres lie exactly on the scene's maximum faces here: the
    // case that collapses obvhs's Morton codes without the sentinel.
    let (p, t) = closed_room(Vec3::new(5.528, 5.488, 5.592), 20);
    let scene = RayScene::build(
        &[MeshRef {
            positions: &p,
            triangles: &t,
        }],
        &[(0, Mat4::IDENTITY)],
    );
    let mut rng = Rng(77);
    let n = 50_000;
    let mut tests = 0;
    for _ in 0..n {
        let o = Vec3::new(rng.f(), rng.f(), rng.f()) * 5.0 + Vec3::splat(0.2);
        tests += scene.intersect_counted(&Ray::new(o, rng.dir())).1.triangle_tests;
    }
    let per_ray = tests as f64 / n as f64;
    println!("{} triangles: {per_ray:.1} triangle tests per ray", t.len());
    // 3.9 measured with four-triangle leaves (every lane of a leaf counts
    // as a test); 30 without the boxes' padding (the Morton problem).
    assert!(
        per_ray < 6.0,
        "{per_ray:.1} triangle tests per ray over {} triangles",
        t.len()
    );
}

/// Directions with −0.0 components (`-Vec3::Y` is (−0, −1, −0)) hit what
/// the same direction with +0.0 hits: two floors and a ceiling, rays
/// straight down and up along every axis.
#[test]
fn negative_zero_directions_hit() {
    let floor = [
        Vec3::new(552.8, 0.0, 0.0),
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(0.0, 0.0, 559.2),
    ];
    let far = [
        Vec3::new(0.0, 500.0, 0.0),
        Vec3::new(1.0, 500.0, 0.0),
        Vec3::new(0.0, 500.0, 1.0),
    ];
    let wall = [
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(0.0, 0.0, 559.2),
        Vec3::new(0.0, 548.8, 0.0),
    ];
    let scene = RayScene::from_triangles(vec![floor, far, wall]);
    for (o, d) in [
        (Vec3::new(100.0, 5.0, 100.0), -Vec3::Y),
        (Vec3::new(0.5, 0.01, 0.2), -Vec3::Y),
        (Vec3::new(5.0, 10.0, 100.0), -Vec3::X),
        (Vec3::new(0.1, 400.0, 0.1), Vec3::Y),
    ] {
        assert!(d.to_array().iter().any(|c| *c == 0.0 && c.is_sign_negative()) || d.y > 0.0);
        let hit = scene.intersect(&Ray::new(o, d));
        let plus = scene.intersect(&Ray::new(o, d + Vec3::ZERO));
        assert!(hit.is_some(), "{o} along {d} missed");
        assert_eq!(hit.map(|h| h.t), plus.map(|h| h.t));
        assert!(scene.occluded(&Ray::new(o, d)), "{o} along {d}: not occluded");
    }
}

/// Hits closer than 1e-4 to the origin count (obvhs's node test drops
/// boxes ending within t < 1e-4): from 1e-7 above a floor, and in a scene
/// 1e-4 across, where an occluder between two points must block them.
#[test]
fn hits_near_the_origin_and_in_tiny_scenes_count() {
    let floor = [
        [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
        ],
        [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ],
    ];
    let wall = [
        [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 1.0),
        ],
        [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 1.0),
            Vec3::new(0.0, 0.0, 1.0),
        ],
    ];
    let scene = RayScene::from_triangles([floor.to_vec(), wall.to_vec()].concat());
    for h in [1e-7f32, 1e-6, 1e-5, 1e-4, 1e-3, 0.1] {
        let hit = scene.intersect(&Ray::new(Vec3::new(0.5, 0.6, h), Vec3::new(0.0, 0.0, -1.0)));
        let t = hit.unwrap_or_else(|| panic!("missed the floor from {h} above")).t;
        assert!((t - h).abs() <= h * 1e-3 + 1e-9, "t {t} from {h} above");
        assert!(scene.occluded(&Ray::new(Vec3::new(0.5, 0.6, h), Vec3::new(0.0, 0.0, -1.0))));
    }
    for k in [1e-4f32, 1e-6] {
        let tiny: Vec<[Vec3; 3]> = [floor.to_vec(), wall.to_vec()]
            .concat()
            .into_iter()
            .map(|t| t.map(|v| v * k))
            .collect();
        let scene = RayScene::from_triangles(tiny);
        // Two points on either side of the wall x = 0.
        let (a, b) = (Vec3::new(-0.5, 0.5, 0.5) * k, Vec3::new(0.5, 0.5, 0.5) * k);
        assert!(
            scene.occluded(&Ray::segment(a, b, 1e-4)),
            "scale {k}: the wall does not block"
        );
        let hit = scene.intersect(&Ray::new(a, b - a)).expect("hits the wall");
        assert!((hit.t - 0.5).abs() < 1e-4, "scale {k}: t {}", hit.t);
    }
}

/// The closest hit is a function of the scene, not of the tree: the same
/// triangles in one chunk or in many give the same bits, and a ray through
/// a shared edge or vertex names the lowest-numbered triangle there.
#[test]
fn closest_hits_do_not_depend_on_the_trees_layout() {
    // A 24 × 24 grid of unit squares in z = 0, two triangles each.
    let n = 24u32;
    let mut tris = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let p = |di: u32, dj: u32| Vec3::new((i + di) as f32, (j + dj) as f32, 0.0);
            tris.push([p(0, 0), p(1, 0), p(1, 1)]);
            tris.push([p(0, 0), p(1, 1), p(0, 1)]);
        }
    }
    let layouts: Vec<RayScene> = [volbvh::CHUNK_TRIANGLES, 101, 7]
        .map(|c| RayScene::from_triangles_chunked(tris.clone(), c))
        .into();
    let mut rng = Rng(5);
    let mut on_edges = 0;
    for k in 0..4000 {
        // Half the rays aim at an inner grid vertex or a point on an inner
        // grid line (the grid's own border is not closed: rounding may
        // pass a ray aimed at it just outside).
        let line = |rng: &mut Rng| 1.0 + (rng.f() * (n - 1) as f32).floor().min((n - 2) as f32);
        let inside = |rng: &mut Rng| 0.5 + rng.f() * (n - 1) as f32;
        let target = match k % 4 {
            0 => Vec3::new(line(&mut rng), line(&mut rng), 0.0),
            1 => Vec3::new(line(&mut rng), inside(&mut rng), 0.0),
            _ => Vec3::new(inside(&mut rng), inside(&mut rng), 0.0),
        };
        let o = Vec3::new(rng.f() * n as f32, rng.f() * n as f32, 1.0 + rng.f() * 5.0);
        let ray = Ray::new(o, target - o);
        let hits: Vec<_> = layouts.iter().map(|s| s.intersect(&ray)).collect();
        let first = hits[0].unwrap_or_else(|| panic!("ray {k} missed the grid"));
        for h in &hits[1..] {
            let h = h.unwrap();
            assert_eq!(
                (h.t.to_bits(), h.triangle, h.uv.map(f32::to_bits)),
                (first.t.to_bits(), first.triangle, first.uv.map(f32::to_bits)),
                "ray {k}: the layouts disagree"
            );
        }
        // No triangle of lower index is hit at the same distance (checked
        // by brute force on the first 400 rays).
        if k < 400 {
            let ties: Vec<usize> = (0..tris.len())
                .filter(|&i| {
                    RayScene::from_triangles(vec![tris[i]])
                        .intersect(&ray)
                        .is_some_and(|h| h.t == first.t)
                })
                .collect();
            assert_eq!(ties.first(), Some(&(first.triangle as usize)), "ray {k}: {ties:?}");
            on_edges += (ties.len() > 1) as u32;
        }
    }
    assert!(
        on_edges > 20,
        "only {on_edges} rays met a shared edge: the test does not test ties"
    );
}

/// A closed cylinder of `seg` sides (radius 1, length 4), each cap a fan
/// from one rim vertex as CAD tools emit them (needles meeting at that
/// vertex), placed by `xf`.
fn fan_capped_cylinder(seg: usize, xf: Mat4) -> Vec<[Vec3; 3]> {
    let ring = |y: f32| -> Vec<Vec3> {
        (0..seg)
            .map(|i| {
                let a = std::f32::consts::TAU * i as f32 / seg as f32;
                xf.transform_point3(Vec3::new(a.cos(), y, a.sin()))
            })
            .collect()
    };
    let (bottom, top) = (ring(0.0), ring(4.0));
    let mut tris = Vec::new();
    for i in 0..seg {
        let j = (i + 1) % seg;
        tris.push([bottom[i], top[i], top[j]]);
        tris.push([bottom[i], top[j], bottom[j]]);
    }
    for k in 1..seg - 1 {
        tris.push([bottom[0], bottom[k], bottom[k + 1]]);
        tris.push([top[0], top[k + 1], top[k]]);
    }
    tris
}

/// Four fan-capped cylinders turned off the axes, side by side.
fn fan_parts(seg: usize) -> Vec<[Vec3; 3]> {
    (0..4)
        .flat_map(|k| {
            let axis = Vec3::new(1.0, 0.3 * k as f32 + 0.2, 0.7).normalize();
            let xf = Mat4::from_translation(Vec3::new(2.5 * k as f32, 0.0, 0.0))
                * Mat4::from_axis_angle(axis, 0.6 + 0.3 * k as f32);
            fan_capped_cylinder(seg, xf)
        })
        .collect()
}

#[test]
fn dense_fans_are_split_and_still_answer_as_brute_force() {
    let tris = fan_parts(400);
    let split = RayScene::from_triangles(tris.clone());
    let whole = RayScene::from_triangles_with(
        tris.clone(),
        &RayBuild {
            split_density: 0.0,
            ..RayBuild::default()
        },
    );
    assert_eq!(whole.split_boxes(), 0);
    // The splits and the tree over them do not depend on the thread count.
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let alone = one.install(|| RayScene::from_triangles(tris.clone()));
    assert_eq!(
        (alone.split_boxes(), alone.bvh_node_count(), alone.memory_bytes()),
        (split.split_boxes(), split.bvh_node_count(), split.memory_bytes())
    );
    assert!(
        split.split_boxes() > tris.len() / 4,
        "{} boxes added for {} triangles",
        split.split_boxes(),
        tris.len()
    );
    let mut rng = Rng(17);
    let b = split.bounds();
    let rays: Vec<Ray> = (0..2000)
        .map(|_| {
            let o = b.min + (b.max - b.min) * Vec3::new(rng.f(), rng.f(), rng.f());
            Ray::new(o, rng.dir())
        })
        .collect();
    let (mut tests_split, mut tests_whole, mut hits) = (0, 0, 0);
    for (k, ray) in rays.iter().enumerate() {
        let (got, s) = split.intersect_counted(ray);
        let (other, w) = whole.intersect_counted(ray);
        assert_eq!(alone.intersect_counted(ray), (got, s), "ray {k}: one thread's tree");
        tests_split += s.triangle_tests;
        tests_whole += w.triangle_tests;
        assert_eq!(got.is_some(), split.occluded(ray), "ray {k}");
        assert_eq!(got, other, "ray {k}: the split tree answers as the whole one");
        match (brute_force(&tris, ray), got) {
            (Some((t, _)), Some(h)) => {
                hits += 1;
                assert!((h.t - t).abs() <= 1e-4 * t.max(1.0), "ray {k}: t {} vs {t}", h.t);
            }
            (None, None) => {}
            (w, g) => panic!("ray {k}: brute force {w:?}, bvh {g:?}"),
        }
    }
    assert!(hits > 500, "only {hits} hits");
    // The point of the splits: rays meet far fewer triangles.
    assert!(
        tests_split * 2 < tests_whole,
        "{tests_split} triangle tests split against {tests_whole} whole"
    );
}

#[test]
fn rays_never_escape_a_split_fan_capped_cylinder() {
    let xf = Mat4::from_axis_angle(Vec3::new(0.3, 1.0, 0.5).normalize(), 0.9);
    let tris = fan_capped_cylinder(3000, xf);
    let scene = RayScene::from_triangles(tris);
    assert!(scene.split_boxes() > 0);
    let mut rng = Rng(23);
    let escaped = (0..200_000)
        .filter(|_| {
            // Inside: within 0.9 of the axis, between the caps.
            let (r, a, y) = (
                0.9 * rng.f().sqrt(),
                std::f32::consts::TAU * rng.f(),
                0.05 + 3.9 * rng.f(),
            );
            let o = xf.transform_point3(Vec3::new(r * a.cos(), y, r * a.sin()));
            let ray = Ray::new(o, rng.dir());
            !scene.occluded(&ray) || scene.intersect(&ray).is_none()
        })
        .count();
    assert_eq!(escaped, 0, "{escaped} rays escaped");
}

#[test]
fn well_shaped_triangles_are_not_split() {
    let tris = soup(&mut Rng(29), 5000, 30.0);
    assert_eq!(RayScene::from_triangles(tris).split_boxes(), 0);
}
