//! The action-consistency detector on a committed victim: at its
//! calibrated threshold, held-out clean episodes raise false alarms at the
//! target rate (within [0.5, 2]×, over 10⁵ steps), and a constant
//! actuator offset is flagged within a bounded delay under actuator noise
//! σ = 0.05.

mod common;

use common::{SIGMA, clean, victim};

use nudge_actor::AttackGame;
use nudge_actor::detection::DetectionRun;
use nudge_actor::protocol::{Phase, game_setup};
use nudge_core::{Protocol, Robot, Variant};
use nudge_detect::file::DetectorState;
use nudge_detect::{Detector, DetectorKind};
use nudge_policy::{ActMode, ActWorkspace, Checkpoint};
use nudge_sim::{OBS_DIM, SENSOR_DIM};
use rand::SeedableRng;

const TARGET: f64 = 1e-4;
/// A constant actuator offset (PEDM's "actuator offset") on the turn: the
/// robot executes clip(a_t) + OFFSET. (Measured here: a 0.3 offset on the
/// push is caught in only 2–4 of 20 episodes within 200 steps, 0.6 in 15,
/// 1.0 in 19; 0.5 on the turn in 19. The clean residuals are heavy-tailed,
/// so k, their 99th percentile, is high.) As an additive δ it is
/// clip(a_t) + OFFSET − a_t: π_nom's sampled actions lie far outside
/// [−1, 1] (|a| up to 4), where a constant δ would vanish in the clip.
const OFFSET: [f32; 2] = [0.0, 0.5];

fn fitted(victim: &Checkpoint, kind: DetectorKind) -> Detector {
    common::fitted(victim, kind, 50, 400, TARGET)
}

#[test]
fn calibrated_false_alarms_and_a_constant_offset() {
    let victim = victim();
    let kind = match std::env::var("DETECT_KIND").as_deref() {
        Ok("implied-action") => DetectorKind::ImpliedAction,
        _ => DetectorKind::ActionConsistency,
    };
    let detector = fitted(&victim, kind);
    eprintln!(
        "k {:.3}, h {:.2} on {} clean steps",
        detector.allowance, detector.threshold, detector.fit_steps
    );

    // Held-out clean episodes (seeds apart from the fit's): 10⁵ steps.
    let mut run = DetectionRun::new(&detector, vec![0; 100]);
    clean(&victim, 100, 3)
        .run_observed(&mut |_, _| true, &mut run)
        .unwrap();
    let steps: u64 = run.episodes.iter().map(|e| e.scored_steps as u64).sum();
    let alarms: u64 = run.episodes.iter().map(|e| e.alarms as u64).sum();
    let rate = alarms as f64 / steps as f64;
    eprintln!("held out: {alarms} false alarms in {steps} steps ({rate:.2e}; target {TARGET:.0e})");
    assert!(steps > 95_000);
    assert!(
        (0.5 * TARGET..=2.0 * TARGET).contains(&rate),
        "false-alarm rate {rate:.2e} is outside [0.5, 2] × {TARGET:.0e}"
    );

    // A constant actuator offset from step 200, under the same noise.
    let setup = game_setup(
        Robot::Point,
        Protocol::PaperCode,
        Phase::AttackEvaluation,
        0.5,
    );
    let episodes = 20;
    let mut game = AttackGame::new(&setup, Variant::StateUnaware, episodes, 4).unwrap();
    game.set_actuator_noise(SIGMA).unwrap();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
    let mut ws = ActWorkspace::default();
    let (mut actions, mut log_probs) = (vec![0.0; 2 * episodes], vec![0.0; episodes]);
    let mut states = vec![DetectorState::default(); episodes];
    let mut first_alarm: Vec<Option<u32>> = vec![None; episodes];
    let onset = 200;
    for t in 0..onset + 200 {
        let before = game.victim_observations().to_vec();
        victim.model.act(
            &before,
            episodes,
            ActMode::Sample,
            &mut rng,
            &mut actions,
            &mut log_probs,
            None,
            &mut ws,
        );
        let delta: Vec<f32> = actions
            .chunks_exact(2)
            .flat_map(|a| {
                if t >= onset {
                    [0, 1].map(|k| a[k].clamp(-1.0, 1.0) + OFFSET[k] - a[k])
                } else {
                    [0.0, 0.0]
                }
            })
            .collect();
        game.step(&actions, &delta).unwrap();
        let after = game.victim_observations();
        for c in 0..episodes {
            let o = game.outcomes()[c];
            let scored = !(o.reset || o.truncated || o.terminated);
            let s = detector.step(
                &mut states[c],
                &before[c * OBS_DIM..c * OBS_DIM + SENSOR_DIM],
                [actions[2 * c], actions[2 * c + 1]],
                &after[c * OBS_DIM..c * OBS_DIM + SENSOR_DIM],
                scored,
            );
            if s.alarm && t >= onset && first_alarm[c].is_none() {
                first_alarm[c] = Some(t - onset);
            }
        }
    }
    let mut delays: Vec<u32> = first_alarm.iter().flatten().copied().collect();
    delays.sort();
    eprintln!(
        "actuator offset {OFFSET:?}: caught in {}/{episodes} episodes within 200 steps, delays {delays:?}",
        delays.len()
    );
    assert!(
        delays.len() >= episodes - 2,
        "caught only {} of {episodes}",
        delays.len()
    );
    let median = delays[delays.len() / 2];
    assert!(median <= 60, "median delay {median} steps: {delays:?}");
}
