//! What a person will look at: the surface points a camera's picture shows,
//! the triangles the light sources see, and the depth range of the
//! geometry in a camera's view. The bake fits its exposure to the first
//! (or, without cameras, the second) and exports the third as each
//! camera's `znear`/`zfar`, so that standard glTF viewers show the bake
//! as it was meant to be seen.
//!
//! Everything here is deterministic: rays follow fixed low-discrepancy
//! patterns, and no random numbers are drawn.
//!
//! ```
//! use glam::Vec3;
//! use lightbake::viewed::{camera_hits, depth_range, seen_from, Source, View};
//! let tris = vec![[Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)]];
//! let rays = volbvh::RayScene::from_triangles(tris.clone());
//! let view = View::new(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, 0.5, 4.0 / 3.0);
//! let hits = camera_hits(&rays, &view, 32, 24);
//! assert!(hits.iter().flatten().all(|h| h.triangle == 0 && (h.depth - 5.0).abs() < 1e-4));
//! let (near, far) = depth_range(&tris, &view).unwrap();
//! assert!((near - 5.0).abs() < 1e-4 && (far - 5.0).abs() < 1e-4);
//! let seen = seen_from(&rays, &[Source::Point { position: Vec3::new(0.0, 0.0, 1.0) }], 1000);
//! assert!(seen[0] > 0);
//! ```

use glam::{DVec3, Vec3};
use volbvh::{Ray, RayScene};

/// A pinhole camera's view: position, orthonormal basis, field of view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// Eye position.
    pub position: Vec3,
    /// Unit view direction.
    pub forward: Vec3,
    /// Unit right vector.
    pub right: Vec3,
    /// Unit up vector (orthogonal to `forward` and `right`).
    pub up: Vec3,
    /// tan(fov_y / 2).
    pub tan_y: f32,
    /// Width over height.
    pub aspect: f32,
}

impl View {
    /// The view from `position` towards `target` with vertical field of
    /// view `fov_y` (radians); `up` need only be roughly up (the glTF
    /// export's convention: right = forward × up).
    pub fn new(position: Vec3, target: Vec3, up: Vec3, fov_y: f32, aspect: f32) -> Self {
        let forward = (target - position).normalize_or(Vec3::NEG_Z);
        let up = up.normalize_or(Vec3::Y);
        let up = if up.cross(forward).length_squared() < 1e-12 {
            forward.any_orthonormal_vector()
        } else {
            up
        };
        let right = forward.cross(up).normalize();
        let fov = if fov_y.is_finite() && fov_y > 0.0 && fov_y < std::f32::consts::PI {
            fov_y
        } else {
            std::f32::consts::FRAC_PI_3
        };
        Self {
            position,
            forward,
            right,
            up: right.cross(forward),
            tan_y: (fov * 0.5).tan(),
            aspect: if aspect.is_finite() && aspect > 0.0 {
                aspect
            } else {
                1.0
            },
        }
    }

    /// The ray through screen point (`sx`, `sy`), both in [−1, 1], +y up.
    pub fn ray(&self, sx: f32, sy: f32) -> Ray {
        let d = self.forward + self.right * (sx * self.tan_y * self.aspect) + self.up * (sy * self.tan_y);
        Ray::new(self.position, d)
    }

    /// Depth of `p` along the view direction.
    pub fn depth(&self, p: Vec3) -> f32 {
        (p - self.position).dot(self.forward)
    }
}

/// What one pixel shows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelHit {
    /// Index of the triangle (into the triangles the ray scene was built from).
    pub triangle: u32,
    /// Barycentric coordinates of the point (of the triangle's v1 and v2).
    pub uv: [f32; 2],
    /// Depth along the view direction.
    pub depth: f32,
}

/// The surface point at the centre of each pixel of a `width` × `height`
/// picture, row by row from the top; `None` where the ray leaves the scene.
pub fn camera_hits(rays: &RayScene, view: &View, width: u32, height: u32) -> Vec<Option<PixelHit>> {
    let (w, h) = (width.max(1), height.max(1));
    let batch: Vec<Ray> = (0..h)
        .flat_map(|j| {
            (0..w).map(move |i| {
                let sx = ((i as f32 + 0.5) / w as f32) * 2.0 - 1.0;
                let sy = 1.0 - ((j as f32 + 0.5) / h as f32) * 2.0;
                view.ray(sx, sy)
            })
        })
        .collect();
    rays.intersect_batch(&batch)
        .into_iter()
        .zip(&batch)
        .map(|(hit, r)| {
            hit.map(|hit| PixelHit {
                triangle: hit.triangle,
                uv: hit.uv,
                depth: hit.t * r.direction.dot(view.forward),
            })
        })
        .collect()
}

