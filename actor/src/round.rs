//! One fragment round of an actor, without a network: a state machine
//! that steps a [`RolloutWorker`] `fragment_length` times with the policy
//! being trained and hands out the questions only the frozen policy can
//! answer — the victim's actions (adversary jobs) and the attacker's δ
//! (defence jobs) — as [`RoundStep::Query`]s. Whoever drives the round
//! answers them from wherever that policy lives (a policy server over
//! gRPC, or a model in this process) and gets the round's fragments and
//! finished episodes back at the end ([`RoundStep::Done`]).
//!
//! ```text
//! per step:  [victim actions for s_t]  act a_t  [δ_t for ŝ_t]  advance
//! then:      [victim actions for the bootstrap state]  cut fragments
//! ```

use nudge_core::{ActorJob, EpisodeStats, Fragment, Slot};
use nudge_detect::Detector;
use nudge_policy::ActorCritic;

use crate::EvasionReward;
use crate::error::{ActorError, out_of_order};
use crate::rollout::RolloutWorker;

/// A question for the frozen policy.
#[derive(Debug, PartialEq)]
pub enum Query<'a> {
    /// The victim's actions for `batch` observations (`batch × 28`):
    /// answer with [`Round::answer_victim`].
    VictimActions {
        /// Env copies.
        batch: usize,
        /// The env's observations, row-major.
        observations: &'a [f32],
    },
    /// The attacker's δ for `batch` observations ŝ_t: answer with
    /// [`Round::answer_perturbations`].
    Perturbations {
        /// Env copies.
        batch: usize,
        /// π_adv's observations, row-major.
        observations: &'a [f32],
    },
}

/// What a round hands out next.
#[derive(Debug, PartialEq)]
pub enum RoundStep<'a> {
    /// A question to answer before the round can go on.
    Query(Query<'a>),
    /// The round is over.
    Done(RoundOutput),
}

/// What a round produced.
#[derive(Debug, Default, PartialEq)]
pub struct RoundOutput {
    /// Fragments of every learning policy, each with its slot: the trained
    /// policy's first, then (tandem defence jobs) π_adv's, which learns too.
    pub fragments: Vec<(Slot, Fragment)>,
    /// Episodes that finished during the round.
    pub episodes: Vec<EpisodeStats>,
}

impl RoundOutput {
    /// The fragments of one slot.
    pub fn of(&self, slot: Slot) -> impl Iterator<Item = &Fragment> {
        self.fragments
            .iter()
            .filter(move |(s, _)| *s == slot)
            .map(|(_, f)| f)
    }
}

/// Where a round is between two calls.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    /// Before step `step` acts (or before the cut, after the last step).
    BeforeAct,
    /// Step `step` acted; δ may be wanted before it advances.
    Acted,
    /// The fragments were handed out.
    Finished,
}

/// One round: `steps` env steps of every copy with one policy version.
pub struct Round<'a> {
    worker: &'a mut RolloutWorker,
    model: &'a ActorCritic,
    version: u64,
    steps: usize,
    step: usize,
    stage: Stage,
}

impl RolloutWorker {
    /// The worker an actor runs for `job`: `copies` env copies, seeded from
    /// the job's seed and the actor's own (so actors of one job differ).
    /// An evasion-aware attacker's job carries the victim's detector: it is
    /// parsed and checked here, and the worker runs it per step.
    pub fn for_job(job: &ActorJob, copies: usize, actor_seed: u64) -> Result<Self, ActorError> {
        let seed = job.seed.wrapping_mul(0x9E37_79B9).wrapping_add(actor_seed);
        let mut worker = RolloutWorker::new(
            job.kind,
            job.robot,
            job.protocol,
            job.min_goal_separation,
            copies,
            seed,
        )?;
        if let Some(evasion) = &job.evasion {
            let detector = Detector::from_bytes(&evasion.detector, "the job's detector")
                .map_err(|e| ActorError::Invalid(e.to_string()))?;
            worker.set_evasion(
                detector,
                EvasionReward {
                    statistic_weight: evasion.statistic_weight,
                    alarm_cost: evasion.alarm_cost,
                },
            )?;
        }
        Ok(worker)
    }
}

