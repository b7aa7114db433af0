//! Packing charts into pages. Each chart is turned to its minimum-area
//! rectangle (and its quarter turns; large charts, where charts are few,
//! also angles between), rasterized conservatively into a texel mask grown
//! by half the gutter, and placed by bottom-left fill ([`Page`]): the
//! lowest row where the mask fits between what is already there, holes
//! under overhangs and inside rings included, then the leftmost place.
//! Each page row keeps its occupied runs, so a test jumps past whole runs.
//! It replaced the "Tetris" skyline of Lévy et al. 2002 §6 (each chart
//! resting on the highest texel below it in each column), which never gave
//! the smaller page on the scenes measured. [`Packing::Rectangles`] packs
//! bounding rectangles, for comparison.

use glam::DVec2;

use crate::{conservative_texels_widened, Packing};

/// A chart's mask at one orientation: occupied rows per column.
pub(crate) struct Mask {
    pub width: u32,
    pub height: u32,
    /// Texel units added to the turned UVs to place them in the mask.
    pub shift: DVec2,
    /// Occupied texels (for utilization).
    pub texels: u64,
    /// Per row, its occupied runs `[start, end)` (grown), left to right:
    /// `runs[row_start[r]..row_start[r + 1]]`.
    pub runs: Vec<(u32, u32)>,
    /// Where each row's runs start in `runs` (height + 1 entries).
    pub row_start: Vec<u32>,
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
    if packing == Packing::Rectangles {
        return Mask {
            width,
            height,
            shift,
            texels: width as u64 * height as u64,
            runs: vec![(0, width); height as usize],
            row_start: (0..=height).collect(),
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
    // The grown mask, row by row (the column dilation of `rows`).
    let mut full = vec![false; grid.len()];
    let mut texels = 0u64;
    for x in 0..width as usize {
        for y in 0..height as usize {
            if rows[y * width as usize + x] {
                let (a, b) = (
                    (y as i64 - g).max(0) as u32,
                    (y as i64 + g + 1).min(height as i64) as u32,
                );
                for yy in a..b {
                    full[yy as usize * width as usize + x] = true;
                }
            }
        }
    }
    let mut runs = Vec::new();
    let mut row_start = Vec::with_capacity(height as usize + 1);
    for y in 0..height as usize {
        row_start.push(runs.len() as u32);
        let row = &full[y * width as usize..(y + 1) * width as usize];
        let mut x = 0;
        while x < row.len() {
            if row[x] {
                let s = x;
                while x < row.len() && row[x] {
                    x += 1;
                }
                runs.push((s as u32, x as u32));
                texels += (x - s) as u64;
            } else {
                x += 1;
            }
        }
    }
    row_start.push(runs.len() as u32);
    Mask {
        width,
        height,
        shift,
        texels,
        runs,
        row_start,
    }
}

/// One page's occupied texels, per row as sorted, disjoint runs
/// `[start, end)`, placed by bottom-left fill: a chart goes to the lowest
/// row where its grown mask fits between what is already there (holes
/// under overhangs included), then the leftmost place in that row.
pub(crate) struct Page {
    width: u32,
    rows: Vec<Vec<(u32, u32)>>,
    /// Per row, its widest free gap (texels).
    widest_gap: Vec<u32>,
    height: u32,
}

impl Page {
    pub fn new(width: u32, max_height: u32) -> Self {
        Page {
            width,
            rows: vec![Vec::new(); max_height as usize],
            widest_gap: vec![width; max_height as usize],
            height: 0,
        }
    }

    /// The first x ≥ `x` where the run `[x + lo, x + hi)` is free in row
    /// `y`, or `None` when it is free at `x`: `Some(next)` is the next x
    /// worth trying (past the blocking run).
    fn blocked(&self, y: usize, x: u32, lo: u32, hi: u32) -> Option<u32> {
        let row = &self.rows[y];
        let (a, b) = (x + lo, x + hi);
        // The first occupied run ending after a.
        let i = row.partition_point(|r| r.1 <= a);
        match row.get(i) {
            Some(&(s, _)) if s < b => {
                // Past it, the first gap as wide as the run: a narrower
                // one holds no free place either, so the next x worth
                // trying is the start of that gap.
                let need = hi - lo;
                let mut j = i;
                while j + 1 < row.len() && row[j + 1].0 - row[j].1 < need {
                    j += 1;
                }
                Some(row[j].1 - lo)
            }
            _ => None,
        }
    }

    /// The lowest, then leftmost, place of a mask whose top stays within
    /// `limit` rows: (x, y).
    pub fn best(&self, m: &Mask, from: u32, limit: u32) -> Option<(u32, u32)> {
        if m.width > self.width || m.height > limit {
            return None;
        }
        // Per mask row, its widest run: a row of the page whose widest gap
        // is narrower rules the place out without a scan.
        let need: Vec<u32> = (0..m.height as usize)
            .map(|r| {
                m.runs[m.row_start[r] as usize..m.row_start[r + 1] as usize]
                    .iter()
                    .map(|&(a, b)| b - a)
                    .max()
                    .unwrap_or(0)
            })
            .collect();
        // The widest row is tested first: it rejects most.
        let probe = (0..need.len())
            .max_by_key(|&r| (need[r], std::cmp::Reverse(r)))
            .unwrap_or(0);
        let last_x = self.width - m.width;
        let mut y = from;
        // A page row narrower than every mask row's need rules out every
        // place that puts one of the mask's rows over it (a chart's rows
        // are occupied from its first to its last: it is connected): the
        // search jumps past it.
        let least = need.iter().copied().filter(|&n| n > 0).min().unwrap_or(0);
        let first = need.iter().position(|&n| n > 0).unwrap_or(0) as u32;
        'rows: while y <= limit - m.height {
            // A row too full for the mask row over it moves the mask on.
            for r in std::iter::once(probe).chain(0..need.len()) {
                let gap = self.widest_gap[y as usize + r];
                if gap < need[r] {
                    y = if gap < least { y + r as u32 + 1 - first } else { y + 1 };
                    continue 'rows;
                }
            }
            let mut x = 0u32;
            'scan: while x <= last_x {
                let order = std::iter::once(probe).chain((0..m.height as usize).filter(|&r| r != probe));
                for r in order {
                    let yy = y as usize + r;
                    for &(lo, hi) in &m.runs[m.row_start[r] as usize..m.row_start[r + 1] as usize] {
                        if let Some(next) = self.blocked(yy, x, lo, hi) {
                            x = next;
                            continue 'scan;
                        }
                    }
                }
                return Some((x, y));
            }
            y += 1;
        }
        None
    }

