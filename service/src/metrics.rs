//! What the roles count, in Prometheus's text format, and the plain HTTP
//! port that serves it (`--metrics-listen`): `/metrics`, `/livez` and
//! `/readyz`.
//!
//! One [`Telemetry`] per process holds one registry; every role in the
//! process registers its metrics under its own `role` label (so `nudge
//! train`, with learner, policy server and actors in one process, serves
//! them all from one port). A role's handles are made once and shared:
//! two actors in one process add to the same counters. Counting is always
//! on (atomic adds); only serving needs the flag.
//!
//! Names follow Prometheus's conventions: the `nudge_` prefix, base units
//! (`_seconds`), counters ending in `_total` (the encoder adds it).

use std::borrow::Cow;
use std::io::Write as _;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use nudge_core::Slot;
use prometheus_client::encoding::text::encode;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;
use tokio::net::TcpListener;
use tokio::sync::watch;

use crate::error::{ServiceError, unavailable};

mod process;
use process::ProcessMetrics;

/// A label set of one pair (`code`, `state`, `outcome`, `slot`).
pub type Label = [(&'static str, &'static str); 1];

/// A family of histograms with the seconds buckets.
type SecondsFamily = Family<Label, Histogram, fn() -> Histogram>;

/// A gauge of a real value.
pub type RealGauge = Gauge<f64, std::sync::atomic::AtomicU64>;

/// The learner's metrics. Those of one learning policy carry a `slot`
/// label (`trained`; `adversary` in tandem defence jobs): see
/// [`LearnerMetrics::slot`].
#[derive(Clone, Debug)]
pub struct LearnerMetrics {
    /// Newest published version, per slot.
    pub version: Family<Label, Gauge>,
    /// Environment steps in the trained slot's accepted fragments (π_adv's
    /// fragments in a tandem job cover the same steps), by this process:
    /// a restarted learner counts from 0 (Prometheus' `rate` and
    /// `increase` see the reset).
    pub env_steps: Counter,
    /// The job's env steps done, as its store holds them (across learner
    /// restarts): what a dashboard's progress bar reads.
    pub job_env_steps: Gauge,
    /// The job's env steps to do (its `steps`).
    pub job_target_env_steps: Gauge,
    /// PPO updates made, per slot.
    pub updates: Family<Label, Counter>,
    /// Time of one update (PPO epochs and the checkpoint write), per slot.
    pub update_seconds: SecondsFamily,
    /// Time from the end of one update to the batch of the next being
    /// full, per slot.
    pub batch_fill_seconds: SecondsFamily,
    /// Fragments not used for being older than the slot's lag allows.
    pub stale_fragments: Family<Label, Counter>,
    /// Batches dropped because their update left a non-finite state.
    pub refused_updates: Family<Label, Counter>,
    /// Fragments dropped because an update on them alone is non-finite.
    pub poisoned_fragments: Family<Label, Counter>,
    /// 1 while the slot's store refuses the last update's files.
    pub store_failing: Family<Label, Gauge>,
    /// Mean return of the slot's recent episodes.
    pub episode_return: Family<Label, RealGauge>,
    /// Mean nominal goals per recent episode.
    pub nominal_goals: Family<Label, RealGauge>,
    /// Mean adversarial goals per recent episode.
    pub adversarial_goals: Family<Label, RealGauge>,
    /// Learner version minus behaviour version of each fragment taken.
    pub policy_lag: Histogram,
    /// Fragments of refused pushes, by gRPC code (`failed_precondition`
    /// for stale fragments from an actor whose lease ran out).
    pub fragments_refused: Family<Label, Counter>,
    /// Actors by lease state (`live`, `expired`).
    pub actors: Family<Label, Gauge>,
    /// Actors the job was planned for (its `actors`).
    pub planned_actors: Gauge,
}

