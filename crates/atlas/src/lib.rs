//! Stage 5 of the light baker: the texture atlas that light maps live in.
//!
//! - **Segmentation** ([`segment`]): each surface's face-cluster root is
//!   parameterized; where the result is invalid its two children are tried
//!   instead, down to single triangles (thesis §5.2.3). A chart must be a
//!   topological disc (checked on its Euler characteristic before solving)
//!   and its map must pass [`ChartLimits`].
//! - **Parameterization** ([`Chart::parameterize`]): least-squares conformal
//!   maps (Lévy et al. 2002) with two distant vertices pinned, solved by
//!   faer's sparse Cholesky on the normal equations; UVs are scaled so that
//!   a chart's UV area equals its surface area (world units).
//! - **Validity**, exact (Shewchuk's `orient2d`): no flipped or collapsed
//!   triangle, no two triangles of a chart overlapping, L2 stretch and mean
//!   angle distortion under the limits ([`validate`]).
//! - **Merging**: a chart of one triangle joins a neighbouring chart
//!   where it can be unfolded across their shared edge without overlap or
//!   crossing a crease (Sponza: 731 single-triangle charts to 22).
//! - **Packing** ([`pack`]): charts turned to their minimum-area rectangle,
//!   rasterized conservatively into texel masks grown by half the gutter,
//!   and placed by bottom-left fill at each of four quarter turns (holes
//!   between and inside charts are used); large charts among few also try
//!   angles between ([`ROTATIONS_LARGE`]). Several page widths are packed
//!   in parallel and the layout with the fewest texels kept; a new page
//!   when one would exceed [`AtlasSettings::max_page_size`].
//!   [`Packing::Rectangles`] packs bounding rectangles, for comparison.
//! - **Checks** ([`Atlas::check`]): every UV inside its page, no two
//!   triangles of a page overlapping (exactly, on the final `f32` UVs, but
//!   for slivers of at most [`ROUNDED_FLAT_AREA`] that rounding may move by
//!   an ulp), and at least `gutter` empty texels between any two charts.
//!
//! Main types: [`Chart`], [`Atlas`], [`AtlasSettings`], [`AtlasStats`]. The
//! crate takes plain slices and a [`facecluster::FaceClusters`] hierarchy
//! (or plain face groups through [`Chart::parameterize`]).
//!
//! ```
//! use atlas::{segment, pack, AtlasSettings, ChartLimits};
//! use glam::Vec3;
//! // A 4 × 4 grid of quads on z = 0, 1 m square.
//! let n = 5;
//! let positions: Vec<Vec3> = (0..n * n)
//!     .map(|i| Vec3::new((i % n) as f32 / 4.0, (i / n) as f32 / 4.0, 0.0))
//!     .collect();
//! let mut triangles = Vec::new();
//! for y in 0..4u32 {
//!     for x in 0..4u32 {
//!         let v = y * 5 + x;
//!         triangles.push([v, v + 1, v + 6]);
//!         triangles.push([v, v + 6, v + 5]);
//!     }
//! }
//! let clusters = facecluster::FaceClusters::build(&positions, &triangles, None, &Default::default()).unwrap();
//! let charts = segment(&positions, &triangles, &clusters, &ChartLimits::default());
//! assert_eq!(charts.len(), 1); // flat: one chart
//! let settings = AtlasSettings { texels_per_unit: 64.0, ..Default::default() };
//! let atlas = pack(charts, &settings).unwrap();
//! atlas.check(&settings).unwrap();
//! assert_eq!(atlas.pages.len(), 1);
//! ```
#![deny(missing_docs)]

mod lscm;
mod merge;
mod pack;
pub mod validate;

use facecluster::{FaceClusters, NodeRef};
use glam::{DVec2, DVec3, Vec3};
use rayon::prelude::*;

pub use validate::Distortion;

/// Why an atlas could not be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AtlasError {
    /// Settings out of range.
    #[error("atlas settings: {0}")]
    Settings(String),
    /// A check failed.
    #[error("atlas check failed: {0}")]
    Check(String),
}

/// When a chart's map is good enough to keep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChartLimits {
    /// Largest L2 stretch (1 is isometric).
    pub max_stretch: f64,
    /// Largest area-weighted mean of Γ/γ (1 keeps angles).
    pub max_angle: f64,
    /// Largest L∞ stretch.
    pub max_stretch_inf: f64,
    /// Largest chart side in world units (0: no limit); the packer needs
    /// every chart to fit a page.
    pub max_extent: f64,
    /// Where the mesh splits its vertices (several indices at one
    /// position), two faces across such an edge are joined in a chart only
    /// when their normals differ by less than this angle, in degrees.
    /// 180 (the default) joins at every bit-identical position, so meshes
    /// split at normal or UV seams unwrap in one piece; 0 joins only faces
    /// that share vertex indices. The light baker uses 30: its radiosity is
    /// per vertex index and jumps at real creases, which a chart across
    /// them would blur over a texel.
    pub weld_crease_deg: f64,
}