    pub fn place(&mut self, m: &Mask, x: u32, y: u32) {
        for r in 0..m.height as usize {
            let runs = &m.runs[m.row_start[r] as usize..m.row_start[r + 1] as usize];
            if runs.is_empty() {
                continue;
            }
            let yy = y as usize + r;
            let row = &mut self.rows[yy];
            for &(lo, hi) in runs {
                let (a, b) = (x + lo, x + hi);
                let i = row.partition_point(|q| q.1 < a);
                // Merge with touching neighbours (they cannot overlap).
                let mut s = a;
                let mut e = b;
                let mut j = i;
                while j < row.len() && row[j].0 <= e {
                    s = s.min(row[j].0);
                    e = e.max(row[j].1);
                    j += 1;
                }
                row.splice(i..j, std::iter::once((s, e)));
            }
            let mut gap = 0;
            let mut at = 0;
            for &(s, e) in row.iter() {
                gap = gap.max(s - at);
                at = e;
            }
            self.widest_gap[yy] = gap.max(self.width - at);
            self.height = self.height.max(yy as u32 + 1);
        }
    }

    pub fn height(&self) -> u32 {
        self.height
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A mask from rows of runs (no shift, no gutter).
    fn mask_of(rows: &[Vec<(u32, u32)>]) -> Mask {
        let mut runs = Vec::new();
        let mut row_start = Vec::new();
        for r in rows {
            row_start.push(runs.len() as u32);
            runs.extend(r.iter().copied());
        }
        row_start.push(runs.len() as u32);
        Mask {
            width: rows.iter().flatten().map(|r| r.1).max().unwrap_or(1),
            height: rows.len() as u32,
            shift: DVec2::ZERO,
            texels: rows.iter().flatten().map(|r| (r.1 - r.0) as u64).sum(),
            runs,
            row_start,
        }
    }

    /// Whether `m` at (x, y) overlaps nothing on `page`, texel by texel.
    fn free(page: &Page, m: &Mask, x: u32, y: u32) -> bool {
        (0..m.height as usize).all(|r| {
            m.runs[m.row_start[r] as usize..m.row_start[r + 1] as usize]
                .iter()
                .all(|&(lo, hi)| {
                    page.rows[y as usize + r]
                        .iter()
                        .all(|&(s, e)| e <= x + lo || s >= x + hi)
                })
        })
    }

    proptest::proptest! {
        /// The search (with its jumps past rows too full and gaps too
        /// narrow) finds the same place as trying every one: the lowest
        /// free row, then the leftmost free place in it.
        #[test]
        fn bottom_left_fill_finds_the_first_free_place(
            shapes in proptest::collection::vec(
                (1u32..9, proptest::collection::vec((0u32..4, 1u32..12), 1..7)),
                1..40,
            )
        ) {
            let (width, height) = (48u32, 160u32);
            let mut page = Page::new(width, height);
            for (seed, (w0, rows)) in shapes.iter().enumerate() {
                // Connected rows of one or two runs each.
                let rows: Vec<Vec<(u32, u32)>> = rows
                    .iter()
                    .enumerate()
                    .map(|(k, &(a, len))| {
                        let a = a.min(*w0);
                        if (seed + k) % 3 == 0 && len > 4 {
                            vec![(a, a + 2), (a + 4, a + len)]
                        } else {
                            vec![(a, a + len)]
                        }
                    })
                    .collect();
                let m = mask_of(&rows);
                let brute = (0..=height - m.height)
                    .flat_map(|y| (0..=width.saturating_sub(m.width)).map(move |x| (x, y)))
                    .find(|&(x, y)| m.width <= width && free(&page, &m, x, y));
                let found = page.best(&m, 0, height);
                proptest::prop_assert_eq!(found, brute);
                if let Some((x, y)) = found {
                    page.place(&m, x, y);
                }
            }
        }
    }
}