/// One slot's handles of the learner's metrics.
#[derive(Clone, Debug)]
pub struct SlotMetrics {
    /// Newest published version.
    pub version: Gauge,
    /// The job's env steps (this process's counter, the store's done and
    /// to do): the trained slot's only.
    pub env_steps: Option<(Counter, Gauge, Gauge)>,
    /// PPO updates made.
    pub updates: Counter,
    /// Time of one update.
    pub update_seconds: Histogram,
    /// Time for a batch to fill.
    pub batch_fill_seconds: Histogram,
    /// Stale fragments.
    pub stale_fragments: Counter,
    /// Refused updates.
    pub refused_updates: Counter,
    /// Poisoned fragments.
    pub poisoned_fragments: Counter,
    /// 1 while the store refuses writes.
    pub store_failing: Gauge,
    /// Recent episodes' mean return, nominal and adversarial goals.
    pub episodes: [RealGauge; 3],
}

impl LearnerMetrics {
    /// The handles of `slot`'s metrics (made on first use).
    pub fn slot(&self, slot: Slot) -> SlotMetrics {
        let label = [("slot", slot.name())];
        SlotMetrics {
            version: self.version.get_or_create(&label).clone(),
            env_steps: (slot == Slot::Trained).then(|| {
                (
                    self.env_steps.clone(),
                    self.job_env_steps.clone(),
                    self.job_target_env_steps.clone(),
                )
            }),
            updates: self.updates.get_or_create(&label).clone(),
            update_seconds: self.update_seconds.get_or_create(&label).clone(),
            batch_fill_seconds: self.batch_fill_seconds.get_or_create(&label).clone(),
            stale_fragments: self.stale_fragments.get_or_create(&label).clone(),
            refused_updates: self.refused_updates.get_or_create(&label).clone(),
            poisoned_fragments: self.poisoned_fragments.get_or_create(&label).clone(),
            store_failing: self.store_failing.get_or_create(&label).clone(),
            episodes: [
                self.episode_return.get_or_create(&label).clone(),
                self.nominal_goals.get_or_create(&label).clone(),
                self.adversarial_goals.get_or_create(&label).clone(),
            ],
        }
    }
}

/// An actor's metrics (all actors of a process together).
#[derive(Clone, Debug)]
pub struct ActorMetrics {
    /// Environment steps played and delivered to the learner.
    pub env_steps: Counter,
    /// Times the actor lost its servers and connected again.
    pub reconnects: Counter,
    /// On-policy waits for the next version that ran out (another actor
    /// was expected to fill the batch and did not in time).
    pub idle_waits: Counter,
}

/// A policy server's metrics.
#[derive(Clone, Debug)]
pub struct PolicyMetrics {
    /// Time to answer one `Act` call.
    pub act_seconds: Histogram,
    /// Rows answered.
    pub act_rows: Counter,
    /// The version of the policy served now.
    pub version: Gauge,
    /// Versions swapped in (from a file or a learner).
    pub swaps: Counter,
    /// Versions refused for their shape.
    pub refused_swaps: Counter,
}

/// The evaluator's metrics.
#[derive(Clone, Debug)]
pub struct EvaluatorMetrics {
    /// Evaluations by outcome (`completed`, `failed`, `cancelled`,
    /// `refused`).
    pub evaluations: Family<Label, Counter>,
    /// Evaluations running now.
    pub running: Gauge,
    /// Evaluations that may run at once (`--max-running`).
    pub capacity: Gauge,
    /// Time of one evaluation that ran (any outcome but `refused`).
    pub seconds: Histogram,
}

/// The gRPC codes a refused push is counted under, present at zero from
/// the start (a dashboard's series exist before the first refusal).
pub const REFUSAL_CODES: [&str; 9] = [
    "invalid_argument",
    "failed_precondition",
    "resource_exhausted",
    "not_found",
    "already_exists",
    "permission_denied",
    "deadline_exceeded",
    "unavailable",
    "internal",
];

/// An evaluation's outcomes, present at zero from the start.
pub const EVALUATION_OUTCOMES: [&str; 4] = ["completed", "failed", "cancelled", "refused"];

/// Connections of a process's servers (registered under `role="connections"`):
/// held now, per server, and closed by the servers' bounds
/// ([`crate::connections`]), per server and reason.
#[derive(Clone)]
pub struct ConnectionMetrics {
    /// Connections held, per `server`.
    pub open: Family<Label, Gauge>,
    /// Connections closed by a bound, per `server` and `reason` (`full`:
    /// no place left; `no_request`: no useful request in time).
    pub closed: Family<[(&'static str, &'static str); 2], Counter>,
}

