//! Roles: what each credential may call, and the gate that checks it in
//! front of every nudge service.
//!
//! A server knows its clients by bearer tokens (one file per role, and
//! `--token-file` for `admin`) and, with `--tls-client-ca`, by client
//! certificates whose subject's organisational units name roles
//! (`OU=actor`; `nudge certs` issues one per role). A call's roles are its
//! token's; its certificate's, when it has no token to show; and the roles
//! both name, when it shows both, so that neither credential alone can
//! widen the other. [`ROLE_TABLE`] is the one list of what each role may
//! call; anything it does not name is refused with `PERMISSION_DENIED`
//! before the call reaches its handler, so a refused call changes nothing.
//! A server with neither tokens nor a client CA admits everyone (and
//! refuses to listen beyond loopback unless told `--insecure`). The gRPC
//! health service is never gated: probes carry no credentials.
//!
//! An admitted call carries its [`Principal`] (roles and an identity that
//! names the credential, never its secret) in its request's extensions,
//! which is how the learner binds an actor id to the credential that
//! claimed it.

use std::convert::Infallible;
use std::sync::Arc;
use std::task::{Context, Poll};

use futures_util::future::{Either, Ready, ready};
use sha2::{Digest, Sha256};
use tonic::Status;
use tonic::body::Body;
use tonic::codegen::Service;
use tonic::codegen::http;
use tonic::server::NamedService;

use crate::certificate_fields;
use crate::token_source::TokenSource;

/// What a credential is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Role {
    /// Steps environments: fetches the job, pushes rollouts, follows
    /// checkpoints, queries the policy server.
    Actor,
    /// Follows the learner's checkpoints to serve them.
    PolicyServer,
    /// Asks for evaluations and queries policies.
    EvaluationClient,
    /// Reads the learner's status and the services' descriptions.
    Observer,
    /// Everything.
    Admin,
}

/// Every role, in the order the docs list them.
pub const ROLES: [Role; 5] = [
    Role::Actor,
    Role::PolicyServer,
    Role::EvaluationClient,
    Role::Observer,
    Role::Admin,
];

const GET_JOB: &str = "/nudge.v1.LearnerService/GetJob";
const PUSH_ROLLOUTS: &str = "/nudge.v1.LearnerService/PushRollouts";
const WATCH_CHECKPOINTS: &str = "/nudge.v1.LearnerService/WatchCheckpoints";
const STATUS: &str = "/nudge.v1.LearnerService/Status";
const ACT: &str = "/nudge.v1.PolicyService/Act";
const DESCRIBE: &str = "/nudge.v1.PolicyService/Describe";
const EVALUATE: &str = "/nudge.v1.EvaluationService/Evaluate";
const REFLECTION_V1: &str = "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo";
const REFLECTION_V1ALPHA: &str = "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo";

/// Every call a nudge server answers behind the gate (health is not
/// gated), for the docs and the tests that try each role on each.
pub const GATED_CALLS: [&str; 9] = [
    GET_JOB,
    PUSH_ROLLOUTS,
    WATCH_CHECKPOINTS,
    STATUS,
    ACT,
    DESCRIBE,
    EVALUATE,
    REFLECTION_V1,
    REFLECTION_V1ALPHA,
];

/// The calls each role may make; `admin` may make every call. The roles
/// table in docs/services.md prints this table.
pub const ROLE_TABLE: [(Role, &[&str]); 5] = [
    (
        Role::Actor,
        &[GET_JOB, PUSH_ROLLOUTS, WATCH_CHECKPOINTS, ACT, DESCRIBE],
    ),
    (Role::PolicyServer, &[GET_JOB, DESCRIBE, WATCH_CHECKPOINTS]),
    (Role::EvaluationClient, &[EVALUATE, ACT, DESCRIBE]),
    (Role::Observer, &[STATUS, REFLECTION_V1, REFLECTION_V1ALPHA]),
    (Role::Admin, &GATED_CALLS),
];

