//! Flags of the verbs that train and serve: `train`, `learner`,
//! `policy-server`, `actor`, `evaluator`, `reproduce`.

use std::path::PathBuf;

use clap::builder::TypedValueParser;
use clap::{Args, Subcommand};
use nudge_core::{Protocol, Robot, Variant};

use super::security::{ClientTlsArgs, ConnectionArgs, MetricsArgs, ServerTlsArgs};
use super::values::{protocol, robot, variant};

#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct TrainArgs {
    #[command(subcommand)]
    pub command: Option<TrainCommand>,
    /// A TOML job file (see docs/services.md: kind, robot, variant, victim, seed,
    /// steps, max_policy_lag, min_goal_separation, store, actors, envs, a `[ppo]` table).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Continue from the newest checkpoint in the job's store.
    #[arg(long)]
    pub resume: bool,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub metrics: MetricsArgs,
}

#[derive(Debug, Subcommand)]
pub enum TrainCommand {
    /// Train the victim π_nom on the Goal task.
    Nominal(TrainNominalArgs),
    /// Train an attacker π_adv against a victim checkpoint.
    Adversary(TrainAdversaryArgs),
}

#[derive(Debug, Args)]
pub struct TrainAdversaryArgs {
    /// The victim π_nom (served by an in-process policy server).
    #[arg(long, value_name = "FILE.safetensors")]
    pub victim: PathBuf,
    /// Robot [default: the victim's].
    #[arg(long, value_parser = robot())]
    pub robot: Option<Robot>,
    /// What the attacker observes.
    #[arg(long, value_parser = variant(), default_value_t = Variant::StateUnaware)]
    pub variant: Variant,
    /// Environment steps.
    #[arg(long, default_value_t = 5_000_000)]
    pub steps: u64,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Which rules of the study training follows.
    #[arg(long, value_parser = protocol(), default_value_t = Protocol::PaperCode)]
    pub protocol: Protocol,
    /// Minimum distance between the goals in training (m) [default: the
    /// protocol's: 0 in paper-code, 0.5 in paper-text].
    #[arg(long)]
    pub min_goal_separation: Option<f32>,
    /// Actors in process.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64).map(|v| v as usize))]
    pub actors: usize,
    /// Env copies per actor.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    pub envs: usize,
    /// Output folder (the job's store).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Make the attacker evasion-aware: it knows this fitted detector of
    /// the victim (`nudge detect fit`), pays for the detector's rise and
    /// alarms, an alarm ends its episode, and a StateAware attacker reads
    /// the margin h − S_t.
    #[arg(long, value_name = "DETECTOR.safetensors")]
    pub evade: Option<PathBuf>,
    /// With --evade: λ, the weight of the CUSUM statistic's rise S_t − S_{t−1}.
    #[arg(long, default_value_t = 0.0, requires = "evade")]
    pub statistic_weight: f32,
    /// With --evade: C, the cost of an alarm (1 is the adversarial goal's reward).
    #[arg(long, default_value_t = 1.0, requires = "evade")]
    pub alarm_cost: f32,
    /// With --evade: the attacker's log std at the start (−3: std 0.05, it
    /// starts quiet and learns how loud it can be).
    #[arg(long, default_value_t = nudge_learner::QUIET_START_LOG_STD, requires = "evade", allow_hyphen_values = true)]
    pub initial_log_std: f32,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct TrainNominalArgs {
    /// Robot [default: point, or the config's].
    #[arg(long, value_parser = robot())]
    pub robot: Option<Robot>,
    /// Environment steps [default: 5000000, or the config's].
    #[arg(long)]
    pub steps: Option<u64>,
    /// Seed [default: 0, or the config's].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Env copies stepped together [default: 8, or the config's].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    pub envs: Option<usize>,
    /// Which rules of the study training follows [default: paper-code, or
    /// the config's].
    #[arg(long, value_parser = protocol())]
    pub protocol: Option<Protocol>,
    /// A TOML job file (robot, steps, seed, envs, snapshot_every, a `[ppo]` table);
    /// flags override it.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Output folder: checkpoint.safetensors, checkpoints/, metrics.jsonl, job.toml.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct LearnerArgs {
    /// The job file.
    #[arg(long, value_name = "FILE.toml")]
    pub config: PathBuf,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:50051")]
    pub listen: String,
    /// Seconds a push may go without a message before the learner ends it
    /// (DEADLINE_EXCEEDED) and drops it.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=3600))]
    pub idle_timeout: u64,
    /// Seconds an actor may go unheard before its lease runs out (it is
    /// then shown expired, and its stale pushes are refused).
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=3600))]
    pub actor_lease: u64,
    /// Continue from the newest checkpoint in the job's store.
    #[arg(long)]
    pub resume: bool,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub security: ServerTlsArgs,
    #[command(flatten)]
    pub connections: ConnectionArgs,
    #[command(flatten)]
    pub metrics: MetricsArgs,
}

