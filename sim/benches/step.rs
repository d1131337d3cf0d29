//! Env steps per second of a vectorised env under random actions, one thread.
//!
//! `cargo bench -p nudge-sim --bench step`. The same measurement, with JSON
//! output, is `nudge bench sim --robot point|car --envs N --steps N --json`.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nudge_sim::{EnvConfig, Robot, VecEnv};

fn vec_env_step(c: &mut Criterion) {
    const ENVS: usize = 64;
    let mut group = c.benchmark_group("vec_env_step");
    group.throughput(Throughput::Elements(ENVS as u64));
    for robot in Robot::ALL {
        let mut env = VecEnv::new(&EnvConfig::new(robot), ENVS, 0).expect("valid config");
        // A fixed table of pseudo-random actions, cycled through.
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let table: Vec<f32> = (0..ENVS * 2 * 256)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 40) as f32 / (1u64 << 23) as f32 - 1.0
            })
            .collect();
        let mut row = 0;
        group.bench_function(robot.name(), |b| {
            b.iter(|| {
                let actions = &table[row * ENVS * 2..(row + 1) * ENVS * 2];
                row = (row + 1) % 256;
                env.step(black_box(actions)).expect("finite actions");
                black_box(env.observations()[0])
            })
        });
    }
    group.finish();
}

criterion_group!(benches, vec_env_step);
criterion_main!(benches);
