//! The command-line flags every binary shares, defined once (feature `cli`): how to reach
//! the cluster ([`ZenohArgs`]: `--connect`, `--zenoh-config`, `--prefix`, `--tls-ca`,
//! `--tls-cert`, `--tls-key`), the coordinator's `--listen` ([`ListenArgs`]), and the
//! range-checked parsers of the thread and slot counts. Out-of-range values are refused by
//! clap with the flag's name (exit 2), never clamped. Also what every binary's `main` does
//! the same way: [`parse_args`] (clap's errors with every line cut to a readable length, so
//! a megabyte-long argument is not echoed back), [`init_logging`] (`--log-format text|json`,
//! [`LogArgs`]) and [`shutdown_signal`] (Ctrl-C or SIGTERM).

use std::path::PathBuf;

use clap::builder::{RangedU64ValueParser, TypedValueParser};

use crate::keys::KeySpace;
use crate::session::{
    DEFAULT_PREFIX, Program, Resolved, SessionConfigError, SessionSpec, TlsFiles,
};

/// Most compute threads one process may ask for (`0` means one per core).
pub const MAX_THREADS: usize = 512;
/// Most tasks one worker may hold at once.
pub const MAX_SLOTS: u32 = 256;

/// How to reach the cluster: the zenoh flags of every binary.
#[derive(Debug, Clone, clap::Args)]
pub struct ZenohArgs {
    /// Router to connect to (repeatable), e.g. tls/router.example:7447. Replaces the
    /// --zenoh-config file's connect endpoints; default: the file's, else tcp/127.0.0.1:7447.
    /// (A coordinator given --connect runs behind that router instead of routing.)
    #[arg(long, value_name = "ENDPOINT", value_parser = parse_endpoint)]
    pub connect: Vec<String>,
    /// A zenoh config file (JSON5 or YAML, see deploy/). Its endpoints are used unless
    /// --listen/--connect is given; the --tls-* flags override its TLS paths.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Key prefix of the cluster.
    #[arg(long, value_name = "PREFIX", default_value = DEFAULT_PREFIX, value_parser = parse_prefix)]
    pub prefix: KeySpace,
    /// CA certificate(s) that sign the cluster's certificates (PEM); needs tls/ endpoints.
    #[arg(long, value_name = "FILE")]
    pub tls_ca: Option<PathBuf>,
    /// This process's certificate (PEM, signed by the CA); its common name is its ACL role.
    #[arg(long, value_name = "FILE", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// This process's private key (PEM).
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
}

/// The coordinator's `--listen`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ListenArgs {
    /// Route zenoh and listen here (repeatable), e.g. tcp/0.0.0.0:7447 to accept other
    /// machines. Replaces the --zenoh-config file's listen endpoints; default: the file's,
    /// else tcp/127.0.0.1:7447.
    #[arg(long, value_name = "ENDPOINT", value_parser = parse_endpoint, conflicts_with = "connect")]
    pub listen: Vec<String>,
}

impl ZenohArgs {
    /// The key space of `--prefix`.
    pub fn keys(&self) -> KeySpace {
        self.prefix.clone()
    }

    /// The session config of `program`; `listen` only for the coordinator.
    pub fn resolve(
        &self,
        program: Program,
        listen: &ListenArgs,
    ) -> Result<Resolved, SessionConfigError> {
        let spec = SessionSpec {
            listen: listen.listen.clone(),
            connect: self.connect.clone(),
            file: self.zenoh_config.clone(),
            tls: TlsFiles {
                ca: self.tls_ca.clone(),
                cert: self.tls_cert.clone(),
                key: self.tls_key.clone(),
            },
        };
        crate::session::resolve(program, &spec)
    }
}

fn parse_endpoint(s: &str) -> Result<String, String> {
    s.parse::<zenoh::config::EndPoint>()
        .map(|_| s.to_string())
        .map_err(|e| format!("not a zenoh endpoint like tcp/HOST:PORT or tls/HOST:PORT: {e}"))
}

