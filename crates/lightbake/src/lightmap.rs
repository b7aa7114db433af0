//! Light maps: the refined radiosity mesh drawn into atlas pages (thesis
//! §5.2.5–5.2.6).
//!
//! - [`rasterize`]: every texel whose square touches a triangle of a chart
//!   is covered (conservative, `texels::conservative_texels`, the rasterizer the atlas packer uses); its value is
//!   the triangle's linear interpolation at the point of the chart nearest
//!   the texel centre, so texels half outside a chart hold the value at its
//!   border rather than an extrapolation past it.
//! - [`LightMap::extrapolate`]: chart borders are grown by a few texels,
//!   each new texel the mean of its already filled neighbours of the chart.
//! - [`LightMap::pull_push`]: the rest of the page is filled by pull-push
//!   (Gortler et al. 1996), so mip-maps average chart texels with values
//!   like their own instead of black.
//! - Seams: [`seam_error`] measures how much the two sides of each seam
//!   disagree under bilinear sampling; [`stitch_seams`] changes the texels
//!   under the seams by least squares (as Iwanicki's seam stitching does):
//!   the two sides' bilinear samples pulled together, each texel held
//!   near its rasterized value, solved by conjugate gradients.

use glam::{DVec2, Vec3};

/// One triangle to draw: page, UVs (normalized to the page), the linear
/// radiosity at its corners, and its chart.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapTriangle {
    /// Page index.
    pub page: u32,
    /// Corner UVs, page-normalized.
    pub uv: [[f32; 2]; 3],
    /// Corner radiosity, linear.
    pub radiosity: [[f32; 3]; 3],
    /// Chart index (texels belong to one chart).
    pub chart: u32,
}

/// One page of linear radiosity.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LightMap {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Linear radiosity per texel, rows from v = 0.
    pub texels: Vec<[f32; 3]>,
    /// The chart a texel belongs to (`u32::MAX`: filled by pull-push only).
    pub owner: Vec<u32>,
    /// Texels the rasterizer covered (before extrapolation).
    pub covered: u64,
}

fn texel_point(uv: [f32; 2], w: u32, h: u32) -> DVec2 {
    DVec2::new(uv[0] as f64 * w as f64, uv[1] as f64 * h as f64)
}

