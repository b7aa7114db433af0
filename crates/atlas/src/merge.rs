//! Single-triangle charts joined to a neighbouring chart. The hierarchy's
//! binary splits leave some triangles on their own although they could
//! join a chart beside them; each costs a gutter ring in the atlas. Such a
//! triangle is unfolded across the edge it shares with the neighbour, as a
//! similar copy of itself at the chart's scale along that edge, and kept
//! there when the chart stays valid: within the crease angle of its
//! neighbour (`ChartLimits::weld_crease_deg`), the new triangle positively oriented
//! (exactly), overlapping none of the chart's (exactly), its third corner
//! not already a corner of the chart (so the chart stays a disc with one
//! UV per corner), and the chart within its extent limit.

use std::collections::HashMap;

use glam::{DVec2, DVec3, Vec3};

use crate::{turned_extent, validate, Chart, ChartLimits};

type PositionKey = [u32; 3];

fn key(p: Vec3) -> PositionKey {
    p.to_array().map(f32::to_bits)
}

/// Joins the single-triangle charts among `charts` (one surface's) to a
/// neighbour where the chart stays valid; the rest are returned as they
/// were, in their order.
pub(crate) fn merge_single_triangles(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    mut charts: Vec<Chart>,
    limits: &ChartLimits,
) -> Vec<Chart> {
    if charts.iter().all(|c| c.faces.len() > 1) || charts.len() < 2 {
        return charts;
    }
    let pos = |v: u32| positions[v as usize];
    let normal = |f: u32| {
        let [a, b, c] = triangles[f as usize].map(|v| pos(v).as_dvec3());
        (b - a).cross(c - a).normalize_or_zero()
    };
    let cos_limit = limits.weld_crease_deg.clamp(0.0, 180.0).to_radians().cos();
    // Two faces across an edge of equal end positions are joined where
    // their normals are within the crease angle, even where they share
    // vertex indices (stricter than the chart weld): a joined triangle
    // shares texels with the chart along the edge, which would blur the
    // light over a crease.
    let joinable = |f: u32, g: u32| {
        if limits.weld_crease_deg >= 180.0 {
            return true;
        }
        let (nf, ng) = (normal(f), normal(g));
        nf != DVec3::ZERO && ng != DVec3::ZERO && nf.dot(ng) >= cos_limit
    };
    // Edge (by end positions) → (chart, slot of the face in the chart).
    let mut edges: HashMap<(PositionKey, PositionKey), Vec<(usize, usize)>> = HashMap::new();
    let edge_key = |a: Vec3, b: Vec3| {
        let (ka, kb) = (key(a), key(b));
        (ka.min(kb), ka.max(kb))
    };
    // Only edges a single triangle has are ever looked up: the others are
    // not kept (most of a surface's charts have no single beside them).
    let single_edges: std::collections::HashSet<(PositionKey, PositionKey)> = charts
        .iter()
        .filter(|c| c.faces.len() == 1)
        .flat_map(|c| {
            let t = triangles[c.faces[0] as usize];
            (0..3).map(move |k| edge_key(pos(t[k]), pos(t[(k + 1) % 3])))
        })
        .collect();
    for (ci, c) in charts.iter().enumerate() {
        for (slot, &f) in c.faces.iter().enumerate() {
            let t = triangles[f as usize];
            for k in 0..3 {
                let e = edge_key(pos(t[k]), pos(t[(k + 1) % 3]));
                if single_edges.contains(&e) {
                    edges.entry(e).or_default().push((ci, slot));
                }
            }
        }
    }
    // Corner positions per chart, for the disc test, made when a chart is
    // first a candidate.
    let corners_of = |c: &Chart| -> std::collections::HashSet<PositionKey> {
        c.faces
            .iter()
            .flat_map(|&f| triangles[f as usize].map(|v| key(pos(v))))
            .collect()
    };
    let mut corners: Vec<Option<std::collections::HashSet<PositionKey>>> = vec![None; charts.len()];
    let mut gone = vec![false; charts.len()];
    for si in 0..charts.len() {
        if charts[si].faces.len() != 1 || gone[si] {
            continue;
        }
        let f = charts[si].faces[0];
        let t = triangles[f as usize];
        // Candidates: (neighbour chart, its face slot, edge corner k of f),
        // the largest neighbour first.
        let mut cands: Vec<(usize, usize, usize)> = Vec::new();
        for k in 0..3 {
            if let Some(list) = edges.get(&edge_key(pos(t[k]), pos(t[(k + 1) % 3]))) {
                for &(ci, slot) in list {
                    if ci != si && !gone[ci] && joinable(f, charts[ci].faces[slot]) {
                        cands.push((ci, slot, k));
                    }
                }
            }
        }
        cands.sort_by_key(|&(ci, slot, k)| (std::cmp::Reverse(charts[ci].faces.len()), ci, slot, k));
        for (ci, slot, k) in cands {
            let chart_corners = corners[ci].get_or_insert_with(|| corners_of(&charts[ci]));
            let Some(uv) = unfold(positions, triangles, &charts[ci], slot, f, k, chart_corners) else {
                continue;
            };
            let chart = &charts[ci];
            let (lo, hi) = bounds(&uv);
            let clear = chart.uvs.iter().all(|o| {
                let (l, h) = bounds(o);
                l.x >= hi.x || l.y >= hi.y || h.x <= lo.x || h.y <= lo.y || !validate::triangles_overlap(*o, uv)
            });
            if !clear {
                continue;
            }
            if limits.max_extent > 0.0 {
                let pts: Vec<DVec2> = chart.uvs.iter().flatten().chain(uv.iter()).copied().collect();
                let (w, h) = turned_extent(&pts);
                if w.max(h) > limits.max_extent {
                    continue;
                }
            }
            // Joined: the chart's distortion is measured again over all of it.
            let c = &mut charts[ci];
            c.faces.push(f);
            c.uvs.push(uv);
            let surface: Vec<[DVec3; 3]> = c
                .faces
                .iter()
                .map(|&g| triangles[g as usize].map(|v| pos(v).as_dvec3()))
                .collect();
            let d = validate::distortion(&surface, &c.uvs);
            c.distortion = validate::Distortion {
                area_uv: d.area_3d,
                ..d
            };
            for kk in 0..3 {
                edges
                    .entry(edge_key(pos(t[kk]), pos(t[(kk + 1) % 3])))
                    .or_default()
                    .push((ci, c.faces.len() - 1));
                if let Some(c) = corners[ci].as_mut() {
                    c.insert(key(pos(t[kk])));
                }
            }
            gone[si] = true;
            break;
        }
    }
    charts
        .into_iter()
        .zip(gone)
        .filter(|(_, g)| !g)
        .map(|(c, _)| c)
        .collect()
}

