//! Zenoh session configuration shared by every binary: `--listen`, `--connect`,
//! `--zenoh-config FILE`. Multicast and gossip scouting are off unless the config file turns
//! them on, so nothing connects to anything it was not told about.

use std::path::Path;

/// A configuration that cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum SessionConfigError {
    /// The zenoh config file could not be read or parsed.
    #[error("zenoh config file {path}: {why}")]
    File {
        /// The file.
        path: String,
        /// Why.
        why: String,
    },
    /// A setting was refused by zenoh (a malformed endpoint, say).
    #[error("zenoh setting {key} = {value}: {why}")]
    Setting {
        /// The setting.
        key: &'static str,
        /// The value.
        value: String,
        /// Why.
        why: String,
    },
}

/// The session's role.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Routes for others (the coordinator with `--listen`, so no zenohd is needed).
    Router,
    /// Connects to a router (workers, clients, a coordinator behind zenohd).
    Client,
}

fn set(c: &mut zenoh::Config, key: &'static str, value: String) -> Result<(), SessionConfigError> {
    c.insert_json5(key, &value).map_err(|e| SessionConfigError::Setting {
        key,
        value,
        why: e.to_string(),
    })
}

fn json_list(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|e| format!("{e:?}")).collect();
    format!("[{}]", quoted.join(","))
}

/// Builds a session config. `file` is loaded first; the flags override it. With
/// `wait_for_router`, a client's `open()` retries until its router is reachable (workers
/// may start before the coordinator); otherwise it fails at once.
pub fn zenoh_config(
    mode: Mode,
    listen: &[String],
    connect: &[String],
    file: Option<&Path>,
    wait_for_router: bool,
) -> Result<zenoh::Config, SessionConfigError> {
    let mut c = match file {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| SessionConfigError::File {
            path: p.display().to_string(),
            why: e.to_string(),
        })?,
        None => {
            let mut c = zenoh::Config::default();
            set(&mut c, "scouting/multicast/enabled", "false".into())?;
            set(&mut c, "scouting/gossip/enabled", "false".into())?;
            c
        }
    };
    let m = match mode {
        Mode::Router => "\"router\"",
        Mode::Client => "\"client\"",
    };
    set(&mut c, "mode", m.into())?;
    if !listen.is_empty() {
        set(&mut c, "listen/endpoints", json_list(listen))?;
    } else if mode == Mode::Client {
        set(&mut c, "listen/endpoints", "[]".into())?;
    }
    if !connect.is_empty() {
        set(&mut c, "connect/endpoints", json_list(connect))?;
    }
    if mode == Mode::Client && wait_for_router {
        set(&mut c, "connect/timeout_ms", "-1".into())?;
        set(&mut c, "connect/exit_on_failure", "false".into())?;
    }
    // Detect silent peers in seconds rather than the 10 s default.
    set(&mut c, "transport/link/tx/lease", "3000".into())?;
    Ok(c)
}

/// The default endpoint of a local coordinator.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";
