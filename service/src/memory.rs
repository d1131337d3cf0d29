//! Memory a burst of work took, given back. glibc's allocator keeps the
//! memory freed by each thread in that thread's arena for reuse, so a
//! server that answered 32 maximum `Act` batches at once (or read 24
//! pushes at their maximum) stays at its peak size long after: 334 MB of a
//! 439 MB peak, measured (`tests/memory.rs`). Every server process runs
//! one trimmer that asks glibc every [`TRIM_EVERY`] to return free pages
//! to the system (`malloc_trim`), which costs little when there is nothing
//! to return. Elsewhere than glibc it does nothing.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// How often free memory is handed back.
pub const TRIM_EVERY: Duration = Duration::from_secs(2);

/// Starts the process's trimmer (once: later calls do nothing), on the
/// current tokio runtime, until `stop`.
pub fn spawn_trimmer(stop: tokio::sync::watch::Receiver<bool>) {
    static STARTED: AtomicBool = AtomicBool::new(false);
    if STARTED.swap(true, Ordering::SeqCst) {
        return;
    }
    tokio::spawn(async move {
        let mut every = tokio::time::interval(TRIM_EVERY);
        every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = every.tick() => {}
                _ = crate::stopped(stop.clone()) => break,
            }
            // Off the async workers: a trim walks the arenas.
            let _ = tokio::task::spawn_blocking(trim).await;
        }
        STARTED.store(false, Ordering::SeqCst);
    });
}

/// Returns free heap pages to the system.
fn trim() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim takes a padding size and only walks glibc's own
    // arenas under their locks; it has no preconditions on the caller.
    unsafe {
        libc::malloc_trim(0);
    }
}
