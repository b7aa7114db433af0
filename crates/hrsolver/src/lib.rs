//! Stages 3–4 of the light baker: vector-radiosity transfers and solvers.
//!
//! - [`hierarchical`]: the solver. [`hierarchical::Solver`] takes meshes
//!   with their face-cluster hierarchies, placed surfaces with materials,
//!   lights (point, spot, directional, sky) and optionally a volume tree,
//!   and runs the interleaved refine / gather / push-pull loop; read the
//!   result per face ([`hierarchical::Solver::face_radiosity`]), as the
//!   mesh refined below the input triangles where shadows cross them
//!   ([`hierarchical::Solver::refined_surface`], patches from `patchmesh`),
//!   or gathered at points ([`hierarchical::Solver::final_gather`]).
//!
//! Below it, the radiometric core, each part tested against closed forms:
//! - [`transfer`]: transfer vectors between elements from sample pairs with
//!   visibility through the [`Visibility`] trait, and the exact irradiance
//!   vector of a polygon (Howell's form factors to within 1%, reciprocity).
//! - [`shaft`]: Haines shaft culling between two boxes, capped by element
//!   planes, to prove links fully visible without rays.
//! - [`matrix`]: the full-matrix Gauss–Seidel reference solver over planar
//!   patches (furnace, energy balance), for small scenes and for measuring
//!   the hierarchical solver.
//! - [`tonemap`]: Reinhard 2002 global tone mapping and sRGB encoding.
//! - [`montecarlo`]: an independent reference, radiosity at points by path
//!   tracing through a [`montecarlo::Tracer`], sharing no code with the solver.
//!
//! Quantities follow `docs/units.md` and `docs/vector-radiosity.md`:
//! radiosity is exitance (π × radiance), per RGB channel.
//!
//! ```
//! use glam::DVec3;
//! use hrsolver::{sampling::Polygon, transfer::{estimate_transfer, form_factor, NoOcclusion}};
//! // Two parallel, directly opposed unit squares one unit apart.
//! let bottom = Polygon::rectangle(DVec3::ZERO, DVec3::X, DVec3::Y);
//! let top = Polygon::rectangle(DVec3::Z, DVec3::Y, DVec3::X); // faces down
//! let t = estimate_transfer(&bottom, &top, 4096, &NoOcclusion, false);
//! let f = form_factor(top.normal, &t);
//! assert!((f - 0.19982).abs() < 0.002, "{f}");
//! ```
//!
//! A closed box (one surface per wall) glowing with e = 1 and ρ = 0.5
//! gives B = e / (1 − ρ) = 2 everywhere:
//!
//! ```
//! use facecluster::{ClusterParams, FaceClusters};
//! use glam::{DMat4, DVec3, Vec3};
//! use hrsolver::hierarchical::{MeshInput, Solver, SolverSettings, SurfaceInput};
//! use hrsolver::transfer::NoOcclusion;
//! // The unit cube, two inward-facing triangles per wall, one material per wall.
//! let p: Vec<Vec3> = (0..8).map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, (i >> 2) as f32)).collect();
//! let quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]];
//! let t: Vec<[u32; 3]> = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
//! let walls: Vec<u32> = (0..12).map(|i| i / 2).collect();
//! let fc = FaceClusters::build(&p, &t, Some(&walls), &ClusterParams::default()).unwrap();
//! let surfaces = (0..fc.surfaces.len() as u32)
//!     .map(|s| SurfaceInput {
//!         mesh: 0,
//!         surface: s,
//!         world_from_object: DMat4::IDENTITY,
//!         reflectance: DVec3::splat(0.5),
//!         emission: DVec3::ONE,
//!     })
//!     .collect();
//! let mesh = MeshInput { positions: &p, triangles: &t, clusters: &fc };
//! let settings = SolverSettings { epsilon: 1e-5, ..Default::default() };
//! let mut solver = Solver::new(vec![mesh], surfaces, Vec::new(), 1.0, settings, &NoOcclusion);
//! solver.solve(&NoOcclusion, |_| true);
//! let b = solver.surface_radiosity(0).x;
//! assert!((b - 2.0).abs() < 0.02, "{b}");
//! ```
#![deny(missing_docs)]

pub mod hierarchical;
pub mod matrix;
pub mod montecarlo;
pub mod sampling;
pub mod shaft;
pub mod tonemap;
pub mod transfer;

pub use transfer::{Visibility, VisibilityState};