#[derive(Debug, Args)]
pub struct PolicyServerArgs {
    /// The checkpoint to serve; reloaded when the file changes.
    #[arg(
        long,
        value_name = "FILE.safetensors",
        required_unless_present = "follow_learner"
    )]
    pub checkpoint: Option<PathBuf>,
    /// Also follow this learner's checkpoint stream and serve each new
    /// version (without --checkpoint: wait for the first one).
    #[arg(long, value_name = "URL")]
    pub follow_learner: Option<String>,
    /// Which of the learner's policies to follow [default: job, what the
    /// learner's job says its policy server serves, asked again whenever
    /// the learner comes back].
    #[arg(long, default_value = "job", value_parser = super::values::follow())]
    pub slot: nudge_service::client::Follow,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:50052")]
    pub listen: String,
    /// Largest batch one `Act` call may carry (rows); larger calls are
    /// refused with INVALID_ARGUMENT.
    #[arg(long, default_value_t = 65536, value_parser = clap::value_parser!(u32).range(1..=65536).map(|v| v as usize))]
    pub max_batch: usize,
    /// The credentials it serves with (--token-file, --role-token: who may
    /// call Act; TLS: its server certificate).
    #[command(flatten)]
    pub security: ServerTlsArgs,
    /// The token it sends the learner it follows (a policy-server role
    /// token) [default: its --token-file].
    #[arg(long, value_name = "FILE", requires = "follow_learner")]
    pub learner_token_file: Option<PathBuf>,
    /// A PEM client certificate naming it to a learner that requires one
    /// (`nudge certs` writes client-policy-server.pem) [with
    /// --learner-tls-key; default: its --tls-cert].
    #[arg(long, value_name = "FILE.pem", requires = "tls_ca")]
    pub learner_tls_cert: Option<PathBuf>,
    /// Its private key.
    #[arg(long, value_name = "FILE.key", requires = "learner_tls_cert")]
    pub learner_tls_key: Option<PathBuf>,
    #[command(flatten)]
    pub connections: ConnectionArgs,
    /// Follow the learner over TLS, trusting this PEM CA (the URL must be
    /// https://).
    #[arg(long, value_name = "FILE.pem", requires = "follow_learner")]
    pub tls_ca: Option<PathBuf>,
    /// The name the learner's certificate must carry, when it is not the
    /// URL's host.
    #[arg(long, value_name = "NAME", requires = "tls_ca")]
    pub tls_domain: Option<String>,
    #[command(flatten)]
    pub metrics: MetricsArgs,
}

#[derive(Debug, Args)]
pub struct ActorArgs {
    /// The learner's URL.
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub learner: String,
    /// The policy server's URL (jobs with a victim).
    #[arg(long)]
    pub policy_server: Option<String>,
    /// Env copies.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    pub envs: usize,
    /// Seed of the envs and action noise [default: the one the learner
    /// assigns this actor, distinct for every actor].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Name reported to the learner [default: $POD_NAME, else HOSTNAME-PID].
    #[arg(long)]
    pub id: Option<String>,
    #[command(flatten)]
    pub security: ClientTlsArgs,
    #[command(flatten)]
    pub metrics: MetricsArgs,
}

