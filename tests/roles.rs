//! Roles on real processes over loopback: each role's token tried on every
//! call of a learner, a policy server and an evaluator (what its role does
//! not name is refused with PERMISSION_DENIED and changes nothing);
//! client certificates naming roles; actor ids bound to the credential
//! that claimed them; and a policy server and an actor working with their
//! roles' credentials only.

mod common;
use common::{channel, dev_certs, nudge, runtime, start_service, temp_dir, with_token};
use nudge_proto::v1::evaluation_service_client::EvaluationServiceClient;
use nudge_proto::v1::learner_service_client::LearnerServiceClient;
use nudge_proto::v1::policy_service_client::PolicyServiceClient;
use nudge_proto::v1::{
    ActRequest, DescribeRequest, EvaluateRequest, GetJobRequest, StatusRequest, WatchRequest,
};
use tonic::Code;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint, Identity};

/// The calls tried, in order.
const CALLS: [&str; 8] = [
    "GetJob",
    "PushRollouts",
    "WatchCheckpoints",
    "Status",
    "Act",
    "Describe",
    "Evaluate",
    "Reflection",
];

/// The calls each role may make, as the roles table in docs/services.md gives them.
fn allowed(role: &str) -> &'static [&'static str] {
    match role {
        "actor" => &[
            "GetJob",
            "PushRollouts",
            "WatchCheckpoints",
            "Act",
            "Describe",
        ],
        "policy-server" => &["GetJob", "WatchCheckpoints", "Describe"],
        "evaluation-client" => &["Evaluate", "Act", "Describe"],
        "observer" => &["Status", "Reflection"],
        "admin" => &CALLS,
        other => panic!("no role {other}"),
    }
}

const ROLES: [&str; 5] = [
    "actor",
    "policy-server",
    "evaluation-client",
    "observer",
    "admin",
];

fn token_file(role: &str) -> String {
    if role == "admin" {
        "token".into()
    } else {
        format!("token-{role}")
    }
}

/// The three servers' channels.
struct Servers {
    learner: Channel,
    policy: Channel,
    evaluator: Channel,
}

/// Each call's status code with `token` (`Code::Ok` for an answer), in
/// [`CALLS`] order; `id` is the actor id the learner calls use.
async fn try_every_call(servers: &Servers, token: Option<&str>, id: &str) -> Vec<Code> {
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    let code = |r: Result<(), tonic::Status>| r.map_or_else(|e| e.code(), |_| Code::Ok);
    let mut learner = LearnerServiceClient::new(servers.learner.clone());
    let mut policy = PolicyServiceClient::new(servers.policy.clone());
    let mut evaluator = EvaluationServiceClient::new(servers.evaluator.clone());
    let session = format!("{id}-session");
    let get_job = learner
        .get_job(with_token(
            GetJobRequest {
                actor_id: id.into(),
                session: session.clone(),
            },
            token,
        ))
        .await
        .map(drop);
    let mut fragment = common::actor_fragment("roles", id, 64, 0);
    fragment.session = session.clone();
    let push = learner
        .push_rollouts(with_token(tokio_stream::iter(vec![fragment]), token))
        .await
        .map(drop);
    let watch = learner
        .watch_checkpoints(with_token(
            WatchRequest {
                actor_id: id.into(),
                slot: 0,
                session,
            },
            token,
        ))
        .await
        .map(drop);
    let status = learner
        .status(with_token(StatusRequest {}, token))
        .await
        .map(drop);
    let act = policy
        .act(with_token(
            ActRequest {
                batch: 1,
                observations: vec![0.0; 28],
                deterministic: true,
                seed: 0,
            },
            token,
        ))
        .await
        .map(drop);
    let describe = policy
        .describe(with_token(DescribeRequest {}, token))
        .await
        .map(drop);
    // An empty request: refused as invalid by a handler that is reached.
    let evaluate = evaluator
        .evaluate(with_token(EvaluateRequest::default(), token))
        .await
        .map(drop);
    let mut reflection = ServerReflectionClient::new(servers.learner.clone());
    let ask = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let reflect = match reflection
        .server_reflection_info(with_token(tokio_stream::iter(vec![ask]), token))
        .await
    {
        Ok(mut answers) => answers.get_mut().message().await.map(drop),
        Err(e) => Err(e),
    };
    [
        get_job, push, watch, status, act, describe, evaluate, reflect,
    ]
    .into_iter()
    .map(code)
    .collect()
}