/// Barycentrics of the point of triangle `t` nearest `p` (clamped onto the
/// triangle), and the distance² to it.
fn nearest_barycentric(t: [DVec2; 3], p: DVec2) -> ([f64; 3], f64) {
    let area2 = (t[1] - t[0]).perp_dot(t[2] - t[0]);
    if area2.abs() > 1e-300 {
        // λ0 is the area opposite vertex 0 (p, t1, t2), and so on.
        let l0 = (t[2] - t[1]).perp_dot(p - t[1]) / area2;
        let l1 = (t[0] - t[2]).perp_dot(p - t[2]) / area2;
        let l = [l0, l1, 1.0 - l0 - l1];
        if l.iter().all(|&x| x >= 0.0) {
            return (l, 0.0);
        }
    }
    // Outside (or degenerate): nearest point on the three edges.
    let mut best = ([1.0, 0.0, 0.0], f64::INFINITY);
    for k in 0..3 {
        let (a, b) = (t[k], t[(k + 1) % 3]);
        let d = b - a;
        let s = if d.length_squared() > 0.0 {
            ((p - a).dot(d) / d.length_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = a + d * s;
        let dist = (p - q).length_squared();
        if dist < best.1 {
            let mut l = [0.0; 3];
            l[k] = 1.0 - s;
            l[(k + 1) % 3] = s;
            best = (l, dist);
        }
    }
    best
}

/// Draws triangles into pages of the given sizes.
pub fn rasterize(pages: &[(u32, u32)], triangles: &[MapTriangle]) -> Vec<LightMap> {
    let mut maps: Vec<LightMap> = pages
        .iter()
        .map(|&(w, h)| LightMap {
            width: w,
            height: h,
            texels: vec![[0.0; 3]; w as usize * h as usize],
            owner: vec![u32::MAX; w as usize * h as usize],
            covered: 0,
        })
        .collect();
    // Distance² of the triangle each texel took its value from.
    let mut dist: Vec<Vec<f64>> = maps.iter().map(|m| vec![f64::INFINITY; m.texels.len()]).collect();
    for tri in triangles {
        let Some(map) = maps.get_mut(tri.page as usize) else {
            continue;
        };
        let (w, h) = (map.width, map.height);
        let t = tri.uv.map(|uv| texel_point(uv, w, h));
        let d = &mut dist[tri.page as usize];
        texels::conservative_texels(t, w, h, |x, y| {
            let i = (y * w + x) as usize;
            let centre = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
            let (l, dd) = nearest_barycentric(t, centre);
            if dd < d[i] {
                d[i] = dd;
                let mut v = Vec3::ZERO;
                for (r, w) in tri.radiosity.iter().zip(l) {
                    v += Vec3::from(*r) * w as f32;
                }
                map.texels[i] = v.to_array();
                map.owner[i] = tri.chart;
            }
        });
    }
    for m in &mut maps {
        m.covered = m.owner.iter().filter(|&&o| o != u32::MAX).count() as u64;
    }
    maps
}

impl LightMap {
    /// Grows every chart by `rings` texels: each empty texel next to a
    /// chart's texels (8-neighbourhood) takes their mean and joins the
    /// chart. Where two charts meet the lower chart index wins, so the
    /// result does not depend on the order of the work.
    pub fn extrapolate(&mut self, rings: u32) {
        let (w, h) = (self.width as i64, self.height as i64);
        for _ in 0..rings {
            let mut updates: Vec<(usize, [f32; 3], u32)> = Vec::new();
            for y in 0..h {
                for x in 0..w {
                    let i = (y * w + x) as usize;
                    if self.owner[i] != u32::MAX {
                        continue;
                    }
                    let mut chart = u32::MAX;
                    for dy in -1..=1 {
                        for dx in -1..=1 {
                            let (xx, yy) = (x + dx, y + dy);
                            if xx >= 0 && yy >= 0 && xx < w && yy < h {
                                chart = chart.min(self.owner[(yy * w + xx) as usize]);
                            }
                        }
                    }
                    if chart == u32::MAX {
                        continue;
                    }
                    let (mut sum, mut n) = (Vec3::ZERO, 0.0f32);
                    for dy in -1..=1 {
                        for dx in -1..=1 {
                            let (xx, yy) = (x + dx, y + dy);
                            if xx >= 0 && yy >= 0 && xx < w && yy < h {
                                let j = (yy * w + xx) as usize;
                                if self.owner[j] == chart {
                                    sum += Vec3::from(self.texels[j]);
                                    n += 1.0;
                                }
                            }
                        }
                    }
                    updates.push((i, (sum / n).to_array(), chart));
                }
            }
            if updates.is_empty() {
                break;
            }
            for (i, v, c) in updates {
                self.texels[i] = v;
                self.owner[i] = c;
            }
        }
    }

    /// Fills every texel no chart owns by pull-push: a pyramid of means of
    /// the filled texels (pull), then each empty texel takes the bilinear
    /// value of the level above (push).
    pub fn pull_push(&mut self) {
        let filled: Vec<f32> = self
            .owner
            .iter()
            .map(|&o| if o != u32::MAX { 1.0 } else { 0.0 })
            .collect();
        let texels: Vec<Vec3> = self.texels.iter().map(|&t| Vec3::from(t)).collect();
        let out = pull_push_level(self.width as usize, self.height as usize, &texels, &filled);
        for (i, v) in out.into_iter().enumerate() {
            if self.owner[i] == u32::MAX {
                self.texels[i] = v.to_array();
            }
        }
    }

    /// Bilinear sample at a page-normalized UV (texel centres at half
    /// integers, clamped at the page border), as a GPU samples it.
    pub fn sample(&self, uv: [f32; 2]) -> Vec3 {
        let mut v = Vec3::ZERO;
        for (i, wgt) in bilinear_taps(self.width, self.height, uv) {
            v += Vec3::from(self.texels[i]) * wgt;
        }
        v
    }

    /// The map tone-mapped to 8-bit sRGB RGBA (alpha 255), with the
    /// operator `tone` (a function of linear radiosity).
    pub fn to_rgba8(&self, tone: impl Fn([f32; 3]) -> [f32; 3]) -> Vec<u8> {
        let enc = |c: f32| {
            let c = c.clamp(0.0, 1.0);
            let s = if c <= 0.003_130_8 {
                12.92 * c
            } else {
                1.055 * c.powf(1.0 / 2.4) - 0.055
            };
            (s * 255.0 + 0.5) as u8
        };
        self.texels
            .iter()
            .flat_map(|&t| {
                let c = tone(t);
                [enc(c[0]), enc(c[1]), enc(c[2]), 255]
            })
            .collect()
    }
}

/// Pull-push on one level; returns a fully filled level.
fn pull_push_level(w: usize, h: usize, v: &[Vec3], wgt: &[f32]) -> Vec<Vec3> {
    if w * h == 0 {
        return Vec::new();
    }
    let any = wgt.iter().any(|&x| x > 0.0);
    if !any {
        return vec![Vec3::ZERO; w * h];
    }
    if w == 1 && h == 1 {
        return vec![if wgt[0] > 0.0 { v[0] / wgt[0] } else { Vec3::ZERO }];
    }
    // Pull: 2 × 2 box, weights clamped at 1 (Gortler's pull).
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let mut cv = vec![Vec3::ZERO; cw * ch];
    let mut cwgt = vec![0.0f32; cw * ch];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let c = (y / 2) * cw + x / 2;
            cv[c] += v[i] * wgt[i].min(1.0);
            cwgt[c] += wgt[i].min(1.0);
        }
    }
    // Normalize coarse values to a weighted mean with weight min(1, Σw).
    for c in 0..cw * ch {
        if cwgt[c] > 0.0 {
            cv[c] = cv[c] / cwgt[c] * cwgt[c].min(1.0);
            cwgt[c] = cwgt[c].min(1.0);
        }
    }
    // Values stored premultiplied by weight at the coarse level.
    let coarse = pull_push_level(cw, ch, &cv, &cwgt);
    // Push: blend each texel's own (normalized) value with the coarse
    // level's bilinear value by its weight.
    let mut out = vec![Vec3::ZERO; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let own = if wgt[i] > 0.0 { v[i] / wgt[i] } else { Vec3::ZERO };
            let a = wgt[i].min(1.0);
            if a >= 1.0 {
                out[i] = own;
                continue;
            }
            // Coarse texel centres at (2c + 1) in this level's half units.
            let fx = ((x as f32 + 0.5) / 2.0 - 0.5).clamp(0.0, (cw - 1) as f32);
            let fy = ((y as f32 + 0.5) / 2.0 - 0.5).clamp(0.0, (ch - 1) as f32);
            let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(cw - 1), (y0 + 1).min(ch - 1));
            let (tx, ty) = (fx - x0 as f32, fy - y0 as f32);
            let c = coarse[y0 * cw + x0] * (1.0 - tx) * (1.0 - ty)
                + coarse[y0 * cw + x1] * tx * (1.0 - ty)
                + coarse[y1 * cw + x0] * (1.0 - tx) * ty
                + coarse[y1 * cw + x1] * tx * ty;
            out[i] = own * a + c * (1.0 - a);
        }
    }
    out
}

