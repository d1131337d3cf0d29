//! The store's lock: one learner at a time writes a store. A claim is a
//! file naming its owner; stale claims (their owner gone) are taken over.

use std::path::{Path, PathBuf};

use super::StoreLayout;
use crate::CoreError;

/// An exclusive claim on a store, held by one learner: the file
/// `STORE/lock` names its owner's pid, host and a random nonce, and the
/// owner refreshes it ([`StoreLock::refresh`]) every [`LOCK_REFRESH`].
/// Dropping the claim removes the file. A claim is stale, and taken over,
/// when its owner is gone: on this host, no such process, or this very pid
/// in an earlier life (a container restarted: its learner is PID 1 again);
/// on another host (a container recreated, a store on a shared disk), not
/// refreshed for [`LOCK_STALE_AFTER`] — a learner finding such a claim
/// fresh waits for it to go stale. A live claim on this host is refused
/// at once.
#[derive(Debug)]
pub struct StoreLock {
    path: PathBuf,
    owner: String,
}

/// How often a learner refreshes its claim.
pub const LOCK_REFRESH: std::time::Duration = std::time::Duration::from_secs(10);
/// A claim from another host not refreshed for this long is stale.
pub const LOCK_STALE_AFTER: std::time::Duration = std::time::Duration::from_secs(30);

/// The lock files this process holds (so a second claim by the same
/// process is refused, while a claim under this pid that it does not hold
/// is an earlier life's).
static HELD: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn held() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    HELD.lock().unwrap_or_else(|e| e.into_inner())
}

/// A value telling this process's claims from an earlier life's under the
/// same pid and host.
fn nonce() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let on_stack = 0u8;
    format!(
        "{:x}",
        t ^ (&on_stack as *const u8 as usize as u128).rotate_left(64)
    )
}

/// What a lock file says, and how old it is.
struct Claim {
    pid: Option<u32>,
    host: String,
    age: std::time::Duration,
}

impl Claim {
    fn read(path: &Path) -> Claim {
        let held = std::fs::read_to_string(path).unwrap_or_default();
        let mut words = held.split_whitespace();
        let pid = words.next().and_then(|p| p.parse::<u32>().ok());
        let host = words.next().unwrap_or("").to_string();
        let age = std::fs::metadata(path)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .unwrap_or_default();
        Claim { pid, host, age }
    }
}

/// This machine's name (as the lock file records it, and actors name
/// themselves by default).
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "localhost".into())
}

/// Whether process `pid` of this host may still run (unknown: assume so).
fn alive(pid: u32) -> bool {
    let proc = Path::new("/proc");
    !proc.is_dir() || proc.join(pid.to_string()).exists()
}

impl StoreLayout {
    /// The lock file.
    pub fn lock_file(&self) -> PathBuf {
        self.root.join("lock")
    }

    /// Claims the store for this process, or says who holds it. A fresh
    /// claim from another host is waited for (at most [`LOCK_STALE_AFTER`]
    /// and a refresh) and taken over if it goes stale.
    pub fn lock(&self) -> Result<StoreLock, CoreError> {
        self.lock_waiting(LOCK_STALE_AFTER + LOCK_REFRESH)
    }

    /// [`StoreLayout::lock`], waiting at most `patience` for a fresh claim
    /// from another host to go stale.
    pub fn lock_waiting(&self, patience: std::time::Duration) -> Result<StoreLock, CoreError> {
        use std::io::Write as _;
        std::fs::create_dir_all(&self.root)
            .map_err(crate::io(format!("cannot create {}", self.root.display())))?;
        let path = self.lock_file();
        let canonical = self.root.canonicalize().unwrap_or(self.root.clone());
        if held().contains(&canonical) {
            return Err(CoreError::Locked(format!(
                "the store {} is in use by the learner with pid {} on host {} (this process)",
                self.root.display(),
                std::process::id(),
                host_name()
            )));
        }
        let owner = format!("{} {} {}", std::process::id(), host_name(), nonce());
        let deadline = std::time::Instant::now() + patience;
        let mut said_waiting = false;
        let mut takeovers = 0;
        loop {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(format!("{owner}\n").as_bytes())
                        .and_then(|_| f.sync_all())
                        .map_err(crate::io(format!("cannot write {}", path.display())))?;
                    held().push(canonical);
                    return Ok(StoreLock { path, owner });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let claim = Claim::read(&path);
                    let here = claim.host == host_name();
                    let stale = match claim.pid {
                        // Torn or empty: a learner died while writing it.
                        None => true,
                        // An earlier life of this pid (not held by us: checked above).
                        Some(pid) if here && pid == std::process::id() => true,
                        Some(pid) if here => !alive(pid),
                        Some(_) => claim.age >= LOCK_STALE_AFTER,
                    };
                    if !stale {
                        let refused = format!(
                            "the store {} is in use by the learner with pid {} on host {} (its lock is {}, refreshed {:.0} s ago; remove it only if that learner is gone)",
                            self.root.display(),
                            claim.pid.map_or("?".to_string(), |p| p.to_string()),
                            claim.host,
                            path.display(),
                            claim.age.as_secs_f64()
                        );
                        if here || std::time::Instant::now() >= deadline {
                            return Err(CoreError::Locked(refused));
                        }
                        if !said_waiting {
                            let _ = writeln!(
                                std::io::stderr(),
                                "{refused}: waiting up to {:?} for it to go stale",
                                LOCK_STALE_AFTER
                            );
                            said_waiting = true;
                        }
                        std::thread::sleep(std::time::Duration::from_secs(1));
                        continue;
                    }
                    takeovers += 1;
                    if takeovers > 3 {
                        return Err(CoreError::Locked(format!(
                            "cannot claim {}: another learner keeps taking it",
                            path.display()
                        )));
                    }
                    std::fs::remove_file(&path)
                        .map_err(crate::io(format!("cannot take over {}", path.display())))?;
                }
                Err(e) => {
                    return Err(crate::io(format!("cannot create {}", path.display()))(e).into());
                }
            }
        }
    }
}

