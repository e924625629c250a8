//! HTTP settings: where to listen and the transport limits of an upload service
//! (reference A4: size limits, slow clients time out, a bounded number of connections).

use std::net::SocketAddr;
use std::time::Duration;

/// Settings of the HTTP server.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HttpConfig {
    /// Listen address (default `127.0.0.1:8080`).
    pub addr: SocketAddr,
    /// Largest accepted upload body, bytes (default 64 MiB, the planner's file limit).
    pub max_upload_bytes: usize,
    /// Connections open at once (default 256). At the cap a new connection closes the one
    /// idle the longest (no request in flight); only when every one is busy do more wait in
    /// the listen backlog.
    pub max_connections: usize,
    /// A request's headers must arrive within this (default 10 s); also the idle limit of
    /// a keep-alive connection and of a stalled body.
    pub header_timeout: Duration,
    /// A request body must arrive completely within this (default 120 s).
    pub body_timeout: Duration,
    /// At shutdown, connections get this long to finish (default 5 s).
    pub drain_timeout: Duration,
}

/// The default listen address of the embedded service.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";

impl Default for HttpConfig {
    fn default() -> Self {
        HttpConfig {
            addr: SocketAddr::from(([127, 0, 0, 1], 8080)),
            max_upload_bytes: planner::mesh::Limits::default().max_bytes,
            max_connections: 256,
            header_timeout: Duration::from_secs(10),
            body_timeout: Duration::from_secs(120),
            drain_timeout: Duration::from_secs(5),
        }
    }
}
