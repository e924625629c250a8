//! The disk fault: the database lives on a tmpfs of a few MB mounted for the run (the soak
//! runs as root); `fill` writes a filler file until the disk is full, `free` deletes it.
//! The mount is always undone on drop.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A tmpfs mounted for the soak.
pub(crate) struct Disk {
    mount: PathBuf,
}

impl Disk {
    /// Mounts a tmpfs of `mb` MiB at `mount` (created).
    pub(crate) fn mount(mount: &Path, mb: u64) -> Result<Disk, String> {
        std::fs::create_dir_all(mount).map_err(|e| format!("{}: {e}", mount.display()))?;
        let o = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={mb}m,mode=0700"), "tmpfs"])
            .arg(mount)
            .output()
            .map_err(|e| format!("cannot run mount: {e}"))?;
        if !o.status.success() {
            return Err(format!(
                "mount -t tmpfs on {} failed (the disk faults need root): {}",
                mount.display(),
                String::from_utf8_lossy(&o.stderr).trim()
            ));
        }
        Ok(Disk { mount: mount.to_path_buf() })
    }

    pub(crate) fn path(&self) -> &Path {
        &self.mount
    }

    fn filler(&self) -> PathBuf {
        self.mount.join("filler")
    }

    /// Writes the filler until the disk is full; returns the bytes written.
    pub(crate) fn fill(&self) -> Result<u64, String> {
        let mut f = std::fs::File::create(self.filler()).map_err(|e| format!("filler: {e}"))?;
        let chunk = vec![0xa5u8; 64 << 10];
        let mut written = 0u64;
        loop {
            match f.write(&chunk) {
                Ok(0) => break,
                Ok(n) => written += n as u64,
                Err(e) if e.raw_os_error() == Some(28) => break, // ENOSPC: full
                Err(e) => return Err(format!("filler: {e}")),
            }
        }
        // Smaller writes take the last partial chunk.
        for size in [4096usize, 512, 1] {
            while let Ok(n) = f.write(&chunk[..size]) {
                if n == 0 {
                    break;
                }
                written += n as u64;
            }
        }
        Ok(written)
    }

    /// Deletes the filler.
    pub(crate) fn free(&self) -> Result<(), String> {
        match std::fs::remove_file(self.filler()) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(format!("filler: {e}")),
        }
    }
}

impl Drop for Disk {
    fn drop(&mut self) {
        for _ in 0..20 {
            let ok = Command::new("umount").arg(&self.mount).status().is_ok_and(|s| s.success());
            if ok {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(250)); // ok: poll interval
        }
        // Still busy (a process we could not stop holds a file): detach it lazily.
        let _ = Command::new("umount").arg("-l").arg(&self.mount).status();
    }
}
