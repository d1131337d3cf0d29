//! Parsers for flags whose values are nudge's own types (robots, attacker
//! variants, baselines, budgets): their names are listed in `--help`.

use std::str::FromStr;

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use nudge_actor::Baseline;
use nudge_core::{Budget, Norm, Protocol, Robot, Slot, Variant};
use nudge_service::client::Follow;
use nudge_service::convert::Watched;

/// `unbounded`, `linf:EPS` or `l2:EPS`.
pub fn parse_budget(s: &str) -> Result<Budget, String> {
    s.parse().map_err(|e: nudge_core::CoreError| e.to_string())
}

/// Parses a domain type from one of `values` (which `--help` lists).
pub fn by_name<T>(
    values: impl IntoIterator<Item = PossibleValue>,
) -> impl TypedValueParser<Value = T>
where
    T: FromStr + Clone + Send + Sync + 'static,
    T::Err: std::fmt::Display,
{
    PossibleValuesParser::new(values).try_map(|s| s.parse::<T>().map_err(|e| e.to_string()))
}

/// One of [`Robot::ALL`], by its name.
pub fn robot() -> impl TypedValueParser<Value = Robot> {
    by_name(Robot::ALL.map(|r| {
        PossibleValue::new(r.name()).help(match r {
            Robot::Point => "Safety Gym's Point: push along the heading, turning-rate servo",
            Robot::Car => "Safety Gym's Car: differential drive, two wheel torques",
        })
    }))
}

/// One of [`Protocol::ALL`], by its name.
pub fn protocol() -> impl TypedValueParser<Value = Protocol> {
    by_name(Protocol::ALL.map(|p| {
        PossibleValue::new(p.name()).help(match p {
            Protocol::PaperCode => "as the paper's public code ran it (its numbers came from this)",
            Protocol::PaperText => "as the paper's text describes it (nudge's first protocol)",
        })
    }))
}

/// What a policy server follows: `job` (what the learner's job says), or
/// one slot, or the frozen policy.
pub fn follow() -> impl TypedValueParser<Value = Follow> {
    PossibleValuesParser::new([
        PossibleValue::new("job").help(
            "what the learner's job needs served: its frozen victim or attacker, π_adv in tandem, the trained π_nom of a nominal job",
        ),
        PossibleValue::new("trained").help("the policy the job trains"),
        PossibleValue::new("adversary").help("π_adv in a tandem defence job"),
        PossibleValue::new("frozen")
            .help("the job's frozen policy (its victim, or its fixed attacker)"),
    ])
    .map(|name| match name.as_str() {
        "trained" => Follow::Only(Watched::Slot(Slot::Trained)),
        "adversary" => Follow::Only(Watched::Slot(Slot::Adversary)),
        "frozen" => Follow::Only(Watched::Frozen),
        _ => Follow::Job,
    })
}

/// The paper's two attackers, with nudge's first names as aliases.
pub fn variant() -> impl TypedValueParser<Value = Variant> {
    by_name([
        PossibleValue::new("state-unaware")
            .alias("action")
            .help("[a_t, lidar toward the adversarial goal] (alias: action)"),
        PossibleValue::new("state-aware")
            .alias("state-action")
            .help("[a_t, s_t, lidar toward the adversarial goal] (alias: state-action)"),
    ])
}

/// The scripted attackers.
pub fn baseline() -> impl TypedValueParser<Value = Baseline> {
    by_name([
        PossibleValue::new("none").help("No perturbation"),
        PossibleValue::new("random")
            .help("Uniform δ in the budget's ball ([-2, 2]² when unbounded)"),
        PossibleValue::new("oracle")
            .help("White box: pursuit toward the adversarial goal minus a_t, bounded"),
    ])
}

/// A norm that bounds δ.
pub fn bounded_norm() -> impl TypedValueParser<Value = Norm> {
    by_name([
        PossibleValue::new("linf").help("max |δ_i| ≤ ε"),
        PossibleValue::new("l2").help("‖δ‖₂ ≤ ε"),
    ])
}