impl Default for ChartLimits {
    fn default() -> Self {
        ChartLimits {
            max_stretch: 1.2,
            max_angle: 1.3,
            max_stretch_inf: 6.0,
            max_extent: 0.0,
            weld_crease_deg: 180.0,
        }
    }
}

/// A parameterized chart: faces and one UV per face corner, in world units
/// with the chart's UV area equal to its surface area.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Chart {
    /// Triangle indices.
    pub faces: Vec<u32>,
    /// Per face, its three corners' UVs.
    pub uvs: Vec<[DVec2; 3]>,
    /// Its distortion.
    pub distortion: Distortion,
}

/// Why a face group was not made a chart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChartRejected {
    /// Not a topological disc (closed, with handles, several pieces or
    /// non-manifold edges).
    Topology,
    /// The sparse factorization failed.
    Solve,
    /// A triangle flipped or collapsed.
    Flipped,
    /// Two triangles overlap.
    Overlap,
    /// Stretch or angle distortion over the limits.
    Distorted,
    /// Larger than a page.
    TooLarge,
}

impl Chart {
    /// Parameterizes a face group with LSCM and checks it against `limits`.
    /// Faces are connected through shared vertex indices, and through
    /// bit-identical positions as [`ChartLimits::weld_crease_deg`] allows.
    pub fn parameterize(
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        faces: &[u32],
        limits: &ChartLimits,
    ) -> Result<Chart, ChartRejected> {
        let (local_positions, local) = weld(positions, triangles, faces, limits.weld_crease_deg);
        let mesh = lscm::ChartMesh {
            positions: local_positions,
            triangles: local,
        };
        let uv = lscm::solve(&mesh).map_err(|r| match r {
            lscm::Reject::Topology => ChartRejected::Topology,
            lscm::Reject::Solve => ChartRejected::Solve,
        })?;
        let mut tris: Vec<[DVec2; 3]> = mesh.triangles.iter().map(|t| t.map(|v| uv[v as usize])).collect();
        let surface: Vec<[DVec3; 3]> = mesh
            .triangles
            .iter()
            .map(|t| t.map(|v| mesh.positions[v as usize]))
            .collect();
        let d = validate::distortion(&surface, &tris);
        if !(d.area_uv > 0.0) {
            return Err(ChartRejected::Flipped);
        }
        let scale = (d.area_3d / d.area_uv).sqrt();
        for t in &mut tris {
            for p in t.iter_mut() {
                *p *= scale;
            }
        }
        if !validate::flipped(&tris).is_empty() {
            return Err(ChartRejected::Flipped);
        }
        if d.stretch_l2 > limits.max_stretch || d.angle > limits.max_angle || d.stretch_inf > limits.max_stretch_inf {
            return Err(ChartRejected::Distorted);
        }
        if limits.max_extent > 0.0 && faces.len() > 1 {
            let hull_pts: Vec<DVec2> = tris.iter().flatten().copied().collect();
            let (w, h) = turned_extent(&hull_pts);
            if w.max(h) > limits.max_extent {
                return Err(ChartRejected::TooLarge);
            }
        }
        if !validate::overlapping_pairs(&tris, 1).is_empty() {
            return Err(ChartRejected::Overlap);
        }
        Ok(Chart {
            faces: faces.to_vec(),
            uvs: tris,
            distortion: validate::Distortion {
                area_uv: d.area_3d,
                ..d
            },
        })
    }

    /// The chart with its UVs multiplied by `s` (an instance's scale).
    pub fn scaled(&self, s: f64) -> Chart {
        Chart {
            faces: self.faces.clone(),
            uvs: self.uvs.iter().map(|t| t.map(|p| p * s)).collect(),
            distortion: Distortion {
                area_3d: self.distortion.area_3d * s * s,
                area_uv: self.distortion.area_uv * s * s,
                ..self.distortion
            },
        }
    }
}

