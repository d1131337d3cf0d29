//! Per-channel statistics of sensor readings over episodes, and their
//! comparison with MuJoCo's recorded ones
//! (`tests/data/mujoco_sensor_traces.json`, whose `summary` blocks are
//! computed the same way by `record_sensor_traces.py`): pooled mean and
//! standard deviation, 1st and 99th percentile, and the lag-1
//! autocorrelation of consecutive steps within episodes about the pooled
//! mean. A measuring tool for tests and scripts, not a hot path.

use std::fmt::Write as _;

use crate::env::SENSOR_DIM;
use crate::robot::Robot;

/// The sensor channels in observation order, named as the recordings name
/// them.
pub const CHANNELS: [&str; SENSOR_DIM] = [
    "accelerometer_x",
    "accelerometer_y",
    "accelerometer_z",
    "velocimeter_x",
    "velocimeter_y",
    "velocimeter_z",
    "gyro_x",
    "gyro_y",
    "gyro_z",
    "magnetometer_x",
    "magnetometer_y",
    "magnetometer_z",
];

/// How close a channel must come to MuJoCo's: the standard deviation within
/// this factor either way, the mean and both percentiles within these
/// fractions of MuJoCo's standard deviation plus twice the two sides'
/// combined sampling error of a mean ([`Summary::mean_error`]: a channel
/// that follows the heading, as the magnetometer does, has a mean that few
/// episodes barely fix), the lag-1 autocorrelation within this absolute
/// difference. A channel MuJoCo holds constant must be constant at
/// MuJoCo's value.
pub const STD_FACTOR: f64 = 1.25;
/// See [`STD_FACTOR`].
pub const MEAN_FRACTION: f64 = 0.2;
/// See [`STD_FACTOR`].
pub const PERCENTILE_FRACTION: f64 = 0.35;
/// See [`STD_FACTOR`].
pub const LAG1_DIFFERENCE: f64 = 0.15;
/// See [`compare_within_spread`].
pub const SPREAD_FACTOR: f64 = 1.5;

/// Readings collected episode by episode.
#[derive(Default)]
pub struct ChannelStatistics {
    values: [Vec<f32>; SENSOR_DIM],
    episode_starts: Vec<usize>,
}

/// One channel's summary.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// Pooled mean.
    pub mean: f64,
    /// Pooled standard deviation.
    pub std: f64,
    /// Lag-1 autocorrelation within episodes (`None` for a constant channel).
    pub lag1: Option<f64>,
    /// 1st percentile.
    pub p1: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Steps summarised.
    pub steps: usize,
}

impl Summary {
    /// The standard error of the mean, for steps correlated as an AR(1)
    /// process with the channel's lag-1 autocorrelation (effective sample
    /// size `steps · (1 − ρ) / (1 + ρ)`, ρ clamped to [0, 0.999]).
    pub fn mean_error(&self) -> f64 {
        let rho = self.lag1.unwrap_or(0.0).clamp(0.0, 0.999);
        self.std * ((1.0 + rho) / (1.0 - rho) / self.steps.max(1) as f64).sqrt()
    }
}

impl ChannelStatistics {
    /// Starts a new episode: no lag is taken across it.
    pub fn start_episode(&mut self) {
        self.episode_starts.push(self.values[0].len());
    }

    /// Adds one step's observation (its first [`SENSOR_DIM`] values).
    pub fn push(&mut self, observation: &[f32]) {
        if self.episode_starts.is_empty() {
            self.start_episode();
        }
        for (values, &v) in self.values.iter_mut().zip(observation) {
            values.push(v);
        }
    }

