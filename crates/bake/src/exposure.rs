//! The output's exposure and the exported cameras' clipping range, chosen
//! from what a person will look at (`lightbake::viewed`):
//!
//! 1. `[tonemap] exposure` set: that scale, `2^exposure`.
//! 2. Else, with cameras (all, or the one `[tonemap] camera` names): the
//!    Reinhard fit over the radiosity their pictures show, one sample per
//!    pixel of a 160 × 120 grid, so each surface counts by how much of the
//!    picture it covers; the white point at the 99.5th percentile.
//! 3. Else: the area-weighted fit over the triangles the light sources see
//!    directly (point and spot lights from where they are, emitters from
//!    their surfaces, the sun and the sky from outside): the backs of shells
//!    and faces nothing lights are left out.
//! 4. Else (nothing seen at all): every surface, area-weighted.
//!
//! Each camera's `znear` is 0.9 of the nearest depth of any geometry inside
//! its frustum (for pictures up to 2:1), `zfar` 1.02 of the farthest, unless
//! the scene file sets them; a far/near ratio above 1e4 is reported.

use glam::{DVec3, Vec3};
use hrsolver::tonemap::{luminance, Fitted, Reinhard};
use lightbake::viewed::{self, Source, View};
use scene::Scene;

/// Pixels of the grid each camera's view is sampled with.
pub const FIT_WIDTH: u32 = 160;
/// See [`FIT_WIDTH`].
pub const FIT_HEIGHT: u32 = 120;
/// The aspect the exported cameras' depth range allows for (2:1 covers
/// 16:9 windows).
pub const CLIP_ASPECT: f32 = 2.0;
/// The far/near ratio above which depth buffers of standard viewers fight.
pub const MAX_DEPTH_RATIO: f32 = 1e4;

/// The output geometry the fit sees: world-space triangles, and for each
/// corner the index of its linear radiosity.
#[derive(Default)]
pub struct FitGeometry {
    /// World-space corners.
    pub triangles: Vec<[Vec3; 3]>,
    /// Indices into the radiosity values, per corner.
    pub corners: Vec<[u32; 3]>,
    /// Emitted exitance (luminance) of each triangle's material; 0 for most.
    pub emission: Vec<f32>,
}

/// How the exposure was chosen (`report.json`'s `output.exposure`).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExposureChoice {
    /// World luminance to scaled luminance (`key / log-average`).
    pub scale: f64,
    /// The same as EV: `log2(scale)`; `[tonemap] exposure` with this value
    /// reproduces it.
    pub exposure_ev: f64,
    /// White point, scaled luminance.
    pub white: f64,
    /// What it was fitted to: `scene file`, `cameras`, `lights` or `all surfaces`.
    pub fitted_to: String,
    /// One sentence for people.
    pub how: String,
}

/// One exported camera's clipping range.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraClip {
    /// The camera.
    pub name: String,
    /// Near distance.
    pub znear: f32,
    /// Far distance.
    pub zfar: f32,
    /// Whether the scene file (or model) set them.
    pub given: bool,
    /// Why a standard viewer may show depth fighting, if it may.
    pub warning: Option<String>,
}