#[test]
fn each_role_token_makes_its_calls_only_and_ids_stay_with_their_credential() {
    let dir = temp_dir("roles-tokens");
    let certs = dev_certs(&dir);
    let file = |name: &str| certs.join(name).to_str().unwrap().to_string();
    let secret = |role: &str| {
        std::fs::read_to_string(certs.join(token_file(role)))
            .unwrap()
            .trim()
            .to_string()
    };
    let mut credentials = vec!["--token-file".to_string(), file("token")];
    for role in &ROLES[..4] {
        credentials.push("--role-token".into());
        credentials.push(format!("{role}={}", file(&token_file(role))));
    }
    let with = |args: &[&str]| -> Vec<String> {
        args.iter()
            .map(|s| s.to_string())
            .chain(credentials.iter().cloned())
            .collect()
    };
    let start = |args: Vec<String>| {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        start_service(&args)
    };
    let credential_args: Vec<&str> = credentials.iter().map(String::as_str).collect();
    let job = common::short_job(&dir, "roles", 2048);
    let learner = common::start_learner_service(&job, &credential_args);
    let checkpoint = common::save_victim_in(&dir);
    let policy = common::start_policy_service(&checkpoint, &credential_args);
    let evaluator = start(with(&[
        "evaluator",
        "--listen",
        "127.0.0.1:0",
        "--allow-path",
        dir.to_str().unwrap(),
    ]));
    runtime().block_on(async {
        let servers = Servers {
            learner: channel(&learner.url).await,
            policy: channel(&policy.url).await,
            evaluator: channel(&evaluator.url).await,
        };
        let admin = secret("admin");
        let status = |servers: &Servers| {
            let mut l = LearnerServiceClient::new(servers.learner.clone());
            let admin = admin.clone();
            async move {
                let s = l
                    .status(with_token(StatusRequest {}, Some(&admin)))
                    .await
                    .unwrap()
                    .into_inner();
                (s.env_steps, s.stale_fragments, s.actors.len())
            }
        };
        for role in ROLES {
            let before = status(&servers).await;
            let codes = try_every_call(&servers, Some(&secret(role)), &format!("id-{role}")).await;
            for (call, code) in CALLS.iter().zip(&codes) {
                if allowed(role).contains(call) {
                    assert!(
                        !matches!(code, Code::PermissionDenied | Code::Unauthenticated),
                        "{role} may call {call}: {code:?}"
                    );
                } else {
                    assert_eq!(*code, Code::PermissionDenied, "{role} may not call {call}");
                }
            }
            if !allowed(role).contains(&"PushRollouts") && !allowed(role).contains(&"GetJob") {
                assert_eq!(
                    before,
                    status(&servers).await,
                    "{role}: refusals change nothing"
                );
            }
        }
        // No token, or an unknown one: unauthenticated everywhere.
        for token in [None, Some("0".repeat(64))] {
            let codes = try_every_call(&servers, token.as_deref(), "nobody").await;
            assert!(
                codes.iter().all(|c| *c == Code::Unauthenticated),
                "{codes:?}"
            );
        }
        // An id claimed with the actor token is refused under the admin's.
        let mut l = LearnerServiceClient::new(servers.learner.clone());
        let claim = |session: &str| GetJobRequest {
            actor_id: "id-actor".into(),
            session: session.into(),
        };
        let refused = l
            .get_job(with_token(claim("another-session"), Some(&admin)))
            .await
            .unwrap_err();
        assert_eq!(refused.code(), Code::PermissionDenied, "{refused:?}");
        assert!(
            refused.message().contains("another credential"),
            "{refused:?}"
        );
        l.get_job(with_token(
            claim("id-actor-session"),
            Some(&secret("actor")),
        ))
        .await
        .expect("the claiming credential keeps it");
    });
    // A real actor with the actor token trains the job to its end.
    let done = nudge(&[
        "actor",
        "--learner",
        &learner.url,
        "--envs",
        "4",
        "--token-file",
        &file("token-actor"),
    ]);
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    // `nudge status` works with the observer's token.
    let observed = nudge(&[
        "status",
        "--learner",
        &learner.url,
        "--json",
        "--token-file",
        &file("token-observer"),
    ]);
    let s: serde_json::Value = serde_json::from_slice(&observed.stdout).unwrap();
    assert_eq!(s["finished"], true, "{s}");
    drop((learner, policy, evaluator));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn client_certificates_name_their_roles() {
    let dir = temp_dir("roles-certificates");
    let certs = dev_certs(&dir);
    let file = |name: &str| certs.join(name).to_str().unwrap().to_string();
    let job = common::short_job(&dir, "roles", 2048);
    let learner = common::start_learner_service(
        &job,
        &[
            "--tls-cert",
            &file("learner.pem"),
            "--tls-key",
            &file("learner.key"),
            "--tls-client-ca",
            &file("ca.pem"),
        ],
    );
    let ca = std::fs::read(certs.join("ca.pem")).unwrap();
    let as_role = |role: &str| {
        let cert = std::fs::read(certs.join(format!("client-{role}.pem"))).unwrap();
        let key = std::fs::read(certs.join(format!("client-{role}.key"))).unwrap();
        let tls = ClientTlsConfig::new()
            .ca_certificate(Certificate::from_pem(&ca))
            .identity(Identity::from_pem(cert, key));
        Endpoint::from_shared(learner.url.clone())
            .unwrap()
            .tls_config(tls)
            .unwrap()
    };
    runtime().block_on(async {
        let get_job = GetJobRequest {
            actor_id: "certified".into(),
            session: "s".into(),
        };
        let mut observer = LearnerServiceClient::new(as_role("observer").connect().await.unwrap());
        observer
            .status(StatusRequest {})
            .await
            .expect("observer reads status");
        let refused = observer.get_job(get_job.clone()).await.unwrap_err();
        assert_eq!(refused.code(), Code::PermissionDenied, "{refused:?}");
        let mut actor = LearnerServiceClient::new(as_role("actor").connect().await.unwrap());
        actor.get_job(get_job).await.expect("actor gets the job");
        let refused = actor.status(StatusRequest {}).await.unwrap_err();
        assert_eq!(refused.code(), Code::PermissionDenied, "{refused:?}");
    });
    // Server certificates are for servers only: the learner's own one
    // does not make a client.
    let stranger = nudge(&[
        "status",
        "--learner",
        &learner.url,
        "--tls-ca",
        &file("ca.pem"),
        "--tls-cert",
        &file("learner.pem"),
        "--tls-key",
        &file("learner.key"),
    ]);
    assert_eq!(stranger.status.code(), Some(1));
    // A policy server follows the learner with its role's certificate
    // (it says where it listens once it has the first checkpoint).
    let policy = start_service(&[
        "policy-server",
        "--follow-learner",
        &learner.url,
        "--tls-ca",
        &file("ca.pem"),
        "--learner-tls-cert",
        &file("client-policy-server.pem"),
        "--learner-tls-key",
        &file("client-policy-server.key"),
        "--listen",
        "127.0.0.1:0",
    ]);
    let described = nudge(&["health", "--server", &policy.url]);
    assert!(described.status.success());
    // And an actor trains with the actor's certificate.
    let done = nudge(&[
        "actor",
        "--learner",
        &learner.url,
        "--envs",
        "4",
        "--tls-ca",
        &file("ca.pem"),
        "--tls-cert",
        &file("client-actor.pem"),
        "--tls-key",
        &file("client-actor.key"),
    ]);
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    drop((learner, policy));
    std::fs::remove_dir_all(&dir).ok();
}
