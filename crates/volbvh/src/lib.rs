//! Stage 2b of the light baker: volume clusters and ray casting.
//!
//! - [`VolumeHierarchy`]: a single-rooted binary hierarchy of axis-aligned
//!   volume clusters over surface boxes (Müller et al.'s top-down build with
//!   the cost of thesis eq. 4.22). The pipeline builds one over all surfaces
//!   and a separate one over the light-emitting surfaces and lights.
//! - [`RayScene`]: every triangle in world space (instances flattened) in a
//!   four-wide BVH (built from obvhs's binary BVHs) with SIMD box and
//!   four-triangle watertight tests, closest-hit and any-hit queries, and
//!   rayon batch versions. [`RayBuild`] says how it is built: the chunk
//!   size, and the box density above which sliver boxes are split.
//!
//! The crate takes plain boxes and slices; it knows nothing of scenes,
//! files or the solver.
//!
//! ```
//! use glam::{Mat4, Vec3};
//! use volbvh::{Aabb, MeshRef, Ray, RayScene, VolumeHierarchy};
//! let boxes = [
//!     Aabb::from_points([Vec3::ZERO, Vec3::ONE]),
//!     Aabb::from_points([Vec3::splat(5.0), Vec3::splat(6.0)]),
//!     Aabb::from_points([Vec3::splat(5.5), Vec3::splat(7.0)]),
//! ];
//! let vh = VolumeHierarchy::build(&boxes);
//! vh.assert_well_formed();
//! assert_eq!(vh.nodes.len(), 2);
//!
//! let positions = [Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)];
//! let mesh = MeshRef { positions: &positions, triangles: &[[0, 1, 2]] };
//! // The same mesh twice, the second copy 3 units further along +z.
//! let scene = RayScene::build(&[mesh], &[(0, Mat4::IDENTITY), (0, Mat4::from_translation(Vec3::Z * 3.0))]);
//! let hit = scene.intersect(&Ray::new(Vec3::new(0.0, 0.0, 5.0), Vec3::NEG_Z)).unwrap();
//! assert_eq!((hit.instance, hit.triangle), (1, 0));
//! assert!((hit.t - 2.0).abs() < 1e-6);
//! assert!(scene.occluded(&Ray::segment(Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 0.0, 1.0), 1e-4)));
//! ```
#![deny(missing_docs)]

mod aabb;
mod bvh4;
mod hierarchy;
mod rays;
mod splits;

pub use aabb::Aabb;
pub use hierarchy::{VolumeHierarchy, VolumeNode, VolumeRef};
pub use rays::{Hit, MeshRef, Ray, RayBuild, RayScene, TraversalStats, CHUNK_TRIANGLES, SPLIT_BUDGET, SPLIT_DENSITY};