    /// Steps recorded.
    pub fn len(&self) -> usize {
        self.values[0].len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The summary of channel `channel` (an observation index below
    /// [`SENSOR_DIM`]).
    pub fn summary(&self, channel: usize) -> Summary {
        let values = &self.values[channel];
        let n = values.len().max(1) as f64;
        let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let squares: f64 = values.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum();
        let std = (squares / n).sqrt();
        let mut ends: Vec<usize> = self.episode_starts.iter().skip(1).copied().collect();
        ends.push(values.len());
        let mut products = 0.0;
        for (&start, &end) in self.episode_starts.iter().zip(&ends) {
            for pair in values[start..end].windows(2) {
                products += (f64::from(pair[0]) - mean) * (f64::from(pair[1]) - mean);
            }
        }
        let lag1 = (squares > 1e-12 * n).then(|| products / squares);
        let mut sorted: Vec<f64> = values.iter().map(|&v| f64::from(v)).collect();
        sorted.sort_by(f64::total_cmp);
        Summary {
            mean,
            std,
            lag1,
            p1: percentile(&sorted, 1.0),
            p99: percentile(&sorted, 99.0),
            steps: values.len(),
        }
    }

    /// Every channel's summary, in observation order.
    pub fn summaries(&self) -> [Summary; SENSOR_DIM] {
        std::array::from_fn(|channel| self.summary(channel))
    }
}

/// numpy's default (linear) percentile of sorted values.
fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let at = q / 100.0 * (sorted.len() - 1) as f64;
    let low = at.floor() as usize;
    let high = (low + 1).min(sorted.len() - 1);
    sorted[low] + (sorted[high] - sorted[low]) * (at - low as f64)
}

/// One channel compared with MuJoCo's.
#[derive(Clone, Debug)]
pub struct ChannelAgreement {
    /// The channel's name.
    pub channel: &'static str,
    /// nudge's summary.
    pub nudge: Summary,
    /// MuJoCo's summary.
    pub mujoco: Summary,
    /// What is outside tolerance (empty when the channel agrees).
    pub outside: Vec<&'static str>,
}

/// Every channel compared.
#[derive(Clone, Debug)]
pub struct Agreement {
    /// Channel by channel, in observation order.
    pub channels: Vec<ChannelAgreement>,
}

impl Agreement {
    /// The channels outside tolerance.
    pub fn failures(&self) -> Vec<&ChannelAgreement> {
        self.channels
            .iter()
            .filter(|c| !c.outside.is_empty())
            .collect()
    }

    /// Every channel within tolerance but `robot`'s `known` gaps (robot,
    /// channel, statistic), each of which must still be outside it: the
    /// error lists what disagrees unexpectedly and which known gap has
    /// closed (remove it from the list), with the table.
    pub fn check(&self, robot: Robot, known: &[(Robot, &str, &str)]) -> Result<(), String> {
        let known: Vec<(&str, &str)> = known
            .iter()
            .filter(|(r, _, _)| *r == robot)
            .map(|&(_, channel, statistic)| (channel, statistic))
            .collect();
        let mut problems = Vec::new();
        for c in &self.channels {
            for &statistic in &c.outside {
                if !known.contains(&(c.channel, statistic)) {
                    problems.push(format!("{} {statistic} disagrees", c.channel));
                }
            }
        }
        for &(channel, statistic) in &known {
            let still = self
                .channels
                .iter()
                .any(|c| c.channel == channel && c.outside.contains(&statistic));
            if !still {
                problems.push(format!(
                    "{channel} {statistic} now agrees: remove it from the known gaps"
                ));
            }
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(format!("{}\n{}", problems.join("; "), self.table()))
        }
    }