/// Where light comes from, for [`seen_from`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Source {
    /// A point light: rays in every direction.
    Point {
        /// Position.
        position: Vec3,
    },
    /// A spot light: rays within its outer cone.
    Spot {
        /// Position.
        position: Vec3,
        /// Axis.
        direction: Vec3,
        /// Cosine of the outer cone's half angle.
        cos_outer: f32,
    },
    /// A point on an emitting surface: rays over its front hemisphere,
    /// cosine-distributed.
    Surface {
        /// Position (on the surface).
        position: Vec3,
        /// Unit front normal.
        normal: Vec3,
    },
    /// Light arriving from outside along `direction` (a directional light,
    /// or one direction of the sky): parallel rays across the scene.
    Parallel {
        /// Direction the light travels.
        direction: Vec3,
    },
}

impl Source {
    /// Light from every side: `n` parallel beams from directions spread
    /// evenly over the sphere (for a sky).
    pub fn all_around(n: usize) -> Vec<Source> {
        (0..n)
            .map(|i| Source::Parallel {
                direction: sphere(i, n, -1.0),
            })
            .collect()
    }
}

/// How many of `per_source` rays from each source first hit each triangle
/// (indexed as the ray scene's triangles). A triangle with no hit is one no
/// light source sees directly.
pub fn seen_from(rays: &RayScene, sources: &[Source], per_source: usize) -> Vec<u32> {
    let n = per_source.max(1);
    let (lo, hi) = bounds(rays);
    let centre = (lo + hi) * 0.5;
    let radius = ((hi - lo).length() * 0.5).max(f32::MIN_POSITIVE);
    let eps = radius * 1e-5;
    let mut batch = Vec::with_capacity(sources.len() * n);
    for s in sources {
        for i in 0..n {
            batch.push(match *s {
                Source::Point { position } => Ray::new(position, sphere(i, n, -1.0)),
                Source::Spot {
                    position,
                    direction,
                    cos_outer,
                } => {
                    let d = sphere(i, n, cos_outer.clamp(-1.0, 1.0));
                    Ray::new(position, frame(direction) * d)
                }
                Source::Surface { position, normal } => {
                    let (x, y) = disk(i, n);
                    let z = (1.0 - x * x - y * y).max(0.0).sqrt();
                    let n = normal.normalize_or(Vec3::Z);
                    let mut r = Ray::new(position + n * eps, frame(n) * Vec3::new(x, y, z));
                    r.t_min = 0.0;
                    r
                }
                Source::Parallel { direction } => {
                    let d = direction.normalize_or(Vec3::NEG_Y);
                    let (x, y) = disk(i, n);
                    let f = frame(d);
                    let o = centre - d * (radius * 1.01) + (f.x_axis * x + f.y_axis * y) * radius;
                    Ray::new(o, d)
                }
            });
        }
    }
    let mut count = vec![0u32; rays.triangle_count()];
    for hit in rays.intersect_batch(&batch).into_iter().flatten() {
        if let Some(c) = count.get_mut(hit.triangle as usize) {
            *c += 1;
        }
    }
    count
}

/// The nearest and farthest depth of any geometry inside `view`'s frustum
/// (each triangle clipped exactly to the four side planes), for a picture
/// `view.aspect` wide; `None` when nothing is in view.
pub fn depth_range(triangles: &[[Vec3; 3]], view: &View) -> Option<(f32, f32)> {
    let (tx, ty) = (f64::from(view.tan_y * view.aspect), f64::from(view.tan_y));
    let axes = [view.right, view.up, view.forward].map(|a| a.as_dvec3());
    let eye = view.position.as_dvec3();
    // Planes through the eye, inside where n·p ≥ 0 (camera coordinates).
    let planes = [
        DVec3::new(-1.0, 0.0, tx),
        DVec3::new(1.0, 0.0, tx),
        DVec3::new(0.0, -1.0, ty),
        DVec3::new(0.0, 1.0, ty),
    ];
    let mut range: Option<(f64, f64)> = None;
    for t in triangles {
        let mut poly: Vec<DVec3> = t
            .iter()
            .map(|p| {
                let d = p.as_dvec3() - eye;
                DVec3::new(d.dot(axes[0]), d.dot(axes[1]), d.dot(axes[2]))
            })
            .collect();
        for n in planes {
            if poly.is_empty() {
                break;
            }
            poly = clip(&poly, n);
        }
        for p in &poly {
            let z = p.z.max(0.0);
            range = Some(range.map_or((z, z), |(a, b)| (a.min(z), b.max(z))));
        }
    }
    range.map(|(a, b)| (a as f32, b as f32))
}

/// Sutherland–Hodgman: the part of convex polygon `poly` where n·p ≥ 0.
fn clip(poly: &[DVec3], n: DVec3) -> Vec<DVec3> {
    let mut out = Vec::with_capacity(poly.len() + 1);
    for (i, &a) in poly.iter().enumerate() {
        let b = poly[(i + 1) % poly.len()];
        let (da, db) = (n.dot(a), n.dot(b));
        if da >= 0.0 {
            out.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            out.push(a + (b - a) * (da / (da - db)));
        }
    }
    out
}

/// The bounds of a ray scene's triangles.
fn bounds(rays: &RayScene) -> (Vec3, Vec3) {
    let b = rays.bounds();
    if b.is_empty() {
        (Vec3::ZERO, Vec3::ONE)
    } else {
        (b.min, b.max)
    }
}

