//! Shadow detail (`lightmap_shadow_samples`): the direct light resolved
//! finer than the elements, on the output triangles, while the solver is
//! still there (`hrsolver`'s `Solver::shadow_detail`). A surface whose
//! detail varies inside its triangles is light-mapped for it.
//!
//! On surfaces refined below their input triangles, a triangle takes
//! detail where a direct link reaching it was partly visible, or where a
//! neighbour's direct links saw otherwise (another source, or the same one
//! otherwise); and, with the links whose light falls off only (emitting
//! surfaces, point and spot lights) and its corners left as they are,
//! where it is large enough for a lattice and such a link reaches it. On
//! surfaces at their input triangles, only those near sources are
//! evaluated, wherever one may cast a shadow edge across the triangle
//! (including links whose rays all got through without a shaft's proof),
//! on a lattice [`VERTEX_LIT_SPACING_TEXELS`] apart.
//!
//! A triangle is cut into `level²` smaller ones by a regular lattice about
//! [`SPACING_TEXELS`] texels apart (of the default budget, whatever the
//! light maps' own). The change at its corners moves the
//! corners themselves (so the vertex means, vertex colours included, take
//! it in; where the corners stay, a light-mapped surface takes it in at
//! output time, [`TriangleDetail::corner_change`]); what the corners'
//! linear interpolation misses is kept per
//! lattice point, averaged with the neighbour along edges both cut alike
//! and zero along the others, so the maps stay continuous. The light maps
//! draw the small triangles. Measured in docs/vector-radiosity.md.

use glam::{DMat4, DVec3};
use hrsolver::hierarchical::{GatherPoint, Solver};
use serde::{Deserialize, Serialize};

use crate::solve::{RayVisibility, Solution};
use scene::Scene;

/// The finest cut of one output triangle: at most `MAX_LEVEL²` pieces.
pub const MAX_LEVEL: u32 = 32;
/// Most lattice points in one bake; past it the spacing grows.
pub const MAX_POINTS: usize = 4 << 20;
/// Lattice spacing in light-map texels of [`SPACING_BUDGET`].
pub const SPACING_TEXELS: f64 = 8.0;
/// The spacing on surfaces at their input triangles (not refined below
/// them), where the detail draws the near lights' shadows: those
/// triangles are the mesh's own and usually small, and a shadow edge the
/// elements miss crosses them anywhere.
pub const VERTEX_LIT_SPACING_TEXELS: f64 = 4.0;
/// Most lattice points evaluated at once (their points, changes and
/// per-point results are held together).
const CHUNK_POINTS: usize = 1 << 18;
/// The texel budget the spacing is measured in: the default
/// `lightmap_budget_texels`, fixed so that a change of the light maps'
/// budget or density re-draws the maps without re-solving.
pub const SPACING_BUDGET: f64 = 1048576.0;

/// One output triangle's shadow detail.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TriangleDetail {
    /// Index in the surface's output triangles (`Solution::triangles`).
    pub triangle: u32,
    /// Lattice level k: `(k + 1)(k + 2) / 2` points, `k²` pieces.
    pub level: u32,
    /// The change in linear radiosity at each lattice point, in
    /// [`lattice`] order.
    pub delta: Vec<[f32; 3]>,
    /// Whether the corners' changes moved the triangle's corners (and so
    /// the vertex colours): only where a shadow edge may pass. Either way
    /// the lattice keeps only what the corners' interpolation misses.
    pub corners: bool,
    /// Where the corners stayed (`corners` false): the change at each
    /// corner that the lattice no longer holds. A surface drawn in light
    /// maps takes it into its vertex means at output time
    /// ([`crate::output`]), so that its maps show the whole change and stay
    /// continuous; a vertex-lit surface leaves it out.
    #[serde(default)]
    pub corner_change: Option<[[f32; 3]; 3]>,
}

/// The barycentric weights `(w0, w1, w2)` of lattice point `(i, j)` of
/// level `k` (`i` steps towards corner 1, `j` towards corner 2).
pub fn weights(k: u32, i: u32, j: u32) -> [f64; 3] {
    let (a, b) = (i as f64 / k as f64, j as f64 / k as f64);
    [1.0 - a - b, a, b]
}