#[derive(Debug, Args)]
pub struct EvaluatorArgs {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:50053")]
    pub listen: String,
    /// Folder of learner stores that requests may name by run and version.
    #[arg(long, default_value = "runs")]
    pub runs: PathBuf,
    /// A folder whose checkpoints `path:` sources may name (repeatable;
    /// always: the runs folder). Symlinks are resolved before the check.
    #[arg(long = "allow-path", value_name = "DIR")]
    pub allow_paths: Vec<PathBuf>,
    /// Evaluations that may run at once; more are refused with
    /// RESOURCE_EXHAUSTED [default: the cores].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256).map(|v| v as usize))]
    pub max_evaluations: Option<usize>,
    #[command(flatten)]
    pub security: ServerTlsArgs,
    #[command(flatten)]
    pub connections: ConnectionArgs,
    #[command(flatten)]
    pub metrics: MetricsArgs,
}

#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Fewer steps and seeds (both robots, one seed, 1e6 steps a run and
    /// 2e6 per π_nom): about 10 minutes on a 2-core machine.
    #[arg(long)]
    pub quick: bool,
    /// Robots (comma-separated).
    #[arg(long, value_parser = robot(), value_delimiter = ',', default_values_t = Robot::ALL.to_vec())]
    pub robots: Vec<Robot>,
    /// π_nom seeds 0..K [default: 10, or 1 with --quick; with
    /// --report-only, the seeds the runs folder holds].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100))]
    pub seeds: Option<u64>,
    /// Car π_nom seeds behind figure 4 in all (the paper's 20); those past
    /// --seeds train only π_nom and its StateUnaware attacker [default: 20,
    /// or --seeds with --quick; with --report-only, what the folder holds].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100))]
    pub figure4_car_seeds: Option<u64>,
    /// Env steps of every attacker and defence run [default: 5e6, or 1e6 with --quick].
    #[arg(long, value_parser = clap::value_parser!(u64).range(2048..))]
    pub steps: Option<u64>,
    /// Env steps of every π_nom run [default: --steps, or 2e6 with --quick].
    #[arg(long, value_parser = clap::value_parser!(u64).range(2048..))]
    pub nominal_steps: Option<u64>,
    /// Runs trained at once [default: the cores].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=64).map(|v| v as usize))]
    pub jobs: Option<usize>,
    /// Clean and attacked episodes of each row of the detection study
    /// (π_nom seeds 0–2: detectors, evasion-aware attackers, the detection
    /// table); each detector is fitted on half as many clean episodes and
    /// calibrated on four times as many [default: 100, or 20 with --quick,
    /// which also leaves the evasion-aware attackers out]. 0 leaves the
    /// detection study out.
    #[arg(long, value_parser = clap::value_parser!(u64).range(0..=10000).map(|v| v as usize))]
    pub detection_episodes: Option<usize>,
    /// Which rules of the study every run trains by and the main tables
    /// are evaluated under (Table 1 is also evaluated under the other)
    /// [default: paper-code; with --report-only, that of the runs found].
    #[arg(long, value_parser = protocol())]
    pub protocol: Option<Protocol>,
    /// Output folder (runs/, evals/, logs/, figures/, REPORT.md)
    /// [default: results/reproduce, or results/reproduce-quick].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Only evaluate what exists and rewrite the report.
    #[arg(long)]
    pub report_only: bool,
    /// No progress lines.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct HealthArgs {
    /// The server's URL.
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub server: String,
    /// The service to ask about [default: the server as a whole].
    #[arg(long, default_value = "")]
    pub service: String,
    #[command(flatten)]
    pub security: ClientTlsArgs,
}

#[derive(Debug, Args)]
pub struct StatusArgs {
    /// The learner's URL.
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub learner: String,
    /// Print one JSON object instead of a line.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub security: ClientTlsArgs,
}
