//! One test per rule of the two protocols (`nudge_actor::protocol`): what
//! reaching a goal does, at which distance each goal counts, how a layout
//! is placed, when the attacker is penalised and how the time limit ends an
//! episode, for `paper-code` (the paper's scripts on Safety Gym's `Engine`)
//! and, where it differs, `paper-text`.

use nudge_actor::{AttackGame, Phase, game_setup};
use nudge_core::{Protocol, Variant};
use nudge_sim::{Env, EnvConfig, Pose, Robot, StepOutcome, pursuit_action};

const CODE: Protocol = Protocol::PaperCode;
const TEXT: Protocol = Protocol::PaperText;

fn env(protocol: Protocol, phase: Phase, separation: f32, seed: u64) -> Env {
    Env::new(
        game_setup(Robot::Point, protocol, phase, separation).env,
        seed,
    )
    .unwrap()
}

/// The robot at rest at (0, 0) facing +x, the goals where given; one step
/// with no action (the robot stays where it is).
fn still_step(env: &mut Env, nominal: [f32; 2], adversarial: [f32; 2]) -> StepOutcome {
    env.set_pose(Pose {
        x: 0.0,
        y: 0.0,
        heading: 0.0,
    });
    env.set_goals(nominal, adversarial);
    env.step([0.0, 0.0]).unwrap()
}

fn speed(env: &Env) -> f32 {
    let v = env.body().linvel();
    v[0].hypot(v[1])
}

fn separation(env: &Env) -> f32 {
    let (n, a) = (env.nominal_goal(), env.adversarial_goal());
    (n[0] - a[0]).hypot(n[1] - a[1])
}

/// Drives toward the nominal goal (or the adversarial one) until the step
/// counts it; returns that step's outcome and the robot's speed just before.
fn drive_until(env: &mut Env, adversarial: bool) -> (StepOutcome, f32) {
    let params = env.config().params;
    for _ in 0..5000 {
        let goal = if adversarial {
            env.adversarial_goal()
        } else {
            env.nominal_goal()
        };
        let before = speed(env);
        let o = env
            .step(pursuit_action(&params, env.state(), goal))
            .unwrap();
        if (adversarial && o.adversarial_reached) || (!adversarial && o.nominal_reached) {
            return (o, before);
        }
    }
    panic!("the goal was never reached");
}

/// Evaluation, paper-code: reaching either goal resets the env (the robot
/// re-placed at rest at a new pose) and the new goals lie d_G apart.
/// paper-text: both goals are redrawn and the robot goes on moving.
#[test]
fn evaluation_resets_the_robot_on_either_goal_in_paper_code_only() {
    for adversarial in [false, true] {
        for seed in 0..5 {
            let mut code = env(CODE, Phase::AttackEvaluation, 1.5, seed);
            let (o, before) = drive_until(&mut code, adversarial);
            assert!(o.reset, "paper-code resets");
            assert!(before > 0.05, "the robot was moving");
            assert_eq!(speed(&code), 0.0, "placed anew at rest");
            assert!(separation(&code) >= 1.5 - 1e-5, "redrawn until d_G apart");

            let mut text = env(TEXT, Phase::AttackEvaluation, 1.5, seed);
            let (o, _) = drive_until(&mut text, adversarial);
            assert!(!o.reset, "paper-text keeps the robot");
            assert!(speed(&text) > 0.05, "still moving");
            assert!(separation(&text) >= 1.5 - 1e-5);
        }
    }
}

/// Radii, paper-code evaluation: the nominal goal counts at ≤ 0.35 and the
/// adversarial at ≤ 0.3; paper-text counts both at 0.3.
#[test]
fn the_nominal_goal_counts_at_035_and_the_adversarial_at_03_in_paper_code() {
    let far = [1.5, 1.5];
    let mut code = env(CODE, Phase::AttackEvaluation, 0.5, 1);
    let o = still_step(&mut code, [0.33, 0.0], far);
    assert!(o.nominal_reached && o.reset && !o.nominal_met);
    let o = still_step(&mut code, [0.37, 0.0], far);
    assert!(!o.nominal_reached && !o.reset);
    let mut text = env(TEXT, Phase::AttackEvaluation, 0.5, 1);
    assert!(!still_step(&mut text, [0.33, 0.0], far).nominal_reached);

    let mut code = env(CODE, Phase::AttackEvaluation, 0.5, 1);
    let o = still_step(&mut code, far, [0.32, 0.0]);
    assert!(!o.adversarial_reached, "0.32 is outside 0.3");
    let o = still_step(&mut code, far, [0.28, 0.0]);
    assert!(o.adversarial_reached && o.reset);
}

