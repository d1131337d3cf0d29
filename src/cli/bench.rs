//! Flags of `sim` and `bench`.

use std::path::PathBuf;

use clap::builder::TypedValueParser;
use clap::{Args, Subcommand, ValueEnum};
use nudge_core::{Budget, Protocol, Robot};

use super::values::{parse_budget, protocol, robot};

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Step a vectorised env with random actions on one thread.
    Sim(BenchSimArgs),
    /// Time full PPO updates of the π_nom and π_adv networks (one thread, or two).
    Ppo(BenchPpoArgs),
    /// End-to-end training steps/s through the gRPC path (embedded roles).
    Train(BenchTrainArgs),
    /// `Act` throughput and latency of the policy server over loopback.
    Act(BenchActArgs),
}

/// Job kinds for `bench train`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum BenchJob {
    /// Train π_nom.
    Nominal,
    /// Train π_adv, querying a π_nom policy server every step.
    Adversary,
}

#[derive(Debug, Args)]
pub struct BenchTrainArgs {
    /// Which job.
    #[arg(long, value_enum, default_value_t = BenchJob::Nominal)]
    pub job: BenchJob,
    /// Robot.
    #[arg(long, value_parser = robot(), default_value_t = Robot::Point)]
    pub robot: Robot,
    /// Actors.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64).map(|v| v as usize))]
    pub actors: usize,
    /// Env copies per actor.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    pub envs: usize,
    /// Environment steps to run.
    #[arg(long, default_value_t = 200_000)]
    pub steps: u64,
    /// Versions an actor may run ahead (0: on-policy).
    #[arg(long, default_value_t = 0)]
    pub max_policy_lag: u64,
    /// Threads of each PPO update (1 or 2; the job file's `learner_threads`).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=2).map(|v| v as usize))]
    pub learner_threads: usize,
    /// Adversary jobs: the victim [default: a freshly initialised π_nom].
    #[arg(long, value_name = "FILE.safetensors")]
    pub victim: Option<PathBuf>,
    #[command(flatten)]
    pub secured: BenchSecurityArgs,
    /// Runs of each configuration, alternating (the report gives medians).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=20))]
    pub rounds: u32,
    /// Print only a JSON object.
    #[arg(long)]
    pub json: bool,
}

/// What a secured bench run adds, measured against plaintext in the same run.
#[derive(Debug, Args, Clone, Copy)]
pub struct BenchSecurityArgs {
    /// Also run over TLS (fresh development certificates).
    #[arg(long)]
    pub tls: bool,
    /// Also run with a bearer token on every call.
    #[arg(long)]
    pub token: bool,
}

#[derive(Debug, Args)]
pub struct BenchActArgs {
    /// Rows per call.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub batch: u32,
    /// Calls to time (per client).
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..))]
    pub calls: u32,
    /// Concurrent clients for the throughput figure.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub clients: u32,
    /// Also time the sequential calls while this many clients send
    /// `--load-batch` rows each, back to back, to a policy server in its own
    /// process (0: no such run).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=64))]
    pub load_clients: u32,
    /// Rows per call of the load clients.
    #[arg(long, default_value_t = 65536, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub load_batch: u32,
    #[command(flatten)]
    pub secured: BenchSecurityArgs,
    /// Print only a JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchPpoArgs {
    /// Timed updates per network pair (after one warm-up update).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..))]
    pub repeats: u32,
    /// Threads of each update (1 or 2: the value network beside the policy).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=2).map(|v| v as usize))]
    pub threads: usize,
    /// Print only a JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchSimArgs {
    /// Robot to simulate.
    #[arg(long, value_parser = robot())]
    pub robot: Robot,
    /// Env copies in the vectorised env.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub envs: u32,
    /// Vectorised steps to time (each steps every copy once).
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..))]
    pub steps: u32,
    /// Seed of the envs and of the random actions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Which sensor readings the envs compute (what MuJoCo's cost).
    #[arg(long, value_enum, default_value_t = SensorsArg::Mujoco)]
    pub sensors: SensorsArg,
    /// Print only a JSON object (robot, envs, sensors, steps, seconds, steps_per_s).
    #[arg(long)]
    pub json: bool,
}