/// The chart's own vertices: face corners joined through shared vertex
/// indices, and through equal positions across edges whose faces' normals
/// differ by less than `crease_deg` (union-find over the corners).
fn weld(positions: &[Vec3], triangles: &[[u32; 3]], faces: &[u32], crease_deg: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    // Sorted lists instead of hash maps: the joins are the same, and a
    // chart's weld is no longer dominated by hashing and per-edge
    // allocations (the charts of a top-down segmentation weld every
    // ancestor that is rejected, several times the mesh in all).
    type PositionKey = [u32; 3];
    let key = |v: u32| -> PositionKey { positions[v as usize].to_array().map(f32::to_bits) };
    let n = faces.len() * 3;
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    let union = |p: &mut Vec<u32>, a: u32, b: u32| {
        let (ra, rb) = (find(p, a), find(p, b));
        if ra != rb {
            p[ra.max(rb) as usize] = ra.min(rb);
        }
    };
    let corner = |i: usize, k: usize| (i * 3 + k) as u32;
    // Joins every run of equal keys in `(key, corner)`, sorted.
    fn join_runs<K: Ord + Copy>(mut list: Vec<(K, u32)>, mut join: impl FnMut(u32, u32)) {
        list.sort_unstable();
        for w in list.windows(2) {
            if w[0].0 == w[1].0 {
                join(w[0].1, w[1].1);
            }
        }
    }
    if crease_deg >= 180.0 {
        let list: Vec<(PositionKey, u32)> = faces
            .iter()
            .enumerate()
            .flat_map(|(i, &f)| (0..3).map(move |k| (i, k, f)))
            .map(|(i, k, f)| (key(triangles[f as usize][k]), corner(i, k)))
            .collect();
        join_runs(list, |a, b| union(&mut parent, a, b));
    } else {
        let list: Vec<(u32, u32)> = faces
            .iter()
            .enumerate()
            .flat_map(|(i, &f)| (0..3).map(move |k| (triangles[f as usize][k], corner(i, k))))
            .collect();
        join_runs(list, |a, b| union(&mut parent, a, b));
        let cos_limit = crease_deg.max(0.0).to_radians().cos();
        let normal = |f: u32| {
            let [a, b, c] = triangles[f as usize].map(|v| positions[v as usize].as_dvec3());
            (b - a).cross(c - a).normalize_or_zero()
        };
        // Edges by end positions, with their face slot and the corner of
        // the edge's start; an edge two faces share is a run of two.
        let mut edges: Vec<((PositionKey, PositionKey), usize, usize)> = Vec::with_capacity(n);
        for (i, &f) in faces.iter().enumerate() {
            let t = triangles[f as usize];
            for k in 0..3 {
                let (a, b) = (key(t[k]), key(t[(k + 1) % 3]));
                edges.push(((a.min(b), a.max(b)), i, k));
            }
        }
        edges.sort_unstable();
        let mut start = 0;
        while start < edges.len() {
            let mut end = start + 1;
            while end < edges.len() && edges[end].0 == edges[start].0 {
                end += 1;
            }
            if end - start == 2 {
                let ((_, i, k), (_, j, l)) = (edges[start], edges[start + 1]);
                let (ti, tj) = (triangles[faces[i] as usize], triangles[faces[j] as usize]);
                let (ni, nj) = (normal(faces[i]), normal(faces[j]));
                let crease = ni != glam::DVec3::ZERO && nj != glam::DVec3::ZERO && ni.dot(nj) < cos_limit;
                if !crease {
                    // Join the corners at equal positions.
                    for a in [k, (k + 1) % 3] {
                        for b in [l, (l + 1) % 3] {
                            if key(ti[a]) == key(tj[b]) {
                                union(&mut parent, corner(i, a), corner(j, b));
                            }
                        }
                    }
                }
            }
            start = end;
        }
    }
    let mut id = vec![u32::MAX; n];
    let mut local_positions = Vec::new();
    let mut local = Vec::with_capacity(faces.len());
    for (i, &f) in faces.iter().enumerate() {
        let t = triangles[f as usize];
        let mut out = [0u32; 3];
        for k in 0..3 {
            let r = find(&mut parent, corner(i, k)) as usize;
            if id[r] == u32::MAX {
                local_positions.push(positions[t[k] as usize].as_dvec3());
                id[r] = local_positions.len() as u32 - 1;
            }
            out[k] = id[r];
        }
        local.push(out);
    }
    (local_positions, local)
}

/// Width and height of the minimum-area rectangle of points.
fn turned_extent(pts: &[DVec2]) -> (f64, f64) {
    let hull: Vec<DVec2> = facecluster::convex_hull(pts).into_iter().map(|i| pts[i]).collect();
    let dir = facecluster::min_area_rect_direction(&hull);
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for p in &hull {
        let q = DVec2::new(p.dot(dir), p.perp_dot(dir));
        lo = lo.min(q);
        hi = hi.max(q);
    }
    let e = (hi - lo).max(DVec2::ZERO);
    (e.x, e.y)
}

/// Segments every surface of a face-cluster hierarchy into charts: the
/// root of each surface is parameterized; an invalid result recurses into
/// its children (single triangles are always valid charts). Surfaces run in
/// parallel; the result is in surface order, whatever the thread count.
pub fn segment(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    clusters: &FaceClusters,
    limits: &ChartLimits,
) -> Vec<Chart> {
    let roots: Vec<NodeRef> = clusters.surfaces.iter().map(|s| s.root).collect();
    segment_nodes(positions, triangles, clusters, &roots, limits)
}

