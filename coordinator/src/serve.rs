//! The coordinator's zenoh surface: one queryable per key of DESIGN.md §3, each served by
//! a receive loop that spawns a task per query (no work in zenoh callbacks), the worker
//! liveliness subscriber, and the event publisher (which also feeds the in-process event
//! broadcast). The work of each query is an operation of [`crate::ops`], shared with HTTP.

use std::sync::Arc;

use protocol::msg::{
    ClaimReply, ClaimRequest, CompleteRequest, GraspsReply, JobEvent, MAX_RESULTS_PER_REQUEST,
    Refusal, Refused, RenewRequest, StatusReply,
};
use protocol::{JobId, decode, encode};
use tokio::sync::mpsc;
use zenoh::key_expr::KeyExpr;
use zenoh::query::Query;
use zenoh::sample::SampleKind;

use crate::engine::Event;
use crate::ops::{self, Ctx};

/// zenoh's error type, wrapped once.
#[derive(Debug, thiserror::Error)]
#[error("zenoh: {0}")]
pub struct ZenohError(pub String);

fn payload(q: &Query) -> Vec<u8> {
    q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default()
}

async fn reply(q: &Query, bytes: Vec<u8>) {
    if let Err(e) = q.reply(q.key_expr().clone(), bytes).await {
        tracing::debug!(error = %e, key = %q.key_expr(), "reply not sent");
    }
}

fn bad(message: impl Into<String>) -> Refused {
    Refused { code: Refusal::BadRequest, message: message.into(), retry_after_ms: None }
}

/// Declares `key` as a queryable and serves every query with `handler` in its own task.
async fn serve<F, Fut>(
    ctx: &Arc<Ctx>,
    key: KeyExpr<'static>,
    handler: F,
) -> Result<tokio::task::JoinHandle<()>, ZenohError>
where
    F: Fn(Arc<Ctx>, Query) -> Fut + Send + Sync + 'static,
    Fut: std::future::Future<Output = ()> + Send + 'static,
{
    let q = ctx
        .session
        .declare_queryable(key.clone())
        .complete(true)
        .await
        .map_err(|e| ZenohError(e.to_string()))?;
    let ctx = ctx.clone();
    Ok(tokio::spawn(async move {
        while let Ok(query) = q.recv_async().await {
            tokio::spawn(handler(ctx.clone(), query));
        }
        tracing::debug!(%key, "queryable closed");
    }))
}

/// Declares every queryable and subscriber; returns their tasks.
pub(crate) async fn start(
    ctx: Arc<Ctx>,
    mut events: mpsc::UnboundedReceiver<(JobId, JobEvent)>,
) -> Result<Vec<tokio::task::JoinHandle<()>>, ZenohError> {
    let k = ctx.keys.clone();
    let mut tasks = vec![
        serve(&ctx, k.jobs_submit(), handle_submit).await?,
        serve(&ctx, k.queue_claim(), handle_claim).await?,
        serve(&ctx, k.queue_renew(), handle_renew).await?,
        serve(&ctx, k.queue_complete(), handle_complete).await?,
        serve(&ctx, k.job_status_all(), handle_status).await?,
        serve(&ctx, k.job_cancel_all(), handle_cancel).await?,
        serve(&ctx, k.jobs_list(), handle_list).await?,
        serve(&ctx, k.meshes_all(), handle_mesh).await?,
        serve(&ctx, k.grasps_all(), handle_grasps).await?,
        serve(&ctx, k.cluster_workers(), handle_workers).await?,
    ];
    // Worker liveliness.
    let sub = ctx
        .session
        .liveliness()
        .declare_subscriber(k.workers_all())
        .history(true)
        .await
        .map_err(|e| ZenohError(e.to_string()))?;
    let c = ctx.clone();
    tasks.push(tokio::spawn(async move {
        while let Ok(s) = sub.recv_async().await {
            let Ok(w) = c.keys.parse_worker(s.key_expr().as_str()) else { continue };
            match s.kind() {
                SampleKind::Put => {
                    tracing::info!(worker = %w, "worker joined");
                    c.engine.notify(Event::WorkerUp(w));
                }
                SampleKind::Delete => {
                    c.engine.notify(Event::WorkerDown(w));
                }
            }
        }
    }));
    // Event publisher.
    let c = ctx.clone();
    tasks.push(tokio::spawn(async move {
        while let Some((job, event)) = events.recv().await {
            // In-process subscribers (HTTP SSE); none listening is fine.
            let _ = c.events.send((job.clone(), event.clone()));
            if let Err(e) = c.session.put(c.keys.job_events(&job), encode(&event)).await {
                tracing::debug!(error = %e, "event not published");
            }
        }
    }));
    Ok(tasks)
}

