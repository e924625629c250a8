//! Every key expression of the cluster, formatted and parsed in one place.
//!
//! ```text
//! <p>/jobs/submit                     queryable (coordinator): submit a job
//! <p>/jobs/<job>/status               queryable: state and progress
//! <p>/jobs/<job>/events               publications: progress, done, failed
//! <p>/jobs/<job>/cancel               queryable
//! <p>/jobs/list                       queryable: recent jobs
//! <p>/tasks/<stage>/<job>/<chunk>     the identity of a task (logs, lease)
//! <p>/queue/claim                     queryable (coordinator): workers pull leases
//! <p>/queue/renew                     queryable (coordinator): lease heartbeats
//! <p>/queue/complete                  queryable (coordinator): results; the reply is the ack
//! <p>/meshes/<mesh_hash>              queryable: the canonical mesh
//! <p>/grasps/<mesh_hash>/<params_hash> queryable: a cached grasp set (`*` lists a mesh's)
//! <p>/workers/<worker_id>             liveliness token of each worker
//! <p>/cluster/workers                 queryable (coordinator): workers, slots and load
//! ```
//! `jobs/list` and `cluster/workers` are additions to DESIGN.md §3 (see ARCHITECTURE.md).

use planner::mesh::MeshHash;
use zenoh::key_expr::KeyExpr;

use crate::ids::{IdError, JobId, ParamsHash, TaskId, TaskStage, WorkerId};

/// A key that does not belong to this key space or is malformed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// The prefix cannot be used (empty, wildcard, or not a valid key expression).
    #[error("key prefix {0:?} is not usable: it must be a non-empty key without wildcards")]
    BadPrefix(String),
    /// The key is not of the expected shape.
    #[error("key {key:?} is not a {expected} key")]
    Shape {
        /// The key.
        key: String,
        /// What was expected.
        expected: &'static str,
    },
    /// An id inside the key is invalid.
    #[error("key {key:?}: {source}")]
    Id {
        /// The key.
        key: String,
        /// Why the id is invalid.
        #[source]
        source: IdError,
    },
}

/// The key space of one cluster: every key is `<prefix>/...`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeySpace {
    prefix: String,
}

impl Default for KeySpace {
    fn default() -> Self {
        KeySpace { prefix: crate::session::DEFAULT_PREFIX.to_string() }
    }
}

fn ke(s: String) -> KeyExpr<'static> {
    // ok: every key is built from a validated prefix and validated ids, so it is canonical.
    KeyExpr::try_from(s).expect("key built from validated parts")
}

