//! dnaas planner: the grasp-planning core of dnaas-rs. Pure and deterministic.
//!
//! No I/O, no clock, no environment, no async: callers pass bytes, seeds and parameters in
//! and get values back. Every stage is chunkable (it takes a slice of the work) so the same
//! function runs in process or on a cluster worker, and merging chunk results in chunk order
//! gives the same output as one chunk.
//!
//! Layout:
//! - [`math`]: scalar and vector aliases, f64 <-> parry3d f32 conversions.
//! - [`seed`]: seeded random streams per (request seed, stage, item).
//! - [`mesh`]: canonical mesh, OBJ/STL loading, welding, orientation, validation, hashing.
//! - [`grasp`]: grasp frames and the grasp distance.
//! - [`gripper`]: the parametric gripper.
//! - [`params`]: request parameters and per-profile settings.
//! - [`object`]: the mesh indexed for ray casts and collision (parry3d BVH).
//! - [`shapes`]: generated boxes, tetrahedra, icospheres, cylinders; subdivision.
//! - [`quality`]: contacts, friction cones, force closure, wrench sets, Ferrari-Canny ε.
#![warn(missing_docs)]

pub mod grasp;
pub mod gripper;
pub mod math;
pub mod mesh;
pub mod object;
pub mod params;
pub mod quality;
pub mod seed;
pub mod shapes;