/// Chooses the exposure for linear radiosities `values` (with per-value
/// area `areas`, for the fallbacks); `None` when nothing is lit.
pub fn choose(scene: &Scene, geo: &FitGeometry, values: &[DVec3], areas: &[f64]) -> Option<(Fitted, ExposureChoice)> {
    let t = &scene.tonemap;
    let key = t.key.unwrap_or(0.18);
    let op = Reinhard { key, white: t.white };
    let rays = (!geo.triangles.is_empty()).then(|| volbvh::RayScene::from_triangles(geo.triangles.clone()));
    let colour = |tri: u32, uv: [f32; 2]| {
        let c = geo.corners[tri as usize].map(|i| values[i as usize]);
        let (u, v) = (f64::from(uv[0]), f64::from(uv[1]));
        c[0] * (1.0 - u - v) + c[1] * u + c[2] * v
    };
    // What the cameras show.
    let cameras: Vec<&scene::Camera> = scene
        .cameras
        .iter()
        .filter(|c| t.camera.as_ref().is_none_or(|n| &c.name == n))
        .collect();
    // Every pixel on geometry (for the white point), and those on surfaces
    // that reflect rather than emit (for the log-average: a lamp in view
    // does not darken the picture).
    let mut seen: Vec<DVec3> = Vec::new();
    let mut pixels: Vec<DVec3> = Vec::new();
    if let Some(rays) = &rays {
        for c in &cameras {
            let view = View::new(c.position, c.target, c.up, c.fov_y_deg.to_radians(), 4.0 / 3.0);
            for h in viewed::camera_hits(rays, &view, FIT_WIDTH, FIT_HEIGHT)
                .into_iter()
                .flatten()
            {
                let c = colour(h.triangle, h.uv);
                seen.push(c);
                if geo.emission[h.triangle as usize] <= 0.0 {
                    pixels.push(c);
                }
            }
        }
    }
    let total = (FIT_WIDTH * FIT_HEIGHT) as usize * cameras.len();
    let names = cameras
        .iter()
        .map(|c| format!("'{}'", c.name))
        .collect::<Vec<_>>()
        .join(", ");
    // What the lights see, area-weighted.
    let lit_weights = |rays: &volbvh::RayScene| -> (Vec<f64>, usize) {
        let sources = light_sources(scene, geo);
        let per = (200_000 / sources.len().max(1)).clamp(2_000, 20_000);
        let seen = viewed::seen_from(rays, &sources, per);
        let mut w = vec![0.0; values.len()];
        let mut faces = 0;
        for (i, &n) in seen.iter().enumerate() {
            if n > 0 {
                faces += 1;
                let [a, b, c] = geo.triangles[i];
                let third = f64::from((b - a).cross(c - a).length()) / 6.0;
                for k in geo.corners[i] {
                    w[k as usize] += third;
                }
            }
        }
        (w, faces)
    };
    let (mut fitted, fitted_to, mut how) = if !pixels.is_empty() {
        let f = op.fit(&pixels, None)?;
        let f = Fitted {
            white: t.white.unwrap_or_else(|| percentile_white(&seen, f.scale, 0.995)),
            ..f
        };
        let share = 100.0 * seen.len() as f64 / total.max(1) as f64;
        (
            f,
            "cameras",
            format!(
                "fitted to what camera{} {names} show{} ({} of {total} pixels on geometry, {share:.0}%; {} on emitters, left out of the average)",
                if cameras.len() == 1 { "" } else { "s" },
                if cameras.len() == 1 { "s" } else { "" },
                seen.len(),
                seen.len() - pixels.len()
            ),
        )
    } else {
        let (w, faces) = rays.as_ref().map(lit_weights).unwrap_or_default();
        if faces > 0 {
            let f = op.fit(values, Some(&w))?;
            (
                f,
                "lights",
                format!(
                    "fitted to the {faces} of {} triangles the light sources see, area-weighted",
                    geo.triangles.len()
                ),
            )
        } else {
            (
                op.fit(values, Some(areas))?,
                "all surfaces",
                "fitted to every surface, area-weighted".into(),
            )
        }
    };
    let mut fitted_to = fitted_to.to_string();
    if let Some(ev) = t.exposure {
        fitted.scale = 2f64.powf(ev);
        if t.white.is_none() {
            fitted.white = if pixels.is_empty() {
                values.iter().map(|c| luminance(*c) * fitted.scale).fold(0.0, f64::max)
            } else {
                percentile_white(&seen, fitted.scale, 0.995)
            };
        }
        fitted_to = "scene file".into();
        how = format!(
            "[tonemap] exposure = {ev} EV (white point {})",
            if t.white.is_some() {
                "from the scene file"
            } else {
                "from the view"
            }
        );
    }
    let fitted = Fitted {
        white: fitted.white.max(1e-6),
        ..fitted
    };
    let choice = ExposureChoice {
        scale: fitted.scale,
        exposure_ev: fitted.scale.log2(),
        white: fitted.white,
        fitted_to,
        how,
    };
    Some((fitted, choice))
}

/// The scaled luminance at quantile `q` of `samples`.
fn percentile_white(samples: &[DVec3], scale: f64, q: f64) -> f64 {
    let mut l: Vec<f64> = samples
        .iter()
        .map(|c| luminance(*c) * scale)
        .filter(|l| l.is_finite())
        .collect();
    if l.is_empty() {
        return 1.0;
    }
    l.sort_by(f64::total_cmp);
    l[((l.len() - 1) as f64 * q) as usize]
}

