//! After a warm-up update, a PPO update (gather, normalise, values and GAE,
//! every minibatch's forward, backward and Adam step, the normaliser's
//! update), on one thread or two, allocates nothing; nor does a batched forward of the policy
//! (`ActorCritic::act`, what actors and the policy server call per step).
//! Counted with a wrapping global allocator; this file holds one test so
//! that no other test allocates meanwhile.
//!
//! matrixmultiply 0.3.11 itself allocates its packing buffer inside every
//! `sgemm` call (`make_packing_buffer`, one allocation). The test measures
//! that on a bare call and allows exactly that many allocations per matrix
//! product the pass makes, and nothing of nudge's own.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use nudge_core::Fragment;
use nudge_learner::{Ppo, PpoConfig};
use nudge_policy::{ActMode, ActWorkspace, ActorCritic, Architecture};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    f();
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

/// Allocations of one bare sgemm call (its packing buffer).
fn sgemm_allocations() -> usize {
    let (a, b, mut c) = (
        vec![1.0f32; 64 * 32],
        vec![1.0f32; 32 * 16],
        vec![0.0f32; 64 * 16],
    );
    allocations_during(|| {
        // SAFETY: a is 64×32, b 32×16 and c 64×16, column-major with the
        // strides given; c is exclusive.
        unsafe {
            matrixmultiply::sgemm(
                64,
                32,
                16,
                1.0,
                a.as_ptr(),
                1,
                64,
                b.as_ptr(),
                1,
                32,
                0.0,
                c.as_mut_ptr(),
                1,
                64,
            )
        }
    })
}

/// Matrix products of one forward (one per layer) and one backward (the
/// weight gradient of every layer, the delta below every layer but the
/// first) of a network with `layers` layers.
fn products(layers: usize) -> (usize, usize) {
    (layers, 2 * layers - 1)
}

/// Matrix products of one PPO update of `architecture` with `cfg` on `n`
/// transitions: the values of the batch and of the bootstrap states, then
/// per minibatch and per chunk of `GEMM_DEPTH_BLOCK` samples a forward and
/// a backward of each network.
fn update_products(architecture: &Architecture, cfg: &PpoConfig, n: usize) -> usize {
    let (policy, value) = (
        architecture.policy_hidden.len() + 1,
        architecture.value_hidden.len() + 1,
    );
    let chunks = cfg.minibatch_size.div_ceil(nudge_policy::GEMM_DEPTH_BLOCK);
    let per_chunk = products(policy).0 + products(policy).1 + products(value).0 + products(value).1;
    2 * products(value).0 + cfg.epochs * (n / cfg.minibatch_size) * chunks * per_chunk
}

fn batch(obs_dim: usize, seed: u64) -> Vec<Fragment> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut normal = || nudge_policy::mlp::standard_normal(&mut rng);
    (0..8)
        .map(|i| Fragment {
            obs: (0..256 * obs_dim).map(|_| normal()).collect(),
            actions: (0..256 * 2).map(|_| normal()).collect(),
            log_probs: (0..256).map(|_| -1.5 + 0.3 * normal()).collect(),
            rewards: (0..256).map(|_| normal()).collect(),
            terminated: i == 3,
            truncated: i == 5,
            bootstrap_obs: (0..obs_dim).map(|_| normal()).collect(),
            behaviour_version: 0,
        })
        .collect()
}

#[test]
fn a_ppo_update_and_a_batched_forward_allocate_nothing_after_warm_up() {
    let per_product = sgemm_allocations();
    assert!(per_product <= 2, "sgemm allocated {per_product} times");
    for (label, architecture) in [
        ("π_nom", Architecture::nominal(28, 2)),
        ("π_adv", Architecture::adversary(46, 2)),
    ] {
        let obs_dim = architecture.obs_dim;
        let mut model = ActorCritic::new(&architecture, 3);
        let cfg = PpoConfig::default();
        for threads in [1, 2] {
            let mut ppo = Ppo::new(cfg.clone(), &model, 3).unwrap();
            ppo.set_threads(threads).unwrap();
            let (warm, next) = (batch(obs_dim, 1), batch(obs_dim, 2));
            ppo.update(&mut model, &warm).unwrap();
            let n = allocations_during(|| {
                ppo.update(&mut model, &next).unwrap();
            });
            let sgemm = update_products(&architecture, &cfg, 8 * 256) * per_product;
            assert_eq!(
                n, sgemm,
                "{label}, {threads} threads: a PPO update allocated {n} times, sgemm's packing buffers {sgemm}"
            );
        }
        let copies = 64;
        let obs: Vec<f32> = batch(obs_dim, 4)[0].obs[..copies * obs_dim].to_vec();
        let mut rng = Pcg64Mcg::seed_from_u64(9);
        let (mut actions, mut log_probs, mut values) =
            (vec![0.0; copies * 2], vec![0.0; copies], vec![0.0; copies]);
        let mut ws = ActWorkspace::default();
        let mut act = |ws: &mut ActWorkspace| {
            model.act(
                &obs,
                copies,
                ActMode::Sample,
                &mut rng,
                &mut actions,
                &mut log_probs,
                Some(&mut values),
                ws,
            )
        };
        act(&mut ws);
        let n = allocations_during(|| act(&mut ws));
        let layers = architecture.policy_hidden.len() + architecture.value_hidden.len() + 2;
        assert_eq!(
            n,
            layers * per_product,
            "{label}: a batched forward allocated {n} times, sgemm's packing buffers {}",
            layers * per_product
        );
    }
}
