//! A private test network made of Linux network namespaces: one "switch" namespace holding
//! a bridge, and one namespace per host joined to the bridge by a veth pair, each host with
//! its own address in 10.77.0.0/24. Nothing is created in the caller's namespace, so the
//! test traffic can only reach the namespaces made here, and deleting the namespaces
//! removes every link and the bridge with them.
//!
//! Names are `dnmh-<pid>-<seq>-...` (unique per run and per topology). Leftovers of a run
//! that crashed (its pid no longer a running test) are removed by [`preclean`]; SIGINT and
//! SIGTERM remove everything still registered before the process exits ([`install_signal_cleanup`]).

use std::net::Ipv4Addr;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU32, Ordering};

/// Prefix of every namespace this test creates.
const PREFIX: &str = "dnmh-";
/// First three octets of the private test subnet (only inside the namespaces).
const SUBNET: [u8; 3] = [10, 77, 0];

/// Namespaces created and not yet deleted (for the signal handler).
static LIVE: Mutex<Vec<String>> = Mutex::new(Vec::new());
static SEQ: AtomicU32 = AtomicU32::new(0);

/// Runs `ip ARGS`; returns stderr on failure.
pub(crate) fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
    }
}

fn ip_ok(args: &[&str]) {
    if let Err(e) = ip(args) {
        panic!("{e}");
    }
}

fn ip_stdout(args: &[&str]) -> String {
    Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
        .unwrap_or_default()
}

fn live() -> std::sync::MutexGuard<'static, Vec<String>> {
    LIVE.lock().unwrap_or_else(|p| p.into_inner())
}

/// Kills every process inside `ns` with SIGKILL, then deletes it (errors ignored: this
/// runs on every cleanup path).
fn destroy(ns: &str) {
    for pid in ip_stdout(&["netns", "pids", ns]).split_whitespace() {
        let _ = Command::new("kill").args(["-KILL", pid]).stderr(Stdio::null()).status();
    }
    let _ = ip(&["netns", "del", ns]);
    live().retain(|n| n != ns);
}

/// Whether `pid` is a running multihost test process.
fn is_live_test(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/comm"))
        .is_ok_and(|comm| comm.trim_end().starts_with("multihost"))
}

/// Deletes the namespaces (and so the links and bridges) of earlier runs that crashed or
/// were killed: those whose creator pid is not a running multihost test.
pub(crate) fn preclean() {
    let listing = ip_stdout(&["netns", "list"]);
    for line in listing.lines() {
        let Some(name) = line.split_whitespace().next() else { continue };
        let Some(rest) = name.strip_prefix(PREFIX) else { continue };
        let pid = rest.split('-').next().and_then(|p| p.parse::<u32>().ok());
        if pid.is_some_and(|p| p != std::process::id() && !is_live_test(p)) {
            eprintln!("multihost: removing leftover namespace {name} of a crashed run");
            destroy(name);
        }
    }
}

/// On SIGINT or SIGTERM: deletes every namespace still registered (killing the processes
/// in them), then exits with 130. Installed once per process.
pub(crate) fn install_signal_cleanup() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        std::thread::Builder::new()
            .name("multihost-signals".into())
            .spawn(|| {
                let rt = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
                    Ok(rt) => rt,
                    Err(e) => {
                        eprintln!("multihost: no signal cleanup ({e})");
                        return;
                    }
                };
                rt.block_on(async {
                    use tokio::signal::unix::{SignalKind, signal};
                    let (Ok(mut int), Ok(mut term)) =
                        (signal(SignalKind::interrupt()), signal(SignalKind::terminate()))
                    else {
                        eprintln!("multihost: no signal cleanup (cannot install handlers)");
                        return;
                    };
                    tokio::select! {
                        _ = int.recv() => {}
                        _ = term.recv() => {}
                    }
                });
                let names: Vec<String> = live().clone();
                eprintln!("multihost: interrupted; removing namespaces {names:?}");
                for n in names.iter().rev() {
                    destroy(n);
                }
                std::process::exit(130);
            })
            .expect("signal thread");
    });
}

/// One host: a namespace with `eth0` at `addr`, plugged into the switch at `port`.
#[derive(Debug, Clone)]
pub(crate) struct Host {
    /// Namespace name.
    pub(crate) ns: String,
    /// Address on the test subnet.
    pub(crate) addr: Ipv4Addr,
    /// The switch-side end of its veth pair.
    port: String,
}

/// The switch namespace and the hosts plugged into it.
#[derive(Debug)]
pub(crate) struct Net {
    base: String,
    switch: String,
    hosts: Vec<Host>,
}

impl Net {
    /// A new network with an empty bridge.
    pub(crate) fn new() -> Net {
        let base =
            format!("{PREFIX}{}-{}", std::process::id(), SEQ.fetch_add(1, Ordering::Relaxed));
        let switch = format!("{base}-sw");
        ip_ok(&["netns", "add", &switch]);
        live().push(switch.clone());
        let net = Net { base, switch, hosts: Vec::new() };
        ip_ok(&["-n", &net.switch, "link", "add", "br0", "type", "bridge"]);
        ip_ok(&["-n", &net.switch, "link", "set", "br0", "up"]);
        net
    }

    /// Adds host `name` with address 10.77.0.`octet`, plugged in and up.
    pub(crate) fn add_host(&mut self, name: &str, octet: u8) -> Host {
        let ns = format!("{}-{name}", self.base);
        ip_ok(&["netns", "add", &ns]);
        live().push(ns.clone());
        let port = format!("p-{name}");
        let addr = Ipv4Addr::new(SUBNET[0], SUBNET[1], SUBNET[2], octet);
        let cidr = format!("{addr}/24");
        let sw = self.switch.as_str();
        ip_ok(&[
            "-n", sw, "link", "add", &port, "type", "veth", "peer", "name", "eth0", "netns", &ns,
        ]);
        ip_ok(&["-n", sw, "link", "set", &port, "master", "br0"]);
        ip_ok(&["-n", sw, "link", "set", &port, "up"]);
        ip_ok(&["-n", &ns, "addr", "add", &cidr, "dev", "eth0"]);
        ip_ok(&["-n", &ns, "link", "set", "eth0", "up"]);
        ip_ok(&["-n", &ns, "link", "set", "lo", "up"]);
        let h = Host { ns, addr, port };
        self.hosts.push(h.clone());
        h
    }

    /// Unplugs `host` from the switch (its switch port goes down: silence both ways, like
    /// a pulled cable; no FIN or RST reaches either side).
    pub(crate) fn cut(&self, host: &Host) {
        ip_ok(&["-n", &self.switch, "link", "set", &host.port, "down"]);
    }

    /// Plugs `host` back in.
    pub(crate) fn restore(&self, host: &Host) {
        ip_ok(&["-n", &self.switch, "link", "set", &host.port, "up"]);
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        for h in self.hosts.iter().rev() {
            destroy(&h.ns);
        }
        destroy(&self.switch);
    }
}
