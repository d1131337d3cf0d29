//! One of a job's learning policies, as the learner service holds it: the
//! learner thread's [`PolicySlot`] (core, broadcast sender, store retry,
//! counters) and the [`SlotView`] the handlers read (setup, published
//! version, checkpoint stream, status). Every slot is handled alike: the
//! trained policy and, in a tandem defence job, π_adv.
//!
//! A store that refuses an update's files does not stop the thread: the
//! slot holds the update, retries on a backoff the thread's loop keeps,
//! and parks the fragments that arrive meanwhile (bounded) until the store
//! takes the update; the other slots, lease sweeps and lock refreshes go on.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nudge_core::store::ClaimCheck;
use nudge_core::{EpisodeStats, Fragment, Slot};
use nudge_learner::{JobSlot, LearnerCore, LearnerError, LearnerSetup, LearnerStatus, Published};
use tokio::sync::watch;

use crate::metrics::{LearnerMetrics, SlotMetrics};

/// The first pause before retrying a refused store write; it doubles up to
/// [`STORE_RETRY_MAX`].
const STORE_RETRY_FIRST: Duration = Duration::from_millis(100);
/// The longest pause between store retries.
const STORE_RETRY_MAX: Duration = Duration::from_secs(5);
/// Most update batches of fragments a slot parks while its store refuses
/// writes; beyond that they are counted as stale and dropped (they would
/// trail the held update anyway).
const MAX_PARKED_BATCHES: usize = 4;

/// What the handlers know of a slot.
pub(super) struct SlotView {
    /// Which slot.
    pub(super) slot: Slot,
    /// What its fragments are checked by.
    pub(super) setup: LearnerSetup,
    /// Its newest published version.
    pub(super) version: AtomicU64,
    /// Its published versions, newest first.
    pub(super) checkpoints: watch::Receiver<Arc<Published>>,
    /// Its counters as of the last published update (and the store's
    /// error while it refuses writes).
    pub(super) status: Mutex<LearnerStatus>,
}

impl SlotView {
    /// Its counters.
    pub(super) fn status(&self) -> LearnerStatus {
        self.status
            .lock()
            .map(|s| s.clone())
            .unwrap_or_else(|e| e.into_inner().clone())
    }

    fn set_status(&self, change: impl FnOnce(&mut LearnerStatus)) {
        change(&mut self.status.lock().unwrap_or_else(|e| e.into_inner()));
    }
}

/// A store write being retried.
struct StoreRetry {
    /// When to try again.
    next_try: Instant,
    /// The pause after the next failure.
    pause: Duration,
}

/// A learning policy, owned by the learner thread.
pub(super) struct PolicySlot {
    core: LearnerCore,
    checkpoints: watch::Sender<Arc<Published>>,
    view: Arc<SlotView>,
    clock: UpdateClock,
    /// Set while the store refuses the core's last update.
    retry: Option<StoreRetry>,
    /// Fragments that came while the store refused writes, in order, with
    /// their senders.
    parked: VecDeque<(Fragment, Vec<EpisodeStats>, String)>,
    parked_transitions: usize,
    /// Set when the store turned out to be another learner's: nothing
    /// more is written, the thread stops.
    lost: Option<String>,
}

impl PolicySlot {
    /// A slot around an opened core, and the view the handlers share.
    pub(super) fn new(opened: JobSlot, metrics: &LearnerMetrics) -> (Self, Arc<SlotView>) {
        let JobSlot { slot, core } = opened;
        let (checkpoints, receiver) = watch::channel(Arc::new(core.current().clone()));
        let view = Arc::new(SlotView {
            slot,
            setup: core.setup().clone(),
            version: AtomicU64::new(core.current().version),
            checkpoints: receiver,
            status: Mutex::new(core.status().clone()),
        });
        let clock = UpdateClock::new(metrics, slot, &core);
        let policy = PolicySlot {
            core,
            checkpoints,
            view: view.clone(),
            clock,
            retry: None,
            parked: VecDeque::new(),
            parked_transitions: 0,
            lost: None,
        };
        (policy, view)
    }

    /// Which slot.
    pub(super) fn slot(&self) -> Slot {
        self.view.slot
    }

    /// The core (counters, whether it still collects).
    pub(super) fn core(&self) -> &LearnerCore {
        &self.core
    }

    /// Whether the store holds back an update of this slot.
    pub(super) fn waiting_for_store(&self) -> bool {
        self.retry.is_some()
    }

