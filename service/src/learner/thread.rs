//! The learner thread: the one owner of the job's cores. It takes what
//! the handlers queue in order, runs PPO updates, publishes each new
//! version (on disk before anyone hears of it), sweeps actor leases and
//! keeps the store's lock.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use nudge_learner::{LearnerCore, Published};
use tokio::sync::watch;

use super::{Intake, LEASE_SWEEP, Shared, Slot};
use crate::metrics::LearnerMetrics;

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

/// Turns the core's counters into the learner's metrics after each
/// fragment: steps and updates as they grow, and how long each update and
/// each batch took.
struct UpdateClock {
    metrics: LearnerMetrics,
    /// Env steps and updates already counted.
    counted: (u64, u64),
    /// When the last update ended (or the first fragment came): the next
    /// batch fills from then.
    batch_start: Option<Instant>,
}

impl UpdateClock {
    fn new(metrics: LearnerMetrics, core: &LearnerCore) -> Self {
        let s = core.status();
        UpdateClock {
            metrics,
            counted: (s.env_steps, s.updates),
            batch_start: None,
        }
    }

    fn fragment(&mut self, at: Instant) {
        self.batch_start.get_or_insert(at);
    }

    /// After `core` took a fragment handed to it at `began`.
    fn record(&mut self, core: &LearnerCore, began: Instant) {
        let s = core.status();
        let m = &self.metrics;
        m.version.set(s.version as i64);
        m.env_steps
            .inc_by(s.env_steps.saturating_sub(self.counted.0));
        if s.updates > self.counted.1 {
            m.updates.inc_by(s.updates - self.counted.1);
            m.update_seconds.observe(began.elapsed().as_secs_f64());
            let filled_from = self.batch_start.unwrap_or(began);
            m.batch_fill_seconds
                .observe(began.saturating_duration_since(filled_from).as_secs_f64());
            self.batch_start = Some(Instant::now());
        }
        self.counted = (
            s.env_steps.max(self.counted.0),
            s.updates.max(self.counted.1),
        );
    }
}

/// The learner thread's loop, until the server stops, the intake closes
/// or another learner takes the store over.
pub(super) fn learner_thread(
    mut core: LearnerCore,
    checkpoints: watch::Sender<Arc<Published>>,
    mut adversary: Option<(LearnerCore, watch::Sender<Arc<Published>>)>,
    intake: std::sync::mpsc::Receiver<Intake>,
    shared: Arc<Shared>,
) {
    let mut clock = UpdateClock::new(shared.metrics.clone(), &core);
    let mut last_sweep = Instant::now();
    let mut last_refresh = Instant::now();
    loop {
        // Stopped: the server is going; calls still queued get UNAVAILABLE.
        if *shared.stop.borrow() {
            break;
        }
        if last_sweep.elapsed() >= LEASE_SWEEP {
            sweep_leases(&shared);
            last_sweep = Instant::now();
        }
        if last_refresh.elapsed() >= nudge_core::store::LOCK_REFRESH {
            last_refresh = Instant::now();
            let kept =
                core.refresh_lock() && adversary.as_ref().is_none_or(|(a, _)| a.refresh_lock());
            if !kept {
                // Another learner took the store over (this one was
                // stopped or cut off for longer than the lock lasts): two
                // writers would corrupt it, so this one stops taking work.
                tracing::error!(
                    "another learner has taken over the store; this learner stops taking fragments"
                );
                break;
            }
        }
        let message = match intake.recv_timeout(LEASE_SWEEP) {
            Ok(m) => m,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => continue,
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        };
        let began = Instant::now();
        if matches!(message, Intake::Fragment(..)) {
            clock.fragment(began);
        }
        match message {
            Intake::Fragment(Slot::Trained, fragment, episodes) => {
                let accepted = core.accept(fragment, &episodes);
                clock.record(&core, began);
                match accepted {
                    Ok(Some(published)) => {
                        shared
                            .trained
                            .version
                            .store(published.version, Ordering::SeqCst);
                        if let Ok(mut s) = shared.status.lock() {
                            *s = core.status().clone();
                        }
                        // The checkpoint is on disk before anyone hears of it.
                        let _ = checkpoints.send(Arc::new(published));
                    }
                    Ok(None) => {
                        if let Ok(mut s) = shared.status.lock() {
                            s.stale_fragments = core.status().stale_fragments;
                            s.refused_updates = core.status().refused_updates;
                        }
                    }
                    Err(e) if core.unpublished() => {
                        // The store refused the update's files: keep trying
                        // (pushes wait meanwhile), say so in Status, and
                        // publish once it takes them.
                        let published = publish_when_stored(&mut core, &shared, e);
                        clock.record(&core, began);
                        shared
                            .trained
                            .version
                            .store(published.version, Ordering::SeqCst);
                        if let Ok(mut s) = shared.status.lock() {
                            *s = core.status().clone();
                        }
                        let _ = checkpoints.send(published);
                    }
                    Err(e) => tracing::error!("learner update failed: {e}"),
                }
            }
            Intake::Stale(slot, n) => {
                match (slot, adversary.as_mut()) {
                    (Slot::Trained, _) => core.count_stale(n),
                    (Slot::Adversary, Some((adv, _))) => adv.count_stale(n),
                    (Slot::Adversary, None) => {}
                }
                if let Ok(mut s) = shared.status.lock() {
                    s.stale_fragments = core.status().stale_fragments;
                }
            }
            Intake::Fragment(Slot::Adversary, fragment, episodes) => {
                let Some((adv, adv_checkpoints)) = adversary.as_mut() else {
                    continue;
                };
                match adv.accept(fragment, &episodes) {
                    Ok(Some(published)) => {
                        if let Some(t) = &shared.adversary {
                            t.version.store(published.version, Ordering::SeqCst);
                        }
                        let _ = adv_checkpoints.send(Arc::new(published));
                    }
                    Ok(None) => {}
                    Err(e) => tracing::error!("adversary update failed: {e}"),
                }
            }
            Intake::Sync(reply) => {
                let s = core.status();
                let _ = reply.send((s.version, core.collecting(), s.finished));
            }
        }
    }
}

/// Retries writing `core`'s last update, with backoff, until the store
/// takes it; meanwhile `Status` carries the error.
fn publish_when_stored(core: &mut LearnerCore, shared: &Shared, first: String) -> Arc<Published> {
    tracing::error!(
        "the store refused update {}: {first}; retrying",
        core.status().version
    );
    let mut error = first;
    let mut pause = Duration::from_millis(100);
    loop {
        if let Ok(mut s) = shared.status.lock() {
            s.store_error = Some(error.clone());
        }
        std::thread::sleep(pause);
        pause = (pause * 2).min(Duration::from_secs(5));
        match core.retry_publish() {
            Ok(Some(published)) => {
                tracing::info!("the store took update {}", published.version);
                return Arc::new(published);
            }
            Ok(None) => return Arc::new(core.current().clone()),
            Err(e) => error = e,
        }
    }
}