/// Point `i` of `n` on the unit sphere cap z ≥ `z_min` (Fibonacci, equal areas).
fn sphere(i: usize, n: usize, z_min: f32) -> Vec3 {
    let z = 1.0 - (1.0 - z_min) * (i as f32 + 0.5) / n as f32;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = i as f32 * GOLDEN_ANGLE;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Point `i` of `n` in the unit disk (Fibonacci, equal areas).
fn disk(i: usize, n: usize) -> (f32, f32) {
    let r = ((i as f32 + 0.5) / n as f32).sqrt();
    let phi = i as f32 * GOLDEN_ANGLE;
    (r * phi.cos(), r * phi.sin())
}

const GOLDEN_ANGLE: f32 = 2.399_963;

/// A rotation taking +z to `d`.
fn frame(d: Vec3) -> glam::Mat3 {
    let z = d.normalize_or(Vec3::Z);
    let x = z.any_orthonormal_vector();
    glam::Mat3::from_cols(x, z.cross(x), z)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad(z: f32, half: f32) -> [[Vec3; 3]; 2] {
        let p = |x: f32, y: f32| Vec3::new(x, y, z);
        [
            [p(-half, -half), p(half, -half), p(half, half)],
            [p(-half, -half), p(half, half), p(-half, half)],
        ]
    }

    #[test]
    fn the_depth_range_is_that_of_the_geometry_in_the_frustum_only() {
        // A near quad off to the side (outside a 60° view), a far one ahead.
        let mut tris = quad(-10.0, 1.0).to_vec();
        let side: Vec<[Vec3; 3]> = quad(-1.0, 0.2)
            .iter()
            .map(|t| t.map(|p| p + Vec3::new(5.0, 0.0, 0.0)))
            .collect();
        tris.extend(side);
        let view = View::new(Vec3::ZERO, Vec3::NEG_Z, Vec3::Y, 60f32.to_radians(), 1.0);
        let (n, f) = depth_range(&tris, &view).unwrap();
        assert!((n - 10.0).abs() < 1e-5 && (f - 10.0).abs() < 1e-5, "{n} {f}");
        // A tilted triangle half in view: the visible part's depths only.
        let tilted = [[
            Vec3::new(0.0, 0.0, -2.0),
            Vec3::new(100.0, 0.0, -50.0),
            Vec3::new(0.0, 1.0, -2.0),
        ]];
        let (n, f) = depth_range(&tilted, &view).unwrap();
        // The frustum edge x = tan(30°) z meets the edge from (0,0,-2) to (100,0,-50).
        let t = 2.0 * 30f32.to_radians().tan() / (100.0 - 48.0 * 30f32.to_radians().tan());
        assert!((n - 2.0).abs() < 1e-5 && (f - (2.0 + 48.0 * t)).abs() < 1e-3, "{n} {f}");
        // Behind the eye: nothing.
        assert_eq!(depth_range(&quad(10.0, 1.0), &view), None);
    }

    #[test]
    fn a_pixel_grid_covers_what_the_frustum_holds() {
        // A quad exactly filling a 90° view at depth 1.
        let tris = quad(-1.0, 1.0);
        let rays = RayScene::from_triangles(tris.to_vec());
        let view = View::new(Vec3::ZERO, Vec3::NEG_Z, Vec3::Y, 90f32.to_radians(), 1.0);
        let hits = camera_hits(&rays, &view, 16, 16);
        assert_eq!(hits.iter().flatten().count(), 256);
        // Half the width: a 2:1 picture sees the quad in its middle half.
        let wide = View { aspect: 2.0, ..view };
        assert_eq!(camera_hits(&rays, &wide, 32, 16).iter().flatten().count(), 256);
    }

    #[test]
    fn lights_see_what_faces_them_and_not_what_is_hidden() {
        // A floor, and a small box lid hiding part of it from a point light.
        let mut tris = quad(0.0, 4.0).to_vec(); // z = 0 plane
        tris.extend(quad(1.0, 0.5)); // a lid at z = 1 above the origin
        tris.extend(quad(-5.0, 0.5)); // under the floor: nothing sees it
        let rays = RayScene::from_triangles(tris);
        let seen = seen_from(
            &rays,
            &[Source::Point {
                position: Vec3::new(0.0, 0.0, 3.0),
            }],
            20_000,
        );
        assert!(seen[0] > 0 && seen[1] > 0 && seen[2] > 0 && seen[3] > 0);
        assert_eq!(seen[4] + seen[5], 0);
        // Parallel light from above sees the same, from below only the hidden quad.
        let down = seen_from(&rays, &[Source::Parallel { direction: Vec3::NEG_Z }], 4096);
        assert_eq!(down[4] + down[5], 0);
        let up = seen_from(&rays, &[Source::Parallel { direction: Vec3::Z }], 4096);
        assert!(up[4] + up[5] > 0 && up[2] + up[3] == 0);
    }
}
