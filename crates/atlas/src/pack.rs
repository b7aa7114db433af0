//! Packing charts into pages: each chart is turned to its minimum-area
//! rectangle, rasterized conservatively into a texel mask grown by half the
//! gutter, and dropped onto the page's horizon where it rests lowest
//! ("Tetris" packing of shapes, Lévy et al. 2002 §6), trying both quarter
//! turns. [`Packing::Rectangles`] drops the chart's rectangle instead, the
//! skyline packing of bounding rectangles that shape packing is measured
//! against.

use glam::DVec2;

use crate::{conservative_texels_widened, Packing};

/// A chart's mask at one orientation: occupied rows per column.
pub(crate) struct Mask {
    pub width: u32,
    pub height: u32,
    /// Per column: first occupied row (u32::MAX when empty).
    pub bottom: Vec<u32>,
    /// Per column: one past the last occupied row (0 when empty).
    pub top: Vec<u32>,
    /// Texel units added to the turned UVs to place them in the mask.
    pub shift: DVec2,
    /// Occupied texels (for utilization).
    pub texels: u64,
}

/// Builds the mask of triangles (texel units, already turned) grown by
/// `grow` texels on every side.
pub(crate) fn mask(tris: &[[DVec2; 3]], grow: u32, packing: Packing) -> Mask {
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for t in tris {
        for p in t {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
    }
    // The chart's lower corner sits half a texel inside its grown border.
    let shift = DVec2::splat(grow as f64 + 0.5) - lo;
    let ext = hi - lo;
    // One spare texel beyond the grown border: the widened coverage of a
    // far side within 1/256 texel of a texel edge reaches the next texel.
    let width = (grow as f64 + 0.5 + ext.x).floor() as u32 + 2 + grow;
    let height = (grow as f64 + 0.5 + ext.y).floor() as u32 + 2 + grow;
    let mut bottom = vec![u32::MAX; width as usize];
    let mut top = vec![0u32; width as usize];
    if packing == Packing::Rectangles {
        bottom.fill(0);
        top.fill(height);
        return Mask {
            width,
            height,
            bottom,
            top,
            shift,
            texels: width as u64 * height as u64,
        };
    }
    let mut grid = vec![false; width as usize * height as usize];
    for t in tris {
        let s = t.map(|p| p + shift);
        conservative_texels_widened(s, width, height, 1.0 / 256.0, |x, y| {
            grid[(y * width + x) as usize] = true
        });
    }
    // Grow: a square dilation by `grow`, done separably.
    let g = grow as i64;
    let mut rows = vec![false; grid.len()];
    for y in 0..height as i64 {
        for x in 0..width as i64 {
            if grid[(y * width as i64 + x) as usize] {
                for dx in (x - g).max(0)..=(x + g).min(width as i64 - 1) {
                    rows[(y * width as i64 + dx) as usize] = true;
                }
            }
        }
    }
    let mut texels = 0u64;
    for x in 0..width as usize {
        for y in 0..height as usize {
            if rows[y * width as usize + x] {
                let (a, b) = (
                    (y as i64 - g).max(0) as u32,
                    (y as i64 + g + 1).min(height as i64) as u32,
                );
                bottom[x] = bottom[x].min(a);
                top[x] = top[x].max(b);
            }
        }
        if top[x] > 0 {
            texels += (top[x] - bottom[x]) as u64;
        }
    }
    Mask {
        width,
        height,
        bottom,
        top,
        shift,
        texels,
    }
}

/// One page's horizon.
pub(crate) struct Horizon {
    pub heights: Vec<u32>,
}

impl Horizon {
    pub fn new(width: u32) -> Self {
        Horizon {
            heights: vec![0; width as usize],
        }
    }

    /// The lowest resting place of a mask: (x, y, top) with the least top,
    /// then the least wasted area under the mask, then the least x.
    pub fn best(&self, m: &Mask, max_height: u32) -> Option<(u32, u32, u32)> {
        let w = self.heights.len() as u32;
        if m.width > w {
            return None;
        }
        let mut best: Option<(u32, u64, u32, u32)> = None; // (top, waste, x, y)
        for x in 0..=(w - m.width) {
            let bound = best.map_or(u32::MAX, |b| b.0);
            let mut y = 0u32;
            let mut over = false;
            for c in 0..m.width as usize {
                if m.top[c] == 0 {
                    continue;
                }
                let need = self.heights[x as usize + c].saturating_sub(m.bottom[c]);
                y = y.max(need);
                if y + m.height > bound {
                    over = true;
                    break;
                }
            }
            if over {
                continue;
            }
            let top = y + m.height;
            if top > max_height {
                continue;
            }
            let waste: u64 = (0..m.width as usize)
                .filter(|&c| m.top[c] > 0)
                .map(|c| (y + m.bottom[c] - self.heights[x as usize + c].min(y + m.bottom[c])) as u64)
                .sum();
            let better = match best {
                None => true,
                Some(b) => (top, waste) < (b.0, b.1),
            };
            if better {
                best = Some((top, waste, x, y));
            }
        }
        best.map(|b| (b.2, b.3, b.0))
    }

    pub fn place(&mut self, m: &Mask, x: u32, y: u32) {
        for c in 0..m.width as usize {
            if m.top[c] > 0 {
                let h = &mut self.heights[x as usize + c];
                *h = (*h).max(y + m.top[c]);
            }
        }
    }

    pub fn height(&self) -> u32 {
        self.heights.iter().copied().max().unwrap_or(0)
    }
}