/// The lattice points of level `k` in storage order: `i` from 0 to k, and
/// for each `j` from 0 to `k − i`.
pub fn lattice(k: u32) -> impl Iterator<Item = (u32, u32)> {
    (0..=k).flat_map(move |i| (0..=k - i).map(move |j| (i, j)))
}

/// Storage index of lattice point `(i, j)` of level `k`.
pub fn index(k: u32, i: u32, j: u32) -> usize {
    // Rows before i hold (k + 1) + k + … + (k − i + 2) points.
    let before = i * (k + 1) - i * (i.saturating_sub(1)) / 2;
    (before + j) as usize
}

/// The length a triangle's lattice level is measured by (the level is this
/// over the spacing): its longest edge, but at most [`SLIVER_SIDES`] times
/// the side of the equilateral triangle of the same area. A lattice's
/// points grow as its level's square, and on a sliver (the CAD scenes'
/// fans, l²/2A in the hundreds or thousands) the longest edge put
/// hundreds of points across a width that needs one; a fan's slivers grow
/// thinner as its cylinder is cut finer, so their points grew with the
/// tessellation at a fixed area. With the cap a sliver's points follow its
/// area. Measured in docs/vector-radiosity.md, *Shadow detail*.
pub fn lattice_size(t: [DVec3; 3]) -> f64 {
    let l = (0..3).map(|k| (t[k] - t[(k + 1) % 3]).length()).fold(0.0, f64::max);
    let area = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length();
    let side = (area * 4.0 / 3f64.sqrt()).sqrt();
    l.min(SLIVER_SIDES * side)
}

/// A lattice's size is at most this many times the side of the
/// equilateral triangle of its triangle's area ([`lattice_size`]): a
/// triangle whose longest edge is within it (l²/2A up to about 18) keeps
/// its level.
pub const SLIVER_SIDES: f64 = 4.0;

/// The `k²` pieces of level `k` as lattice-point triples, counter-clockwise
/// like the triangle's corners.
pub fn pieces(k: u32) -> Vec<[(u32, u32); 3]> {
    let mut out = Vec::with_capacity((k * k) as usize);
    for i in 0..k {
        for j in 0..k - i {
            out.push([(i, j), (i + 1, j), (i, j + 1)]);
            if i + j + 1 < k {
                out.push([(i + 1, j), (i + 1, j + 1), (i, j + 1)]);
            }
        }
    }
    out
}