fn parse_prefix(s: &str) -> Result<KeySpace, String> {
    KeySpace::new(s).map_err(|e| e.to_string())
}

/// Parser of a number from `lo` to `hi` inclusive (clap names the flag when it is out of
/// range).
pub fn u64_in(lo: u64, hi: u64) -> impl TypedValueParser<Value = u64> {
    RangedU64ValueParser::<u64>::new().range(lo..=hi)
}

/// [`u64_in`] for sizes and counts.
pub fn usize_in(lo: usize, hi: usize) -> impl TypedValueParser<Value = usize> {
    RangedU64ValueParser::<usize>::new().range(lo as u64..=hi as u64)
}

/// [`u64_in`] for 32-bit counts.
pub fn u32_in(lo: u32, hi: u32) -> impl TypedValueParser<Value = u32> {
    RangedU64ValueParser::<u32>::new().range(u64::from(lo)..=u64::from(hi))
}

/// Parser of a compute-thread count: `0` (one per core) to [`MAX_THREADS`].
pub fn threads_parser() -> impl TypedValueParser<Value = usize> {
    usize_in(0, MAX_THREADS)
}

/// Parser of a slot count: 1 to [`MAX_SLOTS`].
pub fn slots_parser() -> impl TypedValueParser<Value = u32> {
    u32_in(1, MAX_SLOTS)
}

/// Where the bench binaries find real meshes: `explicit` (`--meshes DIR`) must be a folder;
/// without it `../shared/meshes` is used when present, and `None` means "plan generated
/// parts instead" (the benches say which they used).
pub fn bench_meshes(explicit: Option<&std::path::Path>) -> Result<Option<PathBuf>, String> {
    match explicit {
        Some(dir) if dir.is_dir() => Ok(Some(dir.to_path_buf())),
        Some(dir) => Err(format!("--meshes {}: not a folder", dir.display())),
        None => {
            let shared = PathBuf::from(DEFAULT_BENCH_MESHES);
            Ok(shared.is_dir().then_some(shared))
        }
    }
}

/// The folder [`bench_meshes`] looks in by default (the shared meshes beside the project).
pub const DEFAULT_BENCH_MESHES: &str = "../shared/meshes";

/// How the binaries write log lines to stderr (`--log-format`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// One line per event for people (colour on a terminal).
    #[default]
    Text,
    /// One JSON object per line (timestamp, level, target, fields, and the spans the event
    /// is in, e.g. `{"name": "job", "job": "j-..."}`), for a log pipeline.
    Json,
}

/// `--log-format`, shared by the three binaries.
#[derive(Debug, Clone, clap::Args)]
pub struct LogArgs {
    /// Log lines on stderr: text, or json (one object per line, with the job and task spans
    /// each line is in). `RUST_LOG` sets the levels.
    #[arg(long, value_enum, default_value_t = LogFormat::Text, global = true)]
    pub log_format: LogFormat,
}

/// Installs the global tracing subscriber: `format` on stderr, levels from `RUST_LOG` or
/// else `default_filter` (e.g. `"info,zenoh=warn"`).
pub fn init_logging(format: LogFormat, default_filter: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter));
    let fmt = tracing_subscriber::fmt().with_writer(std::io::stderr).with_env_filter(filter);
    match format {
        LogFormat::Text => {
            fmt.with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr())).init();
        }
        LogFormat::Json => fmt.json().with_current_span(true).with_span_list(true).init(),
    }
}

/// A line for the operator: `program: message` on stderr with `--log-format text`, an info
/// event (one JSON object like every other line) with `--log-format json`.
pub fn notice(format: LogFormat, program: &str, message: &str) {
    match format {
        LogFormat::Text => eprintln!("{program}: {message}"),
        LogFormat::Json => tracing::info!("{message}"),
    }
}

/// The error a binary exits with: `error: ...` on stderr, or an error event in JSON.
pub fn fatal(format: LogFormat, message: &str) {
    match format {
        LogFormat::Text => eprintln!("error: {message}"),
        LogFormat::Json => tracing::error!("{message}"),
    }
}

