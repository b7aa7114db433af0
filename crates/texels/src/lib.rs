//! Conservative rasterization of triangles onto texel grids: every texel
//! whose square the triangle touches, even at one point. The atlas packer
//! draws its chart masks with it and the light-map writer its pages, so the
//! two agree on which texels a chart owns; this crate holds it so that
//! neither the light-map writer nor the renderer reaches the clustering
//! stack for one function.
//!
//! Main functions: [`conservative_texels`] and
//! [`conservative_texels_widened`].
//!
//! ```
//! use glam::DVec2;
//! let mut hit = Vec::new();
//! let t = [DVec2::new(0.5, 0.5), DVec2::new(2.5, 0.5), DVec2::new(0.5, 2.5)];
//! texels::conservative_texels(t, 4, 4, |x, y| hit.push((x, y)));
//! assert!(hit.contains(&(0, 0)) && hit.contains(&(2, 0)) && !hit.contains(&(3, 3)));
//! ```

use glam::DVec2;

/// Calls `f(x, y)` for every texel of a `width` × `height` grid whose square
/// `[x, x+1] × [y, y+1]` touches the triangle (texel units), conservatively:
/// a texel whose footprint meets the triangle, even at one point, is never
/// missed (the test is widened by 1e-9 texel).
pub fn conservative_texels(t: [DVec2; 3], width: u32, height: u32, f: impl FnMut(u32, u32)) {
    conservative_texels_widened(t, width, height, 1e-9, f)
}

/// [`conservative_texels`] with the triangle widened by `widen` texels.
/// The packer draws its masks widened by 1/256 texel, more than storing
/// UVs as `f32` can move a vertex (2⁻²⁴ of a 16384-texel page is 1/1024
/// texel), so a chart never touches a texel its mask left out.
pub fn conservative_texels_widened(t: [DVec2; 3], width: u32, height: u32, widen: f64, mut f: impl FnMut(u32, u32)) {
    if !t.iter().all(|p| p.is_finite()) || width == 0 || height == 0 {
        return;
    }
    let widen = widen.max(0.0);
    let lo = t[0].min(t[1]).min(t[2]);
    let hi = t[0].max(t[1]).max(t[2]);
    let x0 = ((lo.x - widen).floor().max(0.0)) as u32;
    let y0 = ((lo.y - widen).floor().max(0.0)) as u32;
    let x1 = ((hi.x + widen).floor().min(width as f64 - 1.0)).max(0.0) as u32;
    let y1 = ((hi.y + widen).floor().min(height as f64 - 1.0)).max(0.0) as u32;
    if lo.x - widen > width as f64 || lo.y - widen > height as f64 || hi.x + widen < 0.0 || hi.y + widen < 0.0 {
        return;
    }
    let area2 = (t[1] - t[0]).perp_dot(t[2] - t[0]);
    let sign = if area2 < 0.0 { -1.0 } else { 1.0 };
    // Edge functions: inside is sign × perp_dot ≥ 0. A square meets a
    // half-plane when its corner furthest inside does.
    let edges: Vec<(DVec2, DVec2)> = (0..3)
        .filter_map(|k| {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let d = b - a;
            let len = d.length();
            (len > 0.0).then_some((a, d * (sign / len)))
        })
        .collect();
    for y in y0..=y1 {
        for x in x0..=x1 {
            let c = DVec2::new(x as f64, y as f64);
            let ok = edges.iter().all(|&(a, d)| {
                // Inside: d.perp_dot(p − a) ≥ 0; maximize over the square.
                let best = DVec2::new(
                    if -d.y > 0.0 { c.x + 1.0 } else { c.x },
                    if d.x > 0.0 { c.y + 1.0 } else { c.y },
                );
                let v = d.perp_dot(best - a);
                if area2 == 0.0 {
                    // A segment: the square must reach both sides of its line.
                    let worst = DVec2::new(
                        if -d.y > 0.0 { c.x } else { c.x + 1.0 },
                        if d.x > 0.0 { c.y } else { c.y + 1.0 },
                    );
                    v >= -widen && d.perp_dot(worst - a) <= widen
                } else {
                    v >= -widen
                }
            });
            if ok {
                f(x, y);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_texel_touched_at_one_corner_is_covered() {
        // The triangle's corner sits exactly on texel (1, 1)'s lower-left corner.
        let t = [DVec2::new(0.0, 0.0), DVec2::new(1.0, 0.0), DVec2::new(1.0, 1.0)];
        let mut hit = Vec::new();
        conservative_texels(t, 4, 4, |x, y| hit.push((x, y)));
        assert!(hit.contains(&(1, 1)), "{hit:?}");
        assert!(!hit.contains(&(2, 2)), "{hit:?}");
    }

    #[test]
    fn outside_the_grid_and_non_finite_give_nothing() {
        let mut n = 0;
        conservative_texels(
            [DVec2::splat(10.0), DVec2::new(11.0, 10.0), DVec2::splat(11.0)],
            4,
            4,
            |_, _| n += 1,
        );
        conservative_texels([DVec2::NAN, DVec2::ZERO, DVec2::ONE], 4, 4, |_, _| n += 1);
        assert_eq!(n, 0);
    }

    #[test]
    fn a_degenerate_segment_covers_the_texels_it_crosses() {
        let t = [DVec2::new(0.5, 0.5), DVec2::new(3.5, 0.5), DVec2::new(2.0, 0.5)];
        let mut hit = Vec::new();
        conservative_texels(t, 4, 4, |x, y| hit.push((x, y)));
        assert_eq!(hit, vec![(0, 0), (1, 0), (2, 0), (3, 0)]);
    }
}