async fn handle_submit(ctx: Arc<Ctx>, q: Query) {
    let payload = payload(&q);
    tracing::debug!(bytes = payload.len(), "submission received");
    let answer = ops::submit_bytes(&ctx, payload).await;
    reply(&q, encode(&answer)).await;
}

async fn handle_claim(ctx: Arc<Ctx>, q: Query) {
    let Ok(req) = decode::<ClaimRequest>(&payload(&q)) else {
        let _ = q.reply_err("malformed claim").await;
        return;
    };
    let wait_until = ctx.now() + ctx.claim_wait_ms;
    let r = ctx.engine.claim(req.worker, req.slots, req.capacity, wait_until).await;
    let c = r.unwrap_or_else(|_| ClaimReply { leases: Vec::new() });
    reply(&q, encode(&c)).await;
}

async fn handle_renew(ctx: Arc<Ctx>, q: Query) {
    let Ok(req) = decode::<RenewRequest>(&payload(&q)) else {
        let _ = q.reply_err("malformed renew").await;
        return;
    };
    if let Ok(r) = ctx.engine.renew(req).await {
        reply(&q, encode(&r)).await;
    }
}

async fn handle_complete(ctx: Arc<Ctx>, q: Query) {
    let req = match decode::<CompleteRequest>(&payload(&q)) {
        Ok(r) => r,
        Err(e) => {
            let _ = q.reply_err(format!("malformed results: {e}")).await;
            return;
        }
    };
    if req.results.len() > MAX_RESULTS_PER_REQUEST {
        let n = req.results.len();
        let why = format!("{n} results in one request (at most {MAX_RESULTS_PER_REQUEST})");
        let _ = q.reply_err(why).await;
        return;
    }
    // The engine thread replies only after the results are flushed: the reply is the ack.
    // No reply (the engine stopped, or the result could not be made durable): the worker
    // retries.
    if let Ok(r) = ctx.engine.complete(req).await {
        reply(&q, encode(&r)).await;
    }
}

fn status_reply(r: Result<protocol::msg::JobStatus, Refused>) -> StatusReply {
    match r {
        Ok(s) => StatusReply::Status(s),
        Err(r) => StatusReply::Refused(r),
    }
}

async fn handle_status(ctx: Arc<Ctx>, q: Query) {
    let answer = match ctx.keys.parse_job(q.key_expr().as_str()) {
        Ok((job, _)) => status_reply(ops::status(&ctx, job).await),
        Err(e) => StatusReply::Refused(bad(e.to_string())),
    };
    reply(&q, encode(&answer)).await;
}

async fn handle_cancel(ctx: Arc<Ctx>, q: Query) {
    let answer = match ctx.keys.parse_job(q.key_expr().as_str()) {
        Ok((job, _)) => status_reply(ops::cancel(&ctx, job).await),
        Err(e) => StatusReply::Refused(bad(e.to_string())),
    };
    reply(&q, encode(&answer)).await;
}

async fn handle_list(ctx: Arc<Ctx>, q: Query) {
    match ops::list(&ctx).await {
        Ok(l) => reply(&q, encode(&l)).await,
        Err(r) => {
            let _ = q.reply_err(format!("{}: {}", r.code.code(), r.message)).await;
        }
    }
}

async fn handle_workers(ctx: Arc<Ctx>, q: Query) {
    match ops::workers(&ctx).await {
        Ok(w) => reply(&q, encode(&w)).await,
        Err(r) => {
            let _ = q.reply_err(format!("{}: {}", r.code.code(), r.message)).await;
        }
    }
}

async fn handle_mesh(ctx: Arc<Ctx>, q: Query) {
    let Ok(hash) = ctx.keys.parse_mesh(q.key_expr().as_str()) else {
        let _ = q.reply_err("malformed mesh key").await;
        return;
    };
    match ops::mesh_blob(&ctx, hash).await {
        Ok(bytes) => reply(&q, bytes).await,
        Err(r) => {
            let _ = q.reply_err(r.message).await;
        }
    }
}

async fn handle_grasps(ctx: Arc<Ctx>, q: Query) {
    let (mesh, params) = match ctx.keys.parse_grasps(q.key_expr().as_str()) {
        Ok(x) => x,
        Err(e) => {
            reply(&q, encode(&GraspsReply::Refused(bad(e.to_string())))).await;
            return;
        }
    };
    let r = match params {
        None => ops::grasp_sets(&ctx, mesh).await.map(|l| encode(&GraspsReply::List(l))),
        Some(p) => match ops::grasp_set_bytes(&ctx, mesh, p.clone()).await {
            Ok(Some(bytes)) => Ok(bytes),
            Ok(None) => Ok(encode(&GraspsReply::Refused(ops::no_grasp_set(&ctx, mesh, &p).await))),
            Err(e) => Err(e),
        },
    };
    match r {
        Ok(bytes) => reply(&q, bytes).await,
        Err(r) => reply(&q, encode(&GraspsReply::Refused(r))).await,
    }
}
