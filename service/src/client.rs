//! What every client of nudge's servers does alike: connect with backoff,
//! tell a refusal that retrying cannot mend from one that it can, and
//! follow a learner's checkpoint stream (actors follow the trained slot; a
//! policy server what its learner's job says it serves, [`Follow::Job`]).

use std::collections::BTreeSet;
use std::sync::Mutex;
use std::time::Duration;

use nudge_policy::Checkpoint;
use nudge_proto::v1::learner_service_client::LearnerServiceClient;
use nudge_proto::v1::{GetJobRequest, WatchRequest};
use tokio::sync::watch;

use crate::convert::{MAX_MESSAGE_BYTES, Watched, job_from_proto, sha256_hex};
use crate::error::{ServiceError, unavailable};
use crate::security::{AuthChannel, ClientSecurity, source_chain};

/// Connects to `url`, retrying with backoff until it answers or `stop`.
/// A URL that does not suit `security` (TLS options for `http://`) fails
/// at once.
pub async fn connect(
    url: &str,
    security: &ClientSecurity,
    stop: &watch::Receiver<bool>,
) -> Result<AuthChannel, ServiceError> {
    let endpoint = security
        .endpoint(url)?
        .connect_timeout(Duration::from_secs(2));
    let mut delay = Duration::from_millis(50);
    loop {
        if *stop.borrow() {
            return Err(unavailable("stopped"));
        }
        match endpoint.connect().await {
            Ok(channel) => return Ok(security.wrap(channel)),
            Err(e) => {
                let reason = source_chain(&e);
                if first_of_its_kind(url, &reason) {
                    tracing::warn!("connecting to {url}: {reason}; retrying");
                } else {
                    tracing::debug!("connecting to {url}: {reason}; retrying in {delay:?}");
                }
                tokio::time::sleep(delay).await;
                delay = (delay * 2).min(Duration::from_secs(2));
            }
        }
    }
}

/// Whether this process has not yet warned about `reason` connecting to
/// `url`: the first failure of each kind (a refused connection, a TLS name
/// that does not match) is a WARN, so that a misconfigured client does not
/// retry in silence; repeats are DEBUG. At most 64 kinds are remembered.
fn first_of_its_kind(url: &str, reason: &str) -> bool {
    static WARNED: Mutex<BTreeSet<(String, String)>> = Mutex::new(BTreeSet::new());
    let Ok(mut warned) = WARNED.lock() else {
        return false;
    };
    if warned.len() >= 64 {
        return false;
    }
    warned.insert((url.to_string(), reason.to_string()))
}

/// Who follows a learner's checkpoints: the id and session it reports
/// (an actor's own; an empty session for a policy server) and how it
/// connects.
#[derive(Clone, Debug)]
pub struct Watcher {
    /// The id it reports (an actor's own, or `policy-server-FOLLOWED`).
    pub id: String,
    /// Its session (an actor's lease); empty for a policy server.
    pub session: String,
    /// How it connects.
    pub security: ClientSecurity,
}

/// What a follower of a learner follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Follow {
    /// What the learner's job says its policy server serves
    /// ([`Watched::served_for`]), asked again at every connection, so a
    /// learner restarted on another job is followed to it.
    Job,
    /// One stream, whatever the job.
    Only(Watched),
}

impl Follow {
    /// The name in ids and logs (`job`, `trained`, `adversary`, `frozen`).
    pub fn name(self) -> &'static str {
        match self {
            Follow::Job => "job",
            Follow::Only(watched) => watched.name(),
        }
    }
}

/// What `follow` names on the learner `client` reaches now.
pub async fn resolve(
    client: &mut LearnerServiceClient<AuthChannel>,
    follow: Follow,
    watcher_id: &str,
) -> Result<Watched, tonic::Status> {
    match follow {
        Follow::Only(watched) => Ok(watched),
        Follow::Job => {
            // No session: a follower claims no actor id.
            let job = client
                .get_job(GetJobRequest {
                    actor_id: watcher_id.to_string(),
                    session: String::new(),
                })
                .await?;
            let job = job_from_proto(job.get_ref())
                .map_err(|e| tonic::Status::invalid_argument(e.to_string()))?;
            Ok(Watched::served_for(job.kind))
        }
    }
}

/// Follows a learner's `WatchCheckpoints` stream for `follow` until
/// `stop`, reconnecting as needed: every update whose digest matches and
/// whose bytes read as a checkpoint goes to `on_update` with its version
/// and whether it is the first of its stream (the learner's current one,
/// after a reconnection perhaps of another job); the others are reported
/// and skipped. A refusal that retrying cannot mend (a wrong token, a role
/// that may not watch) is logged and ends the watch.
pub fn follow_checkpoints(
    url: String,
    watcher: Watcher,
    follow: Follow,
    mut stop: watch::Receiver<bool>,
    mut on_update: impl FnMut(u64, Checkpoint, bool) + Send + 'static,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        loop {
            let channel = match connect(&url, &watcher.security, &stop).await {
                Ok(c) => c,
                Err(e) => {
                    if !*stop.borrow() {
                        tracing::error!("watching {url}: {e}");
                    }
                    return;
                }
            };
            let mut client =
                LearnerServiceClient::new(channel).max_decoding_message_size(MAX_MESSAGE_BYTES);
            let stream = match resolve(&mut client, follow, &watcher.id).await {
                Ok(watched) => {
                    client
                        .watch_checkpoints(WatchRequest {
                            actor_id: watcher.id.clone(),
                            slot: watched.to_proto() as i32,
                            session: watcher.session.clone(),
                        })
                        .await
                }
                Err(e) => Err(e),
            };
            if let Err(e) = &stream
                && is_final(e.code())
            {
                tracing::error!("watching {url}: {}", e.message());
                return;
            }
            if let Ok(response) = stream {
                let mut stream = response.into_inner();
                let mut first = true;
                loop {
                    let update = tokio::select! {
                        m = stream.message() => match m {
                            Ok(Some(u)) => u,
                            _ => break,
                        },
                        _ = stop.changed() => return,
                    };
                    if sha256_hex(&update.checkpoint) != update.sha256 {
                        tracing::warn!(
                            version = update.version,
                            "checkpoint digest mismatch; ignored"
                        );
                        continue;
                    }
                    match Checkpoint::from_bytes(&update.checkpoint, "broadcast") {
                        Ok(c) => on_update(update.version, c, std::mem::take(&mut first)),
                        Err(e) => tracing::warn!("broadcast checkpoint unreadable: {e}"),
                    }
                }
            }
            if *stop.borrow() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    })
}

/// Refusals that retrying cannot mend. `ALREADY_EXISTS` (another live
/// process holds the actor id) is not one: the holder may be gone within a
/// lease, so an actor waits for the id rather than exit, and nobody can
/// stop a running actor by claiming its id.
pub fn is_final(code: tonic::Code) -> bool {
    matches!(
        code,
        tonic::Code::Unauthenticated | tonic::Code::PermissionDenied
    )
}