impl KeySpace {
    /// A key space under `prefix` (e.g. `dnaas` or `lab/dnaas`).
    pub fn new(prefix: &str) -> Result<KeySpace, KeyError> {
        let bad = || KeyError::BadPrefix(prefix.to_string());
        if prefix.is_empty() || prefix.contains(['*', '$', '#', '?', '@']) {
            return Err(bad());
        }
        let canon = KeyExpr::try_from(prefix.to_string()).map_err(|_| bad())?;
        if canon.as_str() != prefix {
            return Err(bad());
        }
        Ok(KeySpace { prefix: prefix.to_string() })
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// `<p>/jobs/submit`.
    pub fn jobs_submit(&self) -> KeyExpr<'static> {
        ke(format!("{}/jobs/submit", self.prefix))
    }
    /// `<p>/jobs/list`.
    pub fn jobs_list(&self) -> KeyExpr<'static> {
        ke(format!("{}/jobs/list", self.prefix))
    }
    /// `<p>/jobs/<job>/status`.
    pub fn job_status(&self, job: &JobId) -> KeyExpr<'static> {
        ke(format!("{}/jobs/{job}/status", self.prefix))
    }
    /// `<p>/jobs/*/status`: what the coordinator serves.
    pub fn job_status_all(&self) -> KeyExpr<'static> {
        ke(format!("{}/jobs/*/status", self.prefix))
    }
    /// `<p>/jobs/<job>/events`.
    pub fn job_events(&self, job: &JobId) -> KeyExpr<'static> {
        ke(format!("{}/jobs/{job}/events", self.prefix))
    }
    /// `<p>/jobs/<job>/cancel`.
    pub fn job_cancel(&self, job: &JobId) -> KeyExpr<'static> {
        ke(format!("{}/jobs/{job}/cancel", self.prefix))
    }
    /// `<p>/jobs/*/cancel`.
    pub fn job_cancel_all(&self) -> KeyExpr<'static> {
        ke(format!("{}/jobs/*/cancel", self.prefix))
    }
    /// `<p>/tasks/<stage>/<job>/<chunk>`.
    pub fn task(&self, task: &TaskId) -> KeyExpr<'static> {
        ke(format!("{}/tasks/{}/{}/{}", self.prefix, task.stage, task.job, task.chunk))
    }
    /// `<p>/queue/claim`.
    pub fn queue_claim(&self) -> KeyExpr<'static> {
        ke(format!("{}/queue/claim", self.prefix))
    }
    /// `<p>/queue/renew`.
    pub fn queue_renew(&self) -> KeyExpr<'static> {
        ke(format!("{}/queue/renew", self.prefix))
    }
    /// `<p>/queue/complete`.
    pub fn queue_complete(&self) -> KeyExpr<'static> {
        ke(format!("{}/queue/complete", self.prefix))
    }
    /// `<p>/meshes/<hash>`.
    pub fn mesh(&self, hash: &MeshHash) -> KeyExpr<'static> {
        ke(format!("{}/meshes/{hash}", self.prefix))
    }
    /// `<p>/meshes/*`.
    pub fn meshes_all(&self) -> KeyExpr<'static> {
        ke(format!("{}/meshes/*", self.prefix))
    }
    /// `<p>/grasps/<mesh>/<params>`.
    pub fn grasps(&self, mesh: &MeshHash, params: &ParamsHash) -> KeyExpr<'static> {
        ke(format!("{}/grasps/{mesh}/{params}", self.prefix))
    }
    /// `<p>/grasps/<mesh>/*`: every cached set of a mesh.
    pub fn grasps_of_mesh(&self, mesh: &MeshHash) -> KeyExpr<'static> {
        ke(format!("{}/grasps/{mesh}/*", self.prefix))
    }
    /// `<p>/grasps/*/*`: what the coordinator serves.
    pub fn grasps_all(&self) -> KeyExpr<'static> {
        ke(format!("{}/grasps/*/*", self.prefix))
    }
    /// `<p>/workers/<id>`.
    pub fn worker(&self, id: &WorkerId) -> KeyExpr<'static> {
        ke(format!("{}/workers/{id}", self.prefix))
    }
    /// `<p>/workers/*`.
    pub fn workers_all(&self) -> KeyExpr<'static> {
        ke(format!("{}/workers/*", self.prefix))
    }
    /// `<p>/cluster/workers`.
    pub fn cluster_workers(&self) -> KeyExpr<'static> {
        ke(format!("{}/cluster/workers", self.prefix))
    }

    fn rest<'k>(&self, key: &'k str, expected: &'static str) -> Result<Vec<&'k str>, KeyError> {
        let shape = || KeyError::Shape { key: key.to_string(), expected };
        let rest = key.strip_prefix(self.prefix.as_str()).and_then(|r| r.strip_prefix('/'));
        Ok(rest.ok_or_else(shape)?.split('/').collect())
    }

    /// Parses a task key.
    pub fn parse_task(&self, key: &str) -> Result<TaskId, KeyError> {
        let shape = || KeyError::Shape { key: key.to_string(), expected: "task" };
        let id = |source| KeyError::Id { key: key.to_string(), source };
        match self.rest(key, "task")?.as_slice() {
            ["tasks", stage, job, chunk] => {
                let stage: TaskStage = stage.parse().map_err(id)?;
                let job: JobId = job.parse().map_err(id)?;
                if chunk.is_empty() || !chunk.bytes().all(|b| b.is_ascii_digit()) {
                    return Err(shape());
                }
                let chunk = chunk.parse().map_err(|_| shape())?;
                Ok(TaskId { job, stage, chunk })
            }
            _ => Err(shape()),
        }
    }

    /// Parses `<p>/jobs/<job>/<what>` and returns the job and `<what>`.
    pub fn parse_job<'k>(&self, key: &'k str) -> Result<(JobId, &'k str), KeyError> {
        let shape = || KeyError::Shape { key: key.to_string(), expected: "job" };
        match self.rest(key, "job")?.as_slice() {
            ["jobs", job, what @ ("status" | "events" | "cancel")] => {
                let job =
                    job.parse().map_err(|source| KeyError::Id { key: key.to_string(), source })?;
                Ok((job, what))
            }
            _ => Err(shape()),
        }
    }

    /// Parses a worker liveliness key.
    pub fn parse_worker(&self, key: &str) -> Result<WorkerId, KeyError> {
        match self.rest(key, "worker")?.as_slice() {
            ["workers", id] => {
                id.parse().map_err(|source| KeyError::Id { key: key.to_string(), source })
            }
            _ => Err(KeyError::Shape { key: key.to_string(), expected: "worker" }),
        }
    }

    /// Parses a mesh key.
    pub fn parse_mesh(&self, key: &str) -> Result<MeshHash, KeyError> {
        let shape = || KeyError::Shape { key: key.to_string(), expected: "mesh" };
        match self.rest(key, "mesh")?.as_slice() {
            ["meshes", h] => h.parse().map_err(|_| shape()),
            _ => Err(shape()),
        }
    }

    /// Parses a grasp-set key; `None` for the params part means `*` (list all).
    pub fn parse_grasps(&self, key: &str) -> Result<(MeshHash, Option<ParamsHash>), KeyError> {
        let shape = || KeyError::Shape { key: key.to_string(), expected: "grasp set" };
        match self.rest(key, "grasp set")?.as_slice() {
            ["grasps", m, p] => {
                let mesh: MeshHash = m.parse().map_err(|_| shape())?;
                if *p == "*" {
                    return Ok((mesh, None));
                }
                let params =
                    p.parse().map_err(|source| KeyError::Id { key: key.to_string(), source })?;
                Ok((mesh, Some(params)))
            }
            _ => Err(shape()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mesh_hash() -> MeshHash {
        MeshHash([0xab; 32])
    }

    #[test]
    fn every_key_round_trips() {
        for ks in [KeySpace::default(), KeySpace::new("lab/cell-3/dnaas").unwrap()] {
            let p = ks.prefix().to_string();
            let job = JobId::new("j-42").unwrap();
            for stage in
                [TaskStage::Prepare, TaskStage::Sample(3), TaskStage::Collide, TaskStage::Robust]
            {
                let t = TaskId { job: job.clone(), stage, chunk: 17 };
                let k = ks.task(&t);
                assert_eq!(ks.parse_task(k.as_str()).unwrap(), t);
            }
            for (k, what) in [
                (ks.job_status(&job), "status"),
                (ks.job_events(&job), "events"),
                (ks.job_cancel(&job), "cancel"),
            ] {
                assert_eq!(ks.parse_job(k.as_str()).unwrap(), (job.clone(), what));
            }
            let w = WorkerId::new("host-a.1234").unwrap();
            assert_eq!(ks.parse_worker(ks.worker(&w).as_str()).unwrap(), w);
            assert_eq!(ks.parse_mesh(ks.mesh(&mesh_hash()).as_str()).unwrap(), mesh_hash());
            let ph = ParamsHash::new("c".repeat(64)).unwrap();
            assert_eq!(
                ks.parse_grasps(ks.grasps(&mesh_hash(), &ph).as_str()).unwrap(),
                (mesh_hash(), Some(ph))
            );
            assert_eq!(
                ks.parse_grasps(ks.grasps_of_mesh(&mesh_hash()).as_str()).unwrap(),
                (mesh_hash(), None)
            );
            assert_eq!(ks.jobs_submit().as_str(), format!("{p}/jobs/submit"));
            assert_eq!(ks.queue_claim().as_str(), format!("{p}/queue/claim"));
            assert_eq!(ks.queue_renew().as_str(), format!("{p}/queue/renew"));
            assert_eq!(ks.queue_complete().as_str(), format!("{p}/queue/complete"));
            // Wildcard keys intersect their concrete forms.
            assert!(ks.job_status_all().intersects(&ks.job_status(&job)));
            assert!(ks.grasps_all().intersects(&ks.grasps_of_mesh(&mesh_hash())));
            assert!(ks.workers_all().intersects(&ks.worker(&w)));
        }
    }

    #[test]
    fn malformed_keys_are_refused() {
        let ks = KeySpace::default();
        for bad in [
            "dnaas/tasks/prepare/j1",
            "dnaas/tasks/fly/j1/0",
            "dnaas/tasks/prepare/j1/x",
            "other/tasks/prepare/j1/0",
            "dnaas/tasks/prepare/j1/-1",
        ] {
            assert!(ks.parse_task(bad).is_err(), "{bad}");
        }
        assert!(ks.parse_mesh("dnaas/meshes/zz").is_err());
        assert!(ks.parse_job("dnaas/jobs/j1/explode").is_err());
        for bad in ["", "a/*", "a/**", "a//b", "/a", "a/", "$x"] {
            assert!(KeySpace::new(bad).is_err(), "{bad:?}");
        }
    }
}