impl Role {
    /// The role's name in flags, certificates and docs.
    pub fn name(self) -> &'static str {
        match self {
            Role::Actor => "actor",
            Role::PolicyServer => "policy-server",
            Role::EvaluationClient => "evaluation-client",
            Role::Observer => "observer",
            Role::Admin => "admin",
        }
    }

    /// The role a name names.
    pub fn parse(name: &str) -> Option<Role> {
        ROLES.into_iter().find(|r| r.name() == name)
    }

    fn bit(self) -> u8 {
        1 << (self as u8)
    }

    /// Whether this role may make `call` (a gRPC path,
    /// `/package.Service/Method`). Admin may also make calls the table
    /// does not list (the server answers `UNIMPLEMENTED`).
    pub fn may_call(self, call: &str) -> bool {
        self == Role::Admin
            || ROLE_TABLE
                .iter()
                .any(|(role, calls)| *role == self && calls.contains(&call))
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A set of roles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Roles(u8);

impl Roles {
    /// Every role (a server without credentials).
    pub const ALL: Roles = Roles(0b1_1111);

    fn with(self, role: Role) -> Roles {
        Roles(self.0 | role.bit())
    }

    /// Whether the set holds `role`.
    pub fn contains(self, role: Role) -> bool {
        self.0 & role.bit() != 0
    }

    fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The roles both sets name, admin standing for every role.
    fn both(self, other: Roles) -> Roles {
        if self.contains(Role::Admin) {
            other
        } else if other.contains(Role::Admin) {
            self
        } else {
            Roles(self.0 & other.0)
        }
    }

    /// Whether any role in the set may make `call`.
    pub fn may_call(self, call: &str) -> bool {
        ROLES
            .into_iter()
            .any(|r| self.contains(r) && r.may_call(call))
    }

    fn names(self) -> String {
        let names: Vec<&str> = ROLES
            .into_iter()
            .filter(|r| self.contains(*r))
            .map(Role::name)
            .collect();
        if names.is_empty() {
            "no role".to_string()
        } else {
            names.join("+")
        }
    }
}

/// Who made an admitted call: its roles, and an identity naming the
/// credential (which token file, which certificate by fingerprint; empty
/// on a server without credentials), never its secret.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Principal {
    pub roles: Roles,
    pub identity: String,
}

impl Principal {
    /// The principal of a request (empty when it came through no gate:
    /// the embedded path, tests that call handlers directly).
    pub fn of(extensions: &tonic::Extensions) -> Principal {
        extensions.get::<Principal>().cloned().unwrap_or_default()
    }
}

/// The credentials a server admits, and what each may do.
#[derive(Debug, Default)]
pub struct Credentials {
    /// Each token and its role (`--token-file` is `admin`).
    pub tokens: Vec<(Role, Arc<TokenSource>)>,
    /// Whether client certificates are required (and so name roles).
    pub certificates: bool,
}

impl Credentials {
    /// Whether the server admits everyone.
    pub fn open(&self) -> bool {
        self.tokens.is_empty() && !self.certificates
    }

    /// The principal making `call` with the `authorization` header
    /// `presented` and the TLS client certificate `leaf` (DER), or the
    /// refusal.
    pub fn admit(
        &self,
        call: &str,
        presented: Option<&[u8]>,
        leaf: Option<&[u8]>,
    ) -> Result<Principal, Status> {
        if self.open() {
            return Ok(Principal {
                roles: Roles::ALL,
                identity: String::new(),
            });
        }
        let mut identity = Vec::new();
        let by_token = if self.tokens.is_empty() {
            None
        } else {
            // Every token is compared, whatever an earlier one says: the
            // time a refusal takes tells nothing about which came close.
            let mut roles = Roles::default();
            let mut which = None;
            for (index, (role, token)) in self.tokens.iter().enumerate() {
                if token.admits(presented) {
                    roles = roles.with(*role);
                    which.get_or_insert(index);
                }
            }
            let Some(index) = which else {
                // One message whether the header is missing or wrong.
                return Err(Status::unauthenticated(
                    "this server needs a bearer token (authorization: Bearer <token>; --token-file)",
                ));
            };
            identity.push(format!("token {} #{index}", roles.names()));
            Some(roles)
        };
        let by_certificate = match (self.certificates, leaf) {
            (true, Some(der)) => {
                let roles = certificate_fields::subject_units(der)
                    .iter()
                    .filter_map(|unit| Role::parse(unit))
                    .fold(Roles::default(), Roles::with);
                let fingerprint: [u8; 32] = Sha256::digest(der).into();
                let short: String = fingerprint[..8]
                    .iter()
                    .map(|b| format!("{b:02x}"))
                    .collect();
                identity.push(format!("certificate {short}"));
                (!roles.is_empty()).then_some(roles)
            }
            _ => None,
        };
        let roles = match (by_token, by_certificate) {
            (Some(token), Some(certificate)) => token.both(certificate),
            (Some(token), None) => token,
            (None, Some(certificate)) => certificate,
            (None, None) => {
                return Err(Status::permission_denied(
                    "the client certificate names no nudge role (its subject's OU: actor, \
                     policy-server, evaluation-client, observer or admin; `nudge certs` issues them)",
                ));
            }
        };
        if !roles.may_call(call) {
            return Err(Status::permission_denied(format!(
                "{call}: not allowed for this credential ({}); see docs/services.md's roles table",
                roles.names()
            )));
        }
        Ok(Principal {
            roles,
            identity: identity.join(", "),
        })
    }
}

