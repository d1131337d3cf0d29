//! The learner thread: the one owner of the job's slots. It takes what
//! the handlers queue in order, hands each fragment to its slot (which
//! runs the PPO update and publishes each new version, on disk before
//! anyone hears of it), retries a store that refused a write without
//! stopping, sweeps actor leases and keeps every store's lock.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Instant;

use nudge_core::store::ClaimCheck;
use tokio::sync::oneshot;

use super::slot::PolicySlot;
use super::{Intake, LEASE_SWEEP, QueuedPush, Shared, SyncReply};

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
    let lease = leases.lease();
    let gauge = |state| {
        shared
            .metrics
            .actors
            .get_or_create(&[("state", state)])
            .clone()
    };
    gauge("live").set(live as i64);
    gauge("expired").set(expired as i64);
    drop(leases);
    note_plan(shared, live, lease, now);
}

/// Says (at WARN, once per live count) when the live actors have differed
/// from the number the job was planned for (`actors`) for a lease (so that
/// actors joining one by one at the start say nothing): updates then come
/// from the live ones, and an
/// on-policy round does not wait for the missing; says (at INFO) when the
/// plan is met again. `nudge_job_planned_actors` beside
/// `nudge_actors{state="live"}` shows the same on a dashboard.
fn note_plan(shared: &Shared, live: usize, grace: std::time::Duration, now: Instant) {
    let planned = shared.job.actors;
    let mut note = shared.plan_note.lock().unwrap_or_else(|e| e.into_inner());
    if live == planned || live == 0 {
        if note.said.is_some_and(|said| said != planned) && live == planned {
            tracing::info!("all {planned} actors the job was planned for are live again");
        }
        *note = PlanNote {
            since: None,
            said: (live == planned).then_some(planned),
        };
        return;
    }
    let since = *note.since.get_or_insert(now);
    if now.saturating_duration_since(since) >= grace && note.said != Some(live) {
        tracing::warn!(
            "the job was planned for {planned} actors of {} env copies, {live} are live: updates come from the live ones",
            shared.job.envs
        );
        note.said = Some(live);
    }
}

/// What [`note_plan`] last saw and said.
#[derive(Debug, Default)]
pub(super) struct PlanNote {
    /// Since when the live actors differ from the plan.
    since: Option<Instant>,
    /// The live count last said (or met).
    said: Option<usize>,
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
    // nothing is lost); the thread goes on meanwhile. Each waits with what
    // became of its push.
    let mut parked_syncs: Vec<(oneshot::Sender<SyncReply>, SyncReply)> = Vec::new();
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
            refresh_locks(&slots, &shared);
        }
        for slot in &mut slots {
            slot.retry_if_due(now);
            blame(&shared, slot);
        }
        if stop_if_lost(&slots, &shared) {
            break;
        }
        if !slots.iter().any(PolicySlot::waiting_for_store) {
            for (reply, push) in parked_syncs.drain(..) {
                let _ = reply.send(sync_reply(&slots, push));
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
        let (reply, push) = match message {
            Intake::Push(push, reply) => (reply, take_push(&mut slots, push, &shared)),
            Intake::Stale(slot, n) => {
                if let Some(s) = slots.iter_mut().find(|s| s.slot() == slot) {
                    s.count_stale(n);
                }
                continue;
            }
            Intake::Sync(reply) => (reply, SyncReply::default()),
        };
        if stop_if_lost(&slots, &shared) {
            // The push's answer is dropped: the client sees the call fail.
            break;
        }
        if slots.iter().any(PolicySlot::waiting_for_store) {
            parked_syncs.push((reply, push));
        } else {
            let _ = reply.send(sync_reply(&slots, push));
        }
    }
}

/// Refreshes every slot's claim on its store. One that cannot be
/// refreshed (an immutable or unreadable lock file) is said in Status and
/// `/readyz` and tried again at the next refresh; the learner goes on, and
/// checks before every write that the store is still its own. One another
/// learner took over stops the thread ([`stop_if_lost`]).
fn refresh_locks(slots: &[PolicySlot], shared: &Shared) {
    let mut all_refreshed = true;
    for slot in slots {
        match slot.refresh_lock() {
            ClaimCheck::Ours => slot.lock_error(None),
            ClaimCheck::CannotRefresh(why) => {
                if shared.lock_ready.get() {
                    tracing::warn!(
                        "{why}; retrying every {:?} (another host's learner may take the store over after {:?} without a refresh)",
                        nudge_core::store::LOCK_REFRESH,
                        nudge_core::store::LOCK_STALE_AFTER
                    );
                }
                slot.lock_error(Some(why));
                all_refreshed = false;
            }
            ClaimCheck::Lost(why) => {
                lose(shared, why);
                return;
            }
        }
    }
    if all_refreshed && !shared.lock_ready.get() {
        tracing::info!("the store's lock is refreshed again");
    }
    shared.lock_ready.set(all_refreshed);
}

/// Whether a slot found its store taken over (then the failure is set and
/// the thread must stop before anything else is written).
fn stop_if_lost(slots: &[PolicySlot], shared: &Shared) -> bool {
    match slots.iter().find_map(PolicySlot::lost) {
        Some(why) => {
            lose(shared, why.to_string());
            true
        }
        None => false,
    }
}

/// Two writers would corrupt a store, so a learner whose store another
/// learner took over (it was stopped or cut off for longer than the lock
/// lasts, or the lock was removed by hand) stops at once and says why; its
/// process exits non-zero.
fn lose(shared: &Shared, why: String) {
    tracing::error!("{why}; this learner stops");
    shared.lock_ready.set(false);
    shared.failure.send_if_modified(|failure| {
        if failure.is_none() {
            *failure = Some(why);
            true
        } else {
            false
        }
    });
}

/// Hands a push's fragments to their slots in order and counts what became
/// of them (the answer's tallies; the learner's state is added when the
/// answer goes).
fn take_push(slots: &mut [PolicySlot], push: QueuedPush, shared: &Shared) -> SyncReply {
    let mut tally = SyncReply {
        stale_fragments: push.stale.values().sum(),
        ..SyncReply::default()
    };
    for (&slot, &n) in &push.stale {
        if let Some(s) = slots.iter_mut().find(|s| s.slot() == slot) {
            s.count_stale(n);
        }
    }
    for (slot, fragment, episodes) in push.fragments {
        let Some(s) = slots.iter_mut().find(|s| s.slot() == slot) else {
            continue;
        };
        let transitions = fragment.len() as u64;
        if s.take(fragment, episodes, &push.actor_id) {
            tally.taken_fragments += 1;
            tally.taken_transitions += transitions;
        } else {
            tally.stale_fragments += 1;
        }
        blame(shared, s);
    }
    tally
}

/// Counts the fragments a slot's updates dropped as poisoned against the
/// actors that sent them (their `refused_fragments` in Status).
fn blame(shared: &Shared, slot: &mut PolicySlot) {
    let blamed = slot.take_blamed();
    if blamed.is_empty() {
        return;
    }
    let mut leases = shared.leases.lock().unwrap_or_else(|e| e.into_inner());
    for actor_id in blamed {
        leases.credit(&actor_id, 0, 1);
    }
}

/// What a push's summary says: what became of the push (`push`'s tallies)
/// and of the learner: the trained slot's newest version, whether it still
/// collects for it, whether the job is done.
fn sync_reply(slots: &[PolicySlot], push: SyncReply) -> SyncReply {
    let Some(trained) = slots.first() else {
        return push;
    };
    let core = trained.core();
    SyncReply {
        version: core.current().version,
        collecting: core.collecting(),
        finished: core.status().finished,
        ..push
    }
}