/// The four texels and weights of a bilinear sample (clamp to edge).
fn bilinear_taps(w: u32, h: u32, uv: [f32; 2]) -> [(usize, f32); 4] {
    let fx = (uv[0] * w as f32 - 0.5).clamp(0.0, (w - 1) as f32);
    let fy = (uv[1] * h as f32 - 0.5).clamp(0.0, (h - 1) as f32);
    let (x0, y0) = (fx.floor() as u32, fy.floor() as u32);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (tx, ty) = (fx - x0 as f32, fy - y0 as f32);
    let at = |x: u32, y: u32| (y * w + x) as usize;
    [
        (at(x0, y0), (1.0 - tx) * (1.0 - ty)),
        (at(x1, y0), tx * (1.0 - ty)),
        (at(x0, y1), (1.0 - tx) * ty),
        (at(x1, y1), tx * ty),
    ]
}

/// A seam: one mesh edge seen from its two charts, as UV segments
/// (page-normalized) that map to the same points of the surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seam {
    /// Page and end points on side A.
    pub a: (u32, [[f32; 2]; 2]),
    /// Page and end points on side B (same order of surface points).
    pub b: (u32, [[f32; 2]; 2]),
}

/// Seam discontinuity, relative to the mean radiosity of the samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SeamError {
    /// Sample points tested.
    pub samples: usize,
    /// Mean of |A − B| (luminance) over the mean luminance.
    pub mean: f64,
    /// Largest |A − B| over the mean luminance.
    pub max: f64,
}

