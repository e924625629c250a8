//! [`Stage`]: the pipeline stages as the engine reports them, and the one place their names
//! (the `stage` of progress entries, the timing fields) are spelled.

use protocol::TaskStage;

/// A stage of a job's pipeline (sampling rounds are one stage).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Stage {
    /// Mass properties, hull and stable poses.
    Prepare,
    /// Antipodal sampling, in rounds.
    Sample,
    /// Collision checks.
    Collide,
    /// Robust quality.
    Robust,
    /// Benchmark no-op tasks.
    Noop,
}

impl Stage {
    /// Every stage in report order (a planning job's stages, then no-op).
    pub const ALL: [Stage; 5] =
        [Stage::Prepare, Stage::Sample, Stage::Collide, Stage::Robust, Stage::Noop];

    /// The stage a task belongs to.
    pub fn of(t: TaskStage) -> Stage {
        match t {
            TaskStage::Prepare => Stage::Prepare,
            TaskStage::Sample(_) => Stage::Sample,
            TaskStage::Collide => Stage::Collide,
            TaskStage::Robust => Stage::Robust,
            TaskStage::Noop => Stage::Noop,
        }
    }

    /// Its name in progress reports.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Prepare => "prepare",
            Stage::Sample => "sample",
            Stage::Collide => "collide",
            Stage::Robust => "robust",
            Stage::Noop => "noop",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_task_stage_maps_to_a_named_stage_in_order() {
        assert_eq!(Stage::of(TaskStage::Sample(3)), Stage::Sample);
        let names: Vec<_> = Stage::ALL.iter().map(|s| s.name()).collect();
        assert_eq!(names, ["prepare", "sample", "collide", "robust", "noop"]);
        assert!(Stage::ALL.windows(2).all(|w| w[0] < w[1]));
    }
}