/// The shadow detail of every refined, non-emitting surface (`emits` per
/// solver surface), with `samples` rays per link; returns it per solver
/// surface and the rays cast.
pub fn compute(
    scene: &Scene,
    sol: &mut Solution,
    solver: &Solver,
    emits: &[bool],
    samples: usize,
    vis: &RayVisibility,
) -> (Vec<Vec<TriangleDetail>>, u64) {
    let n = sol.placed.len();
    let mut out: Vec<Vec<TriangleDetail>> = vec![Vec::new(); n];
    if samples == 0 {
        return (out, 0);
    }
    // Candidate triangles: world corners, normal, input face, and whether
    // the surface is at its input triangles.
    struct Candidate {
        si: usize,
        triangle: u32,
        face: u32,
        corners: [DVec3; 3],
        normal: DVec3,
        input: bool,
    }
    // Per surface, the output triangles' vertex ids and unit normals (for
    // neighbours).
    let mut vertex_ids: Vec<Vec<[u32; 3]>> = vec![Vec::new(); n];
    let mut normals: Vec<Vec<DVec3>> = vec![Vec::new(); n];
    let mut cands: Vec<Candidate> = Vec::new();
    // Surface area refined below the input triangles, and all of it: the
    // texel of each kind's lattice.
    let (mut area, mut area_all) = (0.0, 0.0);
    for (si, (ids, nrm)) in vertex_ids.iter_mut().zip(normals.iter_mut()).enumerate() {
        if emits.get(si).copied().unwrap_or(false) {
            continue;
        }
        let (inst, _) = sol.placed[si];
        let instance = &scene.instances[inst];
        let mesh = &scene.meshes[instance.mesh as usize];
        let xf = DMat4::from_cols_array(&instance.world_from_object.to_cols_array().map(|x| x as f64));
        for (t, (face, vs, sn, _, live)) in sol.triangles(si, mesh).into_iter().enumerate() {
            ids.push(vs);
            nrm.push(sn.normalize_or_zero());
            area_all += sn.length();
            if sol.refined[si].is_some() {
                area += sn.length();
            }
            if live <= 0.0 || sn == DVec3::ZERO {
                continue;
            }
            cands.push(Candidate {
                si,
                triangle: t as u32,
                face,
                corners: vs.map(|v| xf.transform_point3(sol.position(si, mesh, v))),
                normal: sn.normalize(),
                input: sol.refined[si].is_none(),
            });
        }
    }
    if cands.is_empty() {
        return (out, 0);
    }
    let centres: Vec<GatherPoint> = cands
        .iter()
        .map(|c| GatherPoint {
            surface: c.si as u32,
            face: c.face,
            position: (c.corners[0] + c.corners[1] + c.corners[2]) / 3.0,
            normal: c.normal,
        })
        .collect();
    let sig = solver.direct_visibility(&centres);
    // A triangle takes detail where some direct link was partly visible,
    // or where a neighbour's direct links saw otherwise (a shadow edge may
    // run between elements whose own rays all agreed).
    let mut at: std::collections::HashMap<(usize, u32), usize> = std::collections::HashMap::new();
    for (i, c) in cands.iter().enumerate() {
        at.insert((c.si, c.triangle), i);
    }
    let mut boundary = vec![false; cands.len()];
    for (si, tris) in vertex_ids.iter().enumerate() {
        let mut edges: std::collections::HashMap<(u32, u32), Vec<usize>> = std::collections::HashMap::new();
        for (t, vs) in tris.iter().enumerate() {
            let Some(&i) = at.get(&(si, t as u32)) else {
                continue;
            };
            for e in 0..3 {
                let (a, b) = (vs[e], vs[(e + 1) % 3]);
                edges.entry((a.min(b), a.max(b))).or_default().push(i);
            }
        }
        for sides in edges.values() {
            if sides.iter().any(|&i| sig[i] != sig[sides[0]]) {
                for &i in sides {
                    boundary[i] = true;
                }
            }
        }
    }
    let texel = (area / SPACING_BUDGET).sqrt();
    let texel_all = (area_all / SPACING_BUDGET).sqrt();
    let level_at = |c: &Candidate, spacing: f64| -> u32 {
        if spacing <= 0.0 || !spacing.is_finite() {
            return 1;
        }
        ((lattice_size(c.corners) / spacing).ceil() as u32).clamp(1, MAX_LEVEL)
    };
    // Elsewhere a triangle's direct light varies smoothly, but a near
    // source's falls off faster than the element's linear field follows
    // (the Cornell box's block tops under the lamp): light-map texels take
    // the lattice's difference, the corners stay as the solve left them.
    // A corner is one point standing for a whole vertex-lit triangle, and
    // on Crytek Sponza's large ones corners in the shade of a cornice took
    // whole wall triangles dark (4.4% → 8.4% mean abs. error when every
    // triangle's corners moved).
    //
    // Surfaces at their input triangles take detail only from the near
    // sources (emitting surfaces, point and spot lights), wherever one
    // of their links may have a shadow edge cross the triangle: its rays
    // disagreed, a neighbour's saw otherwise, or they all got through
    // without a shaft proving it (16 rays over a large element miss a
    // chair's shadow on the floor under it). Those triangles' vertices
    // are shared across creases and thin parts (a roof tile's top and
    // bottom), where a vertex's light from one face spills onto the
    // other: with the sky's and the sun's detail too, Crytek Sponza
    // measured 4.4% → 4.6% mean abs. error at 3.4 times the cost; its
    // lights are all far, so it takes none. (Tried again 2026-12-25 with
    // those triangles' corners left as they are and light maps taking the
    // change at them: 4.24% → 4.32%, or 4.34% on the larger triangles
    // alone, at 2.7–4.7 times the detail's cost.) Where the near lights' shadows
    // fall on the floor of the furnished room (`room:200000`), its error
    // went from 3.8% to 3.3% (docs/vector-radiosity.md, *Shadow detail*).
    let shadowed: Vec<(&Candidate, bool)> = cands
        .iter()
        .enumerate()
        .filter(|&(i, _)| sig[i].bits != 0)
        .filter_map(|(i, c)| {
            let (bits, edge) = (sig[i].bits, sig[i].bits & 1 != 0 || boundary[i]);
            let near = bits & 8 != 0;
            let take = if c.input {
                near && (edge || bits & 4 != 0)
            } else {
                edge || (near && level_at(c, SPACING_TEXELS * texel) > 1)
            };
            // At input triangles only the near sources are evaluated.
            take.then_some((c, edge && !c.input))
        })
        .collect();
    let spacing_of = |c: &Candidate| {
        if c.input {
            VERTEX_LIT_SPACING_TEXELS * texel_all
        } else {
            SPACING_TEXELS * texel
        }
    };
    let count = |grow: f64| -> usize {
        shadowed
            .iter()
            .map(|(c, _)| {
                let k = level_at(c, spacing_of(c) * grow) as usize;
                (k + 1) * (k + 2) / 2
            })
            .sum()
    };
    let mut grow = 1.0;
    let total = count(grow);
    if total > MAX_POINTS {
        grow = (total as f64 / MAX_POINTS as f64).sqrt() * 1.01;
    }
    let levels: Vec<u32> = shadowed
        .iter()
        .map(|(c, _)| level_at(c, spacing_of(c) * grow))
        .collect();
    // Lattice points that triangles share (their corners, and the points
    // of an edge both sides cut alike) are one site: its light is
    // evaluated once (`Solver::shadow_detail`).
    #[derive(Hash, PartialEq, Eq)]
    enum Site {
        Vertex(usize, u32),
        Edge(usize, [u32; 2], u32, u32),
    }
    let mut site_ids: std::collections::HashMap<Site, u32> = std::collections::HashMap::new();
    let mut site_of = |key: Site| {
        let next = site_ids.len() as u32;
        *site_ids.entry(key).or_insert(next)
    };
    // In chunks of about CHUNK_POINTS points, held together with their
    // changes. Sites are shared only within a chunk (its triangles lie
    // side by side, in surface order): a point at a chunk's edge costs its
    // rays twice, and nothing else changes.
    let mut rays = 0;
    let mut first = 0;
    while first < shadowed.len() {
        let mut last = first;
        let mut m = 0;
        while last < shadowed.len() && (last == first || m < CHUNK_POINTS) {
            let k = levels[last];
            m += ((k + 1) * (k + 2) / 2) as usize;
            last += 1;
        }
        let mut points = Vec::with_capacity(m);
        let mut near_only = Vec::with_capacity(m);
        let mut sites = Vec::with_capacity(m);
        for (&(c, edge), &k) in shadowed[first..last].iter().zip(&levels[first..last]) {
            near_only.extend(std::iter::repeat_n(!edge, ((k + 1) * (k + 2) / 2) as usize));
            let centroid = (c.corners[0] + c.corners[1] + c.corners[2]) / 3.0;
            let vs = vertex_ids[c.si][c.triangle as usize];
            for (i, j) in lattice(k) {
                // Corner e runs along edge e to corner e + 1, t steps from it.
                let on_edge = if j == 0 {
                    Some((0, i))
                } else if i + j == k {
                    Some((1, j))
                } else if i == 0 {
                    Some((2, k - j))
                } else {
                    None
                };
                sites.push(match on_edge {
                    Some((e, 0)) => site_of(Site::Vertex(c.si, vs[e])),
                    Some((e, t)) if t == k => site_of(Site::Vertex(c.si, vs[(e + 1) % 3])),
                    Some((e, t)) => {
                        let (a, b) = (vs[e], vs[(e + 1) % 3]);
                        let t = if a < b { t } else { k - t };
                        site_of(Site::Edge(c.si, [a.min(b), a.max(b)], k, t))
                    }
                    None => u32::MAX,
                });
                let w = weights(k, i, j);
                let x = c.corners[0] * w[0] + c.corners[1] * w[1] + c.corners[2] * w[2];
                points.push(GatherPoint {
                    surface: c.si as u32,
                    face: c.face,
                    // Points on edges and corners belong to this triangle's
                    // element, not the neighbour's: a thousandth of the way in.
                    position: x + (centroid - x) * 1e-3,
                    normal: c.normal,
                });
            }
        }
        let (delta, chunk_rays) = solver.shadow_detail(&points, &near_only, &sites, samples, vis);
        rays += chunk_rays;
        let mut at = 0;
        for (&(c, edge), &k) in shadowed[first..last].iter().zip(&levels[first..last]) {
            let m = ((k + 1) * (k + 2) / 2) as usize;
            out[c.si].push(TriangleDetail {
                triangle: c.triangle,
                level: k,
                delta: delta[at..at + m].iter().map(|d| d.as_vec3().to_array()).collect(),
                // Input triangles' corners always move: they are the
                // vertex colours, and the near lights' shadows they draw.
                corners: edge || c.input,
                corner_change: None,
            });
            at += m;
        }
        first = last;
    }
    for (si, details) in out.iter_mut().enumerate() {
        if details.is_empty() {
            continue;
        }
        let mut corners: Vec<&mut [DVec3; 3]> = match sol.refined[si].as_mut() {
            Some(r) => r.triangles.iter_mut().map(|t| &mut t.corners).collect(),
            None => sol.face_corners[si].iter_mut().map(|t| &mut t.0).collect(),
        };
        apply(&vertex_ids[si], &normals[si], &mut corners, details);
    }
    (out, rays)
}

