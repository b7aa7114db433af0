//! Segmentation, LSCM, packing and the exact validators.

use atlas::{pack, segment, AtlasSettings, Chart, ChartLimits, ChartRejected, Packing};
use facecluster::FaceClusters;
use glam::{DVec2, Vec3};

fn grid(n: u32, f: impl Fn(f32, f32) -> Vec3) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    for y in 0..=n {
        for x in 0..=n {
            p.push(f(x as f32 / n as f32, y as f32 / n as f32));
        }
    }
    let mut t = Vec::new();
    for y in 0..n {
        for x in 0..n {
            let v = y * (n + 1) + x;
            t.push([v, v + 1, v + n + 2]);
            t.push([v, v + n + 2, v + n + 1]);
        }
    }
    (p, t)
}

/// A UV sphere, poles welded (closed).
fn sphere(n: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let (mut p, t) = grid(n, |u, v| {
        let (th, ph) = (u * std::f32::consts::TAU, v * std::f32::consts::PI);
        Vec3::new(ph.sin() * th.cos(), ph.sin() * th.sin(), -ph.cos())
    });
    // Weld the seam and the poles by exact positions.
    for q in &mut p {
        *q = Vec3::new(
            (q.x * 1e5).round() / 1e5,
            (q.y * 1e5).round() / 1e5,
            (q.z * 1e5).round() / 1e5,
        );
        if q.x == -0.0 {
            q.x = 0.0;
        }
        if q.y == -0.0 {
            q.y = 0.0;
        }
    }
    let t: Vec<[u32; 3]> = t
        .into_iter()
        .filter(|f| {
            let [a, b, c] = f.map(|i| p[i as usize]);
            (b - a).cross(c - a).length() > 1e-9
        })
        .collect();
    (p, t)
}

fn clusters(p: &[Vec3], t: &[[u32; 3]]) -> FaceClusters {
    FaceClusters::build(p, t, None, &Default::default()).unwrap()
}

#[test]
fn a_flat_grid_is_one_isometric_chart() {
    let (p, t) = grid(20, |u, v| Vec3::new(u * 3.0, v * 2.0, 0.0));
    let c = clusters(&p, &t);
    let charts = segment(&p, &t, &c, &ChartLimits::default());
    assert_eq!(charts.len(), 1);
    let d = charts[0].distortion;
    assert!(
        (d.stretch_l2 - 1.0).abs() < 1e-6 && (d.angle - 1.0).abs() < 1e-6,
        "{d:?}"
    );
    let s = AtlasSettings {
        texels_per_unit: 50.0,
        ..Default::default()
    };
    let a = pack(charts, &s).unwrap();
    a.check(&s).unwrap();
    let st = a.stats();
    // 150 × 100 texels of chart: nearly all of the page.
    assert!(st.utilization > 0.85, "{st:?}");
}

#[test]
fn a_sphere_is_cut_into_a_few_valid_charts() {
    let (p, t) = sphere(48);
    let c = clusters(&p, &t);
    let limits = ChartLimits::default();
    // The closed root is never a chart.
    assert_eq!(
        Chart::parameterize(&p, &t, &(0..t.len() as u32).collect::<Vec<_>>(), &limits),
        Err(ChartRejected::Topology)
    );
    let charts = segment(&p, &t, &c, &limits);
    let faces: usize = charts.iter().map(|c| c.faces.len()).sum();
    assert_eq!(faces, t.len(), "every face in exactly one chart");
    assert!(charts.len() >= 2 && charts.len() <= 40, "{} charts", charts.len());
    for ch in &charts {
        assert!(ch.distortion.stretch_l2 <= limits.max_stretch, "{:?}", ch.distortion);
    }
    let s = AtlasSettings {
        texels_per_unit: 40.0,
        ..Default::default()
    };
    let a = pack(charts, &s).unwrap();
    a.check(&s).unwrap();
    let st = a.stats();
    assert!(st.utilization > 0.5, "{st:?}");
}

#[test]
fn an_open_tube_is_rejected_and_split() {
    let (mut p, t) = grid(24, |u, v| {
        let th = u * std::f32::consts::TAU;
        Vec3::new(th.cos(), th.sin(), v * 2.0)
    });
    for q in &mut p {
        q.x = (q.x * 1e5).round() / 1e5;
        q.y = (q.y * 1e5).round() / 1e5;
    }
    // An annulus (genus 0, two boundaries) passes the topology test, but
    // its conformal map folds over: rejected by the exact flip test.
    let all: Vec<u32> = (0..t.len() as u32).collect();
    assert_eq!(
        Chart::parameterize(&p, &t, &all, &ChartLimits::default()),
        Err(ChartRejected::Flipped)
    );
    let charts = segment(&p, &t, &clusters(&p, &t), &ChartLimits::default());
    assert!(charts.len() >= 2 && charts.len() <= 8, "{}", charts.len());
}

