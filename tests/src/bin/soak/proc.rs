//! Process helpers that never panic and never hang: the soak records a failure instead.

use std::process::{Child, ExitStatus};
use std::time::Duration;

/// A finished command's status and output.
pub(crate) struct Finished {
    pub(crate) status: ExitStatus,
    pub(crate) stdout: String,
    pub(crate) stderr: String,
}

/// Waits for `child` at most `timeout` while draining its pipes (so a large output cannot
/// block it); kills it past that.
pub(crate) fn wait_bounded(child: Child, timeout: Duration) -> Result<Finished, String> {
    let pid = child.id();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    match rx.recv_timeout(timeout) {
        Ok(Ok(o)) => Ok(Finished {
            status: o.status,
            stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
        }),
        Ok(Err(e)) => Err(format!("wait failed: {e}")),
        Err(_) => {
            dnaas_tests::try_signal(pid, "KILL");
            let _ = rx.recv_timeout(Duration::from_secs(5));
            Err(format!("no answer within {timeout:?} (killed)"))
        }
    }
}
