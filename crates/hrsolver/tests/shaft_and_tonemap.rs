//! Shaft culling never culls a box that blocks a segment between the two
//! elements; tone mapping's key and white point behave as documented.

use glam::DVec3;
use hrsolver::shaft::{Box3, Cap, Shaft, ShaftTest};
use hrsolver::tonemap::{linear_to_srgb, luminance, Reinhard};

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn v(&mut self, scale: f64) -> DVec3 {
        DVec3::new(self.f(), self.f(), self.f()) * scale
    }
    fn boxed(&mut self, scale: f64, size: f64) -> Box3 {
        let c = self.v(scale);
        let h = self.v(size);
        Box3 { min: c - h, max: c + h }
    }
}

fn segment_hits_box(a: DVec3, b: DVec3, c: &Box3) -> bool {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..3 {
        if d[k].abs() < 1e-300 {
            if a[k] < c.min[k] || a[k] > c.max[k] {
                return false;
            }
            continue;
        }
        let (mut lo, mut hi) = ((c.min[k] - a[k]) / d[k], (c.max[k] - a[k]) / d[k]);
        if lo > hi {
            std::mem::swap(&mut lo, &mut hi);
        }
        t0 = t0.max(lo);
        t1 = t1.min(hi);
        if t0 > t1 {
            return false;
        }
    }
    true
}

fn point_in(b: &Box3, r: &mut Rng) -> DVec3 {
    b.min + (b.max - b.min) * DVec3::new(r.f(), r.f(), r.f())
}

#[test]
fn culled_boxes_never_block_a_segment_between_the_boxes() {
    let mut rng = Rng(1);
    let (mut outside, mut overlaps) = (0, 0);
    for _ in 0..2000 {
        let a = rng.boxed(10.0, 1.5);
        let b = rng.boxed(10.0, 1.5);
        let shaft = Shaft::new(a, b, &[]);
        for _ in 0..20 {
            let c = rng.boxed(10.0, 0.8);
            if shaft.test(&c) == ShaftTest::Outside {
                outside += 1;
                for _ in 0..50 {
                    let (p, q) = (point_in(&a, &mut rng), point_in(&b, &mut rng));
                    assert!(
                        !segment_hits_box(p, q, &c),
                        "culled box {c:?} blocks a segment between {a:?} and {b:?}"
                    );
                }
            } else {
                overlaps += 1;
            }
        }
    }
    // The test must exercise both answers, and the planes must cull more
    // than the bounding box alone would.
    assert!(
        outside > 5000 && overlaps > 2000,
        "{outside} outside, {overlaps} overlapping"
    );
}

#[test]
fn planes_cull_boxes_the_union_box_keeps() {
    // Two small boxes at opposite corners of a large union box: a box at a
    // third corner is inside the union box but outside the shaft.
    let a = Box3 {
        min: DVec3::ZERO,
        max: DVec3::ONE,
    };
    let b = Box3 {
        min: DVec3::splat(9.0),
        max: DVec3::splat(10.0),
    };
    let shaft = Shaft::new(a, b, &[]);
    assert!(shaft.plane_count() > 0);
    let corner = Box3 {
        min: DVec3::new(9.0, 0.0, 0.0),
        max: DVec3::new(10.0, 1.0, 1.0),
    };
    assert_eq!(shaft.test(&corner), ShaftTest::Outside);
    let middle = Box3 {
        min: DVec3::splat(4.5),
        max: DVec3::splat(5.5),
    };
    assert_eq!(shaft.test(&middle), ShaftTest::Overlaps);
}

#[test]
fn caps_cull_what_lies_behind_planar_elements() {
    // Two facing unit squares z = 0 (up) and z = 2 (down); a box just
    // behind the lower square, inside the union box of slightly thick boxes.
    let a = Box3 {
        min: DVec3::new(0.0, 0.0, -0.5),
        max: DVec3::new(1.0, 1.0, 0.0),
    };
    let b = Box3 {
        min: DVec3::new(0.0, 0.0, 2.0),
        max: DVec3::new(1.0, 1.0, 2.5),
    };
    let behind = Box3 {
        min: DVec3::new(0.4, 0.4, -0.4),
        max: DVec3::new(0.6, 0.6, -0.1),
    };
    assert_eq!(Shaft::new(a, b, &[]).test(&behind), ShaftTest::Overlaps);
    let caps = [
        Cap {
            point: DVec3::ZERO,
            normal: DVec3::Z,
        },
        Cap {
            point: DVec3::new(0.0, 0.0, 2.0),
            normal: -DVec3::Z,
        },
    ];
    let capped = Shaft::new(a, b, &caps);
    assert_eq!(capped.test(&behind), ShaftTest::Outside);
    let between = Box3 {
        min: DVec3::new(0.4, 0.4, 0.9),
        max: DVec3::new(0.6, 0.6, 1.1),
    };
    assert_eq!(capped.test(&between), ShaftTest::Overlaps);
    // A cap is ignored when the other element is not entirely in front of it.
    let tilted = [Cap {
        point: DVec3::new(0.0, 0.0, 2.2),
        normal: DVec3::Z,
    }];
    assert_eq!(Shaft::new(a, b, &tilted).test(&between), ShaftTest::Overlaps);
}

#[test]
fn reinhard_maps_the_key_and_the_white_point() {
    let colours: Vec<DVec3> = (0..100).map(|i| DVec3::splat(0.01 * 1.1f64.powi(i))).collect();
    let mapped = Reinhard::default().map(&colours, None);
    // Monotone, in [0, 1], the brightest exactly white.
    for w in mapped.windows(2) {
        assert!(luminance(w[1]) >= luminance(w[0]));
    }
    assert!((luminance(*mapped.last().unwrap()) - 1.0).abs() < 1e-9);
    // A uniform image maps to the key's display value a(1 + a/w²)/(1 + a).
    let flat = vec![DVec3::splat(123.0); 10];
    let m = Reinhard {
        key: 0.18,
        white: Some(1e9),
    }
    .map(&flat, None);
    assert!((luminance(m[0]) - 0.18 / 1.18).abs() < 1e-6, "{}", luminance(m[0]));
    // Scale invariance: multiplying the scene by 1e6 changes nothing.
    let scaled: Vec<DVec3> = colours.iter().map(|c| *c * 1e6).collect();
    let m2 = Reinhard::default().map(&scaled, None);
    for (x, y) in mapped.iter().zip(&m2) {
        assert!((*x - *y).abs().max_element() < 1e-9);
    }
    // Black and non-finite inputs stay black.
    let odd = Reinhard::default().map(&[DVec3::ZERO, DVec3::splat(f64::NAN), DVec3::ONE], None);
    assert_eq!(odd[0], DVec3::ZERO);
    assert_eq!(odd[1], DVec3::ZERO);
    assert!((linear_to_srgb(0.5) - 0.7354).abs() < 1e-3);
    assert_eq!(
        Reinhard::default().map_srgb8(&[DVec3::ONE], None),
        vec![[255, 255, 255]]
    );
}
