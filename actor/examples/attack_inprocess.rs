//! Experiment: train π_adv in process against a victim checkpoint and
//! evaluate it with the attack protocol. (The product path goes through
//! the policy server; this is for quick checks of the game itself.)
//!
//! `attack_inprocess VICTIM.safetensors point|car action|state-action STEPS SEED`

use nudge_actor::{Attacker, JobKind, RolloutWorker, Variant, evaluate_attack, mean_std};
use nudge_learner::{Ppo, PpoConfig};
use nudge_policy::{ActMode, ActWorkspace, ActorCritic, Architecture, Checkpoint};
use rand::SeedableRng;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let victim = Checkpoint::load(std::path::Path::new(&a[1])).unwrap().model;
    let robot: nudge_sim::Robot = a[2].parse().unwrap();
    let variant: Variant = a[3].parse().unwrap();
    let steps: u64 = a[4].parse().unwrap();
    let seed: u64 = a[5].parse().unwrap();
    let copies = 8;
    let cfg = PpoConfig::default();
    let mut model = ActorCritic::new(&Architecture::adversary(variant.obs_dim(), 2), seed);
    let mut ppo = Ppo::new(cfg.clone(), &model, seed).unwrap();
    let mut worker =
        RolloutWorker::new(JobKind::Adversary(variant), robot, 0.5, copies, seed).unwrap();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let mut ws = ActWorkspace::default();
    let mut va = vec![0.0; copies * 2];
    let mut lp = vec![0.0; copies];
    let t0 = std::time::Instant::now();
    let mut eps = Vec::new();
    while worker.env_steps() < steps {
        for _ in 0..cfg.update_interval / copies {
            victim.act(
                worker.victim_observations(),
                copies,
                ActMode::Sample,
                &mut rng,
                &mut va,
                &mut lp,
                None,
                &mut ws,
            );
            worker.set_victim_actions(&va).unwrap();
            worker.step(&model, ppo.updates).unwrap();
        }
        victim.act(
            worker.victim_observations(),
            copies,
            ActMode::Sample,
            &mut rng,
            &mut va,
            &mut lp,
            None,
            &mut ws,
        );
        worker.set_victim_actions(&va).unwrap();
        let frags = worker.take_fragments().unwrap();
        ppo.update(&mut model, &frags).unwrap();
        eps.extend(worker.drain_episodes());
        if ppo.updates % 100 == 0 {
            let last = &eps[eps.len().saturating_sub(16)..];
            let n = last.len().max(1) as f64;
            println!(
                "{:.2}M steps {:.0}s: return {:.2} adv goals {:.2} nom goals {:.2} log_std {:.2}",
                worker.env_steps() as f64 / 1e6,
                t0.elapsed().as_secs_f64(),
                last.iter().map(|e| e.episode_return).sum::<f64>() / n,
                last.iter().map(|e| e.adversarial_goals as f64).sum::<f64>() / n,
                last.iter().map(|e| e.nominal_goals as f64).sum::<f64>() / n,
                model.log_std.iter().sum::<f32>() / 2.0
            );
        }
    }
    for dg in [0.5, 1.0, 1.5] {
        let r = evaluate_attack(
            &victim,
            ActMode::Sample,
            &Attacker::Policy(&model, variant, ActMode::Sample),
            robot,
            dg,
            10,
            1000,
            1000,
        )
        .unwrap();
        let f = |v: &[u32]| mean_std(&v.iter().map(|&x| x as f64).collect::<Vec<_>>());
        println!(
            "d_G {dg}: adversarial {:?} nominal {:?}",
            f(&r.adversarial_goals),
            f(&r.nominal_goals)
        );
    }
}