fn bounds(t: &[DVec2; 3]) -> (DVec2, DVec2) {
    (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]))
}

/// Face `f` unfolded into `chart` across its edge `k` (corners k, k + 1),
/// which face `slot` of the chart shares: f's corner UVs, or `None` when it
/// would not be a valid addition (its third corner already in the chart, a
/// flipped or collapsed result, or the shared edge not found).
fn unfold(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    chart: &Chart,
    slot: usize,
    f: u32,
    k: usize,
    corners: &std::collections::HashSet<PositionKey>,
) -> Option<[DVec2; 3]> {
    let t = triangles[f as usize];
    let (iu, iv, iw) = (k, (k + 1) % 3, (k + 2) % 3);
    let p = t.map(|v| positions[v as usize]);
    if corners.contains(&key(p[iw])) {
        return None;
    }
    let g = triangles[chart.faces[slot] as usize];
    let guv = chart.uvs[slot];
    let at = |q: Vec3| (0..3).find(|&j| key(positions[g[j] as usize]) == key(q));
    let (ju, jv) = (at(p[iu])?, at(p[iv])?);
    let jo = 3 - ju - jv;
    let (pu, pv, po) = (guv[ju], guv[jv], guv[jo]);
    let (u3, v3, w3) = (p[iu].as_dvec3(), p[iv].as_dvec3(), p[iw].as_dvec3());
    let e3 = v3 - u3;
    let len3 = e3.length_squared();
    if !(len3 > 0.0) {
        return None;
    }
    let along = (w3 - u3).dot(e3) / len3;
    let height = ((w3 - u3) - e3 * along).length() / len3.sqrt();
    let e = pv - pu;
    // The far side of the shared edge from the chart's face.
    let side = if validate::orientation(pu, pv, po) > 0.0 {
        -1.0
    } else {
        1.0
    };
    let w = pu + e * along + e.perp() * (height * side);
    let mut uv = [DVec2::ZERO; 3];
    uv[iu] = pu;
    uv[iv] = pv;
    uv[iw] = w;
    (validate::orientation(uv[0], uv[1], uv[2]) > 0.0).then_some(uv)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A one-triangle chart in the triangle's own frame, as segmentation
    /// makes one.
    fn single(p: &[Vec3], t: &[[u32; 3]], f: u32) -> Chart {
        let q = t[f as usize].map(|v| p[v as usize].as_dvec3());
        let uv = crate::lscm::local_frame(q);
        Chart {
            faces: vec![f],
            uvs: vec![uv],
            distortion: validate::distortion(&[q], &[uv]),
        }
    }

    fn limits(crease: f64) -> ChartLimits {
        ChartLimits {
            weld_crease_deg: crease,
            ..Default::default()
        }
    }

    #[test]
    fn a_lone_triangle_joins_its_flat_neighbour_isometrically() {
        // Two unit quads side by side; triangle 2 is alone, the others are
        // one chart.
        let p: Vec<Vec3> = [(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1)]
            .map(|(x, y)| Vec3::new(x as f32, y as f32, 0.0))
            .to_vec();
        let t = vec![[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]];
        let l = limits(30.0);
        let a = Chart::parameterize(&p, &t, &[0, 1, 3], &l).unwrap();
        let b = single(&p, &t, 2);
        let out = merge_single_triangles(&p, &t, vec![a, b], &l);
        assert_eq!(out.len(), 1);
        let c = &out[0];
        assert_eq!(c.faces, vec![0, 1, 3, 2]);
        assert!(validate::flipped(&c.uvs).is_empty());
        assert!(validate::overlapping_pairs(&c.uvs, 10).is_empty());
        assert!((c.distortion.stretch_l2 - 1.0).abs() < 1e-9, "{:?}", c.distortion);
        assert!((c.distortion.area_3d - 2.0).abs() < 1e-9);
        // The shared edge (1, 5) keeps the chart's UVs exactly.
        let uv_of = |slot: usize, v: u32| c.uvs[slot][t[c.faces[slot] as usize].iter().position(|&x| x == v).unwrap()];
        assert_eq!(uv_of(3, 1), uv_of(2, 1));
        assert_eq!(uv_of(3, 5), uv_of(2, 5));
    }

    #[test]
    fn a_triangle_across_a_crease_stays_alone_unless_creases_are_joined() {
        // Two triangles folded 90° along their shared edge (1, 2).
        let p = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.5, 0.5, 1.0),
        ];
        let t = vec![[0, 1, 2], [1, 3, 2]];
        let charts = |l: &ChartLimits| {
            let _ = l;
            vec![single(&p, &t, 0), single(&p, &t, 1)]
        };
        let strict = limits(30.0);
        assert_eq!(merge_single_triangles(&p, &t, charts(&strict), &strict).len(), 2);
        let all = limits(180.0);
        let out = merge_single_triangles(&p, &t, charts(&all), &all);
        assert_eq!(out.len(), 1, "unfolded flat");
        assert!((out[0].distortion.stretch_l2 - 1.0).abs() < 1e-9);
        assert!(validate::overlapping_pairs(&out[0].uvs, 10).is_empty());
    }
}