impl RoleMetrics for ConnectionMetrics {
    const ROLE: &'static str = "connections";

    fn new() -> Self {
        ConnectionMetrics {
            open: Family::default(),
            closed: Family::default(),
        }
    }

    fn register(&self, registry: &mut Registry) {
        registry.register(
            "nudge_connections",
            "Connections a server holds",
            self.open.clone(),
        );
        registry.register(
            "nudge_connections_closed",
            "Connections a server closed for its bounds: no place left (full) or no useful request in time (no_request)",
            self.closed.clone(),
        );
    }
}

/// One server's view of [`ConnectionMetrics`].
struct ServerConnections {
    server: &'static str,
    metrics: ConnectionMetrics,
}

impl crate::connections::ConnectionCounter for ServerConnections {
    fn opened(&self, open: usize) {
        self.metrics
            .open
            .get_or_create(&[("server", self.server)])
            .set(open as i64);
    }

    fn closed(&self, open: usize) {
        self.opened(open);
    }

    fn refused(&self) {
        self.metrics
            .closed
            .get_or_create(&[("server", self.server), ("reason", "full")])
            .inc();
    }

    fn timed_out(&self) {
        self.metrics
            .closed
            .get_or_create(&[("server", self.server), ("reason", "no_request")])
            .inc();
    }
}

/// One role's handles: how they are made and registered (once a process).
trait RoleMetrics {
    /// The `role` label they are registered under.
    const ROLE: &'static str;
    /// Fresh handles.
    fn new() -> Self;
    /// Registers every handle, with its help text.
    fn register(&self, registry: &mut Registry);
}

impl RoleMetrics for LearnerMetrics {
    const ROLE: &'static str = "learner";

    fn new() -> Self {
        let m = LearnerMetrics {
            version: Family::default(),
            env_steps: Counter::default(),
            job_env_steps: Gauge::default(),
            job_target_env_steps: Gauge::default(),
            updates: Family::default(),
            update_seconds: Family::new_with_constructor(seconds_buckets),
            batch_fill_seconds: Family::new_with_constructor(seconds_buckets),
            stale_fragments: Family::default(),
            refused_updates: Family::default(),
            poisoned_fragments: Family::default(),
            store_failing: Family::default(),
            episode_return: Family::default(),
            nominal_goals: Family::default(),
            adversarial_goals: Family::default(),
            policy_lag: Histogram::new([0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0]),
            fragments_refused: Family::default(),
            actors: Family::default(),
            planned_actors: Gauge::default(),
        };
        for state in ["live", "expired"] {
            let _ = m.actors.get_or_create(&[("state", state)]);
        }
        for code in REFUSAL_CODES {
            let _ = m.fragments_refused.get_or_create(&[("code", code)]);
        }
        m
    }

