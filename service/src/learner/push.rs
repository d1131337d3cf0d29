//! The two streaming calls: a push of rollout fragments (read, checked
//! and queued all or nothing) and a watch on a slot's checkpoints.

use std::collections::BTreeMap;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use nudge_core::{EpisodeStats, Fragment};
use nudge_learner::FragmentCheck;
use nudge_proto::v1::{CheckpointUpdate, PushSummary, RolloutFragment, WatchRequest};
use tokio::sync::oneshot;
use tonic::{Request, Response, Streaming};

use nudge_core::Slot;

use super::{
    CheckpointStream, Intake, LearnerServer, MAX_CONCURRENT_PUSHES, MAX_PUSH_BATCHES,
    MAX_PUSH_FRAGMENTS, MAX_WATCHERS, QueuedPush, SyncReply, parse_slot,
};
use crate::ServiceError;
use crate::convert::{
    Watched, error_status, fragment_from_proto, sha256_hex, slot_to_proto, watched_from_proto,
    wire_error,
};
use crate::error::{invalid, unavailable};
use crate::roles::Principal;

/// A push read and checked, not yet queued.
#[derive(Default)]
struct CheckedPush {
    /// The fragments to use, in order, with the episodes that ended in them.
    taken: Vec<(Slot, Fragment, Vec<EpisodeStats>)>,
    /// Their transitions.
    transitions: usize,
    /// Fragments too old to use, per slot.
    stale: BTreeMap<Slot, u64>,
    /// Whether the actor's lease had run out before this push.
    was_expired: bool,
    /// Each taken fragment's policy lag.
    lags: Vec<u64>,
}

/// What a push brought, for its accounting when it ends.
#[derive(Default)]
pub(super) struct PushTally {
    pub(super) actor_id: String,
    /// The identity of the pushing credential (`roles::Principal`).
    pub(super) identity: String,
    pub(super) fragments: u64,
}

impl LearnerServer {
    /// Reads, checks and queues one push (all or nothing).
    pub(super) async fn take_push(
        &self,
        request: Request<Streaming<RolloutFragment>>,
        push: &mut PushTally,
    ) -> Result<Response<PushSummary>, ServiceError> {
        let Ok(_place) = self.shared.pushes.clone().try_acquire_owned() else {
            return Err(ServiceError::Exhausted(format!(
                "the learner reads at most {MAX_CONCURRENT_PUSHES} pushes at once; try again"
            )));
        };
        push.identity = Principal::of(request.extensions()).identity;
        let checked = self.read_push(request.into_inner(), push).await?;
        let stale_total: u64 = checked.stale.values().sum();
        if checked.was_expired && stale_total > 0 {
            return Err(self.refuse_expired(&checked.stale, stale_total).await);
        }
        for &lag in &checked.lags {
            self.shared.metrics.policy_lag.observe(lag as f64);
        }
        let returns: Vec<f64> = checked
            .taken
            .iter()
            .flat_map(|(_, _, episodes)| episodes.iter().map(|e| e.episode_return))
            .collect();
        if !returns.is_empty() {
            self.leases().record_episodes(&push.actor_id, &returns);
        }
        let newest_behaviour = checked
            .taken
            .iter()
            .map(|(_, fragment, _)| fragment.behaviour_version)
            .max();
        let reply = self.queue(checked, &push.actor_id).await?;
        let others_pending = {
            let mut leases = self.leases();
            if let Some(version) = newest_behaviour {
                leases.note_push(&push.actor_id, version);
            }
            leases.others_pending(&push.actor_id, reply.version, Instant::now())
        };
        Ok(Response::new(PushSummary {
            accepted_fragments: reply.taken_fragments,
            accepted_transitions: reply.taken_transitions,
            stale_fragments: reply.stale_fragments,
            learner_version: reply.version,
            collecting: reply.collecting,
            finished: reply.finished,
            others_pending,
        }))
    }