/// What a look at a claim found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ClaimCheck {
    /// Still ours (and, after [`StoreLock::refresh`], marked alive).
    Ours,
    /// Still ours as far as can be told, but the lock file cannot be read
    /// or marked alive (a read-only or immutable file, a full disk): try
    /// again; another host's learner may take the store over once the
    /// claim has not been refreshed for [`LOCK_STALE_AFTER`].
    CannotRefresh(String),
    /// Another owner's, or gone: this learner must not write the store
    /// again.
    Lost(String),
}

impl StoreLock {
    /// Whether the claim is still ours, without touching it: what a
    /// learner asks before each write.
    pub fn check(&self) -> ClaimCheck {
        match std::fs::read_to_string(&self.path) {
            Ok(held) if held.trim() == self.owner => ClaimCheck::Ours,
            Ok(held) => ClaimCheck::Lost(format!(
                "the store's lock {} now names {:?}, not this learner: another learner has taken the store over",
                self.path.display(),
                held.trim()
            )),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => ClaimCheck::Lost(format!(
                "the store's lock {} was removed: another learner may have taken the store over",
                self.path.display()
            )),
            Err(e) => ClaimCheck::CannotRefresh(format!(
                "cannot read the store's lock {}: {e}",
                self.path.display()
            )),
        }
    }

    /// Marks the claim as alive (its file's modification time), if it is
    /// still ours.
    pub fn refresh(&self) -> ClaimCheck {
        match self.check() {
            ClaimCheck::Ours => {}
            other => return other,
        }
        match std::fs::OpenOptions::new()
            .write(true)
            .open(&self.path)
            .and_then(|f| f.set_modified(std::time::SystemTime::now()))
        {
            Ok(()) => ClaimCheck::Ours,
            Err(e) => ClaimCheck::CannotRefresh(format!(
                "cannot refresh the store's lock {}: {e}",
                self.path.display()
            )),
        }
    }
}

impl Drop for StoreLock {
    fn drop(&mut self) {
        // Only our own claim: a learner that took over a stale one owns it now.
        let ours = std::fs::read_to_string(&self.path)
            .map(|held| held.trim() == self.owner)
            .unwrap_or(false);
        if ours {
            let _ = std::fs::remove_file(&self.path);
        }
        let root = self
            .path
            .parent()
            .map(|p| p.canonicalize().unwrap_or(p.to_path_buf()));
        held().retain(|p| Some(p) != root.as_ref());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_learner_holds_a_store_and_a_dead_ones_claim_is_taken_over() {
        let dir = std::env::temp_dir().join(format!("nudge-core-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let store = StoreLayout::new(&dir);
        let held = store.lock().unwrap();
        let refused = store.lock().unwrap_err().to_string();
        assert!(
            refused.contains("in use by the learner with pid"),
            "{refused}"
        );
        drop(held);
        assert!(!store.lock_file().exists(), "released on drop");
        // A claim by a process of this host that no longer runs.
        std::fs::write(
            store.lock_file(),
            format!("{} {}\n", u32::MAX - 1, host_name()),
        )
        .unwrap();
        let taken = store.lock().unwrap();
        drop(taken);
        // This pid on this host, not held by this process: an earlier life
        // (a restarted container's learner is PID 1 again).
        std::fs::write(
            store.lock_file(),
            format!("{} {} earlier-life\n", std::process::id(), host_name()),
        )
        .unwrap();
        let taken = store.lock().unwrap();
        // Held by this process: a second claim is refused.
        assert!(
            store
                .lock()
                .unwrap_err()
                .to_string()
                .contains("this process")
        );
        assert_eq!(taken.refresh(), ClaimCheck::Ours);
        // An unreadable lock (here a directory in its place) is not a
        // takeover: the claim cannot be refreshed, and is ours again once
        // the file is back.
        let ours = std::fs::read(store.lock_file()).unwrap();
        std::fs::remove_file(store.lock_file()).unwrap();
        std::fs::create_dir(store.lock_file()).unwrap();
        assert!(matches!(taken.refresh(), ClaimCheck::CannotRefresh(_)));
        std::fs::remove_dir(store.lock_file()).unwrap();
        std::fs::write(store.lock_file(), ours).unwrap();
        assert_eq!(taken.check(), ClaimCheck::Ours);
        drop(taken);
        // A fresh claim from another host is not taken (here without
        // waiting); one not refreshed for LOCK_STALE_AFTER is.
        std::fs::write(store.lock_file(), "1 some-other-host x\n").unwrap();
        let refused = store
            .lock_waiting(std::time::Duration::ZERO)
            .unwrap_err()
            .to_string();
        assert!(refused.contains("some-other-host"), "{refused}");
        let old = std::time::SystemTime::now() - LOCK_STALE_AFTER * 2;
        std::fs::OpenOptions::new()
            .write(true)
            .open(store.lock_file())
            .unwrap()
            .set_modified(old)
            .unwrap();
        let taken = store.lock_waiting(std::time::Duration::ZERO).unwrap();
        // Taken over from under it: a refresh says so.
        std::fs::write(store.lock_file(), "1 some-other-host y\n").unwrap();
        assert!(matches!(taken.refresh(), ClaimCheck::Lost(_)));
        assert!(matches!(taken.check(), ClaimCheck::Lost(_)));
        std::fs::remove_file(store.lock_file()).unwrap();
        assert!(matches!(taken.check(), ClaimCheck::Lost(_)), "removed");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
