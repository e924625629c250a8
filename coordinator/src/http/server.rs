//! The HTTP accept loop over hyper's HTTP/1 server: at most `max_connections` connections
//! at once, a header read timeout (slow-loris clients and idle keep-alive connections are
//! closed), `TCP_NODELAY`, and graceful shutdown: stop accepting, let in-flight requests
//! finish, then drop what is left after the drain timeout.
//!
//! A connection is *busy* from the moment its request head is in (hyper calls the service)
//! until its response body is sent or dropped (an event stream stays busy), and *idle*
//! otherwise: waiting for a first request head (as a slow-loris client does forever) or
//! kept alive between requests. At the cap, a new connection closes the one idle the
//! longest; only when every connection is busy does the loop wait for one to finish or
//! turn idle (further clients wait in the listen backlog). So slow or idle sockets can
//! never hold a normal request off, and a request being served is never cut.

use std::collections::HashMap;
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll};
use std::time::Instant;

use axum::Router;
use axum::body::{Body, Bytes};
use hyper::body::{Body as HttpBody, Frame, Incoming, SizeHint};
use hyper::server::conn::http1;
use hyper::{Request, Response};
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::net::TcpListener;
use tokio::sync::{Notify, oneshot, watch};
use tokio::task::JoinSet;
use tower::ServiceExt;

use crate::http::HttpConfig;
use crate::http::state::until_true;

/// One open connection as the accept loop sees it.
struct Entry {
    /// Requests in flight (head in, response body not yet done).
    busy: usize,
    /// When it last became idle (accepted, or its last response ended).
    idle_since: Instant,
    /// Closes the connection (sent only while it is idle).
    evict: Option<oneshot::Sender<()>>,
}

/// The open connections, shared by the accept loop, the connection tasks and the
/// response bodies.
#[derive(Default)]
struct Registry {
    conns: Mutex<(u64, HashMap<u64, Entry>)>,
    /// Signalled whenever a connection closes or turns idle.
    changed: Notify,
}

impl Registry {
    fn lock(&self) -> MutexGuard<'_, (u64, HashMap<u64, Entry>)> {
        // A panic while holding this lock leaves the map consistent (every update is one
        // statement), so a poisoned lock is still usable.
        self.conns.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Adds an idle connection; returns its id and its eviction signal.
    fn register(&self) -> (u64, oneshot::Receiver<()>) {
        let (tx, rx) = oneshot::channel();
        let mut g = self.lock();
        g.0 += 1;
        let id = g.0;
        g.1.insert(id, Entry { busy: 0, idle_since: Instant::now(), evict: Some(tx) });
        (id, rx)
    }

    fn unregister(&self, id: u64) {
        self.lock().1.remove(&id);
        self.changed.notify_waiters();
    }

    /// Marks a request of connection `id` in flight; `None` when the connection was just
    /// evicted (it is being closed, so the request is never answered).
    fn begin(self: &Arc<Self>, id: u64) -> Option<Busy> {
        let mut g = self.lock();
        let e = g.1.get_mut(&id)?;
        e.busy += 1;
        Some(Busy { registry: self.clone(), id })
    }

    /// Whether a new connection may be served: below `cap`, or after closing the
    /// connection idle the longest. `false` when every connection is busy.
    fn make_room(&self, cap: usize) -> bool {
        let mut g = self.lock();
        if g.1.len() < cap {
            return true;
        }
        let oldest = g.1.iter().filter(|(_, e)| e.busy == 0).min_by_key(|(_, e)| e.idle_since);
        let Some((&id, _)) = oldest else { return false };
        if let Some(e) = g.1.remove(&id)
            && let Some(tx) = e.evict
        {
            let _ = tx.send(());
        }
        tracing::debug!(conn = id, "HTTP connection cap reached: closed the oldest idle one");
        true
    }
}

/// A request in flight; dropped when its response body is done.
struct Busy {
    registry: Arc<Registry>,
    id: u64,
}

