//! The actor role over gRPC: asks the learner for the job, keeps the newest
//! broadcast weights, steps its env copies (querying the policy server once
//! per step for all copies when the job has a victim), streams fragments,
//! and reconnects with backoff when a server goes away.

use std::sync::Arc;
use std::time::Duration;

use nudge_actor::{JobKind, RolloutWorker};
use nudge_policy::{ActorCritic, Checkpoint};
use nudge_proto::v1::learner_service_client::LearnerServiceClient;
use nudge_proto::v1::policy_service_client::PolicyServiceClient;
use nudge_proto::v1::{ActRequest, DescribeRequest, EpisodeStats, GetJobRequest, WatchRequest};
use tokio::sync::watch;
use tonic::transport::{Channel, Endpoint};

use super::convert::{ADVERSARY_SLOT, MAX_MESSAGE_BYTES, fragment_to_proto, sha256_hex};
use super::job::{job_budget, job_kind};

/// How an actor is started.
#[derive(Clone, Debug)]
pub struct ActorOptions {
    /// The learner's URL (`http://host:port`).
    pub learner: String,
    /// The policy server's URL, for jobs with a victim.
    pub policy_server: Option<String>,
    /// Env copies.
    pub envs: usize,
    /// Seed of the envs and action noise (mixed with the job's seed).
    pub seed: u64,
    /// Name reported to the learner.
    pub actor_id: String,
}

/// How long an on-policy actor waits for the next version before it
/// collects another round with the current one.
const SAME_VERSION_WAIT: Duration = Duration::from_secs(2);

/// The newest weights an actor has: version and networks.
type Latest = Option<(u64, Arc<ActorCritic>)>;

/// Connects to `url`, retrying with backoff until it answers or `stop`.
pub async fn connect(url: &str, stop: &watch::Receiver<bool>) -> Result<Channel, String> {
    let mut delay = Duration::from_millis(50);
    loop {
        if *stop.borrow() {
            return Err("stopped".into());
        }
        let endpoint =
            Endpoint::from_shared(url.to_string()).map_err(|e| format!("bad URL {url:?}: {e}"))?;
        match endpoint
            .connect_timeout(Duration::from_secs(2))
            .tcp_nodelay(true)
            .connect()
            .await
        {
            Ok(channel) => return Ok(channel),
            Err(e) => {
                tracing::debug!("connecting to {url}: {e}; retrying in {delay:?}");
                tokio::time::sleep(delay).await;
                delay = (delay * 2).min(Duration::from_secs(2));
            }
        }
    }
}

/// Follows a learner's `WatchCheckpoints` stream for `slot` ("" for the
/// trained policy) until `stop`, reconnecting as needed: every update whose
/// digest matches and whose bytes read as a checkpoint goes to `on_update`
/// with its version; the others are reported and skipped.
pub fn follow_checkpoints(
    url: String,
    watcher_id: String,
    slot: String,
    mut stop: watch::Receiver<bool>,
    mut on_update: impl FnMut(u64, Checkpoint) + Send + 'static,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        loop {
            let Ok(channel) = connect(&url, &stop).await else {
                return;
            };
            let mut client =
                LearnerServiceClient::new(channel).max_decoding_message_size(MAX_MESSAGE_BYTES);
            let stream = client
                .watch_checkpoints(WatchRequest {
                    actor_id: watcher_id.clone(),
                    slot: slot.clone(),
                })
                .await;
            if let Ok(response) = stream {
                let mut stream = response.into_inner();
                loop {
                    let update = tokio::select! {
                        m = stream.message() => match m {
                            Ok(Some(u)) => u,
                            _ => break,
                        },
                        _ = stop.changed() => return,
                    };
                    if sha256_hex(&update.checkpoint) != update.sha256 {
                        tracing::warn!(
                            version = update.version,
                            "checkpoint digest mismatch; ignored"
                        );
                        continue;
                    }
                    match Checkpoint::from_bytes(&update.checkpoint, "broadcast") {
                        Ok(c) => on_update(update.version, c),
                        Err(e) => tracing::warn!("broadcast checkpoint unreadable: {e}"),
                    }
                }
            }
            if *stop.borrow() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    })
}