/// [`segment`] from given hierarchy nodes (for example one surface's root).
pub fn segment_nodes(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    clusters: &FaceClusters,
    roots: &[NodeRef],
    limits: &ChartLimits,
) -> Vec<Chart> {
    fn recurse(
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        clusters: &FaceClusters,
        node: NodeRef,
        limits: &ChartLimits,
        out: &mut Vec<Chart>,
    ) {
        let faces = clusters.faces(node);
        let limits_here = if faces.len() == 1 {
            ChartLimits {
                max_stretch: f64::INFINITY,
                max_angle: f64::INFINITY,
                max_stretch_inf: f64::INFINITY,
                max_extent: 0.0,
                weld_crease_deg: limits.weld_crease_deg,
            }
        } else {
            *limits
        };
        match Chart::parameterize(positions, triangles, faces, &limits_here) {
            Ok(c) => out.push(c),
            Err(_) => match clusters.children(node) {
                Some([a, b]) => {
                    let (mut left, mut right) = (Vec::new(), Vec::new());
                    rayon::join(
                        || recurse(positions, triangles, clusters, a, limits, &mut left),
                        || recurse(positions, triangles, clusters, b, limits, &mut right),
                    );
                    out.extend(left);
                    out.extend(right);
                }
                None => {
                    // A triangle whose map collapsed (degenerate within f64):
                    // its own frame, for the record.
                    let f = faces[0];
                    let p = triangles[f as usize].map(|v| positions[v as usize].as_dvec3());
                    let uv = lscm::local_frame(p);
                    let d = validate::distortion(&[p], &[uv]);
                    out.push(Chart {
                        faces: vec![f],
                        uvs: vec![uv],
                        distortion: d,
                    });
                }
            },
        }
    }
    let parts: Vec<Vec<Chart>> = roots
        .par_iter()
        .map(|&r| {
            let mut out = Vec::new();
            recurse(positions, triangles, clusters, r, limits, &mut out);
            merge::merge_single_triangles(positions, triangles, out, limits)
        })
        .collect();
    parts.into_iter().flatten().collect()
}

/// How charts are packed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Packing {
    /// Chart shapes, by bottom-left fill (default).
    Shapes,
    /// Bounding rectangles, for comparison.
    Rectangles,
}

/// Atlas settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AtlasSettings {
    /// Texel density, texels per world unit.
    pub texels_per_unit: f64,
    /// Empty texels between any two charts.
    pub gutter: u32,
    /// Largest page side, texels.
    pub max_page_size: u32,
    /// Shapes or rectangles.
    pub packing: Packing,
}

impl Default for AtlasSettings {
    fn default() -> Self {
        AtlasSettings {
            texels_per_unit: 32.0,
            gutter: 2,
            max_page_size: 2048,
            packing: Packing::Shapes,
        }
    }
}

/// A page's size in texels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Page {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

/// A chart placed on a page.
#[derive(Clone, Debug, PartialEq)]
pub struct PlacedChart {
    /// Page index.
    pub page: u32,
    /// Triangle indices (as in the chart given to [`pack`]).
    pub faces: Vec<u32>,
    /// Per face, its corners' UVs, normalized to the page: (0, 0) is the
    /// first texel's corner, (1, 1) the far corner; v grows with rows.
    pub uvs: Vec<[[f32; 2]; 3]>,
    /// The angle it was turned by from its own UVs, radians
    /// (counter-clockwise).
    pub rotation: f64,
    /// Its distortion (as parameterized).
    pub distortion: Distortion,
}

/// Charts packed into pages.
#[derive(Clone, Debug, PartialEq)]
pub struct Atlas {
    /// Page sizes.
    pub pages: Vec<Page>,
    /// The charts, in the order given.
    pub charts: Vec<PlacedChart>,
    /// The density used, texels per world unit.
    pub texels_per_unit: f64,
    /// Empty texels kept between charts.
    pub gutter: u32,
}

/// Summary numbers of an atlas.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct AtlasStats {
    /// Charts.
    pub charts: usize,
    /// Charts of a single triangle.
    pub single_triangle_charts: usize,
    /// Pages (`page_count` when serialized, beside a caller's page sizes).
    #[cfg_attr(feature = "serde", serde(rename = "page_count"))]
    pub pages: usize,
    /// Texels of all pages.
    pub texels: u64,
    /// Share of the pages' texels that some chart's triangle touches.
    pub utilization: f64,
    /// The same with each chart grown by half the gutter: the texels the
    /// packer reserved for it, as xatlas counts utilization (its chart
    /// images include their padding, `gutter / 2`).
    pub padded_utilization: f64,
    /// Area-weighted L2 stretch over all charts.
    pub stretch_l2: f64,
    /// Largest L∞ stretch of any chart.
    pub stretch_inf: f64,
    /// Area-weighted mean angle distortion Γ/γ.
    pub angle: f64,
    /// Sliver triangles at or under [`ROUNDED_FLAT_AREA`], which the
    /// checks leave out.
    pub rounded_flat: usize,
}