#[test]
fn charts_stop_at_vertex_splits_on_creases() {
    // Two quads folded at 90°, their shared edge's vertices duplicated.
    let p = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(1.0, 1.0, 1.0),
        Vec3::new(0.0, 1.0, 1.0),
    ];
    let t = vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]];
    let all = [0, 1, 2, 3];
    let welded = ChartLimits::default();
    assert!(
        Chart::parameterize(&p, &t, &all, &welded).is_ok(),
        "welded: one chart over the fold"
    );
    let split = ChartLimits {
        weld_crease_deg: 30.0,
        ..Default::default()
    };
    assert_eq!(Chart::parameterize(&p, &t, &all, &split), Err(ChartRejected::Topology));
    let charts = segment(&p, &t, &clusters(&p, &t), &split);
    assert_eq!(charts.len(), 2, "one chart per side of the split");
    // Fold the second quad only 10° up: under 30°, the split is welded.
    let (c, s) = (10f32.to_radians().cos(), 10f32.to_radians().sin());
    let mut p = p;
    p[6] = Vec3::new(1.0, 1.0 + c, s);
    p[7] = Vec3::new(0.0, 1.0 + c, s);
    assert!(
        Chart::parameterize(&p, &t, &all, &split).is_ok(),
        "a gentle fold is welded"
    );
    let index_only = ChartLimits {
        weld_crease_deg: 0.0,
        ..Default::default()
    };
    assert_eq!(
        Chart::parameterize(&p, &t, &all, &index_only),
        Err(ChartRejected::Topology)
    );
}

#[test]
fn a_curved_cap_stays_conformal() {
    // A spherical cap of 60°: LSCM keeps angles, stretch is mild.
    let (p, t) = grid(30, |u, v| {
        let (a, b) = ((u - 0.5) * 1.0, (v - 0.5) * 1.0);
        Vec3::new(a.sin(), b.sin(), (1.0 - a.sin().powi(2) - b.sin().powi(2)).sqrt())
    });
    let all: Vec<u32> = (0..t.len() as u32).collect();
    let ch = Chart::parameterize(&p, &t, &all, &ChartLimits::default()).unwrap();
    assert!(ch.distortion.angle < 1.05, "{:?}", ch.distortion);
    assert!(ch.distortion.stretch_l2 < 1.1, "{:?}", ch.distortion);
}

#[test]
fn shape_packing_beats_rectangles_on_l_shaped_charts() {
    // Many L-shaped charts: rectangles waste the notch, shapes fill it.
    let mut charts = Vec::new();
    for k in 0..60 {
        let s = 1.0 + (k % 7) as f64 * 0.3;
        let q = |x: f64, y: f64| DVec2::new(x * s, y * s);
        let uvs = vec![
            [q(0.0, 0.0), q(3.0, 0.0), q(3.0, 1.0)],
            [q(0.0, 0.0), q(3.0, 1.0), q(1.0, 1.0)],
            [q(0.0, 0.0), q(1.0, 1.0), q(1.0, 3.0)],
            [q(0.0, 0.0), q(1.0, 3.0), q(0.0, 3.0)],
        ];
        charts.push(Chart {
            faces: (0..4).map(|f| f + 4 * k).collect(),
            uvs,
            distortion: Default::default(),
        });
    }
    let mut util = Vec::new();
    for packing in [Packing::Shapes, Packing::Rectangles] {
        let s = AtlasSettings {
            texels_per_unit: 8.0,
            gutter: 2,
            packing,
            ..Default::default()
        };
        let a = pack(charts.clone(), &s).unwrap();
        a.check(&s).unwrap();
        util.push(a.stats().texels);
    }
    assert!(
        (util[0] as f64) < 0.9 * util[1] as f64,
        "shapes {} vs rectangles {} texels",
        util[0],
        util[1]
    );
}

#[test]
fn gutters_and_pages_hold_for_every_gutter_and_small_pages() {
    let (p, t) = sphere(24);
    let charts = segment(&p, &t, &clusters(&p, &t), &ChartLimits::default());
    for gutter in [0, 1, 3, 6] {
        let s = AtlasSettings {
            texels_per_unit: 60.0,
            gutter,
            max_page_size: 128,
            ..Default::default()
        };
        let a = pack(charts.clone(), &s).unwrap();
        a.check(&s).unwrap();
        assert!(a.pages.len() > 1, "gutter {gutter}: {} pages", a.pages.len());
        assert!(a.pages.iter().all(|p| p.width <= 128 && p.height <= 128));
    }
}

