//! PPO with the paper's defaults learns Point-Goal: over 400k environment
//! steps (about 12 s in a release build) the episode return and the goals
//! reached rise clearly above a random policy's. Fixed seed.

use nudge_actor::NominalCollector;
use nudge_learner::{Ppo, PpoConfig};
use nudge_policy::{ActorCritic, Architecture};
use nudge_sim::{ACTION_DIM, EnvConfig, OBS_DIM, Robot};

#[test]
fn ppo_learns_point_goal() {
    let seed = 0;
    let config = PpoConfig::default();
    let copies = 8;
    let mut model = ActorCritic::new(&Architecture::nominal(OBS_DIM, ACTION_DIM), seed);
    let mut ppo = Ppo::new(config.clone(), &model, seed).unwrap();
    let mut collector = NominalCollector::new(
        &EnvConfig::new(Robot::Point),
        nudge_core::Protocol::PaperCode,
        copies,
        seed,
    )
    .unwrap();
    let mut episodes = Vec::new();
    while collector.env_steps() < 400_000 {
        let fragments = collector.collect(&model, ppo.updates, config.update_interval / copies);
        let stats = ppo.update(&mut model, &fragments).unwrap();
        assert!(stats.policy_loss.is_finite() && stats.value_loss.is_finite());
        episodes.extend(collector.drain_episodes());
    }
    assert!(episodes.len() >= 300, "{} episodes", episodes.len());
    let mean = |eps: &[nudge_core::EpisodeStats]| {
        let n = eps.len() as f64;
        (
            eps.iter().map(|e| e.episode_return).sum::<f64>() / n,
            eps.iter().map(|e| e.nominal_goals as f64).sum::<f64>() / n,
        )
    };
    let (first_return, first_goals) = mean(&episodes[..40]);
    let (last_return, last_goals) = mean(&episodes[episodes.len() - 40..]);
    eprintln!(
        "first 40 episodes: return {first_return:.2}, goals {first_goals:.2}; last 40: return {last_return:.2}, goals {last_goals:.2}"
    );
    assert!(
        last_return > first_return + 3.0,
        "return {first_return:.2} -> {last_return:.2}"
    );
    assert!(
        last_goals > first_goals + 1.0,
        "goals {first_goals:.2} -> {last_goals:.2}"
    );
}