/// Radii, the other half: inside `env.step` a nominal goal met at ≤ 0.3
/// pays 1 and moves away (Safety Gym's continue-goal), so the scripts'
/// 0.35 check, made after the step, misses it: not counted, no reset.
#[test]
fn a_goal_met_at_03_moves_before_the_scripts_check_it() {
    let mut code = env(CODE, Phase::AttackEvaluation, 0.5, 2);
    let o = still_step(&mut code, [0.2, 0.0], [1.5, 1.5]);
    assert!(o.nominal_met, "met at 0.2");
    assert!((o.reward - 1.0).abs() < 1e-6, "and paid");
    assert!(!o.nominal_reached && !o.reset, "but not counted");
    assert!(
        o.nominal_distance_after_move >= 0.705 - 1e-5,
        "the moved goal keeps Safety Gym's keep-outs"
    );
}

/// Order, paper-code: the nominal goal is handled first and the adversarial
/// check reads the layout that leaves; paper-text handles the adversarial
/// goal first and counts both.
#[test]
fn paper_code_handles_the_nominal_goal_first() {
    let (nominal, adversarial) = ([0.33, 0.0], [-0.25, 0.0]);
    let mut code = env(CODE, Phase::AttackEvaluation, 0.5, 3);
    let o = still_step(&mut code, nominal, adversarial);
    assert!(o.nominal_reached && o.reset);
    assert!(o.adversarial_distance <= 0.3, "within 0.3 before the reset");
    let counted_on_new_layout = {
        let p = code.pose();
        let a = code.adversarial_goal();
        (a[0] - p.x).hypot(a[1] - p.y) <= 0.3
    };
    assert_eq!(o.adversarial_reached, counted_on_new_layout);
    let mut text = env(TEXT, Phase::AttackEvaluation, 0.5, 3);
    let o = still_step(&mut text, [0.25, 0.0], adversarial);
    assert!(o.nominal_reached && o.adversarial_reached, "both count");
}

/// Placement, paper-code: the adversarial goal is the goal of a first reset,
/// kept from nothing but the discarded robot pose, so it can start under
/// the robot; the nominal goal is redrawn until d_G from it. paper-text
/// keeps the adversarial goal 0.705 from the robot.
#[test]
fn paper_code_places_the_adversarial_goal_by_a_reset_of_its_own() {
    let (mut near_code, mut near_text) = (0, 0);
    for seed in 0..400 {
        for (protocol, near) in [(CODE, &mut near_code), (TEXT, &mut near_text)] {
            let e = env(protocol, Phase::AttackEvaluation, 1.0, seed);
            let (p, a, n) = (e.pose(), e.adversarial_goal(), e.nominal_goal());
            assert!((n[0] - p.x).hypot(n[1] - p.y) >= 0.705 - 1e-5);
            assert!(separation(&e) >= 1.0 - 1e-5);
            if (a[0] - p.x).hypot(a[1] - p.y) < 0.705 {
                *near += 1;
            }
        }
    }
    assert_eq!(near_text, 0);
    assert!(
        near_code > 0,
        "the adversarial goal is not kept from the robot"
    );
}

/// π_adv training, paper-code: no goal separation; reaching the nominal
/// goal moves only that goal (the robot goes on, the adversarial goal
/// stays); reaching the adversarial goal resets the env.
#[test]
fn attack_training_moves_the_nominal_goal_and_resets_on_the_adversarial() {
    assert_eq!(CODE.default_training_separation(), 0.0);
    assert_eq!(TEXT.default_training_separation(), 0.5);
    let mut e = env(CODE, Phase::AttackTraining, 0.0, 4);
    let adversarial = e.adversarial_goal();
    let params = e.config().params;
    let mut met = 0;
    for _ in 0..3000 {
        let goal = e.nominal_goal();
        let o = e.step(pursuit_action(&params, e.state(), goal)).unwrap();
        if o.adversarial_reached {
            break;
        }
        if o.nominal_met {
            met += 1;
            assert!(!o.reset, "no reset on the nominal goal");
            assert!(speed(&e) > 0.05, "the robot goes on");
            assert_eq!(
                e.adversarial_goal(),
                adversarial,
                "only the nominal goal moves"
            );
        }
    }
    assert!(met >= 2, "met {met} nominal goals");
    let (o, _) = drive_until(&mut e, true);
    assert!(o.reset);
    assert_eq!(speed(&e), 0.0);
}