    fn register(&self, registry: &mut Registry) {
        registry.register(
            "nudge_learner_version",
            "Newest published policy version, per slot",
            self.version.clone(),
        );
        registry.register(
            "nudge_env_steps",
            "Environment steps in fragments this learner process took (from 0 at each start)",
            self.env_steps.clone(),
        );
        registry.register(
            "nudge_job_env_steps",
            "The job's environment steps done, as its store holds them (across learner restarts)",
            self.job_env_steps.clone(),
        );
        registry.register(
            "nudge_job_target_env_steps",
            "The job's environment steps to do",
            self.job_target_env_steps.clone(),
        );
        registry.register(
            "nudge_updates",
            "PPO updates made, per slot",
            self.updates.clone(),
        );
        registry.register(
            "nudge_update_seconds",
            "Time of one update: PPO epochs and the checkpoint write, per slot",
            self.update_seconds.clone(),
        );
        registry.register(
            "nudge_batch_fill_seconds",
            "Time from the end of one update until the next batch is full, per slot",
            self.batch_fill_seconds.clone(),
        );
        registry.register(
            "nudge_stale_fragments",
            "Fragments not used for being older than the slot's policy lag allows",
            self.stale_fragments.clone(),
        );
        registry.register(
            "nudge_refused_updates",
            "Batches dropped because their update left a non-finite state, per slot",
            self.refused_updates.clone(),
        );
        registry.register(
            "nudge_poisoned_fragments",
            "Fragments dropped because an update on them alone is non-finite (the rest of their batch is used), per slot",
            self.poisoned_fragments.clone(),
        );
        registry.register(
            "nudge_store_failing",
            "1 while the slot's store refuses the last update's files",
            self.store_failing.clone(),
        );
        registry.register(
            "nudge_episode_return_mean",
            "Mean return of the slot's recent episodes",
            self.episode_return.clone(),
        );
        registry.register(
            "nudge_episode_nominal_goals_mean",
            "Mean nominal goals reached per recent episode",
            self.nominal_goals.clone(),
        );
        registry.register(
            "nudge_episode_adversarial_goals_mean",
            "Mean adversarial goals reached per recent episode (attack and defence jobs)",
            self.adversarial_goals.clone(),
        );
        registry.register(
            "nudge_policy_lag",
            "Learner version minus behaviour version of each fragment taken",
            self.policy_lag.clone(),
        );
        registry.register(
            "nudge_fragments_refused",
            "Fragments of refused pushes, by gRPC code",
            self.fragments_refused.clone(),
        );
        registry.register(
            "nudge_actors",
            "Actors the learner holds a lease for, by state",
            self.actors.clone(),
        );
        registry.register(
            "nudge_job_planned_actors",
            "Actors the job was planned for (its actors); updates come from the live ones",
            self.planned_actors.clone(),
        );
    }
}

impl RoleMetrics for ActorMetrics {
    const ROLE: &'static str = "actor";

    fn new() -> Self {
        ActorMetrics {
            env_steps: Counter::default(),
            reconnects: Counter::default(),
            idle_waits: Counter::default(),
        }
    }

    fn register(&self, registry: &mut Registry) {
        registry.register(
            "nudge_actor_env_steps",
            "Environment steps played and delivered to the learner",
            self.env_steps.clone(),
        );
        registry.register(
            "nudge_actor_reconnects",
            "Times the actor lost a server and connected again",
            self.reconnects.clone(),
        );
        registry.register(
            "nudge_actor_idle_waits",
            "On-policy waits for the next version that ran out (2 s each): another actor was expected to fill the batch",
            self.idle_waits.clone(),
        );
    }
}

impl RoleMetrics for PolicyMetrics {
    const ROLE: &'static str = "policy-server";

    fn new() -> Self {
        PolicyMetrics {
            act_seconds: Histogram::new(exponential_buckets(1e-5, 3.0, 12)),
            act_rows: Counter::default(),
            version: Gauge::default(),
            swaps: Counter::default(),
            refused_swaps: Counter::default(),
        }
    }

    fn register(&self, registry: &mut Registry) {
        registry.register(
            "nudge_act_seconds",
            "Time to answer one Act call",
            self.act_seconds.clone(),
        );
        registry.register("nudge_act_rows", "Rows answered", self.act_rows.clone());
        registry.register(
            "nudge_policy_version",
            "Version of the policy served now",
            self.version.clone(),
        );
        registry.register(
            "nudge_policy_swaps",
            "Versions swapped in (from the checkpoint file or the learner followed)",
            self.swaps.clone(),
        );
        registry.register(
            "nudge_policy_refused_swaps",
            "Versions refused for another shape than the one served",
            self.refused_swaps.clone(),
        );
    }
}

impl RoleMetrics for EvaluatorMetrics {
    const ROLE: &'static str = "evaluator";

    fn new() -> Self {
        let m = EvaluatorMetrics {
            evaluations: Family::default(),
            running: Gauge::default(),
            capacity: Gauge::default(),
            seconds: Histogram::new(exponential_buckets(0.01, 3.0, 12)),
        };
        for outcome in EVALUATION_OUTCOMES {
            let _ = m.evaluations.get_or_create(&[("outcome", outcome)]);
        }
        m
    }