#[test]
fn the_validators_catch_overlaps_pages_and_gutters() {
    let (p, t) = grid(4, |u, v| Vec3::new(u, v, 0.0));
    let mut charts = Vec::new();
    for f in 0..t.len() as u32 {
        charts.push(Chart::parameterize(&p, &t, &[f], &ChartLimits::default()).unwrap());
    }
    let s = AtlasSettings {
        texels_per_unit: 32.0,
        gutter: 2,
        ..Default::default()
    };
    let a = pack(charts, &s).unwrap();
    a.check(&s).unwrap();
    let mut bad = a.clone();
    bad.charts[1].uvs = bad.charts[0].uvs.clone();
    assert!(bad.check(&s).is_err(), "a copied chart overlaps");
    let mut bad = a.clone();
    bad.charts[0].uvs[0][0][0] = 1.5;
    assert!(bad.check(&s).unwrap_err().to_string().contains("outside its page"));
    let tighter = AtlasSettings { gutter: 8, ..s };
    assert!(a.check(&tighter).unwrap_err().to_string().contains("gutter"));
}

#[test]
fn extreme_scales_and_slivers() {
    for scale in [1e-6f32, 1.0, 1e6] {
        let (p, t) = grid(10, |u, v| {
            Vec3::new(u * scale, v * scale * 1e-3, (u * 3.0).sin() * scale * 0.1)
        });
        let charts = segment(&p, &t, &clusters(&p, &t), &ChartLimits::default());
        let s = AtlasSettings {
            texels_per_unit: 200.0 / scale as f64,
            ..Default::default()
        };
        let a = pack(charts, &s).unwrap();
        a.check(&s).unwrap_or_else(|e| panic!("scale {scale}: {e}"));
    }
    // A fan of slivers: aspect up to 1e5.
    let mut p = vec![Vec3::ZERO];
    let mut t = Vec::new();
    for k in 0..=200 {
        let a = k as f32 * 1e-5;
        p.push(Vec3::new(a.cos(), a.sin(), 0.0));
        if k > 0 {
            t.push([0, k, k + 1]);
        }
    }
    let charts = segment(&p, &t, &clusters(&p, &t), &ChartLimits::default());
    assert_eq!(charts.len(), 1);
    let s = AtlasSettings {
        texels_per_unit: 100.0,
        ..Default::default()
    };
    pack(charts, &s).unwrap().check(&s).unwrap();
}

#[test]
fn the_page_check_tolerates_only_ulp_size_slivers() {
    // One 64 × 64 page, one chart: a big triangle and a sliver lying over
    // its edge by `h` texels (as f32 rounding can leave a sliver whose UV
    // height is a few ulps).
    let uv = |x: f32, y: f32| [x / 64.0, y / 64.0];
    let chart = |h: f32| atlas::PlacedChart {
        page: 0,
        faces: vec![0, 1],
        uvs: vec![
            [uv(10.0, 10.0), uv(50.0, 10.0), uv(10.0, 50.0)],
            [uv(20.0, 10.0 + h), uv(21.0, 10.0 - 0.1 * h), uv(22.0, 10.0 + h)],
        ],
        rotation: 0.0,
        distortion: Default::default(),
    };
    let atlas_with = |h: f32| atlas::Atlas {
        pages: vec![atlas::Page { width: 64, height: 64 }],
        charts: vec![chart(h)],
        texels_per_unit: 1.0,
        gutter: 2,
    };
    let s = AtlasSettings::default();
    // Area about h texels²: 1e-5 is an ulp-size sliver, 0.5 a real overlap.
    let tiny = atlas_with(1e-5);
    tiny.check(&s).unwrap();
    assert_eq!(tiny.stats().rounded_flat, 1);
    let err = atlas_with(0.5).check(&s).unwrap_err().to_string();
    assert!(err.contains("overlap"), "{err}");
}

#[test]
fn bad_settings_are_errors() {
    for s in [
        AtlasSettings {
            texels_per_unit: 0.0,
            ..Default::default()
        },
        AtlasSettings {
            texels_per_unit: f64::NAN,
            ..Default::default()
        },
        AtlasSettings {
            max_page_size: 4,
            ..Default::default()
        },
    ] {
        assert!(pack(Vec::new(), &s).is_err());
    }
}

#[test]
fn the_atlas_does_not_depend_on_the_thread_count() {
    let (p, t) = sphere(40);
    let c = clusters(&p, &t);
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let charts = segment(&p, &t, &c, &ChartLimits::default());
                pack(charts, &AtlasSettings::default()).unwrap()
            })
    };
    assert_eq!(run(1), run(2));
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
    #[test]
    fn random_height_fields_always_give_valid_atlases(
        seed in 0u32..10_000, n in 3u32..14, amp in 0.0f32..3.0, density in 4.0f64..80.0, gutter in 0u32..4
    ) {
        let h = |u: f32, v: f32| ((u * 7.0 + seed as f32).sin() * (v * 5.0 - seed as f32 * 0.3).cos()) * amp;
        let (p, t) = grid(n, |u, v| Vec3::new(u, v, h(u, v)));
        let charts = segment(&p, &t, &clusters(&p, &t), &ChartLimits::default());
        let faces: usize = charts.iter().map(|c| c.faces.len()).sum();
        proptest::prop_assert_eq!(faces, t.len());
        let s = AtlasSettings { texels_per_unit: density, gutter, max_page_size: 256, ..Default::default() };
        let a = pack(charts, &s).unwrap();
        a.check(&s).unwrap();
    }
}