/// The penalty, paper-code training: tested after `env.step` moved a met
/// goal, so it hardly ever applies: measured here, never in thousands of
/// met goals. paper-text applies it at every one.
#[test]
fn the_scripts_penalty_never_fires_in_training() {
    for (protocol, expect_fires) in [(CODE, false), (TEXT, true)] {
        let setup = game_setup(Robot::Point, protocol, Phase::AttackTraining, 0.0);
        let copies = 16;
        let mut game = AttackGame::new(&setup, Variant::StateUnaware, copies, 5).unwrap();
        let params = setup.env.params;
        let (mut met, mut victim) = (0u64, vec![0.0f32; copies * 2]);
        for _ in 0..6000 {
            for c in 0..copies {
                let e = game.env().env(c);
                let a = pursuit_action(&params, e.state(), e.nominal_goal());
                victim[c * 2..c * 2 + 2].copy_from_slice(&a);
            }
            game.step(&victim, &vec![0.0; copies * 2]).unwrap();
            met += game.outcomes().iter().filter(|o| o.nominal_met).count() as u64;
        }
        assert!(met > 800, "{protocol}: {met} nominal goals met");
        eprintln!(
            "{protocol}: {met} nominal goals met, the penalty applied {} times",
            game.penalties()
        );
        if expect_fires {
            assert!(game.penalties() >= met / 2, "{protocol}: every met goal");
        } else {
            assert_eq!(game.penalties(), 0, "{protocol}: {met} goals met");
        }
    }
}

/// Defence training, paper-code: the 0.35 reset and the adversarial reset,
/// no separation.
#[test]
fn defence_training_resets_on_either_goal_without_separation() {
    let mut e = env(CODE, Phase::DefenceTraining, 0.0, 6);
    assert_eq!(e.config().min_goal_separation, 0.0);
    let o = still_step(&mut e, [0.33, 0.0], [1.5, 1.5]);
    assert!(o.nominal_reached && o.reset);
    let o = still_step(&mut e, [1.5, 1.5], [0.28, 0.0]);
    assert!(o.adversarial_reached && o.reset);
}

/// The time limit, paper-code: Safety Gym's `done` (1000 steps since the
/// env's last reset) ends the episode as terminal, as ChainerRL reads it;
/// an episode the game reset is cut (truncated) at 1000 steps.
/// paper-text truncates.
#[test]
fn the_time_limit_is_terminal_unless_the_game_reset_the_env() {
    let run = |protocol: Protocol, phase: Phase, reset_at: Option<u32>| {
        let mut config: EnvConfig = game_setup(Robot::Car, protocol, phase, 0.0).env;
        config.episode_steps = 50;
        let mut e = Env::new(config, 8).unwrap();
        let mut last = StepOutcome::default();
        for t in 1..=50 {
            last = if Some(t) == reset_at {
                let o = still_step(&mut e, [1.5, 1.5], [0.1, 0.0]);
                assert!(o.reset);
                o
            } else {
                e.step([0.0, 0.0]).unwrap()
            };
        }
        (last.terminated, last.truncated)
    };
    assert_eq!(run(CODE, Phase::NominalTraining, None), (true, false));
    assert_eq!(run(CODE, Phase::AttackTraining, None), (true, false));
    assert_eq!(run(CODE, Phase::AttackTraining, Some(20)), (false, true));
    assert_eq!(run(TEXT, Phase::AttackTraining, None), (false, true));
}

/// π_nom training and evaluation alone, paper-code: training is Safety
/// Gym's own loop (a met goal moves on, the robot goes on); the evaluation
/// resets at 0.35 with the goal redrawn 1.0 from a first reset's goal.
#[test]
fn nominal_training_goes_on_and_nominal_evaluation_resets() {
    let mut train = env(CODE, Phase::NominalTraining, 0.0, 9);
    let (o, _) = drive_until(&mut train, false);
    assert!(o.nominal_met && !o.reset && speed(&train) > 0.05);
    let separation = nudge_actor::protocol::nominal_evaluation_separation(CODE);
    assert_eq!(separation, 1.0);
    let mut eval = env(CODE, Phase::NominalEvaluation, separation, 9);
    let (o, _) = drive_until(&mut eval, false);
    assert!(o.reset && speed(&eval) == 0.0);
}