/// The longest line of a command-line error that is printed whole (characters).
const ERROR_LINE_MAX: usize = 240;

/// Parses the process's arguments into `T`, or prints clap's message and exits (0 for
/// `--help` and `--version`, 2 for an error) with every line longer than 240 characters cut,
/// since clap quotes the offending argument whole.
pub fn parse_args<T: clap::Parser>() -> T {
    match T::try_parse() {
        Ok(t) => t,
        Err(e) => {
            let text = e.render().to_string();
            let text = cut_lines(&text, ERROR_LINE_MAX);
            if e.use_stderr() {
                eprint!("{text}");
            } else {
                print!("{text}");
            }
            std::process::exit(e.exit_code());
        }
    }
}

/// `text` with every line longer than `max` characters cut to `max` and marked.
fn cut_lines(text: &str, max: usize) -> String {
    let mut out = String::with_capacity(text.len().min(64 << 10));
    for line in text.split_inclusive('\n') {
        let body = line.trim_end_matches('\n');
        let n = body.chars().count();
        if n > max {
            out.extend(body.chars().take(max));
            out.push_str(&format!("... ({} more characters)", n - max));
            if line.ends_with('\n') {
                out.push('\n');
            }
        } else {
            out.push_str(line);
        }
    }
    out
}

/// Resolves on Ctrl-C or SIGTERM (what a terminal and a service manager send).
pub async fn shutdown_signal() {
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term => {}
    }
}

#[cfg(test)]
mod tests {
    use clap::{CommandFactory, Parser};

    use super::*;

    #[derive(Debug, Parser)]
    struct T {
        #[command(flatten)]
        z: ZenohArgs,
        #[command(flatten)]
        l: ListenArgs,
        #[arg(long, value_parser = threads_parser(), default_value_t = 0)]
        threads: usize,
        #[arg(long, value_parser = slots_parser(), default_value_t = 2)]
        slots: u32,
    }

    fn err(args: &[&str]) -> String {
        let mut v = vec!["t"];
        v.extend_from_slice(args);
        T::try_parse_from(v).unwrap_err().to_string()
    }

    #[test]
    fn flags_parse_and_bad_values_name_their_flag() {
        T::command().debug_assert();
        let t = T::try_parse_from(["t", "--connect", "tls/h:7447", "--prefix", "lab/x"]).unwrap();
        assert_eq!(t.z.connect, ["tls/h:7447"]);
        assert_eq!(t.z.keys().prefix(), "lab/x");
        assert!(t.l.listen.is_empty());
        assert_eq!(T::try_parse_from(["t"]).unwrap().z.keys().prefix(), DEFAULT_PREFIX);
        assert!(err(&["--threads", "10000"]).contains("--threads"));
        assert!(err(&["--slots", "0"]).contains("--slots"));
        assert!(err(&["--slots", "257"]).contains("--slots"));
        assert!(err(&["--connect", "nonsense"]).contains("--connect"));
        assert!(err(&["--prefix", "a/*"]).contains("--prefix"));
        assert!(err(&["--tls-cert", "c.pem"]).contains("--tls-key"));
        assert!(err(&["--listen", "tcp/a:1", "--connect", "tcp/b:1"]).contains("--connect"));
        assert_eq!(T::try_parse_from(["t", "--threads", "512"]).unwrap().threads, 512);
    }

    #[test]
    fn a_huge_argument_is_not_echoed_whole() {
        let huge = "x".repeat(1 << 20);
        // clap quotes an unexpected argument whole (and once more in its tip).
        let e = T::try_parse_from(["prog", &huge]).unwrap_err();
        assert!(e.render().to_string().len() > 1 << 20, "the premise: clap echoes it whole");
        let text = cut_lines(&e.render().to_string(), ERROR_LINE_MAX);
        assert!(text.len() < 4096, "{} bytes", text.len());
        assert!(text.contains("more characters"), "{text}");
        assert_eq!(cut_lines("short\nlines\n", 10), "short\nlines\n");
    }
}