fn luminance(v: Vec3) -> f64 {
    (0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z) as f64
}

/// Points along a seam: about two per texel of its longer side.
fn seam_samples(maps: &[LightMap], s: &Seam) -> Vec<([f32; 2], [f32; 2])> {
    let len = |page: u32, e: [[f32; 2]; 2]| {
        let m = &maps[page as usize];
        let d = [
            (e[1][0] - e[0][0]) * m.width as f32,
            (e[1][1] - e[0][1]) * m.height as f32,
        ];
        (d[0] * d[0] + d[1] * d[1]).sqrt()
    };
    let n = ((len(s.a.0, s.a.1).max(len(s.b.0, s.b.1)) * 2.0).ceil() as usize).clamp(1, 4096);
    (0..n)
        .map(|k| {
            let t = (k as f32 + 0.5) / n as f32;
            let lerp = |e: [[f32; 2]; 2]| [e[0][0] + (e[1][0] - e[0][0]) * t, e[0][1] + (e[1][1] - e[0][1]) * t];
            (lerp(s.a.1), lerp(s.b.1))
        })
        .collect()
}

/// How well `maps` reproduce the linear radiosity of the triangles drawn
/// into them: bilinear samples at each triangle's corners, edge midpoints
/// and centroid (pulled a tenth of the way to the centroid, inside the
/// chart) against the exact linear interpolation, weighted by the
/// triangles' UV area. Returns (relative RMS, relative mean absolute
/// error), both over the weighted mean radiosity (channel means).
pub fn fidelity(maps: &[LightMap], triangles: &[MapTriangle]) -> (f64, f64) {
    let (mut w_sum, mut mean, mut sq, mut abs) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let bary: [[f32; 3]; 7] = [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.5, 0.5, 0.0],
        [0.0, 0.5, 0.5],
        [0.5, 0.0, 0.5],
        [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0],
    ];
    for t in triangles {
        let Some(m) = maps.get(t.page as usize) else { continue };
        let [a, b, c] = t.uv;
        let area = 0.5
            * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])).abs() as f64
            * m.width as f64
            * m.height as f64;
        if !(area > 0.0) {
            continue;
        }
        let w = area / bary.len() as f64;
        for l in bary {
            let l = l.map(|x| 0.9 * x + 0.1 / 3.0);
            let uv = [0, 1].map(|k| l[0] * a[k] + l[1] * b[k] + l[2] * c[k]);
            let exact = (0..3)
                .map(|ch| (l[0] * t.radiosity[0][ch] + l[1] * t.radiosity[1][ch] + l[2] * t.radiosity[2][ch]) as f64)
                .sum::<f64>()
                / 3.0;
            let got = m.sample(uv).element_sum() as f64 / 3.0;
            w_sum += w;
            mean += w * exact;
            sq += w * (got - exact).powi(2);
            abs += w * (got - exact).abs();
        }
    }
    let scale = (mean / w_sum.max(f64::MIN_POSITIVE)).abs().max(f64::MIN_POSITIVE);
    let w_sum = w_sum.max(f64::MIN_POSITIVE);
    ((sq / w_sum).sqrt() / scale, abs / w_sum / scale)
}

/// Measures the discontinuity along seams under bilinear sampling.
pub fn seam_error(maps: &[LightMap], seams: &[Seam]) -> SeamError {
    let (mut sum, mut max, mut lum, mut n) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for s in seams {
        if s.a.0 as usize >= maps.len() || s.b.0 as usize >= maps.len() {
            continue;
        }
        for (ua, ub) in seam_samples(maps, s) {
            let (a, b) = (maps[s.a.0 as usize].sample(ua), maps[s.b.0 as usize].sample(ub));
            let d = luminance((a - b).abs());
            sum += d;
            max = max.max(d);
            lum += 0.5 * (luminance(a) + luminance(b));
            n += 1;
        }
    }
    let mean_lum = if n > 0 { lum / n as f64 } else { 0.0 };
    if n == 0 || !(mean_lum > 0.0) {
        return SeamError {
            samples: n,
            ..Default::default()
        };
    }
    SeamError {
        samples: n,
        mean: sum / n as f64 / mean_lum,
        max: max / mean_lum,
    }
}