/// Runs an actor until the job finishes or `stop` turns true.
pub async fn run_actor(options: ActorOptions, stop: watch::Receiver<bool>) -> Result<(), String> {
    let (latest_tx, mut latest_rx) = watch::channel::<Latest>(None);
    follow_checkpoints(
        options.learner.clone(),
        options.actor_id.clone(),
        String::new(),
        stop.clone(),
        move |version, c| {
            let _ = latest_tx.send(Some((version, Arc::new(c.model))));
        },
    );
    let mut worker: Option<(String, RolloutWorker)> = None;
    let mut victim_call = 0u64;
    let mut backoff = Duration::from_millis(100);
    loop {
        if *stop.borrow() {
            return Ok(());
        }
        let channel = connect(&options.learner, &stop).await?;
        let mut learner = LearnerServiceClient::new(channel)
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES);
        let job = match learner
            .get_job(GetJobRequest {
                actor_id: options.actor_id.clone(),
            })
            .await
        {
            Ok(j) => j.into_inner(),
            Err(e) => {
                tracing::warn!("GetJob: {}; retrying", e.message());
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(Duration::from_secs(2));
                continue;
            }
        };
        let (kind, robot) = job_kind(&job)?;
        let budget_plan = job_budget(&job)?;
        if worker
            .as_ref()
            .map(|(id, _)| id != &job.job_id)
            .unwrap_or(true)
        {
            let seed = job
                .seed
                .wrapping_mul(0x9E37_79B9)
                .wrapping_add(options.seed);
            let w = RolloutWorker::new(kind, robot, job.min_goal_separation, options.envs, seed)
                .map_err(|e| e.to_string())?;
            worker = Some((job.job_id.clone(), w));
        }
        let (_, w) = worker.as_mut().expect("set above");
        // The frozen policy behind the policy server: the victim π_nom
        // (adversary jobs) or the attacker π_adv (robust jobs).
        let frozen_obs_dim = match kind {
            JobKind::Nominal => None,
            JobKind::Adversary(_) => Some(nudge_sim::OBS_DIM),
            JobKind::Robust(_) => Some(nudge_actor::Variant::Action.obs_dim()),
        };
        let mut victim = match frozen_obs_dim {
            None => None,
            Some(frozen_obs_dim) => {
                let url = options.policy_server.clone().ok_or(
                    "this job needs a frozen policy (victim or attacker): pass --policy-server URL",
                )?;
                let channel = connect(&url, &stop).await?;
                let mut client = PolicyServiceClient::new(channel)
                    .max_decoding_message_size(MAX_MESSAGE_BYTES)
                    .max_encoding_message_size(MAX_MESSAGE_BYTES);
                match client.describe(DescribeRequest {}).await {
                    Ok(d) if d.get_ref().obs_dim as usize == frozen_obs_dim => Some(client),
                    Ok(d) => {
                        return Err(format!(
                            "the policy server's policy reads {} values, this job's frozen policy must read {frozen_obs_dim}",
                            d.get_ref().obs_dim,
                        ));
                    }
                    Err(e) => {
                        tracing::warn!("policy server Describe: {}; retrying", e.message());
                        tokio::time::sleep(backoff).await;
                        continue;
                    }
                }
            }
        };
        // Wait for the first weights.
        while latest_rx.borrow().is_none() {
            if latest_rx.changed().await.is_err() {
                return Err("weight watcher stopped".into());
            }
        }
        let max_lag = job.max_policy_lag as u64;
        let mut target_version = 0u64;
        // Rounds until an RPC fails (then reconnect) or the job ends.
        let failure: String = loop {
            if *stop.borrow() {
                return Ok(());
            }
            // On-policy within max_policy_lag of what the learner has published.
            let (version, model) = loop {
                let (v, m) = latest_rx.borrow().clone().expect("weights arrived");
                if v + max_lag >= target_version {
                    break (v, m);
                }
                if latest_rx.changed().await.is_err() {
                    return Err("weight watcher stopped".into());
                }
            };
            w.set_budget(budget_plan.at_version(version));
            let mut error = None;
            for step in 0..=job.fragment_length {
                if w.needs_victim_actions()
                    && let Some(client) = victim.as_mut()
                {
                    victim_call += 1;
                    let request = ActRequest {
                        batch: w.copies() as u32,
                        observations: w.victim_observations().to_vec(),
                        deterministic: false,
                        seed: victim_call ^ options.seed.rotate_left(32),
                    };
                    match client.act(request).await {
                        Ok(r) => {
                            if let Err(e) = w.set_victim_actions(&r.into_inner().actions) {
                                error = Some(e);
                                break;
                            }
                        }
                        Err(e) => {
                            error = Some(format!("policy server Act: {}", e.message()));
                            break;
                        }
                    }
                }
                if step == job.fragment_length {
                    break;
                }
                w.act(&model, version)?;
                if let Some(obs) = w.perturbation_query()
                    && let Some(client) = victim.as_mut()
                {
                    victim_call += 1;
                    let request = ActRequest {
                        batch: w.copies() as u32,
                        observations: obs.to_vec(),
                        deterministic: false,
                        seed: victim_call ^ options.seed.rotate_left(32),
                    };
                    match client.act(request).await {
                        Ok(r) => {
                            let r = r.into_inner();
                            if let Err(e) =
                                w.set_perturbations(&r.actions, &r.log_probs, r.policy_version)
                            {
                                error = Some(e);
                                break;
                            }
                        }
                        Err(e) => {
                            error = Some(format!("policy server Act: {}", e.message()));
                            break;
                        }
                    }
                }
                w.advance()?;
            }
            if let Some(e) = error {
                break e;
            }
            let fragments = w.take_fragments()?;
            let adversary_fragments = w.take_adversary_fragments();
            let mut episodes: Vec<EpisodeStats> = w
                .drain_episodes()
                .into_iter()
                .map(|e| EpisodeStats {
                    episode_return: e.episode_return,
                    nominal_goals: e.nominal_goals,
                    adversarial_goals: e.adversarial_goals,
                    extreme_actions: e.extreme_actions,
                    length: e.length,
                })
                .collect();
            let obs_dim = w.obs_dim();
            let mut messages: Vec<_> = fragments
                .into_iter()
                .map(|f| {
                    let eps = std::mem::take(&mut episodes);
                    fragment_to_proto(f, &job.job_id, &options.actor_id, obs_dim, eps, "")
                })
                .collect();
            let adversary_dim = nudge_actor::Variant::Action.obs_dim();
            messages.extend(adversary_fragments.into_iter().map(|f| {
                fragment_to_proto(
                    f,
                    &job.job_id,
                    &options.actor_id,
                    adversary_dim,
                    Vec::new(),
                    ADVERSARY_SLOT,
                )
            }));
            match learner.push_rollouts(tokio_stream::iter(messages)).await {
                Ok(summary) => {
                    let s = summary.into_inner();
                    backoff = Duration::from_millis(100);
                    if s.finished {
                        return Ok(());
                    }
                    // While the learner still gathers for our version we may
                    // go on; otherwise wait for the version it is making.
                    target_version = if s.collecting {
                        s.learner_version
                    } else {
                        s.learner_version + 1
                    };
                    // On-policy with other actors: our round is in, theirs
                    // will most likely fill the batch, and another round of
                    // ours with this version would arrive stale. So wait a
                    // little for the next version; if it does not come (an
                    // actor died), go on with this one, which the learner
                    // still needs.
                    if max_lag == 0 && s.collecting && s.learner_version == version {
                        let _ = tokio::time::timeout(
                            SAME_VERSION_WAIT,
                            latest_rx.wait_for(|l| l.as_ref().is_some_and(|(v, _)| *v > version)),
                        )
                        .await;
                    }
                }
                Err(e) => break format!("PushRollouts: {}", e.message()),
            }
        };
        tracing::warn!("{}: {failure}; reconnecting", options.actor_id);
        tokio::time::sleep(backoff).await;
        backoff = (backoff * 2).min(Duration::from_secs(2));
    }
}