    /// Reads the whole stream, checking every fragment as it arrives and
    /// holding it. All or nothing: a refused fragment (or a stream cut
    /// mid-message: an actor killed) fails the call and nothing of it is
    /// used.
    async fn read_push(
        &self,
        mut stream: Streaming<RolloutFragment>,
        push: &mut PushTally,
    ) -> Result<CheckedPush, ServiceError> {
        let mut checked = CheckedPush::default();
        // A client that stops sending mid-push holds a call and its
        // fragments: after `idle_timeout` without a message the call ends.
        let idle = Duration::from_millis(self.shared.idle_timeout_ms.load(Ordering::Relaxed));
        loop {
            let next = tokio::time::timeout(idle, stream.message())
                .await
                .map_err(|_| {
                    ServiceError::TimedOut(format!(
                        "no message for {idle:?} in the middle of a push; the push is dropped"
                    ))
                })?;
            let Some(message) = next.map_err(wire_error)? else {
                return Ok(checked);
            };
            push.fragments += 1;
            if push.actor_id.is_empty() {
                push.actor_id = message.actor_id.clone();
            }
            self.check_fragment(message, &push.identity, &mut checked)?;
        }
    }

    /// Checks one fragment of a push and holds it (or counts it stale).
    fn check_fragment(
        &self,
        message: RolloutFragment,
        identity: &str,
        checked: &mut CheckedPush,
    ) -> Result<(), ServiceError> {
        let shared = &self.shared;
        if message.job_id != shared.job.job_id {
            return Err(ServiceError::NotFound(format!(
                "unknown job {:?}: this learner runs {:?}",
                message.job_id, shared.job.job_id
            )));
        }
        if checked.taken.len() >= MAX_PUSH_FRAGMENTS {
            return Err(invalid(format!(
                "a push carries at most {MAX_PUSH_FRAGMENTS} fragments"
            )));
        }
        let heard = self.hear(&message.actor_id, &message.session, identity)?;
        checked.was_expired |= heard.was_expired;
        let slot = parse_slot(message.slot)?;
        let view = shared.slot(slot).ok_or_else(|| {
            invalid(format!(
                "job {:?} trains no {slot} slot: its fragments have no learner",
                shared.job.job_id
            ))
        })?;
        let arch = &view.setup.architecture;
        let (fragment, episodes) = fragment_from_proto(message, arch.obs_dim, arch.act_dim)?;
        let version = view.version.load(Ordering::SeqCst);
        let rules = view.setup.intake_rules(version);
        match rules.check(&fragment, &episodes)? {
            FragmentCheck::Stale => *checked.stale.entry(slot).or_default() += 1,
            FragmentCheck::Take => {
                checked
                    .lags
                    .push(version.saturating_sub(fragment.behaviour_version));
                checked.transitions += fragment.len();
                let most = MAX_PUSH_BATCHES * shared.job.ppo.update_interval;
                if checked.transitions > most {
                    return Err(invalid(format!(
                        "a push carries at most {most} transitions ({MAX_PUSH_BATCHES} batches)"
                    )));
                }
                checked.taken.push((slot, fragment, episodes));
            }
        }
        Ok(())
    }

    /// An actor back from an expired lease (stopped, paused, cut off) with
    /// fragments too old to use: the push is refused as a whole, so it
    /// knows to fetch the newest weights before it plays again. The stale
    /// fragments are counted (before the answer, so Status agrees with
    /// it); nothing of the push is used.
    async fn refuse_expired(&self, stale: &BTreeMap<Slot, u64>, total: u64) -> ServiceError {
        let intake = &self.shared.intake;
        for (&slot, &n) in stale {
            let _ = intake.send(Intake::Stale(slot, n));
        }
        let (reply_tx, reply_rx) = oneshot::channel();
        if intake.send(Intake::Sync(reply_tx)).is_ok() {
            let _ = reply_rx.await;
        }
        ServiceError::Precondition(format!(
            "{total} fragments older than max_policy_lag allows, from an actor whose lease ran out: fetch the newest weights"
        ))
    }