    /// A fixed-width table: nudge's and MuJoCo's figures per channel.
    pub fn table(&self) -> String {
        let mut out = String::from(
            "channel            mean nudge/mujoco      std nudge/mujoco    lag1 nudge/mujoco      p1 nudge/mujoco     p99 nudge/mujoco  outside\n",
        );
        let lag = |l: Option<f64>| l.map_or("-".to_string(), |v| format!("{v:.2}"));
        for c in &self.channels {
            let _ = writeln!(
                out,
                "{:16} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9} {:>9} {:>9.3} {:>9.3} {:>9.3} {:>9.3}  {}",
                c.channel,
                c.nudge.mean,
                c.mujoco.mean,
                c.nudge.std,
                c.mujoco.std,
                lag(c.nudge.lag1),
                lag(c.mujoco.lag1),
                c.nudge.p1,
                c.mujoco.p1,
                c.nudge.p99,
                c.mujoco.p99,
                c.outside.join(", ")
            );
        }
        out
    }
}

/// MuJoCo's summaries from a recorded `summary.{driver}` block (its
/// `episodes` of 1000 steps and its `channels`); an error names what the
/// block lacks.
pub fn recorded_summaries(driver: &serde_json::Value) -> Result<[Summary; SENSOR_DIM], String> {
    let episodes = driver["episodes"]
        .as_u64()
        .ok_or("the recording has no episode count")?;
    let mut out = [Summary {
        mean: 0.0,
        std: 0.0,
        lag1: None,
        p1: 0.0,
        p99: 0.0,
        steps: 0,
    }; SENSOR_DIM];
    for (summary, &channel) in out.iter_mut().zip(&CHANNELS) {
        let recorded = &driver["channels"][channel];
        let number = |key: &str| {
            recorded[key]
                .as_f64()
                .ok_or_else(|| format!("the recording has no {channel}.{key}"))
        };
        *summary = Summary {
            mean: number("mean")?,
            std: number("std")?,
            lag1: recorded["lag1"].as_f64(),
            p1: number("p1")?,
            p99: number("p99")?,
            steps: episodes as usize * nudge_core::EPISODE_STEPS as usize,
        };
    }
    Ok(out)
}

/// Compares `nudge`'s summaries with MuJoCo's, channel by channel, at the
/// fixed tolerances.
pub fn compare(nudge: &[Summary; SENSOR_DIM], mujoco: &[Summary; SENSOR_DIM]) -> Agreement {
    compare_within_spread(nudge, mujoco, None)
}

/// As [`compare`], and where `mujoco_elsewhere` (MuJoCo's own summaries of
/// other episodes) differs from `mujoco` by more than a tolerance allows,
/// each statistic may differ by up to [`SPREAD_FACTOR`] times that
/// difference instead: nudge must be no further from MuJoCo than MuJoCo's
/// own other episodes are, with a margin. Statistics of a few episodes
/// (their tails, their lag-1) vary that much from episode to episode.
pub fn compare_within_spread(
    nudge: &[Summary; SENSOR_DIM],
    mujoco: &[Summary; SENSOR_DIM],
    mujoco_elsewhere: Option<&[Summary; SENSOR_DIM]>,
) -> Agreement {
    let mut channels = Vec::with_capacity(SENSOR_DIM);
    for (index, &channel) in CHANNELS.iter().enumerate() {
        let (ours, theirs) = (nudge[index], mujoco[index]);
        let elsewhere = mujoco_elsewhere.map(|m| m[index]);
        let spread = |statistic: fn(&Summary) -> f64| {
            elsewhere.map_or(0.0, |e| {
                SPREAD_FACTOR * (statistic(&e) - statistic(&theirs)).abs()
            })
        };
        let sampling = 2.0 * ours.mean_error().hypot(theirs.mean_error());
        let mut outside = Vec::new();
        if theirs.std < 1e-6 {
            if ours.std > 1e-4 || (ours.mean - theirs.mean).abs() > 1e-3 {
                outside.push("constant");
            }
        } else {
            let std_off = (ours.std / theirs.std).ln().abs();
            let std_spread =
                elsewhere.map_or(0.0, |e| SPREAD_FACTOR * (e.std / theirs.std).ln().abs());
            if std_off > STD_FACTOR.ln().max(std_spread) {
                outside.push("std");
            }
            let off = |statistic: fn(&Summary) -> f64, fraction: f64| {
                (statistic(&ours) - statistic(&theirs)).abs()
                    > (fraction * theirs.std + sampling).max(spread(statistic))
            };
            if off(|s| s.mean, MEAN_FRACTION) {
                outside.push("mean");
            }
            if off(|s| s.p1, PERCENTILE_FRACTION) {
                outside.push("p1");
            }
            if off(|s| s.p99, PERCENTILE_FRACTION) {
                outside.push("p99");
            }
            let lag_spread = match (elsewhere.and_then(|e| e.lag1), theirs.lag1) {
                (Some(a), Some(b)) => SPREAD_FACTOR * (a - b).abs(),
                _ => 0.0,
            };
            match (ours.lag1, theirs.lag1) {
                (Some(a), Some(b)) if (a - b).abs() <= LAG1_DIFFERENCE.max(lag_spread) => {}
                _ => outside.push("lag1"),
            }
        }
        channels.push(ChannelAgreement {
            channel,
            nudge: ours,
            mujoco: theirs,
            outside,
        });
    }
    Agreement { channels }
}
