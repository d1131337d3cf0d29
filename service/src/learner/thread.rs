//! The learner thread: the one owner of the job's slots. It takes what
//! the handlers queue in order, hands each fragment to its slot (which
//! runs the PPO update and publishes each new version, on disk before
//! anyone hears of it), retries a store that refused a write without
//! stopping, sweeps actor leases and keeps every store's lock.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Instant;

use tokio::sync::oneshot;

use super::slot::PolicySlot;
use super::{Intake, LEASE_SWEEP, Shared, SyncReply};

/// Marks leases that ran out (logging each once) and sets the actor gauges.
pub(super) fn sweep_leases(shared: &Shared) {
    let now = Instant::now();
    let mut leases = shared.leases.lock().unwrap_or_else(|e| e.into_inner());
    for id in leases.sweep(now) {
        tracing::warn!(
            "actor {id} not heard from for {:?}: its lease ran out (expired)",
            leases.lease()
        );
    }
    let (live, expired) = leases.counts(now);
    let gauge = |state| {
        shared
            .metrics
            .actors
            .get_or_create(&[("state", state)])
            .clone()
    };
    gauge("live").set(live as i64);
    gauge("expired").set(expired as i64);
}

/// The learner thread's loop, until the server stops, the intake closes
/// or another learner takes a store over.
pub(super) fn learner_thread(
    mut slots: Vec<PolicySlot>,
    intake: Receiver<Intake>,
    shared: Arc<Shared>,
) {
    let mut last_sweep = Instant::now();
    let mut last_refresh = Instant::now();
    // Push summaries wait while a slot's store refuses writes (pushes wait,
    // nothing is lost); the thread goes on meanwhile.
    let mut parked_syncs: Vec<oneshot::Sender<SyncReply>> = Vec::new();
    loop {
        // Stopped: the server is going; calls still queued get UNAVAILABLE.
        if *shared.stop.borrow() {
            break;
        }
        let now = Instant::now();
        if now.duration_since(last_sweep) >= LEASE_SWEEP {
            sweep_leases(&shared);
            last_sweep = now;
        }
        if now.duration_since(last_refresh) >= nudge_core::store::LOCK_REFRESH {
            last_refresh = now;
            if !slots.iter().all(PolicySlot::refresh_lock) {
                // Another learner took a store over (this one was stopped
                // or cut off for longer than the lock lasts): two writers
                // would corrupt it, so this one stops taking work.
                tracing::error!(
                    "another learner has taken over the store; this learner stops taking fragments"
                );
                break;
            }
        }
        for slot in &mut slots {
            slot.retry_if_due(now);
        }
        if !slots.iter().any(PolicySlot::waiting_for_store) {
            for reply in parked_syncs.drain(..) {
                let _ = reply.send(sync_reply(&slots));
            }
        }
        // Wake for the next lease sweep, or sooner for a store retry.
        let wake = slots
            .iter()
            .filter_map(PolicySlot::next_retry)
            .fold(last_sweep + LEASE_SWEEP, Instant::min);
        let message = match intake.recv_timeout(wake.saturating_duration_since(Instant::now())) {
            Ok(m) => m,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        match message {
            Intake::Fragment(slot, fragment, episodes) => {
                if let Some(s) = slots.iter_mut().find(|s| s.slot() == slot) {
                    s.take(fragment, episodes);
                }
            }
            Intake::Stale(slot, n) => {
                if let Some(s) = slots.iter_mut().find(|s| s.slot() == slot) {
                    s.count_stale(n);
                }
            }
            Intake::Sync(reply) => {
                if slots.iter().any(PolicySlot::waiting_for_store) {
                    parked_syncs.push(reply);
                } else {
                    let _ = reply.send(sync_reply(&slots));
                }
            }
        }
    }
}

/// What a push's summary says of the learner: the trained slot's newest
/// version, whether it still collects for it, whether the job is done.
fn sync_reply(slots: &[PolicySlot]) -> SyncReply {
    let Some(trained) = slots.first() else {
        return SyncReply::default();
    };
    let core = trained.core();
    SyncReply {
        version: core.current().version,
        collecting: core.collecting(),
        finished: core.status().finished,
    }
}