#[test]
fn small_charts_fill_the_hole_of_a_ring() {
    // A square ring 10 wide with a 6 × 6 hole, and sixteen unit squares:
    // bottom-left fill puts squares in the hole, which a horizon (each
    // chart resting on the highest texel below it) cannot reach.
    let o = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)].map(|(x, y)| DVec2::new(x, y));
    let i = [(2.0, 2.0), (8.0, 2.0), (8.0, 8.0), (2.0, 8.0)].map(|(x, y)| DVec2::new(x, y));
    let mut uvs = Vec::new();
    for k in 0..4 {
        let n = (k + 1) % 4;
        uvs.push([o[k], o[n], i[n]]);
        uvs.push([o[k], i[n], i[k]]);
    }
    let mut charts = vec![Chart {
        faces: (0..8).collect(),
        uvs,
        distortion: Default::default(),
    }];
    for k in 0..16u32 {
        let q = |x: f64, y: f64| DVec2::new(x, y);
        charts.push(Chart {
            faces: vec![8 + 2 * k, 9 + 2 * k],
            uvs: vec![
                [q(0.0, 0.0), q(1.0, 0.0), q(1.0, 1.0)],
                [q(0.0, 0.0), q(1.0, 1.0), q(0.0, 1.0)],
            ],
            distortion: Default::default(),
        });
    }
    let s = AtlasSettings {
        texels_per_unit: 4.0,
        gutter: 2,
        ..Default::default()
    };
    let a = pack(charts.clone(), &s).unwrap();
    a.check(&s).unwrap();
    let bounds = |ci: usize| {
        a.texel_triangles(ci).iter().flatten().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(l, h), p| (l.min(*p), h.max(*p)),
        )
    };
    let (lo, hi) = bounds(0);
    // The hole, in texels: the ring's middle 60% on each axis.
    let (hole_lo, hole_hi) = (lo + (hi - lo) * 0.2, lo + (hi - lo) * 0.8);
    let inside = (1..17)
        .filter(|&ci| {
            let (l, h) = bounds(ci);
            a.charts[ci].page == a.charts[0].page && l.cmpge(hole_lo).all() && h.cmple(hole_hi).all()
        })
        .count();
    assert!(inside >= 4, "{inside} squares in the ring's hole");
    // Packed as rectangles, nothing goes in the hole.
    let rect = AtlasSettings {
        packing: Packing::Rectangles,
        ..s
    };
    let r = pack(charts, &rect).unwrap();
    r.check(&rect).unwrap();
    assert!(
        a.stats().texels < r.stats().texels,
        "shapes {} texels, rectangles {}",
        a.stats().texels,
        r.stats().texels
    );
}

#[test]
fn padded_utilization_counts_half_the_gutter_around_each_chart() {
    // One 8 × 8-texel square on a page: its texels, then grown by 2.
    let q = |x: f64, y: f64| DVec2::new(x, y);
    let chart = Chart {
        faces: vec![0, 1],
        uvs: vec![
            [q(0.0, 0.0), q(1.0, 0.0), q(1.0, 1.0)],
            [q(0.0, 0.0), q(1.0, 1.0), q(0.0, 1.0)],
        ],
        distortion: Default::default(),
    };
    let s = AtlasSettings {
        texels_per_unit: 8.0,
        gutter: 4,
        ..Default::default()
    };
    let a = pack(vec![chart], &s).unwrap();
    let st = a.stats();
    let texels = st.texels as f64;
    let covered = (st.utilization * texels).round();
    let padded = (st.padded_utilization * texels).round();
    // A square of side n (conservative coverage) grown by 2 on every side.
    let n = covered.sqrt();
    assert_eq!(n * n, covered, "covered {covered}");
    assert_eq!(padded, (n + 4.0) * (n + 4.0), "covered {covered}, padded {padded}");
    let (t, c, p) = atlas::coverage(
        &[(16, 16)],
        [
            (0, [q(4.0, 4.0), q(8.0, 4.0), q(8.0, 8.0)]),
            (0, [q(4.0, 4.0), q(8.0, 8.0), q(4.0, 8.0)]),
        ]
        .into_iter(),
        0,
    );
    assert_eq!((t, c, p), (256, c, c), "grown by 0 is the coverage itself");
}