    fn register(&self, registry: &mut Registry) {
        registry.register(
            "nudge_evaluations",
            "Evaluations by outcome",
            self.evaluations.clone(),
        );
        registry.register(
            "nudge_evaluations_running",
            "Evaluations running now",
            self.running.clone(),
        );
        registry.register(
            "nudge_evaluations_capacity",
            "Evaluations that may run at once",
            self.capacity.clone(),
        );
        registry.register(
            "nudge_evaluation_seconds",
            "Time of one evaluation that ran, whatever its outcome",
            self.seconds.clone(),
        );
    }
}

/// Whether a role can do its work (`/readyz`).
#[derive(Clone, Debug)]
pub struct Readiness {
    role: &'static str,
    ready: Arc<AtomicBool>,
}

impl Readiness {
    /// Marks the role ready or not.
    pub fn set(&self, ready: bool) {
        self.ready.store(ready, Ordering::Relaxed);
    }

    /// Whether it is.
    pub fn get(&self) -> bool {
        self.ready.load(Ordering::Relaxed)
    }
}

/// A process's registry and the readiness of its roles (cheap to clone).
#[derive(Clone, Default)]
pub struct Telemetry {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Telemetry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Telemetry")
    }
}

#[derive(Default)]
struct Inner {
    registry: Mutex<Registry>,
    learner: OnceLock<LearnerMetrics>,
    actor: OnceLock<ActorMetrics>,
    policy: OnceLock<PolicyMetrics>,
    evaluator: OnceLock<EvaluatorMetrics>,
    connections: OnceLock<ConnectionMetrics>,
    /// `process_*` and `nudge_build_info`, registered at the first render.
    process: OnceLock<ProcessMetrics>,
    readiness: Mutex<Vec<Readiness>>,
}

/// Buckets from 100 µs to about 100 s.
fn seconds_buckets() -> Histogram {
    Histogram::new(exponential_buckets(1e-4, 4.0, 11))
}

