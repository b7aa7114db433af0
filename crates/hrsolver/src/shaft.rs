//! Shaft culling (Haines and Wallace 1991): the convex region swept by all
//! segments between two boxes, optionally capped by the planes of planar
//! elements. A box outside the shaft cannot block any segment between the
//! two elements, so a link whose shaft holds no geometry is fully visible
//! without casting a ray.

use glam::DVec3;

/// An axis-aligned box in double precision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Box3 {
    /// Lower corner.
    pub min: DVec3,
    /// Upper corner.
    pub max: DVec3,
}

impl Box3 {
    /// The empty box (the identity of [`Box3::union`]).
    pub const EMPTY: Box3 = Box3 {
        min: DVec3::INFINITY,
        max: DVec3::NEG_INFINITY,
    };

    /// The box around `points`.
    pub fn around(points: impl IntoIterator<Item = DVec3>) -> Self {
        let mut b = Box3 {
            min: DVec3::splat(f64::INFINITY),
            max: DVec3::splat(f64::NEG_INFINITY),
        };
        for p in points {
            b.min = b.min.min(p);
            b.max = b.max.max(p);
        }
        b
    }

    /// The box around both.
    pub fn union(&self, o: &Box3) -> Box3 {
        Box3 {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// The corner that is largest along `n` (the support point).
    fn support(&self, n: DVec3) -> DVec3 {
        DVec3::select(n.cmpge(DVec3::ZERO), self.max, self.min)
    }
}

/// A plane `n · p = d`; the shaft lies where `n · p ≤ d`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Plane {
    n: DVec3,
    d: f64,
}

/// A cap: a planar element's plane, with the other element in front of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cap {
    /// A point on the element.
    pub point: DVec3,
    /// The element's unit normal, facing the other element.
    pub normal: DVec3,
}

/// The shaft between two boxes.
#[derive(Clone, Debug, PartialEq)]
pub struct Shaft {
    bounds: Box3,
    planes: Vec<Plane>,
}

/// Where a box lies relative to a shaft.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShaftTest {
    /// Entirely outside: it cannot block the link.
    Outside,
    /// It may intersect the shaft.
    Overlaps,
}

impl Shaft {
    /// Builds the shaft between boxes `a` and `b`. `caps` are planes of
    /// planar elements; each is used only when the other box lies entirely in
    /// front of it, so that every segment between the elements stays in front.
    pub fn new(a: Box3, b: Box3, caps: &[Cap]) -> Self {
        let bounds = a.union(&b);
        let mut planes = Vec::new();
        // Which box owns each face of the union: faces are (axis, side),
        // side 0 = min, 1 = max. 0 = a, 1 = b, 2 = both (equal).
        let coord = |bx: &Box3, axis: usize, side: usize| if side == 0 { bx.min[axis] } else { bx.max[axis] };
        let owner = |axis: usize, side: usize| {
            let (ca, cb) = (coord(&a, axis, side), coord(&b, axis, side));
            if ca == cb {
                2
            } else if (side == 1) == (ca > cb) {
                0
            } else {
                1
            }
        };
        for a1 in 0..3 {
            for a2 in (a1 + 1)..3 {
                for s1 in 0..2 {
                    for s2 in 0..2 {
                        let (o1, o2) = (owner(a1, s1), owner(a2, s2));
                        if o1 == 2 || o2 == 2 || o1 == o2 {
                            continue;
                        }
                        // Plane through the (a1, s1)-(a2, s2) edges of both
                        // boxes, parallel to the third axis.
                        let pa = (coord(&a, a1, s1), coord(&a, a2, s2));
                        let pb = (coord(&b, a1, s1), coord(&b, a2, s2));
                        let (dx, dy) = (pb.0 - pa.0, pb.1 - pa.1);
                        let mut n = DVec3::ZERO;
                        n[a1] = dy;
                        n[a2] = -dx;
                        // Orient outwards: towards the corner direction (s1, s2).
                        let mut corner = DVec3::ZERO;
                        corner[a1] = if s1 == 1 { 1.0 } else { -1.0 };
                        corner[a2] = if s2 == 1 { 1.0 } else { -1.0 };
                        if n.dot(corner) < 0.0 {
                            n = -n;
                        }
                        let len = n.length();
                        if len == 0.0 {
                            continue;
                        }
                        n /= len;
                        let mut p = DVec3::ZERO;
                        p[a1] = pa.0;
                        p[a2] = pa.1;
                        let d = n.dot(p).max(n.dot(a.support(n))).max(n.dot(b.support(n)));
                        planes.push(Plane { n, d });
                    }
                }
            }
        }
        for (i, cap) in caps.iter().enumerate() {
            let other = if i == 0 { &b } else { &a };
            let n = cap.normal.normalize_or_zero();
            if n == DVec3::ZERO {
                continue;
            }
            // The other box must lie entirely in front of the cap.
            let behind_most = n.dot(other.support(-n)) - n.dot(cap.point);
            if behind_most >= 0.0 {
                planes.push(Plane {
                    n: -n,
                    d: -n.dot(cap.point),
                });
            }
        }
        Shaft { bounds, planes }
    }

    /// Classifies box `c` against the shaft (conservatively: `Overlaps` may
    /// be returned for a box that misses the true shaft, never the reverse).
    pub fn test(&self, c: &Box3) -> ShaftTest {
        let b = &self.bounds;
        if c.max.cmplt(b.min).any() || c.min.cmpgt(b.max).any() {
            return ShaftTest::Outside;
        }
        for p in &self.planes {
            // The box's corner deepest into the shaft.
            let inner = c.support(-p.n);
            if p.n.dot(inner) > p.d {
                return ShaftTest::Outside;
            }
        }
        ShaftTest::Overlaps
    }

    /// Number of planes (for statistics).
    pub fn plane_count(&self) -> usize {
        self.planes.len()
    }
}