    /// When the next store retry is due, if one is.
    pub(super) fn next_retry(&self) -> Option<Instant> {
        self.retry.as_ref().map(|r| r.next_try)
    }

    /// Refreshes the claim on the slot's store.
    pub(super) fn refresh_lock(&self) -> ClaimCheck {
        self.core.refresh_lock()
    }

    /// Why the slot's store is no longer this learner's, once it is not.
    pub(super) fn lost(&self) -> Option<&str> {
        self.lost.as_deref()
    }

    /// Says in Status why the store's lock cannot be refreshed (`None`:
    /// it can again).
    pub(super) fn lock_error(&self, error: Option<String>) {
        self.view.set_status(|s| s.lock_error = error);
    }

    /// Takes a checked fragment from `origin` (an actor id): into the
    /// core, or parked while the store refuses writes. False when it is
    /// not used: it went stale (a batch completed before it in the same
    /// push), there is no room to park it, or the job is finished.
    pub(super) fn take(
        &mut self,
        fragment: Fragment,
        episodes: Vec<EpisodeStats>,
        origin: &str,
    ) -> bool {
        self.clock.fragment(Instant::now());
        if self.lost.is_some() {
            return false;
        }
        if self.retry.is_some() {
            return self.park(fragment, episodes, origin);
        }
        self.feed(fragment, &episodes, origin)
    }

    /// The senders of fragments dropped as poisoned since the last call.
    pub(super) fn take_blamed(&mut self) -> Vec<String> {
        self.core.take_blamed()
    }

    /// Counts `n` fragments refused at intake for being too old.
    pub(super) fn count_stale(&mut self, n: u64) {
        self.core.count_stale(n);
        self.clock.counters(&self.core);
        self.copy_counters();
    }

    /// Tries the held update again when its pause is over; once the store
    /// takes it, publishes it and feeds the parked fragments.
    pub(super) fn retry_if_due(&mut self, now: Instant) {
        if self.retry.as_ref().is_none_or(|r| now < r.next_try) {
            return;
        }
        match self.core.retry_publish() {
            Ok(published) => {
                tracing::info!(
                    "the {} slot's store took update {}",
                    self.slot(),
                    self.core.current().version
                );
                self.retry = None;
                self.clock.store_failing(false);
                if let Some(published) = published {
                    self.publish(published);
                }
                while self.retry.is_none()
                    && let Some((fragment, episodes, origin)) = self.parked.pop_front()
                {
                    self.parked_transitions -= fragment.len();
                    self.feed(fragment, &episodes, &origin);
                }
            }
            Err(LearnerError::LostStore(why)) => self.lose(why),
            Err(e) => {
                if let Some(retry) = self.retry.as_mut() {
                    retry.next_try = now + retry.pause;
                    retry.pause = (retry.pause * 2).min(STORE_RETRY_MAX);
                }
                self.view
                    .set_status(|s| s.store_error = Some(e.to_string()));
            }
        }
    }

    fn feed(&mut self, fragment: Fragment, episodes: &[EpisodeStats], origin: &str) -> bool {
        let began = Instant::now();
        let accepted = self.core.accept(fragment, episodes, origin);
        self.clock.record(&self.core, began);
        match accepted {
            Ok(accepted) => {
                match accepted.published {
                    Some(published) => self.publish(published),
                    None => self.copy_counters(),
                }
                accepted.taken
            }
            // The fragment completed a batch whose update the store did
            // not take: it is in the held update.
            Err(e @ LearnerError::StoreRefused { .. }) => {
                self.hold(e.to_string());
                true
            }
            Err(LearnerError::LostStore(why)) => {
                self.lose(why);
                false
            }
            Err(e) => {
                tracing::error!("the {} slot's update failed: {e}", self.slot());
                false
            }
        }
    }

    /// The store is another learner's now: write nothing more.
    fn lose(&mut self, why: String) {
        tracing::error!("the {} slot: {why}", self.slot());
        self.retry = None;
        self.lost = Some(why);
    }

    /// The store refused the update's files: keep it, say so in Status,
    /// and retry after a pause.
    fn hold(&mut self, error: String) {
        tracing::error!("the {} slot: {error}; retrying", self.slot());
        self.clock.store_failing(true);
        self.view.set_status(|s| s.store_error = Some(error));
        self.retry = Some(StoreRetry {
            next_try: Instant::now() + STORE_RETRY_FIRST,
            pause: STORE_RETRY_FIRST * 2,
        });
    }

