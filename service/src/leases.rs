//! The learner's leases on actor ids: who is live, who went quiet, and
//! which process an id belongs to.
//!
//! Every message from an actor renews its lease. An actor not heard from
//! for the lease's length (stopped, paused, cut off: TCP keepalive cannot
//! tell, its kernel still answers) is *expired*: logged once, counted, and
//! shown as such in `Status`; its later pushes with fragments older than
//! the job allows are refused, so it learns to fetch new weights.
//!
//! An id is leased to one *session* (a random value each actor process
//! picks at start): while the lease is live, a call under the same id from
//! another session is refused, which is how two actors given one name are
//! told apart from one actor reconnecting. Calls without a session (a
//! policy server following the learner, a hand-made client) never claim
//! an id, and renew only one no process claimed: they cannot keep a dead
//! actor shown as live.
//!
//! An id is also bound to the *credential* that first claimed it (its
//! [`Principal`](crate::roles::Principal)'s identity: which token, which
//! client certificate): a claim under another credential is refused with
//! `PERMISSION_DENIED`, live lease or not, until the id is forgotten, so a
//! client holding another role's token or another actor's certificate
//! cannot take an actor's place. On a server without credentials every
//! caller has the same (empty) identity.
//!
//! The table is bounded: ids have at most [`MAX_ACTOR_ID_BYTES`], at most
//! [`MAX_TRACKED_ACTORS`] are held, ids quiet for [`FORGET_AFTER`] (or ten
//! leases, if longer) are forgotten, and when the table is full every id
//! whose lease ran out makes room at once, so a client inventing ids costs
//! the learner nothing lasting and locks no actor out for longer than a
//! lease. Transport-free: the service maps refusals
//! to gRPC codes.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use nudge_core::{ActorSeeds, CoreError, StoreLayout};

/// Longest actor id the learner keeps.
pub const MAX_ACTOR_ID_BYTES: usize = 128;
/// Longest session the learner keeps.
pub const MAX_SESSION_BYTES: usize = 64;
/// Most actors the learner keeps track of at once.
pub const MAX_TRACKED_ACTORS: usize = 1024;
/// An actor quiet for this long is forgotten.
pub const FORGET_AFTER: Duration = Duration::from_secs(300);
/// The lease unless the learner is told otherwise (`--actor-lease`).
pub const DEFAULT_LEASE: Duration = Duration::from_secs(30);

/// Why a call under an actor id was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum LeaseRefusal {
    /// The id or session is longer than the learner keeps.
    TooLong(&'static str, usize, usize),
    /// The table is full of live actors.
    Full,
    /// Another live process holds the id.
    HeldByAnother(String),
    /// Another credential claimed the id.
    OtherCredential(String),
}

impl std::fmt::Display for LeaseRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LeaseRefusal::TooLong(what, max, got) => {
                write!(f, "an {what} has at most {max} bytes, got {got}")
            }
            LeaseRefusal::Full => write!(
                f,
                "the learner tracks at most {MAX_TRACKED_ACTORS} actors; try again later"
            ),
            LeaseRefusal::HeldByAnother(id) => write!(
                f,
                "actor id {id:?} is held by another live actor; give each actor its own --id"
            ),
            LeaseRefusal::OtherCredential(id) => write!(
                f,
                "actor id {id:?} was claimed under another credential; give this actor its own --id"
            ),
        }
    }
}

/// What the learner knows of one actor id.
#[derive(Clone, Debug)]
struct Lease {
    session: String,
    /// The identity of the credential that claimed the id ("" until one
    /// did, and on a server without credentials).
    owner: Option<String>,
    last_heard: Instant,
    seed_index: u64,
    /// Marked expired by a sweep (so it is logged once).
    expired: bool,
    accepted_fragments: u64,
    refused_fragments: u64,
    episodes: u64,
    first_episode_return: Option<f64>,
    /// The newest behaviour version the id pushed fragments of (none: it
    /// never pushed, e.g. a policy server watching the learner).
    pushed_version: Option<u64>,
}

