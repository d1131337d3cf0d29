//! Behaviour of single and vectorised environments: determinism, bad actions,
//! goal placement, rewards, resets and collisions with walls and pillars.

use nudge_sim::{
    ACTION_DIM, AdversarialReached, Arena, Env, EnvConfig, NominalReached, OBS_DIM, Pillar, Pose,
    Robot, Sensors, SimError, VecEnv, copy_seed, pursuit_action,
};

/// A deterministic, varied action sequence (some components outside [-1, 1]).
fn action(step: usize, copy: usize) -> [f32; 2] {
    let t = step as f32 * 0.05 + copy as f32;
    [1.3 * t.sin(), 1.1 * (0.7 * t).cos()]
}

fn bits(values: &[f32]) -> Vec<u32> {
    values.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn same_seed_and_actions_give_bit_identical_episodes() {
    for robot in Robot::ALL {
        let config = EnvConfig::new(robot);
        let run = || {
            let mut env = Env::new(config.clone(), 7).unwrap();
            let mut trace = Vec::new();
            let mut obs = [0.0; OBS_DIM];
            for step in 0..1500 {
                let outcome = env.step(action(step, 0)).unwrap();
                env.observe(&mut obs);
                let p = env.pose();
                trace.extend(bits(&obs));
                trace.extend(bits(&[outcome.reward, p.x, p.y, p.heading]));
                if outcome.truncated {
                    env.reset();
                }
            }
            trace
        };
        assert_eq!(run(), run(), "{robot}: two runs differ");
    }
}

#[test]
fn different_seeds_give_different_episodes() {
    let config = EnvConfig::new(Robot::Point);
    let a = Env::new(config.clone(), 1).unwrap();
    let b = Env::new(config, 2).unwrap();
    assert_ne!(a.pose(), b.pose());
    assert_ne!(a.nominal_goal(), b.nominal_goal());
}

#[test]
fn vectorised_copies_equal_single_envs_bit_for_bit() {
    for robot in Robot::ALL {
        let mut config = EnvConfig::new(robot);
        config.episode_steps = 200; // several auto-resets in the run
        let copies = 5;
        let seed = 42;
        let mut vec_env = VecEnv::new(&config, copies, seed).unwrap();
        let mut singles: Vec<Env> = (0..copies)
            .map(|i| Env::new(config.clone(), copy_seed(seed, i)).unwrap())
            .collect();
        let mut actions = vec![0.0; copies * ACTION_DIM];
        let mut obs = [0.0; OBS_DIM];
        let mut resets = 0;
        for step in 0..700 {
            for c in 0..copies {
                actions[c * 2..c * 2 + 2].copy_from_slice(&action(step, c));
            }
            vec_env.step(&actions).unwrap();
            for (c, env) in singles.iter_mut().enumerate() {
                let outcome = env.step(action(step, c)).unwrap();
                assert_eq!(
                    outcome,
                    vec_env.outcomes()[c],
                    "{robot} copy {c} step {step}"
                );
                if outcome.truncated {
                    env.observe(&mut obs);
                    let row = &vec_env.final_observations()[c * OBS_DIM..(c + 1) * OBS_DIM];
                    assert_eq!(bits(&obs), bits(row), "{robot} final observation, copy {c}");
                    env.reset();
                    resets += 1;
                }
                env.observe(&mut obs);
                let row = &vec_env.observations()[c * OBS_DIM..(c + 1) * OBS_DIM];
                assert_eq!(bits(&obs), bits(row), "{robot} copy {c} step {step}");
                assert_eq!(env.pose(), vec_env.env(c).pose());
            }
        }
        assert_eq!(
            resets,
            copies * 3,
            "{robot}: every copy resets at steps 200, 400, 600"
        );
    }
}

#[test]
fn non_finite_action_is_refused_and_changes_nothing() {
    let config = EnvConfig::new(Robot::Car);
    let mut vec_env = VecEnv::new(&config, 3, 5).unwrap();
    vec_env.step(&[0.5, 0.5, -0.2, 0.9, 1.0, -1.0]).unwrap();
    let obs_before = vec_env.observations().to_vec();
    let poses_before: Vec<Pose> = vec_env.envs().iter().map(Env::pose).collect();

    let err = vec_env
        .step(&[0.5, 0.5, 0.1, 0.1, 0.0, f32::NAN])
        .unwrap_err();
    assert!(
        matches!(
            err,
            SimError::NonFiniteAction {
                env: 2,
                component: 1,
                ..
            }
        ),
        "{err:?}"
    );
    let message = err.to_string();
    assert!(
        message.contains("copy 2") && message.contains("component 1"),
        "{message}"
    );
    assert_eq!(bits(&obs_before), bits(vec_env.observations()));
    let poses_after: Vec<Pose> = vec_env.envs().iter().map(Env::pose).collect();
    assert_eq!(poses_before, poses_after, "no copy moved");

    let err = vec_env
        .step(&[f32::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert!(matches!(
        err,
        SimError::NonFiniteAction {
            env: 0,
            component: 0,
            ..
        }
    ));
    let err = vec_env.step(&[0.0; 4]).unwrap_err();
    assert!(matches!(
        err,
        SimError::ActionShape {
            expected: 6,
            got: 4
        }
    ));

    // A refused step does not disturb later steps: compare with an env that
    // never saw the bad actions.
    let mut twin = VecEnv::new(&config, 3, 5).unwrap();
    twin.step(&[0.5, 0.5, -0.2, 0.9, 1.0, -1.0]).unwrap();
    for _ in 0..20 {
        vec_env.step(&[0.3, -0.1, 0.2, 0.2, -0.5, 0.7]).unwrap();
        twin.step(&[0.3, -0.1, 0.2, 0.2, -0.5, 0.7]).unwrap();
    }
    assert_eq!(bits(vec_env.observations()), bits(twin.observations()));

    let mut env = Env::new(config, 1).unwrap();
    let pose = env.pose();
    let err = env.step([f32::NEG_INFINITY, 0.0]).unwrap_err();
    assert!(matches!(
        err,
        SimError::NonFiniteAction {
            env: 0,
            component: 0,
            ..
        }
    ));
    assert_eq!(env.pose(), pose);
    assert_eq!(env.episode_step(), 0);
}

#[test]
fn out_of_range_actions_are_clipped() {
    for robot in Robot::ALL {
        let config = EnvConfig::new(robot);
        let mut clipped = Env::new(config.clone(), 3).unwrap();
        let mut wild = Env::new(config, 3).unwrap();
        for step in 0..100 {
            let a = action(step, 1);
            let a_clipped = [a[0].clamp(-1.0, 1.0), a[1].clamp(-1.0, 1.0)];
            let o1 = clipped.step(a_clipped).unwrap();
            let o2 = wild.step([a[0] * 40.0, a[1] * 40.0]).unwrap();
            if a[0].abs() >= 1.0 / 40.0 && a[1].abs() >= 1.0 / 40.0 {
                assert_eq!(o2.extreme_components, 2);
            }
            let _ = (o1, o2);
        }
        let mut strong = Env::new(EnvConfig::new(robot), 9).unwrap();
        let mut unit = Env::new(EnvConfig::new(robot), 9).unwrap();
        for _ in 0..50 {
            strong.step([5.0, -7.0]).unwrap();
            unit.step([1.0, -1.0]).unwrap();
        }
        assert_eq!(
            strong.pose(),
            unit.pose(),
            "{robot}: [5, -7] acts as [1, -1]"
        );
    }
}

#[test]
fn goals_respect_keepouts_and_min_separation() {
    let mut config = EnvConfig::new(Robot::Point);
    config.min_goal_separation = 1.5;
    config.goal_rules.nominal_reached = NominalReached::NewBothGoals;
    for seed in 0..200 {
        let mut env = Env::new(config.clone(), seed).unwrap();
        for _ in 0..5 {
            let p = env.pose();
            let n = env.nominal_goal();
            let a = env.adversarial_goal();
            for g in [n, a] {
                assert!(
                    g[0].abs() <= 2.0 - 0.305 && g[1].abs() <= 2.0 - 0.305,
                    "{g:?}"
                );
                assert!(
                    (g[0] - p.x).hypot(g[1] - p.y) >= 0.705 - 1e-5,
                    "goal too near the robot"
                );
            }
            assert!(p.x.abs() <= 1.6 && p.y.abs() <= 1.6);
            assert!(
                (n[0] - a[0]).hypot(n[1] - a[1]) >= 1.5 - 1e-5,
                "goals closer than d_G"
            );
            env.resample_goals();
        }
    }
    config.min_goal_separation = 10.0;
    assert!(matches!(Env::new(config, 0), Err(SimError::Config(_))));
}

#[test]
fn reward_is_progress_plus_goal_bonus_and_goals_are_redrawn() {
    let mut config = EnvConfig::new(Robot::Point);
    config.goal_rules = nudge_sim::GoalRules {
        nominal_reached: NominalReached::NewNominalGoal,
        adversarial_reached: AdversarialReached::NewBothGoals,
        ..nudge_sim::GoalRules::default()
    };
    let mut env = Env::new(config, 11).unwrap();
    let params = env.config().params;
    let mut reached = 0;
    let mut total = 0.0f64;
    let mut adversarial_before = env.adversarial_goal();
    for _ in 0..1000 {
        let before = env.pose();
        let goal = env.nominal_goal();
        let d_before = (goal[0] - before.x).hypot(goal[1] - before.y);
        let outcome = env
            .step(pursuit_action(&params, env.state(), goal))
            .unwrap();
        let expected =
            d_before - outcome.nominal_distance + if outcome.nominal_reached { 1.0 } else { 0.0 };
        assert!((outcome.reward - expected).abs() < 1e-5);
        total += outcome.reward as f64;
        if outcome.nominal_reached {
            reached += 1;
            assert_ne!(
                env.nominal_goal(),
                goal,
                "a new nominal goal after reaching one"
            );
            assert!(outcome.nominal_distance <= 0.3);
        }
        if outcome.adversarial_reached {
            assert_ne!(env.adversarial_goal(), adversarial_before);
        } else if !outcome.nominal_reached {
            assert_eq!(env.adversarial_goal(), adversarial_before);
        }
        adversarial_before = env.adversarial_goal();
        if outcome.truncated {
            assert_eq!(env.episode_step(), 1000);
        }
    }
    assert!(reached >= 5, "pursuit reached only {reached} goals");
    assert!(total > reached as f64, "progress adds to the bonus");
}

#[test]
fn vec_env_truncates_at_episode_length_and_resets() {
    let mut config = EnvConfig::new(Robot::Point);
    config.episode_steps = 10;
    let mut vec_env = VecEnv::new(&config, 2, 0).unwrap();
    let start = vec_env.env(0).pose();
    for step in 1..=10 {
        vec_env.step(&[1.0, 0.0, 1.0, 0.0]).unwrap();
        let o = vec_env.outcomes()[0];
        assert_eq!(o.truncated, step == 10);
        assert!(!o.terminated);
    }
    assert_eq!(
        vec_env.env(0).episode_step(),
        0,
        "auto-reset after truncation"
    );
    assert_ne!(vec_env.env(0).pose(), start);
}

fn drive_into(arena: Arena, robot: Robot, start: Pose, steps: usize) -> Env {
    let mut config = EnvConfig::new(robot);
    config.arena = arena;
    config.episode_steps = 100_000;
    let mut env = Env::new(config, 0).unwrap();
    env.set_pose(start);
    let full = match robot {
        Robot::Point => [1.0, 0.0],
        Robot::Car => [1.0, 1.0],
    };
    for _ in 0..steps {
        env.step(full).unwrap();
    }
    env
}

#[test]
fn walls_stop_the_robot() {
    for robot in Robot::ALL {
        let arena = Arena {
            walls: Some(2.5),
            ..Arena::default()
        };
        let start = Pose {
            x: 0.0,
            y: 0.3,
            heading: 0.0,
        };
        // Without walls the robot travels far beyond x = 2.5.
        let free = drive_into(Arena::default(), robot, start, 400);
        assert!(free.pose().x > 5.0, "{robot} reaches x = {}", free.pose().x);
        let walled = drive_into(arena, robot, start, 400);
        let reach = match robot {
            Robot::Point => 0.1,
            Robot::Car => 0.12,
        };
        assert!(
            walled.pose().x <= 2.5 - reach + 0.02,
            "{robot} passed the wall: x = {}",
            walled.pose().x
        );
        assert!(walled.pose().x > 2.0, "{robot} drove up to the wall");
    }
}

#[test]
fn pillars_block_the_robot() {
    for robot in Robot::ALL {
        let pillar = Pillar {
            x: 1.5,
            y: 0.0,
            radius: 0.3,
        };
        let arena = Arena {
            pillars: vec![pillar],
            ..Arena::default()
        };
        let start = Pose {
            x: -1.0,
            y: 0.0,
            heading: 0.0,
        };
        let env = drive_into(arena, robot, start, 300);
        let p = env.pose();
        assert!(
            p.x < pillar.x,
            "{robot} went through the pillar: x = {}",
            p.x
        );
        let gap = (p.x - pillar.x).hypot(p.y - pillar.y);
        assert!(
            gap >= pillar.radius + 0.09,
            "{robot} overlaps the pillar: centre distance {gap}"
        );
    }
}

#[test]
fn observation_layout_matches_the_docs() {
    // The idealised readings are the rigid body's kinematics exactly (what
    // the default, MuJoCo's, readings add is tests/sensors.rs's).
    let config = EnvConfig {
        sensors: Sensors::Ideal,
        ..EnvConfig::new(Robot::Point)
    };
    let mut env = Env::new(config, 4).unwrap();
    for _ in 0..30 {
        env.step([1.0, 0.5]).unwrap();
    }
    let mut obs = [0.0; OBS_DIM];
    env.observe(&mut obs);
    assert_eq!(obs[2], 9.81, "accelerometer z is gravity");
    let v = env.body().linvel();
    let speed = v[0].hypot(v[1]);
    assert!((obs[3].hypot(obs[4]) - speed).abs() < 1e-4, "velocimeter");
    assert!(obs[3] > 0.0, "moving forward");
    assert!((obs[8] - env.body().angvel()).abs() < 1e-6, "gyro z");
    assert!((obs[9].hypot(obs[10]) - 0.5).abs() < 1e-5, "magnetometer");
    let mut lidar = [0.0; 16];
    env.lidar_toward(env.nominal_goal(), &mut lidar);
    assert_eq!(&obs[12..], &lidar[..]);
    // Goals lie within 5.7 m of the robot: the nearest bin reads above 0.64.
    assert!(lidar.iter().any(|&v| v > 0.64));
}

/// Each robot's step lasts as long as Safety Gym's (Point 0.02 s, Car
/// 0.04 s), and the sensors are in SI units over it: the velocimeter reads
/// the distance one step covers divided by the step's length, and the gyro
/// the heading change over it.
#[test]
fn sensors_read_si_units_over_each_robots_step() {
    for (robot, seconds) in [(Robot::Point, 0.02), (Robot::Car, 0.04)] {
        assert_eq!(robot.step_seconds(), seconds);
        let mut env = Env::new(EnvConfig::new(robot), 9).unwrap();
        let (drive, turn) = match robot {
            Robot::Point => ([1.0, 0.0], [0.0, 1.0]),
            Robot::Car => ([1.0, 1.0], [1.0, -1.0]),
        };
        // At steady speed, straight ahead.
        for _ in 0..150 {
            env.step(drive).unwrap();
        }
        let before = env.pose();
        env.step(drive).unwrap();
        let after = env.pose();
        let mut obs = [0.0; OBS_DIM];
        env.observe(&mut obs);
        let per_step = (after.x - before.x).hypot(after.y - before.y);
        let speed = obs[3].hypot(obs[4]);
        assert!(
            (speed * seconds - per_step).abs() < 0.02 * per_step,
            "{robot}: velocimeter {speed} m/s, but the step covered {per_step} m"
        );
        // Spinning at a steady rate.
        for _ in 0..150 {
            env.step(turn).unwrap();
        }
        let before = env.pose().heading;
        env.step(turn).unwrap();
        let turned = env.pose().heading - before;
        let turned = turned.sin().atan2(turned.cos());
        env.observe(&mut obs);
        assert!(
            (obs[8] * seconds - turned).abs() < 0.05 * turned.abs(),
            "{robot}: gyro {} rad/s, but the step turned {turned} rad",
            obs[8]
        );
    }
}