impl Telemetry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    fn register(&self, role: &'static str, add: impl FnOnce(&mut Registry)) {
        let mut registry = self
            .inner
            .registry
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let sub = registry.sub_registry_with_label((Cow::Borrowed("role"), Cow::Borrowed(role)));
        add(sub);
    }

    /// The handles of `M`'s role in `cell`, made and registered under
    /// the role's label on first use.
    fn handles<M: RoleMetrics + Clone>(&self, cell: &OnceLock<M>) -> M {
        cell.get_or_init(|| {
            let m = M::new();
            self.register(M::ROLE, |r| m.register(r));
            m
        })
        .clone()
    }

    /// What `server`'s connection bounds count (registered on first use).
    pub fn connections(
        &self,
        server: &'static str,
    ) -> Arc<dyn crate::connections::ConnectionCounter> {
        let metrics: ConnectionMetrics = self.handles(&self.inner.connections);
        // The server's series exist from the start, at zero.
        let _ = metrics.open.get_or_create(&[("server", server)]);
        for reason in ["full", "no_request"] {
            let _ = metrics
                .closed
                .get_or_create(&[("server", server), ("reason", reason)]);
        }
        Arc::new(ServerConnections { server, metrics })
    }

    /// The learner's handles (registered on first use).
    pub fn learner(&self) -> LearnerMetrics {
        self.handles(&self.inner.learner)
    }

    /// The actors' handles.
    pub fn actor(&self) -> ActorMetrics {
        self.handles(&self.inner.actor)
    }

    /// The policy server's handles.
    pub fn policy(&self) -> PolicyMetrics {
        self.handles(&self.inner.policy)
    }

    /// The evaluator's handles.
    pub fn evaluator(&self) -> EvaluatorMetrics {
        self.handles(&self.inner.evaluator)
    }

    /// A readiness flag for `role`, not ready until set; `/readyz` is 200
    /// only when every flag is set.
    pub fn readiness(&self, role: &'static str) -> Readiness {
        let flag = Readiness {
            role,
            ready: Arc::new(AtomicBool::new(false)),
        };
        self.inner
            .readiness
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(flag.clone());
        flag
    }

    /// The registry in Prometheus's text (OpenMetrics) format, the
    /// process's own series read afresh.
    pub fn render(&self) -> String {
        let mut registry = self
            .inner
            .registry
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let process = self.inner.process.get_or_init(|| {
            let m = ProcessMetrics::default();
            m.register(&mut registry);
            m
        });
        process.refresh();
        let mut text = String::new();
        // Writing to a String cannot fail.
        let _ = encode(&mut text, &registry);
        text
    }

    /// The roles not ready (empty: ready).
    pub fn not_ready(&self) -> Vec<&'static str> {
        self.inner
            .readiness
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .filter(|r| !r.get())
            .map(|r| r.role)
            .collect()
    }

    /// Serves `/metrics`, `/livez` and `/readyz` on `listener` until `stop`.
    pub async fn serve(
        self,
        listener: TcpListener,
        stop: watch::Receiver<bool>,
    ) -> Result<(), ServiceError> {
        // Scrapes are short and scrapers reconnect: a connection lives at
        // most the bound's timeout, so a slow sender (a header byte every
        // few seconds) holds its place no longer than that.
        let listener = crate::connections::GuardedListener::new(
            listener,
            crate::connections::ConnectionLimits::default(),
            crate::connections::Deadline::Lifetime,
            self.connections("metrics"),
            |_| {},
        );
        use axum::http::{StatusCode, header};
        use axum::routing::get;
        let metrics = self.clone();
        let ready = self.clone();
        let app = axum::Router::new()
            .route(
                "/metrics",
                get(move || {
                    let text = metrics.render();
                    async move {
                        (
                            [(
                                header::CONTENT_TYPE,
                                "application/openmetrics-text; version=1.0.0; charset=utf-8",
                            )],
                            text,
                        )
                    }
                }),
            )
            .route("/livez", get(|| async { "live\n" }))
            .route(
                "/readyz",
                get(move || {
                    let waiting = ready.not_ready();
                    async move {
                        if waiting.is_empty() {
                            (StatusCode::OK, "ready\n".to_string())
                        } else {
                            (
                                StatusCode::SERVICE_UNAVAILABLE,
                                format!("not ready: {}\n", waiting.join(", ")),
                            )
                        }
                    }
                }),
            );
        axum::serve(listener, app)
            .with_graceful_shutdown(super::stopped(stop))
            .await
            .map_err(|e| unavailable(format!("metrics server: {e}")))
    }

    /// Binds `address` and serves there in the background; prints the
    /// bound address (one line, so scripts can use port 0).
    pub async fn spawn(
        &self,
        address: &str,
        stop: watch::Receiver<bool>,
    ) -> Result<std::net::SocketAddr, ServiceError> {
        let (listener, addr) = super::bind(address).await?;
        let _ = writeln!(std::io::stdout(), "metrics on http://{addr}/metrics");
        let telemetry = self.clone();
        tokio::spawn(async move {
            if let Err(e) = telemetry.serve(listener, stop).await {
                tracing::error!("{e}");
            }
        });
        Ok(addr)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_share_one_registry_under_their_labels() {
        let t = Telemetry::new();
        t.learner().env_steps.inc_by(5);
        t.actor().env_steps.inc_by(3);
        // A second actor in the process adds to the same counter.
        t.actor().env_steps.inc_by(4);
        t.learner()
            .fragments_refused
            .get_or_create(&[("code", "failed_precondition")])
            .inc();
        let text = t.render();
        assert!(
            text.contains("nudge_env_steps_total{role=\"learner\"} 5"),
            "{text}"
        );
        assert!(
            text.contains("nudge_actor_env_steps_total{role=\"actor\"} 7"),
            "{text}"
        );
        assert!(text.contains("nudge_actors{role=\"learner\",state=\"expired\"} 0"));
        assert!(text.contains("code=\"failed_precondition\""));
        assert!(text.trim_end().ends_with("# EOF"));
    }

    #[test]
    fn ready_only_when_every_role_is() {
        let t = Telemetry::new();
        assert!(t.not_ready().is_empty());
        let learner = t.readiness("learner");
        let actor = t.readiness("actor");
        assert_eq!(t.not_ready(), vec!["learner", "actor"]);
        learner.set(true);
        actor.set(true);
        assert!(t.not_ready().is_empty());
        actor.set(false);
        assert_eq!(t.not_ready(), vec!["actor"]);
    }
}