/// Least-squares seam stitching: minimizes Σ over seam samples
/// |bilerp_A − bilerp_B|² + `hold` Σ over the texels involved |t − t₀|²
/// by conjugate gradients (per channel at once; the system is symmetric
/// positive definite for `hold` > 0). Returns the seam error after.
pub fn stitch_seams(maps: &mut [LightMap], seams: &[Seam], hold: f32, iterations: usize) -> SeamError {
    // Unknowns: the texels any seam sample touches.
    let mut index: std::collections::HashMap<(u32, usize), usize> = std::collections::HashMap::new();
    let mut keys: Vec<(u32, usize)> = Vec::new();
    // Each equation: taps with signed weights.
    let mut rows: Vec<[(usize, f32); 8]> = Vec::new();
    for s in seams {
        if s.a.0 as usize >= maps.len() || s.b.0 as usize >= maps.len() {
            continue;
        }
        for (ua, ub) in seam_samples(maps, s) {
            let ta = bilinear_taps(maps[s.a.0 as usize].width, maps[s.a.0 as usize].height, ua);
            let tb = bilinear_taps(maps[s.b.0 as usize].width, maps[s.b.0 as usize].height, ub);
            let mut row = [(0usize, 0.0f32); 8];
            for (k, (i, wgt)) in ta
                .into_iter()
                .map(|(i, w)| ((s.a.0, i), w))
                .chain(tb.into_iter().map(|(i, w)| ((s.b.0, i), -w)))
                .enumerate()
            {
                let id = *index.entry(i).or_insert_with(|| {
                    keys.push(i);
                    keys.len() - 1
                });
                row[k] = (id, wgt);
            }
            rows.push(row);
        }
    }
    let n = keys.len();
    if n == 0 {
        return seam_error(maps, seams);
    }
    let x0: Vec<Vec3> = keys
        .iter()
        .map(|&(p, i)| Vec3::from(maps[p as usize].texels[i]))
        .collect();
    // A x = hold x0, with A = Σ r rᵀ + hold I.
    let apply = |x: &[Vec3]| -> Vec<Vec3> {
        let mut y: Vec<Vec3> = x.iter().map(|&v| v * hold).collect();
        for r in &rows {
            let mut d = Vec3::ZERO;
            for &(i, wgt) in r {
                d += x[i] * wgt;
            }
            for &(i, wgt) in r {
                y[i] += d * wgt;
            }
        }
        y
    };
    let b: Vec<Vec3> = x0.iter().map(|&v| v * hold).collect();
    let mut x = x0.clone();
    let ax = apply(&x);
    let mut r: Vec<Vec3> = b.iter().zip(&ax).map(|(b, a)| *b - *a).collect();
    let mut p = r.clone();
    let mut rr: Vec3 = r.iter().map(|v| *v * *v).sum();
    for _ in 0..iterations {
        if rr.max_element() <= 1e-20 {
            break;
        }
        let ap = apply(&p);
        let pap: Vec3 = p.iter().zip(&ap).map(|(p, a)| *p * *a).sum();
        let alpha = Vec3::select(pap.cmpgt(Vec3::ZERO), rr / pap, Vec3::ZERO);
        for i in 0..n {
            x[i] += p[i] * alpha;
            r[i] -= ap[i] * alpha;
        }
        let rr_new: Vec3 = r.iter().map(|v| *v * *v).sum();
        let beta = Vec3::select(rr.cmpgt(Vec3::ZERO), rr_new / rr, Vec3::ZERO);
        for i in 0..n {
            p[i] = r[i] + p[i] * beta;
        }
        rr = rr_new;
    }
    for (k, &(page, i)) in keys.iter().enumerate() {
        maps[page as usize].texels[i] = x[k].max(Vec3::ZERO).to_array();
    }
    seam_error(maps, seams)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad_maps() -> (Vec<LightMap>, Vec<Seam>) {
        // Two charts side by side on one 32 × 16 page, a gradient across
        // the seam between them: left chart x ∈ [2, 14], right [18, 30].
        let (w, h) = (32u32, 16u32);
        let uv = |x: f32, y: f32| [x / w as f32, y / h as f32];
        let val = |s: f32| [s, s, s];
        let mk = |x0: f32, c: u32, r0: f32, r1: f32| {
            [
                MapTriangle {
                    page: 0,
                    uv: [uv(x0, 2.0), uv(x0 + 12.0, 2.0), uv(x0 + 12.0, 14.0)],
                    radiosity: [val(r0), val(r1), val(r1)],
                    chart: c,
                },
                MapTriangle {
                    page: 0,
                    uv: [uv(x0, 2.0), uv(x0 + 12.0, 14.0), uv(x0, 14.0)],
                    radiosity: [val(r0), val(r1), val(r0)],
                    chart: c,
                },
            ]
        };
        let mut tris = Vec::new();
        tris.extend(mk(2.0, 0, 0.0, 1.0));
        tris.extend(mk(18.0, 1, 1.0, 3.0));
        let mut maps = rasterize(&[(w, h)], &tris);
        for m in &mut maps {
            m.extrapolate(2);
            m.pull_push();
        }
        let seams = vec![Seam {
            a: (0, [uv(14.0, 2.0), uv(14.0, 14.0)]),
            b: (0, [uv(18.0, 2.0), uv(18.0, 14.0)]),
        }];
        (maps, seams)
    }

    #[test]
    fn coverage_is_conservative_and_the_page_is_filled() {
        let (maps, _) = quad_maps();
        let m = &maps[0];
        // Chart 0 spans texels 2..14 wide → 12 × 12 covered, plus the
        // touching ring: 13 or 14 per side with the conservative rule.
        assert!(m.covered >= 2 * 144, "{}", m.covered);
        assert!(m.texels.iter().all(|t| t.iter().all(|c| c.is_finite())));
        // Pull-push: the gap between the charts holds values between them.
        let mid = m.texels[(8 * 32 + 16) as usize][0];
        assert!(mid > 0.5 && mid < 1.5, "{mid}");
    }

    #[test]
    fn texels_hold_the_linear_interpolation_of_the_corners() {
        // Radiosity r = x + 2y + 3 over a triangle in texel units.
        let (w, h) = (16u32, 16u32);
        let p = [[1.0f32, 1.0], [15.0, 2.0], [3.0, 14.0]];
        let r = |q: [f32; 2]| q[0] + 2.0 * q[1] + 3.0;
        let tri = MapTriangle {
            page: 0,
            uv: p.map(|q| [q[0] / w as f32, q[1] / h as f32]),
            radiosity: p.map(|q| [r(q); 3]),
            chart: 0,
        };
        let m = &rasterize(&[(w, h)], &[tri])[0];
        let mut inside = 0;
        for y in 0..h {
            for x in 0..w {
                let c = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let t = p.map(|q| DVec2::new(q[0] as f64, q[1] as f64));
                let (_, d) = nearest_barycentric(t, c);
                if d == 0.0 && m.owner[(y * w + x) as usize] == 0 {
                    let want = r([c.x as f32, c.y as f32]);
                    let got = m.texels[(y * w + x) as usize][0];
                    assert!((got - want).abs() < 1e-4, "texel ({x}, {y}): {got} vs {want}");
                    inside += 1;
                }
            }
        }
        assert!(inside > 50, "{inside}");
    }

    #[test]
    fn stitching_closes_the_seam() {
        let (mut maps, seams) = quad_maps();
        let before = seam_error(&maps, &seams);
        let after = stitch_seams(&mut maps, &seams, 0.05, 200);
        assert!(before.mean > 0.05, "{before:?}");
        assert!(after.mean < before.mean * 0.2, "{before:?} → {after:?}");
    }

    #[test]
    fn pull_push_of_an_empty_page_is_black_and_of_one_texel_is_flat() {
        let mut m = rasterize(&[(8, 8)], &[])[0].clone();
        m.pull_push();
        assert!(m.texels.iter().all(|t| *t == [0.0; 3]));
        m.texels[10] = [2.0; 3];
        m.owner[10] = 0;
        m.pull_push();
        assert!(m.texels.iter().all(|t| (t[0] - 2.0).abs() < 1e-5), "{:?}", m.texels);
    }
}