    fn park(&mut self, fragment: Fragment, episodes: Vec<EpisodeStats>, origin: &str) -> bool {
        let room = MAX_PARKED_BATCHES * self.view.setup.ppo.update_interval;
        if self.parked_transitions + fragment.len() > room {
            self.count_stale(1);
            return false;
        }
        self.parked_transitions += fragment.len();
        self.parked
            .push_back((fragment, episodes, origin.to_owned()));
        true
    }

    /// On disk already: tell the handlers and every subscriber.
    fn publish(&mut self, published: Published) {
        self.view.version.store(published.version, Ordering::SeqCst);
        let status = self.core.status().clone();
        // The lock's state is the thread's to say (its refreshes), not
        // the core's.
        self.view.set_status(|s| {
            let lock_error = s.lock_error.take();
            *s = status;
            s.lock_error = lock_error;
        });
        self.clock.counters(&self.core);
        let _ = self.checkpoints.send(Arc::new(published));
    }

    fn copy_counters(&self) {
        let status = self.core.status();
        let (stale, refused, poisoned) = (
            status.stale_fragments,
            status.refused_updates,
            status.poisoned_fragments,
        );
        self.view.set_status(|s| {
            s.stale_fragments = stale;
            s.refused_updates = refused;
            s.poisoned_fragments = poisoned;
        });
    }
}

/// Turns a slot core's counters into its metrics after each fragment:
/// steps, updates, stale and refused counts as they grow, and how long
/// each update and each batch took.
struct UpdateClock {
    metrics: SlotMetrics,
    /// Env steps, updates, stale fragments, refused updates and poisoned
    /// fragments already counted.
    counted: [u64; 5],
    /// When the last update ended (or the first fragment came): the next
    /// batch fills from then.
    batch_start: Option<Instant>,
}

/// A count as a gauge's value (saturating: no job runs 2⁶³ steps).
fn gauge(count: u64) -> i64 {
    i64::try_from(count).unwrap_or(i64::MAX)
}

impl UpdateClock {
    fn new(metrics: &LearnerMetrics, slot: Slot, core: &LearnerCore) -> Self {
        let metrics = metrics.slot(slot);
        metrics.version.set(core.current().version as i64);
        if let Some((_, done, to_do)) = &metrics.env_steps {
            done.set(gauge(core.status().env_steps));
            to_do.set(gauge(core.setup().total_steps));
        }
        UpdateClock {
            metrics,
            counted: Self::counts(core.status()),
            batch_start: None,
        }
    }

    fn counts(s: &LearnerStatus) -> [u64; 5] {
        [
            s.env_steps,
            s.updates,
            s.stale_fragments,
            s.refused_updates,
            s.poisoned_fragments,
        ]
    }

    fn fragment(&mut self, at: Instant) {
        self.batch_start.get_or_insert(at);
    }

    fn store_failing(&self, failing: bool) {
        self.metrics.store_failing.set(i64::from(failing));
    }

    /// After `core` took a fragment handed to it at `began`.
    fn record(&mut self, core: &LearnerCore, began: Instant) {
        if core.status().updates > self.counted[1] {
            let m = &self.metrics;
            m.update_seconds.observe(began.elapsed().as_secs_f64());
            let filled_from = self.batch_start.unwrap_or(began);
            m.batch_fill_seconds
                .observe(began.saturating_duration_since(filled_from).as_secs_f64());
            self.batch_start = Some(Instant::now());
        }
        self.counters(core);
    }

    /// Adds what the counters grew by since last time.
    fn counters(&mut self, core: &LearnerCore) {
        let now = Self::counts(core.status());
        let m = &self.metrics;
        m.version.set(core.current().version as i64);
        let grew = |i: usize| now[i].saturating_sub(self.counted[i]);
        if let Some((counted, done, _)) = &m.env_steps {
            counted.inc_by(grew(0));
            done.set(gauge(now[0]));
        }
        m.updates.inc_by(grew(1));
        m.stale_fragments.inc_by(grew(2));
        m.refused_updates.inc_by(grew(3));
        m.poisoned_fragments.inc_by(grew(4));
        let s = core.status();
        let means = [
            s.mean_episode_return,
            s.mean_nominal_goals,
            s.mean_adversarial_goals,
        ];
        for (gauge, mean) in m.episodes.iter().zip(means) {
            if mean.is_finite() {
                gauge.set(mean);
            }
        }
        for (counted, now) in self.counted.iter_mut().zip(now) {
            *counted = (*counted).max(now);
        }
    }
}
