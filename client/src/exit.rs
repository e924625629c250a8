//! How a command failed, which decides the exit code.

/// A failed command.
#[derive(Debug)]
pub(crate) enum Failure {
    /// The input was refused or the job failed (exit 1).
    Refused(anyhow::Error),
    /// Usage, file or connection error (exit 2).
    Usage(anyhow::Error),
    /// Stdout was closed by its reader (`dnaas list | head`): stop quietly (exit 0).
    StdoutClosed,
}

pub(crate) type CmdResult = Result<(), Failure>;
