//! Gripper collision checking (reference §9-§10): the open gripper along its approach path
//! against the object, the table of a stable pose, and crane grasps per stable pose.
//!
//! - [`approach`]: [`approach_is_free`], [`first_free_angle`] and the checker behind them.
//! - `sweep` (private): the exact narrow phase (contact offsets of a part against one triangle).
//! - [`table`]: [`TablePlane`], a stable pose's table as a half-space.
//! - [`crane`]: [`crane_angle`], the crane grasp of a stable pose.

pub mod approach;
pub mod crane;
mod sweep;
pub mod table;

pub use approach::{
    approach_is_free, approach_is_free_on_table, first_free_angle, gripper_is_free,
};
pub use crane::{crane_angle, table_aligned_angle};
pub use table::TablePlane;