impl Drop for Busy {
    fn drop(&mut self) {
        let idle = {
            let mut g = self.registry.lock();
            match g.1.get_mut(&self.id) {
                Some(e) => {
                    e.busy = e.busy.saturating_sub(1);
                    if e.busy == 0 {
                        e.idle_since = Instant::now();
                    }
                    e.busy == 0
                }
                None => false,
            }
        };
        if idle {
            self.registry.changed.notify_waiters();
        }
    }
}

/// A response body that keeps its connection busy until it is sent or dropped.
struct Tracked {
    body: Body,
    _busy: Option<Busy>,
}

impl HttpBody for Tracked {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::Error>>> {
        Pin::new(&mut self.body).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.body.size_hint()
    }
}

/// The answer to a request whose connection is being closed (never sent in practice).
fn closing() -> Response<Tracked> {
    let body = Body::from(r#"{"error":{"code":"internal","message":"connection closed"}}"#);
    let mut r = Response::new(Tracked { body, _busy: None });
    *r.status_mut() = hyper::StatusCode::SERVICE_UNAVAILABLE;
    r
}

/// Serves `router` on `listener` until `shutdown` resolves, then drains.
pub async fn serve(
    listener: TcpListener,
    router: Router,
    cfg: HttpConfig,
    shutdown: impl Future<Output = ()>,
) -> std::io::Result<()> {
    let cap = cfg.max_connections.max(1);
    let registry = Arc::new(Registry::default());
    let (drain_tx, drain_rx) = watch::channel(false);
    let mut conns = JoinSet::new();
    tokio::pin!(shutdown);
    'accept: loop {
        let (stream, peer) = tokio::select! {
            r = listener.accept() => match r {
                Ok(x) => x,
                Err(e) => {
                    // Out of file descriptors and the like: back off rather than spin.
                    tracing::warn!(error = %e, "HTTP accept failed");
                    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        // Room for it: below the cap, or by closing the connection idle the longest; when
        // every connection is busy, wait until one ends or turns idle.
        loop {
            let changed = registry.changed.notified();
            if registry.make_room(cap) {
                break;
            }
            tokio::select! {
                () = changed => {}
                () = &mut shutdown => break 'accept,
            }
        }
        let _ = stream.set_nodelay(true);
        let (id, evicted) = registry.register();
        let reg = registry.clone();
        let router = router.clone();
        let service = hyper::service::service_fn(move |req: Request<Incoming>| {
            let busy = reg.begin(id);
            let router = router.clone();
            async move {
                // Evicted as its head came in: the connection is being closed, so the
                // handler is not run at all.
                let Some(busy) = busy else { return Ok(closing()) };
                let resp = match router.oneshot(req).await {
                    Ok(r) => r,
                    Err(never) => match never {},
                };
                let resp = resp.map(|body| Tracked { body, _busy: Some(busy) });
                Ok::<_, std::convert::Infallible>(resp)
            }
        });
        let mut drain = drain_rx.clone();
        let header_timeout = cfg.header_timeout;
        let reg = registry.clone();
        conns.spawn(async move {
            let mut builder = http1::Builder::new();
            builder.timer(TokioTimer::new()).header_read_timeout(header_timeout);
            let conn = builder.serve_connection(TokioIo::new(stream), service);
            tokio::pin!(conn);
            let result = tokio::select! {
                r = conn.as_mut() => r,
                () = until_true(&mut drain) => {
                    conn.as_mut().graceful_shutdown();
                    conn.as_mut().await
                }
                // Idle (no request in flight): closing it loses nothing.
                Ok(()) = evicted => Ok(()),
            };
            reg.unregister(id);
            if let Err(e) = result {
                tracing::debug!(%peer, error = %e, "HTTP connection ended with an error");
            }
        });
        while conns.try_join_next().is_some() {}
    }
    tracing::info!(open = conns.len(), "HTTP server draining");
    let _ = drain_tx.send(true);
    let drained = tokio::time::timeout(cfg.drain_timeout, async {
        while conns.join_next().await.is_some() {}
    })
    .await;
    if drained.is_err() {
        tracing::warn!(left = conns.len(), "HTTP connections still open after the drain timeout");
        conns.abort_all();
    }
    Ok(())
}