/// Where light enters the scene: lights, up to 32 points on the emitters
/// (chosen by emitted power, stratified), and 26 directions of the sky.
fn light_sources(scene: &Scene, geo: &FitGeometry) -> Vec<Source> {
    let mut out = Vec::new();
    for l in &scene.lights {
        out.push(match *l {
            scene::Light::Point { position, .. } => Source::Point { position },
            scene::Light::Spot {
                position,
                direction,
                outer_cone,
                ..
            } => Source::Spot {
                position,
                direction,
                cos_outer: outer_cone.cos(),
            },
            scene::Light::Directional { direction, .. } => Source::Parallel { direction },
        });
    }
    let power: Vec<f64> = geo
        .triangles
        .iter()
        .zip(&geo.emission)
        .map(|([a, b, c], e)| f64::from(*e) * f64::from((*b - *a).cross(*c - *a).length()))
        .collect();
    let total: f64 = power.iter().sum();
    if total > 0.0 {
        let picks = 32;
        let (mut acc, mut next, mut k) = (0.0, 0.5, 0);
        for (i, p) in power.iter().enumerate() {
            acc += p / total * picks as f64;
            while next < acc && k < picks {
                let [a, b, c] = geo.triangles[i];
                let n = (b - a).cross(c - a).normalize_or_zero();
                out.push(Source::Surface {
                    position: (a + b + c) / 3.0,
                    normal: n,
                });
                next += 1.0;
                k += 1;
            }
        }
    }
    if scene.sky.is_some() {
        out.extend(Source::all_around(26));
    }
    out
}