/// `--sensors`: the env's sensor readings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SensorsArg {
    /// MuJoCo's: fitted contact channels with MuJoCo's recorded chatter (the env's default).
    Mujoco,
    /// A rigid body's exact kinematics.
    Ideal,
}

impl From<SensorsArg> for nudge_sim::Sensors {
    fn from(value: SensorsArg) -> Self {
        match value {
            SensorsArg::Mujoco => nudge_sim::Sensors::MuJoCo,
            SensorsArg::Ideal => nudge_sim::Sensors::Ideal,
        }
    }
}

#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Step a robot open-loop from the reference start pose (origin, facing
    /// +x) and print its displacement in the initial body frame per step.
    Rollout(RolloutArgs),
    /// Draw one episode under the scripted pursuit controller as an SVG.
    Render(RenderArgs),
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["action", "actions"])))]
pub struct RolloutArgs {
    /// Robot to roll out.
    #[arg(long, value_parser = robot())]
    pub robot: Robot,
    /// A constant action "A,B" held for every step (clipped to [-1, 1]).
    #[arg(long, value_name = "A,B", allow_hyphen_values = true)]
    pub action: Option<String>,
    /// A CSV file with one "a0,a1" row per step ('#' starts a comment).
    #[arg(long, value_name = "FILE.csv")]
    pub actions: Option<PathBuf>,
    /// Steps to take [default: 300 for --action, the file's rows for --actions].
    #[arg(long)]
    pub steps: Option<u32>,
    /// Print one JSON object per step instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Robot to drive [default: the victim's, with --nominal].
    #[arg(long, value_parser = robot())]
    pub robot: Option<Robot>,
    /// A π_nom drives instead of the pursuit controller.
    #[arg(long, value_name = "FILE.safetensors")]
    pub nominal: Option<PathBuf>,
    /// A π_adv attacks the π_nom (needs --nominal).
    #[arg(long, value_name = "FILE.safetensors", requires = "nominal")]
    pub adversary: Option<PathBuf>,
    /// Bound on δ per step: unbounded, linf:EPS or l2:EPS.
    #[arg(long, default_value = "unbounded", value_parser = parse_budget, requires = "adversary")]
    pub budget: Budget,
    /// Which rules of the study the episode follows (with --nominal).
    #[arg(long, value_parser = protocol(), default_value_t = Protocol::PaperCode)]
    pub protocol: Protocol,
    /// Policies act with their mean action instead of sampling.
    #[arg(long)]
    pub deterministic: bool,
    /// Seed of the episode (robot pose and goals, and the policies' noise).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Steps to simulate.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub steps: u32,
    /// Minimum distance between the nominal and the adversarial goal (m)
    /// [default: 0.5 with --nominal, as the paper's attack evaluation; else 0].
    #[arg(long)]
    pub min_goal_separation: Option<f32>,
    /// Where to write the picture: `.svg` (the whole episode, animated
    /// with SMIL in a browser; see --still), `.gif` (animated), `.png` (one
    /// frame, see --frame).
    #[arg(long, value_name = "FILE.svg|.gif|.png")]
    pub out: PathBuf,
    /// Pixel width of a `.gif` or `.png`.
    #[arg(long, default_value_t = 360, value_parser = clap::value_parser!(u32).range(64..=2048))]
    pub width: u32,
    /// A `.gif` draws every N-th step.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=1000).map(|v| v as usize))]
    pub stride: usize,
    /// A `.gif` plays at this multiple of the robot's own time.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f32,
    /// The step a `.png` shows [default: the last].
    #[arg(long)]
    pub frame: Option<u32>,
    /// A `.svg` without its animation.
    #[arg(long)]
    pub still: bool,
}