/// A call's effect on its id's lease.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Heard {
    /// The seed index assigned to the id (first come, first numbered).
    pub seed_index: u64,
    /// The lease had run out before this call.
    pub was_expired: bool,
}

/// One lease as `Status` shows it.
#[derive(Clone, Debug, PartialEq)]
pub struct LeaseView {
    pub actor_id: String,
    pub expired: bool,
    pub idle: Duration,
    pub seed_index: u64,
    pub accepted_fragments: u64,
    pub refused_fragments: u64,
    pub episodes: u64,
    pub first_episode_return: Option<f64>,
}

/// Refuses an actor id longer than the learner keeps (for callers that
/// name an id without claiming it).
pub fn check_id(actor_id: &str) -> Result<(), LeaseRefusal> {
    if actor_id.len() > MAX_ACTOR_ID_BYTES {
        return Err(LeaseRefusal::TooLong(
            "actor id",
            MAX_ACTOR_ID_BYTES,
            actor_id.len(),
        ));
    }
    Ok(())
}

/// The leases.
#[derive(Debug)]
pub struct Leases {
    lease: Duration,
    table: HashMap<String, Lease>,
    /// The seed index of every id ever heard, and the next one.
    seeds: ActorSeeds,
    /// Where `seeds` is kept, when it is (a learner's store).
    book: Option<StoreLayout>,
}

impl Leases {
    /// No leases yet; each lasts `lease`; seed indexes kept in memory.
    pub fn new(lease: Duration) -> Self {
        Leases {
            lease,
            table: HashMap::new(),
            seeds: ActorSeeds::default(),
            book: None,
        }
    }

    /// No leases yet; seed indexes read from and kept in `store`'s seed
    /// book, so a restarted learner gives each returning id its index again.
    pub fn kept_in(lease: Duration, store: &StoreLayout) -> Result<Self, CoreError> {
        Ok(Leases {
            seeds: store.read_actor_seeds()?,
            book: Some(store.clone()),
            ..Leases::new(lease)
        })
    }

    /// The lease's length.
    pub fn lease(&self) -> Duration {
        self.lease
    }

    /// Leases last `lease` from now on.
    pub fn set_lease(&mut self, lease: Duration) {
        self.lease = lease;
    }

    /// The seed index of `actor_id`, written to the book when new.
    fn seed_index(&mut self, actor_id: &str) -> u64 {
        let (index, new) = self.seeds.index_of(actor_id);
        if new
            && let Some(store) = &self.book
            && let Err(e) = store.write_actor_seeds(&self.seeds)
        {
            // The actor can play on; after a restart it may be given
            // another index, which status would show.
            tracing::warn!("actor {actor_id}'s seed index {index} is not kept: {e}");
        }
        index
    }

    fn forget_after(&self) -> Duration {
        FORGET_AFTER.max(self.lease * 10)
    }