/// A service behind the gate: every call is admitted by its credentials
/// ([`Credentials::admit`]) or answered with the refusal; an admitted call
/// marks its connection as one of use (`connections`) and carries its
/// [`Principal`]. Without credentials (`None`: the health service) every
/// call is admitted and marked.
#[derive(Clone, Debug)]
pub struct Gated<S> {
    inner: S,
    credentials: Option<Arc<Credentials>>,
}

impl<S> Gated<S> {
    /// `inner` behind `credentials`.
    pub fn new(inner: S, credentials: Arc<Credentials>) -> Self {
        Gated {
            inner,
            credentials: Some(credentials),
        }
    }

    /// `inner` open to every call (health).
    pub fn open(inner: S) -> Self {
        Gated {
            inner,
            credentials: None,
        }
    }
}

impl<S: NamedService> NamedService for Gated<S> {
    const NAME: &'static str = S::NAME;
}

/// The DER of the TLS client certificate a request came with, if any.
fn client_certificate(extensions: &http::Extensions) -> Option<Vec<u8>> {
    let info = extensions.get::<crate::server_tls::ConnectionInfo>()?;
    let certificates = info.peer_certificates.as_ref()?;
    certificates.first().map(|c| c.as_ref().to_vec())
}

impl<S> Service<http::Request<Body>> for Gated<S>
where
    S: Service<http::Request<Body>, Response = http::Response<Body>, Error = Infallible>,
{
    type Response = http::Response<Body>;
    type Error = Infallible;
    type Future = Either<S::Future, Ready<Result<http::Response<Body>, Infallible>>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, mut request: http::Request<Body>) -> Self::Future {
        if let Some(credentials) = &self.credentials {
            let presented = request.headers().get("authorization").map(|v| v.as_bytes());
            let leaf = if credentials.certificates {
                client_certificate(request.extensions())
            } else {
                None
            };
            match credentials.admit(request.uri().path(), presented, leaf.as_deref()) {
                Ok(principal) => {
                    request.extensions_mut().insert(principal);
                }
                Err(refusal) => return Either::Right(ready(Ok(refusal.into_http()))),
            }
        }
        crate::connections::mark_first_request(request.extensions());
        Either::Left(self.inner.call(request))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::security::Token;

    fn header(token: &str) -> Vec<u8> {
        format!("Bearer {token}").into_bytes()
    }

    fn credentials(tokens: &[(Role, &str)], certificates: bool) -> Credentials {
        Credentials {
            tokens: tokens
                .iter()
                .map(|(role, token)| {
                    let token = Token::new(token).unwrap();
                    (*role, Arc::new(TokenSource::fixed(token)))
                })
                .collect(),
            certificates,
        }
    }

    fn client_certificate_with_unit(unit: Option<&str>) -> Vec<u8> {
        let mut params = rcgen::CertificateParams::new(vec!["client".to_string()]).unwrap();
        if let Some(unit) = unit {
            params
                .distinguished_name
                .push(rcgen::DnType::OrganizationalUnitName, unit);
        }
        let key = rcgen::KeyPair::generate().unwrap();
        params.self_signed(&key).unwrap().der().to_vec()
    }

    /// Each role's token may make exactly the calls the table gives it.
    #[test]
    fn each_token_may_make_its_roles_calls_only() {
        let tokens: Vec<(Role, String)> = ROLES
            .into_iter()
            .map(|r| (r, format!("token-of-{r}")))
            .collect();
        let pairs: Vec<(Role, &str)> = tokens.iter().map(|(r, t)| (*r, t.as_str())).collect();
        let gate = credentials(&pairs, false);
        let expected: [(Role, &[&str]); 5] = [
            (
                Role::Actor,
                &[GET_JOB, PUSH_ROLLOUTS, WATCH_CHECKPOINTS, ACT, DESCRIBE],
            ),
            (Role::PolicyServer, &[GET_JOB, WATCH_CHECKPOINTS, DESCRIBE]),
            (Role::EvaluationClient, &[EVALUATE, ACT, DESCRIBE]),
            (Role::Observer, &[STATUS, REFLECTION_V1, REFLECTION_V1ALPHA]),
            (Role::Admin, &GATED_CALLS),
        ];
        for (role, allowed) in expected {
            let presented = header(&format!("token-of-{role}"));
            for call in GATED_CALLS {
                let answer = gate.admit(call, Some(&presented), None);
                if allowed.contains(&call) {
                    let principal = answer.unwrap_or_else(|e| panic!("{role} {call}: {e:?}"));
                    assert!(principal.roles.contains(role));
                    assert!(!principal.identity.contains("token-of"), "no secret");
                } else {
                    let refusal = answer.expect_err(call);
                    assert_eq!(
                        refusal.code(),
                        tonic::Code::PermissionDenied,
                        "{role} {call}"
                    );
                }
            }
        }
        for bad in [None, Some(header("token-of-nobody"))] {
            let refusal = gate.admit(STATUS, bad.as_deref(), None).unwrap_err();
            assert_eq!(refusal.code(), tonic::Code::Unauthenticated);
        }
    }

    /// A certificate's OU names its roles; with a token too, only what
    /// both allow; a certificate naming no role needs a token.
    #[test]
    fn certificates_name_roles_and_never_widen_a_token() {
        let observer = client_certificate_with_unit(Some("observer"));
        let actor = client_certificate_with_unit(Some("actor"));
        let plain = client_certificate_with_unit(None);
        let by_certificate = credentials(&[], true);
        assert!(by_certificate.admit(STATUS, None, Some(&observer)).is_ok());
        let refusal = by_certificate
            .admit(PUSH_ROLLOUTS, None, Some(&observer))
            .unwrap_err();
        assert_eq!(refusal.code(), tonic::Code::PermissionDenied);
        assert!(
            by_certificate
                .admit(PUSH_ROLLOUTS, None, Some(&actor))
                .is_ok()
        );
        let refusal = by_certificate
            .admit(STATUS, None, Some(&plain))
            .unwrap_err();
        assert!(
            refusal.message().contains("names no nudge role"),
            "{refusal:?}"
        );

        let both = credentials(&[(Role::Admin, "admin-token")], true);
        let admin = header("admin-token");
        // An admin token through an observer certificate is an observer.
        let answer = both.admit(STATUS, Some(&admin), Some(&observer));
        assert!(answer.is_ok(), "{answer:?}");
        let refusal = both
            .admit(PUSH_ROLLOUTS, Some(&admin), Some(&observer))
            .unwrap_err();
        assert_eq!(refusal.code(), tonic::Code::PermissionDenied);
        // A certificate naming no role leaves the token's.
        let principal = both
            .admit(PUSH_ROLLOUTS, Some(&admin), Some(&plain))
            .unwrap();
        assert!(principal.identity.contains("certificate"));
        // An actor certificate with an observer token: nothing both name.
        let mixed = credentials(&[(Role::Observer, "observer-token")], true);
        let refusal = mixed
            .admit(STATUS, Some(&header("observer-token")), Some(&actor))
            .unwrap_err();
        assert_eq!(refusal.code(), tonic::Code::PermissionDenied);
    }

    #[test]
    fn without_credentials_everyone_may_call_everything() {
        let open = Credentials::default();
        for call in GATED_CALLS {
            assert_eq!(open.admit(call, None, None).unwrap().roles, Roles::ALL);
        }
        assert_eq!(Role::parse("policy-server"), Some(Role::PolicyServer));
        assert_eq!(Role::parse("root"), None);
    }
}