/// UV area (texels²) at or under which a triangle may be collapsed,
/// flipped or pushed a few ulps over a neighbour by storing its UVs as
/// `f32`: [`Atlas::check`] leaves these out (they are counted in
/// [`AtlasStats::rounded_flat`]; together they cover no measurable part of
/// a texel) and tests every other triangle exactly.
pub const ROUNDED_FLAT_AREA: f64 = 1e-4;

pub use texels::{conservative_texels, conservative_texels_widened};

/// Charts whose minimum-area rectangle covers at least this many texels
/// are also tried at [`ROTATIONS_LARGE`] angles per quarter turn, when the
/// charts are [`FEW_CHARTS`] or fewer.
pub const LARGE_CHART_TEXELS: f64 = 4096.0;

/// Up to this many charts, more page widths are tried, and large charts
/// at more angles.
pub const FEW_CHARTS: usize = 256;

/// Angles tried per quarter turn for large charts (evenly spaced from the
/// minimum-area rectangle's axes).
pub const ROTATIONS_LARGE: usize = 4;

/// Packs charts (world-unit UVs) at `settings.texels_per_unit`.
pub fn pack(charts: Vec<Chart>, settings: &AtlasSettings) -> Result<Atlas, AtlasError> {
    if !(settings.texels_per_unit > 0.0) || !settings.texels_per_unit.is_finite() {
        return Err(AtlasError::Settings(format!(
            "texels per unit must be positive and finite, got {}",
            settings.texels_per_unit
        )));
    }
    if settings.max_page_size < 16 || settings.max_page_size > 16384 {
        return Err(AtlasError::Settings(format!(
            "max page size must be within 16..=16384 texels, got {}",
            settings.max_page_size
        )));
    }
    if settings.gutter > 64 {
        return Err(AtlasError::Settings(format!(
            "gutter must be at most 64 texels, got {}",
            settings.gutter
        )));
    }
    let grow = settings.gutter.div_ceil(2);
    let max = settings.max_page_size;
    // Each chart, turned to its minimum-area rectangle, in texels, at its
    // four quarter turns; a chart larger than a page is scaled down to fit.
    // Large charts also try angles between (ROTATIONS_LARGE), whose irregular
    // outlines nest better at some of them.
    struct Prepared {
        tris: Vec<Vec<[DVec2; 3]>>,
        masks: Vec<pack::Mask>,
        /// Per orientation, its angle from the chart's own UVs (radians).
        angles: Vec<f64>,
    }
    let few = charts.len() <= FEW_CHARTS;
    let prepared: Vec<Prepared> = charts
        .par_iter()
        .map(|c| {
            let pts: Vec<DVec2> = c.uvs.iter().flatten().copied().collect();
            let hull: Vec<DVec2> = facecluster::convex_hull(&pts).into_iter().map(|i| pts[i]).collect();
            let dir = facecluster::min_area_rect_direction(&hull);
            let mut s = settings.texels_per_unit;
            let (w, h) = turned_extent(&pts);
            let room = (max - 2 * grow - 2) as f64;
            if w.max(h) * s > room {
                s = room / w.max(h);
            }
            // Only where charts are few: among many, small charts fill
            // the gaps the angles would close (measured: no gain on Sponza
            // or the 2CylinderEngine, at twice the time).
            let large = few && w * h * s * s >= LARGE_CHART_TEXELS;
            let base = (-dir.y).atan2(dir.x);
            let mut out = Prepared {
                tris: Vec::new(),
                masks: Vec::new(),
                angles: Vec::new(),
            };
            let steps = if large { ROTATIONS_LARGE } else { 1 };
            for k in 0..steps {
                for q in 0..4 {
                    let angle = base + std::f64::consts::FRAC_PI_2 * (q as f64 + k as f64 / steps as f64);
                    let rot = DVec2::from_angle(angle);
                    let t: Vec<[DVec2; 3]> = c.uvs.iter().map(|t| t.map(|p| rot.rotate(p) * s)).collect();
                    if k > 0 {
                        // Off the rectangle's axes the chart is wider: it
                        // must still fit a page.
                        let (lo, hi) = t.iter().flatten().fold(
                            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
                            |(l, h), p| (l.min(*p), h.max(*p)),
                        );
                        if (hi - lo).max_element() > room {
                            continue;
                        }
                    }
                    out.masks.push(pack::mask(&t, grow, settings.packing));
                    out.tris.push(t);
                    out.angles.push(angle);
                }
            }
            out
        })
        .collect();
    // Tallest first (then the original order, for determinism).
    let mut order: Vec<usize> = (0..charts.len()).collect();
    order.sort_by_key(|&i| {
        let m = &prepared[i].masks[0];
        (std::cmp::Reverse(m.width.min(m.height)), std::cmp::Reverse(m.texels), i)
    });
    let total: u64 = prepared.iter().map(|p| p.masks[0].texels).sum();
    let widest = prepared
        .iter()
        .map(|p| p.masks[0].width.min(p.masks[1].width))
        .max()
        .unwrap_or(1);
    let base = ((total as f64 / 0.9).sqrt().ceil() as u32).max(widest).min(max);
    // A few page widths; keep the one with the fewest texels in all.
    // (page, x, y, orientation index into `Prepared::masks`) per chart.
    type Places = Vec<(u32, u32, u32, usize)>;
    // The widths are packed in parallel; the first with the fewest texels
    // wins, whatever the thread count.
    struct Input<'a> {
        prepared: &'a [Prepared],
        order: &'a [usize],
        widest: u32,
        max: u32,
    }
    fn try_width(factor: f64, base: u32, input: &Input) -> Result<(u64, Vec<Page>, Places), AtlasError> {
        let Input {
            prepared,
            order,
            widest,
            max,
        } = *input;
        let width = (((base as f64 * factor).ceil() as u32).max(widest).min(max)).div_ceil(4) * 4;
        let width = width.min(max);
        let mut pages: Vec<pack::Page> = vec![pack::Page::new(width, max)];
        let mut places = vec![(0u32, 0u32, 0u32, 0usize); prepared.len()];
        // Per chart size (its mask's shorter and longer side, on a 1.25×
        // scale), the row the last chart of that size went to on the
        // current page: the search for the next starts there (as xatlas's
        // brute-force packer keeps start positions per size bucket).
        let mut from: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
        let bucket = |m: &pack::Mask| {
            let b = |v: u32| ((v.max(1) as f64).ln() / 1.25f64.ln()).floor() as u32;
            (b(m.width.min(m.height)), b(m.width.max(m.height)))
        };
        for &i in order {
            let p = &prepared[i];
            let key = bucket(&p.masks[0]);
            let mut placed = false;
            // The current (last) page first, then a fresh one.
            for attempt in 0..2 {
                let page = pages.len() - 1;
                // The turn whose top ends lowest, then the lowest, then the
                // leftmost place; turns that cannot end lower are not searched.
                let mut choice: Option<(u32, u32, u32, usize)> = None; // (top, y, x, orientation)
                for (q, m) in p.masks.iter().enumerate() {
                    let limit = choice.map_or(max, |c| c.0);
                    let start = from.get(&key).copied().unwrap_or(0);
                    if let Some((x, y)) = pages[page].best(m, start, limit) {
                        let c = (y + m.height, y, x, q);
                        if choice.is_none_or(|b| c < b) {
                            choice = Some(c);
                        }
                    }
                }
                if let Some((_, y, x, q)) = choice {
                    pages[page].place(&p.masks[q], x, y);
                    places[i] = (page as u32, x, y, q);
                    from.insert(key, y);
                    placed = true;
                    break;
                }
                if attempt == 0 {
                    pages.push(pack::Page::new(width, max));
                    from.clear();
                }
            }
            if !placed {
                return Err(AtlasError::Settings(format!(
                    "a chart of {}×{} texels does not fit a {max}-texel page",
                    p.masks[0].width, p.masks[0].height
                )));
            }
        }
        let sizes: Vec<Page> = pages
            .iter()
            .map(|h| Page {
                width,
                height: (h.height().div_ceil(4) * 4).clamp(4, max),
            })
            .collect();
        let texels: u64 = sizes.iter().map(|p| p.width as u64 * p.height as u64).sum();
        Ok((texels, sizes, places))
    }
    // Bottom-left fill at four widths, every orientation. Where charts are
    // few, the width decides more (a few large charts fill a row or not):
    // twelve widths. The first layout with the fewest texels wins.
    let mut jobs: Vec<f64> = Vec::new();
    if few {
        for k in 0..12 {
            let f = 0.6 + k as f64 / 11.0;
            jobs.push(f);
        }
    } else {
        // (Six widths measured within 0.2% of these four on Sponza and
        // the 2CylinderEngine.)
        jobs.extend([1.0, 0.8, 1.25, 0.9]);
    }
    let input = Input {
        prepared: &prepared,
        order: &order,
        widest,
        max,
    };
    let tried = jobs
        .into_par_iter()
        .map(|factor| try_width(factor, base, &input))
        .collect::<Result<Vec<_>, _>>()?;
    let mut best = None;
    for t in tried {
        if best.as_ref().is_none_or(|b: &(u64, Vec<Page>, Places)| t.0 < b.0) {
            best = Some(t);
        }
    }
    let (_, pages, places) = best.expect("at least one width tried");
    let placed = charts
        .into_iter()
        .enumerate()
        .map(|(i, c)| {
            let (page, x, y, q) = places[i];
            let p = &prepared[i];
            let size = pages[page as usize];
            let shift = p.masks[q].shift + DVec2::new(x as f64, y as f64);
            let uvs = p.tris[q]
                .iter()
                .map(|t| {
                    t.map(|v| {
                        let w = v + shift;
                        [(w.x / size.width as f64) as f32, (w.y / size.height as f64) as f32]
                    })
                })
                .collect();
            PlacedChart {
                page,
                faces: c.faces,
                uvs,
                rotation: p.angles[q],
                distortion: c.distortion,
            }
        })
        .collect();
    Ok(Atlas {
        pages,
        charts: placed,
        texels_per_unit: settings.texels_per_unit,
        gutter: settings.gutter,
    })
}

