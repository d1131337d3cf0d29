//! A persistent second thread for a PPO update: [`WorkerPair::join`] runs
//! one closure on the calling thread and another on the worker, and returns
//! when both are done.
//!
//! An update hands it the two independent halves of every minibatch (the
//! policy network's forward and backward, the value network's), dozens of
//! times an update: a thread spawned per minibatch would cost more than it
//! saves, so the worker lives as long as the learner and waits on a condition
//! variable between jobs. Nothing is allocated per job: the worker is handed
//! a pointer to a closure on the caller's stack, which `join` keeps alive by
//! not returning (nor unwinding) before the worker is done with it.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// A pointer to the caller's closure. Only [`WorkerPair::join`] makes one,
/// and it waits until the worker is done with it.
struct Job(*mut (dyn FnMut() + Send));

// SAFETY: the closure behind the pointer is `Send`, and `join` keeps it
// alive and untouched by the caller until the worker has run it.
unsafe impl Send for Job {}

enum State {
    /// No job.
    Idle,
    /// A job handed in, not yet taken.
    Run(Job),
    /// The worker runs it.
    Running,
    /// The worker is done with it.
    Done { panicked: bool },
    /// The pair is being dropped.
    Exit,
}

struct Shared {
    state: Mutex<State>,
    changed: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // The worker never panics while holding the lock (the job runs
        // outside it), so a poisoned lock still holds a consistent state.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// The calling thread and one persistent worker.
pub struct WorkerPair {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl WorkerPair {
    /// Starts the worker thread.
    pub fn new() -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            state: Mutex::new(State::Idle),
            changed: Condvar::new(),
        });
        let worker = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("nudge-learner-value".into())
            .spawn(move || work(&worker))?;
        Ok(WorkerPair {
            shared,
            thread: Some(thread),
        })
    }

    /// Runs `here` on this thread and `there` on the worker; returns
    /// `here`'s result once both are done. A panic in either is raised
    /// here, after both have stopped.
    pub fn join<R>(&self, here: impl FnOnce() -> R, there: impl FnOnce() + Send) -> R {
        let mut there = Some(there);
        let mut call = move || {
            if let Some(f) = there.take() {
                f()
            }
        };
        let job: &mut (dyn FnMut() + Send) = &mut call;
        // SAFETY (of the lifetime erasure): `job` points into this frame;
        // `Wait` below does not let the frame go (returning or unwinding)
        // before the worker reports it done.
        let job: *mut (dyn FnMut() + Send + 'static) = unsafe { std::mem::transmute(job) };
        *self.shared.lock() = State::Run(Job(job));
        self.shared.changed.notify_all();
        let wait = Wait(&self.shared);
        let result = here();
        let panicked = wait.finish();
        assert!(!panicked, "the learner's worker thread panicked");
        result
    }
}

/// Waits for the worker's job to end, also when the caller unwinds.
struct Wait<'a>(&'a Shared);

impl Wait<'_> {
    /// Waits, and says whether the job panicked.
    fn finish(self) -> bool {
        let panicked = wait_done(self.0);
        std::mem::forget(self);
        panicked
    }
}

impl Drop for Wait<'_> {
    fn drop(&mut self) {
        wait_done(self.0);
    }
}

fn wait_done(shared: &Shared) -> bool {
    let mut state = shared.lock();
    loop {
        match &*state {
            State::Done { panicked } => {
                let panicked = *panicked;
                *state = State::Idle;
                return panicked;
            }
            State::Exit | State::Idle => return false,
            State::Run(_) | State::Running => {
                state = shared
                    .changed
                    .wait(state)
                    .unwrap_or_else(|p| p.into_inner())
            }
        }
    }
}

fn work(shared: &Shared) {
    loop {
        let job = {
            let mut state = shared.lock();
            loop {
                match std::mem::replace(&mut *state, State::Running) {
                    State::Run(job) => break job,
                    State::Exit => return,
                    other => {
                        *state = other;
                        state = shared
                            .changed
                            .wait(state)
                            .unwrap_or_else(|p| p.into_inner());
                    }
                }
            }
        };
        // SAFETY: `join` keeps the closure alive until `Done` is set below.
        let f = unsafe { &mut *job.0 };
        let panicked = catch_unwind(AssertUnwindSafe(f)).is_err();
        *shared.lock() = State::Done { panicked };
        shared.changed.notify_all();
    }
}

impl Drop for WorkerPair {
    fn drop(&mut self) {
        *self.shared.lock() = State::Exit;
        self.shared.changed.notify_all();
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_halves_run_and_borrow_disjoint_data() {
        let pair = WorkerPair::new().unwrap();
        let (mut left, mut right) = (vec![0u64; 1000], vec![0u64; 1000]);
        for round in 0..50u64 {
            let sum = pair.join(
                || {
                    left.iter_mut().for_each(|v| *v += round);
                    left.iter().sum::<u64>()
                },
                || right.iter_mut().for_each(|v| *v += 2 * round),
            );
            assert_eq!(sum, 1000 * (0..=round).sum::<u64>());
        }
        assert!(right.iter().all(|&v| v == 2 * (0..50).sum::<u64>()));
    }

    #[test]
    fn a_panic_on_the_worker_is_raised_by_the_caller_and_the_pair_goes_on() {
        let pair = WorkerPair::new().unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| {
            pair.join(|| 1, || panic!("value half"))
        }));
        assert!(r.is_err());
        assert_eq!(pair.join(|| 2, || {}), 2, "still works afterwards");
    }
}