    /// A call from `actor_id` in `session` ("" for none), made with the
    /// credential `identity` names, at `now`.
    pub fn hear(
        &mut self,
        actor_id: &str,
        session: &str,
        identity: &str,
        now: Instant,
    ) -> Result<Heard, LeaseRefusal> {
        check_id(actor_id)?;
        if session.len() > MAX_SESSION_BYTES {
            return Err(LeaseRefusal::TooLong(
                "actor session",
                MAX_SESSION_BYTES,
                session.len(),
            ));
        }
        if !self.table.contains_key(actor_id) && self.table.len() >= MAX_TRACKED_ACTORS {
            self.make_room(now)?;
        }
        let lease = self.lease;
        if !self.table.contains_key(actor_id) {
            let seed_index = self.seed_index(actor_id);
            self.table.insert(
                actor_id.to_string(),
                Lease {
                    session: String::new(),
                    owner: None,
                    last_heard: now,
                    seed_index,
                    expired: false,
                    accepted_fragments: 0,
                    refused_fragments: 0,
                    episodes: 0,
                    first_episode_return: None,
                    pushed_version: None,
                },
            );
        }
        let Some(entry) = self.table.get_mut(actor_id) else {
            return Err(LeaseRefusal::Full);
        };
        let was_expired = entry.expired || now.saturating_duration_since(entry.last_heard) >= lease;
        if session.is_empty() {
            // A caller without a session renews only an id no actor
            // process claimed: it cannot keep a dead actor shown as live.
            if !entry.session.is_empty() {
                return Ok(Heard {
                    seed_index: entry.seed_index,
                    was_expired,
                });
            }
        } else {
            if entry
                .owner
                .as_deref()
                .is_some_and(|owner| owner != identity)
            {
                return Err(LeaseRefusal::OtherCredential(actor_id.to_string()));
            }
            if !was_expired && !entry.session.is_empty() && entry.session != session {
                return Err(LeaseRefusal::HeldByAnother(actor_id.to_string()));
            }
            if entry.session != session {
                if entry.session.is_empty() {
                    tracing::info!("actor {actor_id} joined (seed index {})", entry.seed_index);
                } else {
                    tracing::info!("actor {actor_id} is back as a new process");
                }
                entry.session = session.to_string();
            }
            if entry.owner.is_none() {
                entry.owner = Some(identity.to_string());
            }
        }
        if entry.expired {
            tracing::info!("actor {actor_id} is back after its lease ran out");
        }
        entry.expired = false;
        entry.last_heard = now;
        Ok(Heard {
            seed_index: entry.seed_index,
            was_expired,
        })
    }

    /// Frees a place for a new id in a full table: ids long quiet are
    /// forgotten, and if that is not enough, every id whose lease has run
    /// out (it keeps nothing a live actor needs: an expired actor that
    /// comes back is given its seed index again, from the seed book). Only
    /// live actors fill it.
    fn make_room(&mut self, now: Instant) -> Result<(), LeaseRefusal> {
        let (lease, forget) = (self.lease, self.forget_after());
        self.table
            .retain(|_, l| now.saturating_duration_since(l.last_heard) < forget);
        if self.table.len() >= MAX_TRACKED_ACTORS {
            self.table
                .retain(|_, l| !l.expired && now.saturating_duration_since(l.last_heard) < lease);
        }
        if self.table.len() >= MAX_TRACKED_ACTORS {
            return Err(LeaseRefusal::Full);
        }
        Ok(())
    }

    /// Marks leases that ran out by `now` (each logged once) and forgets
    /// ids long quiet; returns the ids that expired in this sweep.
    pub fn sweep(&mut self, now: Instant) -> Vec<String> {
        let (lease, forget) = (self.lease, self.forget_after());
        self.table
            .retain(|_, l| now.saturating_duration_since(l.last_heard) < forget);
        let mut expired = Vec::new();
        for (id, l) in self.table.iter_mut() {
            if !l.expired && now.saturating_duration_since(l.last_heard) >= lease {
                l.expired = true;
                expired.push(id.clone());
            }
        }
        expired.sort();
        expired
    }

    /// Adds to an id's tally of fragments used and refused.
    pub fn credit(&mut self, actor_id: &str, accepted: u64, refused: u64) {
        if let Some(l) = self.table.get_mut(actor_id) {
            l.accepted_fragments += accepted;
            l.refused_fragments += refused;
        }
    }

    /// Notes that `actor_id` pushed fragments acted by `version`.
    pub fn note_push(&mut self, actor_id: &str, version: u64) {
        if let Some(l) = self.table.get_mut(actor_id) {
            l.pushed_version = Some(l.pushed_version.map_or(version, |v| v.max(version)));
        }
    }

    /// Whether a live id other than `actor_id`, one that has pushed
    /// before, has not yet pushed for `version` at `now`: whether an
    /// on-policy actor can expect another's round to fill the batch.
    pub fn others_pending(&self, actor_id: &str, version: u64, now: Instant) -> bool {
        self.table.iter().any(|(id, l)| {
            id != actor_id
                && !l.expired
                && now.saturating_duration_since(l.last_heard) < self.lease
                && l.pushed_version.is_some_and(|v| v < version)
        })
    }

