//! Stages 3–4 of the light baker: vector-radiosity transfers and solvers.
//!
//! This crate holds the radiometric core that the hierarchical solver is
//! built on, each part tested against closed forms:
//! - [`transfer`]: transfer vectors between elements from sample pairs with
//!   visibility through the [`Visibility`] trait, and the exact irradiance
//!   vector of a polygon (Howell's form factors to within 1%, reciprocity).
//! - [`shaft`]: Haines shaft culling between two boxes, capped by element
//!   planes, to prove links fully visible without rays.
//! - [`matrix`]: the full-matrix Gauss–Seidel reference solver over planar
//!   patches (furnace, energy balance), for small scenes and for measuring
//!   the hierarchical solver.
//! - [`tonemap`]: Reinhard 2002 global tone mapping and sRGB encoding.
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
#![deny(missing_docs)]

pub mod hierarchical;
pub mod matrix;
pub mod sampling;
pub mod shaft;
pub mod tonemap;
pub mod transfer;

pub use transfer::{Visibility, VisibilityState};