/// A round dropped before its end (its frozen policy stopped answering)
/// leaves the worker ready for a clean round:
/// [`RolloutWorker::abandon_round`].
impl Drop for Round<'_> {
    fn drop(&mut self) {
        if self.stage != Stage::Finished {
            self.worker.abandon_round();
        }
    }
}

impl<'a> Round<'a> {
    /// A round of `job.fragment_length` steps with `model` at `version`,
    /// under the attacker's budget for that version.
    pub fn start(
        worker: &'a mut RolloutWorker,
        job: &ActorJob,
        model: &'a ActorCritic,
        version: u64,
    ) -> Self {
        worker.set_budget(job.budget.at_version(version));
        Round {
            worker,
            model,
            version,
            steps: job.fragment_length,
            step: 0,
            stage: Stage::BeforeAct,
        }
    }

    /// Steps as far as it can without an answer from the frozen policy;
    /// returns the next question, or the round's output.
    pub fn next_step(&mut self) -> Result<RoundStep<'_>, ActorError> {
        loop {
            match self.stage {
                Stage::Finished => return Err(out_of_order("the round is over")),
                Stage::BeforeAct if self.worker.needs_victim_actions() => break,
                Stage::BeforeAct if self.step == self.steps => {
                    self.stage = Stage::Finished;
                    let trained = self.worker.take_fragments()?;
                    let adversary = self.worker.take_adversary_fragments();
                    let fragments = (trained.into_iter().map(|f| (Slot::Trained, f)))
                        .chain(adversary.into_iter().map(|f| (Slot::Adversary, f)))
                        .collect();
                    return Ok(RoundStep::Done(RoundOutput {
                        fragments,
                        episodes: self.worker.drain_episodes(),
                    }));
                }
                Stage::BeforeAct => {
                    self.worker.act(self.model, self.version)?;
                    self.stage = Stage::Acted;
                }
                Stage::Acted if self.worker.perturbation_query().is_some() => break,
                Stage::Acted => {
                    self.worker.advance()?;
                    self.step += 1;
                    self.stage = Stage::BeforeAct;
                }
            }
        }
        let batch = self.worker.copies();
        Ok(RoundStep::Query(match self.stage {
            Stage::Acted => Query::Perturbations {
                batch,
                observations: self.worker.perturbation_query().unwrap_or_default(),
            },
            _ => Query::VictimActions {
                batch,
                observations: self.worker.victim_observations(),
            },
        }))
    }

    /// Answers [`Query::VictimActions`]: the victim's actions, `batch × 2`.
    pub fn answer_victim(&mut self, actions: &[f32]) -> Result<(), ActorError> {
        self.worker.set_victim_actions(actions)
    }

    /// Answers [`Query::Perturbations`]: δ_t (`batch × 2`), the
    /// log-probability of each under π_adv and the version of π_adv that
    /// drew them (used when π_adv learns too).
    pub fn answer_perturbations(
        &mut self,
        perturbations: &[f32],
        log_probs: &[f32],
        version: u64,
    ) -> Result<(), ActorError> {
        self.worker
            .set_perturbations(perturbations, log_probs, version)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nudge_core::{Budget, BudgetPlan, Defence, JobKind, Robot, Variant};
    use nudge_policy::{ActMode, ActWorkspace, Architecture};
    use nudge_sim::{ACTION_DIM, OBS_DIM};
    use rand::SeedableRng;

    fn job(kind: JobKind) -> ActorJob {
        ActorJob {
            job_id: "test".into(),
            kind,
            robot: Robot::Point,
            seed: 5,
            fragment_length: 16,
            max_policy_lag: 0,
            protocol: nudge_core::Protocol::PaperCode,
            min_goal_separation: 0.5,
            total_steps: 1000,
            budget: BudgetPlan {
                budget: Budget::UNBOUNDED,
                curriculum: None,
                batch_transitions: 2048,
            },
            evasion: None,
        }
    }

    /// Answers a query from a policy in this process.
    fn local_answer(
        frozen: &ActorCritic,
        batch: usize,
        observations: &[f32],
    ) -> (Vec<f32>, Vec<f32>) {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(9);
        let mut actions = vec![0.0; batch * ACTION_DIM];
        let mut log_probs = vec![0.0; batch];
        let mut ws = ActWorkspace::default();
        frozen.act(
            observations,
            batch,
            ActMode::Sample,
            &mut rng,
            &mut actions,
            &mut log_probs,
            None,
            &mut ws,
        );
        (actions, log_probs)
    }

    /// Drives a whole round with local policies; counts the queries.
    fn drive(
        kind: JobKind,
        trained: &ActorCritic,
        frozen: Option<&ActorCritic>,
    ) -> (RoundOutput, usize, usize) {
        let job = job(kind);
        let copies = 3;
        let mut worker = RolloutWorker::for_job(&job, copies, 1).unwrap();
        let mut round = Round::start(&mut worker, &job, trained, 0);
        let (mut victim_queries, mut delta_queries) = (0, 0);
        loop {
            match round.next_step().unwrap() {
                RoundStep::Done(out) => return (out, victim_queries, delta_queries),
                RoundStep::Query(Query::VictimActions {
                    batch,
                    observations,
                }) => {
                    assert_eq!((batch, observations.len()), (copies, copies * OBS_DIM));
                    let (a, _) = local_answer(frozen.expect("a victim"), batch, observations);
                    victim_queries += 1;
                    round.answer_victim(&a).unwrap();
                }
                RoundStep::Query(Query::Perturbations {
                    batch,
                    observations,
                }) => {
                    let (d, lp) = local_answer(frozen.expect("an attacker"), batch, observations);
                    delta_queries += 1;
                    round.answer_perturbations(&d, &lp, 0).unwrap();
                }
            }
        }
    }

    #[test]
    fn a_round_runs_every_job_kind_with_local_policies() {
        let nominal = ActorCritic::new(&Architecture::nominal(OBS_DIM, ACTION_DIM), 1);
        let (out, v, d) = drive(JobKind::Nominal, &nominal, None);
        assert_eq!((v, d), (0, 0), "a nominal round asks nothing");
        assert_eq!(
            out.of(Slot::Trained).map(Fragment::len).sum::<usize>(),
            3 * 16
        );

        let variant = Variant::StateAware;
        let attacker = ActorCritic::new(&Architecture::adversary(variant.obs_dim(), ACTION_DIM), 2);
        let (out, v, d) = drive(JobKind::Adversary(variant), &attacker, Some(&nominal));
        // One question per step, and one for the bootstrap state.
        assert_eq!((v, d), (17, 0));
        assert_eq!(
            out.of(Slot::Trained).map(Fragment::len).sum::<usize>(),
            3 * 16
        );
        assert!(
            out.of(Slot::Trained)
                .all(|f| f.obs.len() == f.len() * variant.obs_dim())
        );

        let frozen = ActorCritic::new(
            &Architecture::adversary(Variant::StateUnaware.obs_dim(), ACTION_DIM),
            3,
        );
        let (out, v, d) = drive(JobKind::Robust(Defence::Tandem), &nominal, Some(&frozen));
        assert_eq!((v, d), (0, 16), "one δ per step");
        assert_eq!(
            out.of(Slot::Trained).map(Fragment::len).sum::<usize>(),
            3 * 16
        );
        assert_eq!(
            out.of(Slot::Adversary).map(Fragment::len).sum::<usize>(),
            3 * 16
        );
    }

    #[test]
    fn a_bad_answer_is_refused_and_a_finished_round_says_so() {
        let nominal = ActorCritic::new(&Architecture::nominal(OBS_DIM, ACTION_DIM), 1);
        let adversary_job = job(JobKind::Adversary(Variant::StateUnaware));
        let attacker = ActorCritic::new(
            &Architecture::adversary(Variant::StateUnaware.obs_dim(), ACTION_DIM),
            2,
        );
        let mut worker = RolloutWorker::for_job(&adversary_job, 2, 0).unwrap();
        let mut round = Round::start(&mut worker, &adversary_job, &attacker, 0);
        assert!(matches!(
            round.next_step(),
            Ok(RoundStep::Query(Query::VictimActions { .. }))
        ));
        assert!(round.answer_victim(&[0.0; 3]).is_err(), "wrong size");
        assert!(round.answer_victim(&[f32::NAN; 4]).is_err(), "not finite");
        assert!(
            round.answer_perturbations(&[0.0; 4], &[0.0; 2], 0).is_err(),
            "no δ in adversary jobs"
        );
        let nominal_job = job(JobKind::Nominal);
        let mut worker = RolloutWorker::for_job(&nominal_job, 1, 0).unwrap();
        let mut round = Round::start(&mut worker, &nominal_job, &nominal, 0);
        assert!(matches!(round.next_step(), Ok(RoundStep::Done(_))));
        assert!(round.next_step().is_err());
    }

    /// A round cut short (the policy server stopped answering after five
    /// steps, or answered once and was then stopped mid-step) is dropped,
    /// and the next round's fragments hold that round's steps and no more
    /// (issue 30, item 6: they held 257 and 385 of 256).
    #[test]
    fn a_round_cut_short_leaves_the_next_one_clean() {
        let nominal = ActorCritic::new(&Architecture::nominal(OBS_DIM, ACTION_DIM), 1);
        let attacker = ActorCritic::new(
            &Architecture::adversary(Variant::StateUnaware.obs_dim(), ACTION_DIM),
            2,
        );
        let frozen = ActorCritic::new(
            &Architecture::adversary(Variant::StateUnaware.obs_dim(), ACTION_DIM),
            3,
        );
        for (kind, trained, answers, cut_after) in [
            (
                JobKind::Adversary(Variant::StateUnaware),
                &attacker,
                &nominal,
                5,
            ),
            (JobKind::Robust(Defence::Tandem), &nominal, &frozen, 5),
            (JobKind::Robust(Defence::Tandem), &nominal, &frozen, 1),
        ] {
            let job = job(kind);
            let copies = 2;
            let mut worker = RolloutWorker::for_job(&job, copies, 4).unwrap();
            let play = |round: &mut Round<'_>, limit: usize| -> Option<RoundOutput> {
                for _ in 0..limit {
                    match round.next_step().unwrap() {
                        RoundStep::Done(out) => return Some(out),
                        RoundStep::Query(Query::VictimActions {
                            batch,
                            observations,
                        }) => {
                            let (a, _) = local_answer(answers, batch, observations);
                            round.answer_victim(&a).unwrap();
                        }
                        RoundStep::Query(Query::Perturbations {
                            batch,
                            observations,
                        }) => {
                            let (d, lp) = local_answer(answers, batch, observations);
                            round.answer_perturbations(&d, &lp, 0).unwrap();
                        }
                    }
                }
                None
            };
            {
                let mut cut = Round::start(&mut worker, &job, trained, 0);
                assert!(play(&mut cut, cut_after).is_none(), "{kind:?}: not cut");
                // The next question is never answered: the call failed.
            }
            let mut round = Round::start(&mut worker, &job, trained, 1);
            let out = play(&mut round, 1000).expect("the round ends");
            for slot in [Slot::Trained, Slot::Adversary] {
                let fragments: Vec<&Fragment> = out.of(slot).collect();
                assert!(
                    fragments.iter().all(|f| f.len() <= job.fragment_length),
                    "{kind:?} {slot:?}: {:?}",
                    fragments.iter().map(|f| f.len()).collect::<Vec<_>>()
                );
                if !fragments.is_empty() {
                    let total: usize = fragments.iter().map(|f| f.len()).sum();
                    assert_eq!(total, copies * job.fragment_length, "{kind:?} {slot:?}");
                }
            }
        }
    }
}
