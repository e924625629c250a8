//! `GET /api/v1/jobs/{job}/events`: server-sent events from the engine's job events (the
//! same ones published on zenoh, taken from the in-process broadcast). The stream opens with
//! the job's current status, then sends `progress` per finished task and ends with `done`,
//! `failed` or `cancelled`. Each event's data is JSON with at least `job_id` and `state`.
//! It also ends when the server shuts down.

use std::convert::Infallible;
use std::time::Duration;

use axum::extract::{Path, State};
use axum::response::sse::{Event, KeepAlive, Sse};
use futures::Stream;
use protocol::JobId;
use protocol::msg::{JobEvent, JobState, JobStatus};
use serde_json::json;
use tokio::sync::{broadcast, watch};

use crate::http::jobs::{parse_job, stages};
use crate::http::state::until_true;
use crate::http::{ApiError, AppState};
use crate::ops::{self, Ctx};

fn sse(name: &str, data: serde_json::Value) -> Event {
    Event::default().event(name).data(data.to_string())
}

/// The event describing a status snapshot, and whether it is the last one.
fn of_status(s: &JobStatus) -> (Event, bool) {
    let job = s.job.as_str();
    let ev = match s.state {
        JobState::Done => sse(
            "done",
            json!({"job_id": job, "state": "done", "mesh_hash": s.mesh_hash.to_string(),
                   "params_hash": s.params_hash.as_str(), "progress": stages(&s.progress)}),
        ),
        JobState::Failed => {
            sse("failed", json!({"job_id": job, "state": "failed", "error": s.error}))
        }
        JobState::Cancelled => sse("cancelled", json!({"job_id": job, "state": "cancelled"})),
        JobState::Queued | JobState::Running => sse(
            "progress",
            json!({"job_id": job, "state": s.state.name(), "progress": stages(&s.progress)}),
        ),
    };
    (ev, s.state.is_terminal())
}

/// The event of an engine publication, and whether it is the last one.
fn of_event(job: &JobId, e: &JobEvent) -> (Event, bool) {
    let job = job.as_str();
    match e {
        JobEvent::Progress(p) => (
            sse("progress", json!({"job_id": job, "state": "running", "progress": stages(p)})),
            false,
        ),
        JobEvent::Done { mesh_hash, params_hash } => (
            sse(
                "done",
                json!({"job_id": job, "state": "done", "mesh_hash": mesh_hash.to_string(),
                       "params_hash": params_hash.as_str()}),
            ),
            true,
        ),
        JobEvent::Failed { reason } => {
            (sse("failed", json!({"job_id": job, "state": "failed", "error": reason})), true)
        }
        JobEvent::Cancelled => {
            (sse("cancelled", json!({"job_id": job, "state": "cancelled"})), true)
        }
    }
}

/// What the stream still has to do.
struct Feed {
    ctx: std::sync::Arc<Ctx>,
    job: JobId,
    rx: broadcast::Receiver<(JobId, JobEvent)>,
    shutdown: watch::Receiver<bool>,
    first: Option<JobStatus>,
    finished: bool,
}

impl Feed {
    async fn next(&mut self) -> Option<Event> {
        if self.finished {
            return None;
        }
        if let Some(s) = self.first.take() {
            let (ev, last) = of_status(&s);
            self.finished = last;
            return Some(ev);
        }
        loop {
            tokio::select! {
                r = self.rx.recv() => match r {
                    Ok((job, e)) if job == self.job => {
                        let (ev, last) = of_event(&job, &e);
                        self.finished = last;
                        return Some(ev);
                    }
                    Ok(_) => continue,
                    Err(broadcast::error::RecvError::Lagged(n)) => {
                        // Missed some: the current status says where the job is.
                        tracing::debug!(job = %self.job, missed = n, "event stream lagged");
                        let s = ops::status(&self.ctx, self.job.clone()).await.ok()?;
                        let (ev, last) = of_status(&s);
                        self.finished = last;
                        return Some(ev);
                    }
                    Err(broadcast::error::RecvError::Closed) => return None,
                },
                () = until_true(&mut self.shutdown) => return None,
            }
        }
    }
}

/// `GET /api/v1/jobs/{job}/events`.
pub(crate) async fn stream(
    State(st): State<AppState>,
    Path(job): Path<String>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let job = parse_job(&job)?;
    // Subscribe before reading the status, so nothing falls between the two.
    let rx = st.ctx.events.subscribe();
    let first = ops::status(&st.ctx, job.clone()).await?;
    let feed = Feed {
        ctx: st.ctx.clone(),
        job,
        rx,
        shutdown: st.shutdown.clone(),
        first: Some(first),
        finished: false,
    };
    let stream = futures::stream::unfold(feed, |mut feed| async move {
        feed.next().await.map(|ev| (Ok::<_, Infallible>(ev), feed))
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}