    /// Notes the returns of episodes an id's used fragments finished.
    pub fn record_episodes(&mut self, actor_id: &str, returns: &[f64]) {
        if let Some(l) = self.table.get_mut(actor_id) {
            l.episodes += returns.len() as u64;
            if l.first_episode_return.is_none() {
                l.first_episode_return = returns.first().copied();
            }
        }
    }

    /// (live, expired) at `now`.
    pub fn counts(&self, now: Instant) -> (usize, usize) {
        let expired = self
            .table
            .values()
            .filter(|l| l.expired || now.saturating_duration_since(l.last_heard) >= self.lease)
            .count();
        (self.table.len() - expired, expired)
    }

    /// Every lease, by id.
    pub fn list(&self, now: Instant) -> Vec<LeaseView> {
        let mut all: Vec<LeaseView> = self
            .table
            .iter()
            .map(|(id, l)| {
                let idle = now.saturating_duration_since(l.last_heard);
                LeaseView {
                    actor_id: id.clone(),
                    expired: l.expired || idle >= self.lease,
                    idle,
                    seed_index: l.seed_index,
                    accepted_fragments: l.accepted_fragments,
                    refused_fragments: l.refused_fragments,
                    episodes: l.episodes,
                    first_episode_return: l.first_episode_return,
                }
            })
            .collect();
        all.sort_by(|a, b| a.actor_id.cmp(&b.actor_id));
        all
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEASE: Duration = Duration::from_secs(30);

    #[test]
    fn ids_get_distinct_seed_indices_and_keep_them() {
        let mut leases = Leases::new(LEASE);
        let t = Instant::now();
        let a = leases.hear("a", "s1", "", t).unwrap();
        let b = leases.hear("b", "s2", "", t).unwrap();
        assert_ne!(a.seed_index, b.seed_index);
        assert_eq!(
            leases.hear("a", "s1", "", t).unwrap().seed_index,
            a.seed_index
        );
    }

    #[test]
    fn a_second_live_session_is_refused_until_the_lease_runs_out() {
        let mut leases = Leases::new(LEASE);
        let t = Instant::now();
        leases.hear("a", "first", "", t).unwrap();
        // The same process, and session-less callers, are fine.
        leases.hear("a", "first", "", t + LEASE / 2).unwrap();
        leases.hear("a", "", "", t + LEASE / 2).unwrap();
        // A session-less call does not renew a claimed lease: the id still
        // runs out a lease after its process was last heard.
        leases
            .hear("a", "", "", t + LEASE / 2 + LEASE - Duration::from_secs(1))
            .unwrap();
        assert_eq!(leases.counts(t + LEASE / 2 + LEASE).1, 1, "expired");
        assert_eq!(
            leases.hear("a", "second", "", t + LEASE / 2),
            Err(LeaseRefusal::HeldByAnother("a".into()))
        );
        // Once the first goes quiet for a lease, the id may be taken.
        let later = t + LEASE / 2 + LEASE;
        let heard = leases.hear("a", "second", "", later).unwrap();
        assert!(heard.was_expired);
        assert!(leases.hear("a", "first", "", later).is_err());
    }

    #[test]
    fn an_id_stays_with_the_credential_that_claimed_it() {
        let mut leases = Leases::new(LEASE);
        let t = Instant::now();
        leases.hear("a", "s1", "certificate 01", t).unwrap();
        // Another credential is refused, even once the lease ran out.
        for at in [t, t + LEASE * 2] {
            assert_eq!(
                leases.hear("a", "s2", "certificate 02", at),
                Err(LeaseRefusal::OtherCredential("a".into()))
            );
        }
        // The same credential in a new process takes it back.
        assert!(
            leases
                .hear("a", "s3", "certificate 01", t + LEASE * 2)
                .is_ok()
        );
        // A session-less watcher claims nothing.
        leases.hear("w", "", "token observer #1", t).unwrap();
        assert!(leases.hear("w", "s4", "token actor #0", t).is_ok());
    }

    #[test]
    fn expiry_is_reported_once_and_renewed_by_any_call() {
        let mut leases = Leases::new(LEASE);
        let t = Instant::now();
        leases.hear("a", "s", "", t).unwrap();
        leases.hear("b", "s2", "", t).unwrap();
        assert!(leases.sweep(t + LEASE / 2).is_empty());
        leases.hear("b", "s2", "", t + LEASE / 2).unwrap();
        let now = t + LEASE + Duration::from_secs(1);
        assert_eq!(leases.sweep(now), vec!["a".to_string()]);
        assert!(leases.sweep(now).is_empty(), "logged once");
        assert_eq!(leases.counts(now), (1, 1));
        let view = leases.list(now);
        assert!(view[0].expired && !view[1].expired);
        let back = leases.hear("a", "s", "", now).unwrap();
        assert!(back.was_expired);
        assert_eq!(leases.counts(now), (2, 0));
        assert!(!leases.hear("a", "s", "", now).unwrap().was_expired);
    }

    #[test]
    fn the_table_is_bounded() {
        let mut leases = Leases::new(LEASE);
        let t = Instant::now();
        assert!(matches!(
            leases.hear(&"x".repeat(MAX_ACTOR_ID_BYTES + 1), "", "", t),
            Err(LeaseRefusal::TooLong(..))
        ));
        for i in 0..MAX_TRACKED_ACTORS {
            leases.hear(&format!("actor-{i}"), "", "", t).unwrap();
        }
        assert_eq!(leases.hear("one-more", "", "", t), Err(LeaseRefusal::Full));
        // Ids whose lease ran out make room at once, not after FORGET_AFTER.
        let expired = t + LEASE + Duration::from_secs(1);
        leases.hear("actor-7", "", "", expired).unwrap();
        assert!(leases.hear("one-more", "", "", expired).is_ok());
        assert_eq!(
            leases.list(expired).len(),
            2,
            "the live one and the new one"
        );
        // Long-quiet ids are forgotten by the sweeps.
        let later = expired + FORGET_AFTER + Duration::from_secs(1);
        leases.sweep(later);
        assert!(leases.list(later).is_empty());
    }

    #[test]
    fn seed_indexes_kept_in_a_store_survive_a_new_table() {
        let root = std::env::temp_dir().join(format!("nudge-leases-book-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let store = StoreLayout::new(&root);
        let t = Instant::now();
        let mut leases = Leases::kept_in(LEASE, &store).unwrap();
        assert_eq!(leases.hear("a", "s1", "", t).unwrap().seed_index, 0);
        assert_eq!(leases.hear("b", "s2", "", t).unwrap().seed_index, 1);
        let mut again = Leases::kept_in(LEASE, &store).unwrap();
        assert_eq!(again.hear("b", "s2", "", t).unwrap().seed_index, 1);
        assert_eq!(again.hear("c", "s3", "", t).unwrap().seed_index, 2);
        assert_eq!(again.hear("a", "s4", "", t).unwrap().seed_index, 0);
        // A book that does not read is refused, not started over.
        std::fs::write(store.actor_seeds(), "{not json").unwrap();
        assert!(Leases::kept_in(LEASE, &store).is_err());
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn others_are_pending_only_while_an_actor_that_pushed_has_not_pushed_this_version() {
        let mut leases = Leases::new(LEASE);
        let t = Instant::now();
        leases.hear("a", "s1", "", t).unwrap();
        leases.hear("watcher", "", "", t).unwrap();
        // Alone, or beside callers that never push: nothing to wait for.
        leases.note_push("a", 3);
        assert!(!leases.others_pending("a", 3, t));
        leases.hear("b", "s2", "", t).unwrap();
        leases.note_push("b", 2);
        assert!(leases.others_pending("a", 3, t), "b has yet to push for 3");
        leases.note_push("b", 3);
        assert!(!leases.others_pending("a", 3, t));
        // An actor whose lease ran out is not waited for.
        assert!(leases.others_pending("a", 4, t));
        assert!(!leases.others_pending("a", 4, t + LEASE));
    }
}