impl Atlas {
    /// Texel-space triangles of a chart on its page.
    pub fn texel_triangles(&self, chart: usize) -> Vec<[DVec2; 3]> {
        let c = &self.charts[chart];
        let size = self.pages[c.page as usize];
        let s = DVec2::new(size.width as f64, size.height as f64);
        c.uvs
            .iter()
            .map(|t| t.map(|p| DVec2::new(p[0] as f64, p[1] as f64) * s))
            .collect()
    }

    /// Per page, the chart owning each texel (conservative coverage), or
    /// `u32::MAX`; a texel touched by two charts is an error.
    pub fn owners(&self) -> Result<Vec<Vec<u32>>, AtlasError> {
        let mut owners: Vec<Vec<u32>> = self
            .pages
            .iter()
            .map(|p| vec![u32::MAX; p.width as usize * p.height as usize])
            .collect();
        for ci in 0..self.charts.len() {
            let page = self.charts[ci].page as usize;
            let size = self.pages[page];
            let mut clash = None;
            for t in self.texel_triangles(ci) {
                conservative_texels(t, size.width, size.height, |x, y| {
                    let o = &mut owners[page][(y * size.width + x) as usize];
                    if *o != u32::MAX && *o != ci as u32 {
                        clash = Some((x, y, *o));
                    }
                    *o = ci as u32;
                });
            }
            if let Some((x, y, o)) = clash {
                return Err(AtlasError::Check(format!(
                    "charts {o} and {ci} both touch texel ({x}, {y}) of page {page}"
                )));
            }
        }
        Ok(owners)
    }