/// Each camera's clipping range (see the module docs).
pub fn clip_ranges(scene: &Scene, geo: &FitGeometry) -> Vec<CameraClip> {
    scene
        .cameras
        .iter()
        .map(|c| {
            let view = View::new(c.position, c.target, c.up, c.fov_y_deg.to_radians(), CLIP_ASPECT);
            let range = viewed::depth_range(&geo.triangles, &view);
            let extent = geo
                .triangles
                .iter()
                .flatten()
                .fold(0.0f32, |m, p| m.max((*p - c.position).length()))
                .max(1e-3);
            let (near, far) = match range {
                Some((n, f)) => (n * 0.9, f * 1.02),
                None => (extent * 1e-3, extent * 1.02),
            };
            let far = c.zfar.unwrap_or(far).max(f32::MIN_POSITIVE);
            let near = c.znear.unwrap_or(near).max(far * 1e-7).min(far * 0.99);
            let given = c.znear.is_some() && c.zfar.is_some();
            let warning = (far / near > MAX_DEPTH_RATIO).then(|| {
                let why = match (c.znear.is_some(), c.zfar.is_some()) {
                    (false, false) => format!(
                        "geometry in view lies from {:.4} to {:.4}",
                        near / 0.9,
                        far / 1.02
                    ),
                    _ => format!("the scene sets znear {near} and zfar {far}"),
                };
                format!(
                    "camera '{}': {why}: far/near {:.0} is above {:.0}, so standard viewers may show depth fighting; move the camera away from the nearest surface, or set znear/zfar in the scene file",
                    c.name,
                    far / near,
                    MAX_DEPTH_RATIO
                )
            });
            CameraClip {
                name: c.name.clone(),
                znear: near,
                zfar: far,
                given,
                warning,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A lit floor quad (radiosity 1, or `lit`) and a quad under it no
    /// light sees (radiosity 0), as fit geometry: values 0–3 the floor's
    /// corners, 4–7 the hidden quad's.
    fn floor_and_hidden(lit: f64) -> (FitGeometry, Vec<DVec3>, Vec<f64>) {
        let quad = |y: f32| {
            let p = |x: f32, z: f32| Vec3::new(x, y, z);
            [p(-1.0, -1.0), p(1.0, -1.0), p(1.0, 1.0), p(-1.0, 1.0)]
        };
        let (a, b) = (quad(0.0), quad(-1.0));
        let geo = FitGeometry {
            triangles: vec![
                [a[0], a[2], a[1]],
                [a[0], a[3], a[2]],
                [b[0], b[1], b[2]],
                [b[0], b[2], b[3]],
            ],
            corners: vec![[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7]],
            emission: vec![0.0; 4],
        };
        let mut values = vec![DVec3::splat(lit); 4];
        values.extend([DVec3::ZERO; 4]);
        (geo, values, vec![1.0; 8])
    }

    fn lit_scene() -> Scene {
        Scene {
            lights: vec![scene::Light::Point {
                name: "lamp".into(),
                position: Vec3::new(0.0, 2.0, 0.0),
                intensity: Vec3::ONE,
            }],
            ..Default::default()
        }
    }

    #[test]
    fn without_cameras_only_what_the_lights_see_sets_the_exposure() {
        let (geo, values, areas) = floor_and_hidden(2.0);
        let (f, c) = choose(&lit_scene(), &geo, &values, &areas).unwrap();
        assert_eq!(c.fitted_to, "lights");
        // The log-average is over the lit floor alone: 2.
        assert!((f.scale - 0.18 / 2.0).abs() < 1e-9, "{}", f.scale);
        assert!((f.white - 0.18).abs() < 1e-9);
        // Every surface, the old way, lets the hidden black quad pull the
        // exposure up by orders of magnitude.
        let all = Reinhard::default().fit(&values, Some(&areas)).unwrap();
        assert!(all.scale > 1e3 * f.scale);
    }

    #[test]
    fn a_camera_sets_the_exposure_from_what_it_shows() {
        let (geo, mut values, areas) = floor_and_hidden(1.0);
        // Half the floor (corner 1's side) twice as bright.
        values[1] = DVec3::splat(3.0);
        let mut s = lit_scene();
        s.cameras.push(scene::Camera {
            name: "top".into(),
            position: Vec3::new(0.0, 5.0, 0.0),
            target: Vec3::ZERO,
            up: Vec3::Z,
            fov_y_deg: 5.0,
            znear: None,
            zfar: None,
        });
        let (f, c) = choose(&s, &geo, &values, &areas).unwrap();
        assert_eq!(c.fitted_to, "cameras");
        // A 5° view sees only the middle of the floor, near radiosity 1–2:
        // the log-average of what it shows, not of the whole floor.
        let l = 0.18 / f.scale;
        assert!((1.0..2.2).contains(&l), "{l}");
        // The exposure in EV, when given, replaces the fit.
        s.tonemap.exposure = Some(1.0);
        let (f, c) = choose(&s, &geo, &values, &areas).unwrap();
        assert_eq!((f.scale, c.fitted_to.as_str(), c.exposure_ev), (2.0, "scene file", 1.0));
        // So does a key, scaling the fit.
        s.tonemap = scene::ToneSettings {
            key: Some(0.36),
            ..Default::default()
        };
        let (g, _) = choose(&s, &geo, &values, &areas).unwrap();
        assert!((g.scale / (0.36 / l) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn the_clipping_range_holds_the_geometry_in_view_and_no_more() {
        let (geo, ..) = floor_and_hidden(1.0);
        let mut s = lit_scene();
        s.cameras.push(scene::Camera {
            name: "above".into(),
            position: Vec3::new(0.0, 4.0, 0.0),
            target: Vec3::ZERO,
            up: Vec3::Z,
            fov_y_deg: 90.0,
            znear: None,
            zfar: None,
        });
        let c = &clip_ranges(&s, &geo)[0];
        // The floor is 4 away, the quad under it 5.
        assert!(
            (c.znear - 0.9 * 4.0).abs() < 1e-5 && (c.zfar - 1.02 * 5.0).abs() < 1e-5,
            "{c:?}"
        );
        assert!(c.warning.is_none() && !c.given);
        // Up against the floor the ratio cannot be kept, and it says so.
        s.cameras[0].position.y = 1e-5;
        let c = &clip_ranges(&s, &geo)[0];
        assert!(
            c.znear <= 0.9e-5 && c.warning.as_deref().is_some_and(|w| w.contains("above")),
            "{c:?}"
        );
        // Values the scene gives are kept.
        s.cameras[0].znear = Some(0.5);
        s.cameras[0].zfar = Some(50.0);
        let c = &clip_ranges(&s, &geo)[0];
        assert_eq!((c.znear, c.zfar, c.given), (0.5, 50.0, true));
    }
}