    /// Queues a checked push to the learner thread as one message, and
    /// waits for what became of it and the learner's state after it.
    async fn queue(&self, checked: CheckedPush, actor_id: &str) -> Result<SyncReply, ServiceError> {
        let gone = || unavailable("the learner is shutting down");
        let push = QueuedPush {
            actor_id: actor_id.to_owned(),
            fragments: checked.taken,
            stale: checked.stale,
        };
        let (reply_tx, reply_rx) = oneshot::channel();
        self.shared
            .intake
            .send(Intake::Push(push, reply_tx))
            .map_err(|_| gone())?;
        reply_rx.await.map_err(|_| gone())
    }

    /// Streams `slot`'s versions, newest first.
    pub(super) async fn watch(
        &self,
        request: Request<WatchRequest>,
    ) -> Result<Response<CheckpointStream>, ServiceError> {
        // A watcher without a session (a policy server following this
        // learner) holds no lease and is not an actor; an actor's watch
        // renews its lease like any call.
        let watch = request.get_ref();
        if watch.session.is_empty() {
            crate::leases::check_id(&watch.actor_id)?;
        } else {
            let identity = Principal::of(request.extensions()).identity;
            self.hear(&watch.actor_id, &watch.session, &identity)?;
        }
        // What to stream: a slot's versions, or the job's frozen policy
        // (one version that never changes; in tandem, π_adv's slot).
        let (mut versions, wire_slot) = match watched_from_proto(request.get_ref().slot)? {
            Watched::Frozen if !self.shared.job.kind.trains_adversary() => {
                let frozen = self.shared.frozen.as_ref().ok_or_else(|| {
                    ServiceError::NotFound(format!(
                        "job {:?} ({}) has no frozen policy: follow its trained slot",
                        self.shared.job.job_id,
                        self.shared.job.kind.kind_name()
                    ))
                })?;
                (frozen.subscribe(), Watched::Frozen.to_proto())
            }
            watched => {
                let slot = match watched {
                    Watched::Slot(slot) => slot,
                    Watched::Frozen => Slot::Adversary,
                };
                let view = self.shared.slot(slot).ok_or_else(|| {
                    ServiceError::NotFound(format!(
                        "job {:?} trains no {slot} slot",
                        self.shared.job.job_id
                    ))
                })?;
                (view.checkpoints.clone(), slot_to_proto(slot))
            }
        };
        let Ok(place) = self.shared.watchers.clone().try_acquire_owned() else {
            return Err(ServiceError::Exhausted(format!(
                "the learner serves at most {MAX_WATCHERS} checkpoint streams at once; try again"
            )));
        };
        // Every new version, the newest first, until the client goes or the
        // server stops (then UNAVAILABLE, so the client knows to retry).
        let (tx, rx) = tokio::sync::mpsc::channel(2);
        let stop = self.shared.stop.clone();
        tokio::spawn(async move {
            // The stream's place is given back when it ends.
            let _place = place;
            loop {
                let p = versions.borrow_and_update().clone();
                let update = CheckpointUpdate {
                    version: p.version,
                    sha256: sha256_hex(&p.bytes),
                    checkpoint: p.bytes.clone(),
                    slot: wire_slot as i32,
                };
                if tx.send(Ok(update)).await.is_err() {
                    return;
                }
                tokio::select! {
                    changed = versions.changed() => if changed.is_err() { break },
                    _ = crate::stopped(stop.clone()) => break,
                    _ = tx.closed() => return,
                }
            }
            let _ = tx
                .send(Err(error_status(unavailable(
                    "the learner is shutting down",
                ))))
                .await;
        });
        let stream = tokio_stream::wrappers::ReceiverStream::new(rx);
        Ok(Response::new(Box::pin(stream)))
    }
}