    /// The validators: every UV inside its page; no two triangles of a page
    /// overlapping (exactly, on the stored `f32` UVs) and none flipped,
    /// slivers under [`ROUNDED_FLAT_AREA`] aside;
    /// at least `settings.gutter` empty texels between two charts.
    pub fn check(&self, settings: &AtlasSettings) -> Result<(), AtlasError> {
        for (ci, c) in self.charts.iter().enumerate() {
            if c.page as usize >= self.pages.len() {
                return Err(AtlasError::Check(format!(
                    "chart {ci} is on page {} of {}",
                    c.page,
                    self.pages.len()
                )));
            }
            for t in &c.uvs {
                for p in t {
                    if !(p[0] >= 0.0 && p[0] <= 1.0 && p[1] >= 0.0 && p[1] <= 1.0) {
                        return Err(AtlasError::Check(format!("chart {ci} has a UV {p:?} outside its page")));
                    }
                }
            }
        }
        for page in 0..self.pages.len() {
            let mut tris = Vec::new();
            let mut which = Vec::new();
            for (ci, c) in self.charts.iter().enumerate() {
                if c.page as usize == page {
                    for (k, t) in self.texel_triangles(ci).into_iter().enumerate() {
                        // Charts are valid in f64; storing UVs as f32 can
                        // collapse, flip or push over its neighbour a sliver
                        // whose UV height is a few ulps. Such a triangle
                        // covers no measurable area and is left out of the
                        // overlap test; any larger flip is an error.
                        let area2 = (t[1] - t[0]).perp_dot(t[2] - t[0]);
                        if area2.abs() <= 2.0 * ROUNDED_FLAT_AREA {
                            continue;
                        }
                        if validate::orientation(t[0], t[1], t[2]) < 0.0 {
                            return Err(AtlasError::Check(format!(
                                "chart {ci} face {} is flipped (area {:.3e} texels²)",
                                c.faces[k],
                                area2 / 2.0
                            )));
                        }
                        tris.push(t);
                        which.push((ci, c.faces[k]));
                    }
                }
            }
            // Exact on the stored values; an overlap of ulp size (a sliver
            // pushed over its neighbour by f32 rounding: the charts were
            // tested exactly in f64) is tolerated up to ROUNDED_FLAT_AREA.
            let pairs = validate::overlapping_pairs(&tris, usize::MAX);
            let bad = pairs
                .iter()
                .find(|&&(a, b)| validate::overlap_area(tris[a as usize], tris[b as usize]) > ROUNDED_FLAT_AREA);
            if let Some(&(a, b)) = bad {
                let (ca, fa) = which[a as usize];
                let (cb, fb) = which[b as usize];
                let area = |i: u32| {
                    let t = tris[i as usize];
                    (t[1] - t[0]).perp_dot(t[2] - t[0]) / 2.0
                };
                return Err(AtlasError::Check(format!(
                    "page {page}: face {fa} (chart {ca}, {:.3e} texels²) and face {fb} (chart {cb}, {:.3e} texels²) overlap",
                    area(a),
                    area(b)
                )));
            }
        }
        let owners = self.owners()?;
        let g = settings.gutter as i64;
        for (page, own) in owners.iter().enumerate() {
            let size = self.pages[page];
            let (w, h) = (size.width as i64, size.height as i64);
            for y in 0..h {
                for x in 0..w {
                    let o = own[(y * w + x) as usize];
                    if o == u32::MAX {
                        continue;
                    }
                    for yy in (y - g).max(0)..=(y + g).min(h - 1) {
                        for xx in (x - g).max(0)..=(x + g).min(w - 1) {
                            let p = own[(yy * w + xx) as usize];
                            if p != u32::MAX && p != o {
                                return Err(AtlasError::Check(format!(
                                    "page {page}: charts {o} and {p} are closer than the {} texel gutter at ({x}, {y})",
                                    settings.gutter
                                )));
                            }
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Charts, pages, utilization and distortion.
    pub fn stats(&self) -> AtlasStats {
        let sizes: Vec<(u32, u32)> = self.pages.iter().map(|p| (p.width, p.height)).collect();
        let (texels, covered, padded) = coverage(
            &sizes,
            (0..self.charts.len()).flat_map(|ci| {
                let page = self.charts[ci].page as usize;
                self.texel_triangles(ci).into_iter().map(move |t| (page, t))
            }),
            self.gutter.div_ceil(2),
        );
        let area: f64 = self.charts.iter().map(|c| c.distortion.area_3d).sum();
        let (mut l2, mut angle, mut inf) = (0.0, 0.0, 0.0f64);
        for c in &self.charts {
            let d = c.distortion;
            if d.area_3d > 0.0 {
                l2 += d.area_3d * d.stretch_l2 * d.stretch_l2;
                angle += d.area_3d * d.angle;
            }
            inf = inf.max(d.stretch_inf);
        }
        AtlasStats {
            charts: self.charts.len(),
            single_triangle_charts: self.charts.iter().filter(|c| c.faces.len() == 1).count(),
            pages: self.pages.len(),
            texels,
            utilization: if texels > 0 {
                covered as f64 / texels as f64
            } else {
                0.0
            },
            padded_utilization: if texels > 0 { padded as f64 / texels as f64 } else { 0.0 },
            stretch_l2: if area > 0.0 { (l2 / area).sqrt() } else { 1.0 },
            stretch_inf: inf,
            angle: if area > 0.0 { angle / area } else { 1.0 },
            rounded_flat: (0..self.charts.len())
                .flat_map(|ci| self.texel_triangles(ci))
                .filter(|t| ((t[1] - t[0]).perp_dot(t[2] - t[0])).abs() <= 2.0 * ROUNDED_FLAT_AREA)
                .count(),
        }
    }
}

/// How much of some pages triangles cover: page texels, the texels some
/// triangle touches (conservatively), and those grown by `grow` texels on
/// every side (a square dilation; the way xatlas counts utilization, its
/// chart images including their padding). Triangles are (page, texel-space
/// corners); a page index out of range is skipped.
pub fn coverage(pages: &[(u32, u32)], tris: impl Iterator<Item = (usize, [DVec2; 3])>, grow: u32) -> (u64, u64, u64) {
    let mut grids: Vec<Vec<bool>> = pages
        .iter()
        .map(|&(w, h)| vec![false; w as usize * h as usize])
        .collect();
    for (p, t) in tris {
        let Some(&(w, h)) = pages.get(p) else { continue };
        let g = &mut grids[p];
        conservative_texels(t, w, h, |x, y| g[(y * w + x) as usize] = true);
    }
    let texels = pages.iter().map(|&(w, h)| w as u64 * h as u64).sum();
    let covered = grids.iter().flatten().filter(|&&b| b).count() as u64;
    let g = grow as usize;
    let mut grown = 0u64;
    for (grid, &(w, h)) in grids.iter().zip(pages) {
        let (w, h) = (w as usize, h as usize);
        let mut rows = vec![false; grid.len()];
        for y in 0..h {
            for x in 0..w {
                if grid[y * w + x] {
                    rows[y * w + x.saturating_sub(g)..=y * w + (x + g).min(w - 1)].fill(true);
                }
            }
        }
        for x in 0..w {
            let mut last_set: Option<usize> = None;
            for y in 0..h + g {
                if y < h && rows[y * w + x] {
                    last_set = Some(y);
                }
                // Row y - g is covered when a set row lies within g of it.
                if y >= g {
                    let r = y - g;
                    let near = last_set.is_some_and(|l| l + g >= r);
                    if near && r < h {
                        grown += 1;
                    }
                }
            }
        }
    }
    (texels, covered, grown)
}

/// The density that spreads a budget of `texels` evenly over `area` world
/// units² at an expected utilization (§5.3).
pub fn density_for_budget(area: f64, texels: u64, utilization: f64) -> f64 {
    (texels as f64 * utilization.clamp(0.05, 1.0) / area.max(1e-30)).sqrt()
}