/// Moves each detailed triangle's corners by their change (the vertex
/// means, and so the vertex colours and the texels next to other
/// triangles, take it in), or keeps it in `corner_change` where the
/// corners stay, leaves in `delta` only what the linear
/// interpolation of the corners misses (zero at the corners), and makes
/// that agree along shared edges: the mean of the two sides where both
/// triangles have the same lattice, zero where not (the neighbour draws
/// the edge linearly). Only edges the surface is smooth across
/// ([`crate::output::SMOOTH_COS`]) are shared: across a crease each side keeps its
/// own light, which differs with the faces' turn (a wall's foot and the
/// floor beside it), and zeroing it there left the edges of a box's walls
/// lit by a cylinder inside it a tenth dark.
fn apply(ids: &[[u32; 3]], normals: &[DVec3], corners: &mut [&mut [DVec3; 3]], details: &mut [TriangleDetail]) {
    for d in details.iter_mut() {
        let k = d.level;
        let corner = [index(k, 0, 0), index(k, k, 0), index(k, 0, k)].map(|i| glam::Vec3::from(d.delta[i]));
        if let Some(t) = corners.get_mut(d.triangle as usize).filter(|_| d.corners) {
            for (b, c) in t.iter_mut().zip(corner) {
                *b = (*b + c.as_dvec3()).max(DVec3::ZERO);
            }
        }
        if !d.corners {
            d.corner_change = Some(corner.map(|c| c.to_array()));
        }
        for (n, (i, j)) in lattice(k).enumerate() {
            let w = weights(k, i, j);
            let lin = corner[0] * w[0] as f32 + corner[1] * w[1] as f32 + corner[2] * w[2] as f32;
            d.delta[n] = (glam::Vec3::from(d.delta[n]) - lin).to_array();
        }
    }
    // Lattice points along edge e (corner e to corner e + 1), in order.
    fn edge_points(k: u32, e: usize) -> Vec<usize> {
        (0..=k)
            .map(|t| match e {
                0 => index(k, t, 0),
                1 => index(k, k - t, t),
                _ => index(k, 0, k - t),
            })
            .collect()
    }
    let by_triangle: std::collections::HashMap<u32, usize> =
        details.iter().enumerate().map(|(i, d)| (d.triangle, i)).collect();
    let mut edges: std::collections::HashMap<(u32, u32), Vec<(u32, usize)>> = std::collections::HashMap::new();
    for (t, vs) in ids.iter().enumerate() {
        for e in 0..3 {
            let (a, b) = (vs[e], vs[(e + 1) % 3]);
            edges.entry((a.min(b), a.max(b))).or_default().push((t as u32, e));
        }
    }
    let mut keys: Vec<&(u32, u32)> = edges.keys().collect();
    keys.sort_unstable();
    for key in keys {
        let sides = &edges[key];
        let detailed: Vec<(usize, usize, bool)> = sides
            .iter()
            .filter_map(|&(t, e)| {
                let i = *by_triangle.get(&t)?;
                // Whether the edge runs from the lower vertex id.
                let forward = ids[t as usize][e] == key.0;
                Some((i, e, forward))
            })
            .collect();
        if detailed.is_empty() {
            continue;
        }
        let smooth = sides.len() == 2 && {
            let n = |t: u32| normals.get(t as usize).copied().unwrap_or(DVec3::ZERO);
            n(sides[0].0).dot(n(sides[1].0)) >= crate::output::SMOOTH_COS
        };
        if !smooth {
            continue;
        }
        let same = detailed.len() == 2 && details[detailed[0].0].level == details[detailed[1].0].level;
        if same {
            let k = details[detailed[0].0].level;
            let run = |(i, e, fwd): (usize, usize, bool)| {
                let mut p = edge_points(k, e);
                if !fwd {
                    p.reverse();
                }
                (i, p)
            };
            let (a, pa) = run(detailed[0]);
            let (b, pb) = run(detailed[1]);
            for (&x, &y) in pa.iter().zip(&pb) {
                let m = (glam::Vec3::from(details[a].delta[x]) + glam::Vec3::from(details[b].delta[y])) * 0.5;
                details[a].delta[x] = m.to_array();
                details[b].delta[y] = m.to_array();
            }
        } else {
            for &(i, e, _) in &detailed {
                let k = details[i].level;
                for p in edge_points(k, e) {
                    details[i].delta[p] = [0.0; 3];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_slivers_lattice_is_not_sized_by_its_longest_edge_alone() {
        let tri = |l: f64, h: f64| [DVec3::ZERO, DVec3::new(l, 0.0, 0.0), DVec3::new(0.5 * l, h, 0.0)];
        // Well-shaped triangles keep their longest edge.
        let eq = tri(1.0, 0.75f64.sqrt());
        assert!((lattice_size(eq) - 1.0).abs() < 1e-12);
        let right = [DVec3::ZERO, DVec3::X, DVec3::Y];
        assert_eq!(lattice_size(right), 2f64.sqrt());
        // So does one whose longest edge is just within the cap.
        let long = tri(10.0, 1.5);
        assert_eq!(lattice_size(long), 10.0);
        // A sliver 300 long and 1 wide: a few percent of the points the
        // longest edge gave (level 300), and at a fixed width its points
        // grow as its length (its area), not as its length squared.
        let spacing = 1.0;
        let points = |k: f64| (k + 1.0) * (k + 2.0) / 2.0;
        let of = |t: [DVec3; 3]| points((lattice_size(t) / spacing).ceil());
        let sliver = tri(300.0, 1.0);
        assert!(of(sliver) < 0.07 * points(300.0), "{} points", of(sliver));
        let ratio = of(tri(600.0, 1.0)) / of(sliver);
        assert!((1.9..2.1).contains(&ratio), "ratio {ratio}");
    }

    #[test]
    fn lattice_indices_are_storage_order_and_pieces_cover_the_triangle() {
        for k in 1..=6 {
            for (n, (i, j)) in lattice(k).enumerate() {
                assert_eq!(index(k, i, j), n, "k {k} ({i}, {j})");
            }
            let p = pieces(k);
            assert_eq!(p.len() as u32, k * k);
            // Signed areas in barycentric coordinates sum to the whole.
            let area: f64 = p
                .iter()
                .map(|t| {
                    let q = t.map(|(i, j)| {
                        let w = weights(k, i, j);
                        (w[1], w[2])
                    });
                    0.5 * ((q[1].0 - q[0].0) * (q[2].1 - q[0].1) - (q[2].0 - q[0].0) * (q[1].1 - q[0].1))
                })
                .sum();
            assert!((area - 0.5).abs() < 1e-12, "k {k}: {area}");
            assert!(p.iter().all(|t| t.iter().all(|&(i, j)| i + j <= k)));
        }
    }
}
