//! Flags that secure and observe the services: TLS, tokens, metrics, and
//! `nudge certs`. Secrets are named by file, never given on the command
//! line (argv is visible to every user of the machine).

use std::path::PathBuf;

use clap::Args;
use clap::builder::TypedValueParser as _;
use nudge_service::security::{ClientFiles, ServerFiles};

/// A server's TLS identity and token.
#[derive(Debug, Args, Clone, Default)]
pub struct ServerTlsArgs {
    /// Serve TLS with this PEM certificate (chain) [with --tls-key].
    #[arg(long, value_name = "FILE.pem")]
    pub tls_cert: Option<PathBuf>,
    /// The certificate's PEM private key.
    #[arg(long, value_name = "FILE.key", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Require client certificates signed by this PEM CA (mutual TLS).
    #[arg(long, value_name = "FILE.pem", requires = "tls_cert")]
    pub tls_client_ca: Option<PathBuf>,
    /// Require `authorization: Bearer <token>` on every nudge call (and
    /// reflection; health stays open); the token is this file's content,
    /// and it may make every call (the admin role).
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
    /// Admit the token in FILE for ROLE's calls only (actor,
    /// policy-server, evaluation-client, observer, admin; see the roles
    /// table in docs/services.md); repeat for each role.
    #[arg(long = "role-token", value_name = "ROLE=FILE", value_parser = role_token)]
    pub role_tokens: Vec<(nudge_service::roles::Role, PathBuf)>,
    /// Serve a non-loopback address without TLS and a token anyway
    /// (refused otherwise): for a private network you trust.
    #[arg(long)]
    pub insecure: bool,
}

impl ServerTlsArgs {
    /// The files, for `ServerSecurity::from_files`.
    pub fn files(&self) -> ServerFiles {
        ServerFiles {
            tls_cert: self.tls_cert.clone(),
            tls_key: self.tls_key.clone(),
            tls_client_ca: self.tls_client_ca.clone(),
            token_file: self.token_file.clone(),
            role_tokens: self.role_tokens.clone(),
        }
    }
}

/// Parses `--role-token ROLE=FILE`.
fn role_token(text: &str) -> Result<(nudge_service::roles::Role, PathBuf), String> {
    let names = || nudge_service::roles::ROLES.map(|r| r.name()).join(", ");
    let (role, file) = text
        .split_once('=')
        .ok_or_else(|| format!("expected ROLE=FILE (ROLE: {})", names()))?;
    let role = nudge_service::roles::Role::parse(role)
        .ok_or_else(|| format!("unknown role {role:?} (roles: {})", names()))?;
    if file.is_empty() {
        return Err("expected ROLE=FILE: the file is missing".to_string());
    }
    Ok((role, PathBuf::from(file)))
}

/// How many connections a server holds, and how long one may stay open
/// before it carries an admitted call.
#[derive(Debug, Args, Clone, Default)]
pub struct ConnectionArgs {
    /// Most connections held at once (beyond them a connection is closed
    /// as soon as accepted) [default: 512, lowered to leave 64 of the
    /// process's open-file limit free]. The metrics port has its own.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1_000_000).map(|v| v as usize))]
    pub max_connections: Option<usize>,
    /// Seconds a connection may stay open without an admitted call (or a
    /// health check) before it is closed: a TLS handshake, an HTTP/2
    /// preface, a token must all come within it.
    #[arg(long, value_name = "SECONDS", default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=3600))]
    pub first_request_timeout: u64,
}

impl ConnectionArgs {
    /// The bounds these flags give.
    pub fn limits(&self) -> nudge_service::connections::ConnectionLimits {
        let default = nudge_service::connections::ConnectionLimits::default();
        nudge_service::connections::ConnectionLimits {
            max_connections: self.max_connections.unwrap_or(default.max_connections),
            first_request_timeout: std::time::Duration::from_secs(self.first_request_timeout),
        }
    }
}

/// How a client reaches TLS servers and proves who it is.
#[derive(Debug, Args, Clone, Default)]
pub struct ClientTlsArgs {
    /// Connect with TLS, trusting servers signed by this PEM CA (URLs must
    /// then be https://).
    #[arg(long, value_name = "FILE.pem")]
    pub tls_ca: Option<PathBuf>,
    /// A PEM client certificate, for servers that require one [with --tls-key].
    #[arg(long, value_name = "FILE.pem", requires = "tls_ca")]
    pub tls_cert: Option<PathBuf>,
    /// The client certificate's PEM private key.
    #[arg(long, value_name = "FILE.key", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// The name the servers' certificates must carry, when it is not the
    /// URL's host.
    #[arg(long, value_name = "NAME", requires = "tls_ca")]
    pub tls_domain: Option<String>,
    /// Send `authorization: Bearer <token>`; the token is this file's content.
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
}

impl ClientTlsArgs {
    /// The files, for `ClientSecurity::from_files`.
    pub fn files(&self) -> ClientFiles {
        ClientFiles {
            tls_ca: self.tls_ca.clone(),
            tls_cert: self.tls_cert.clone(),
            tls_key: self.tls_key.clone(),
            tls_domain: self.tls_domain.clone(),
            token_file: self.token_file.clone(),
        }
    }
}

/// Where a role serves its Prometheus metrics.
#[derive(Debug, Args, Clone, Default)]
pub struct MetricsArgs {
    /// Serve /metrics (Prometheus text), /livez and /readyz over plain
    /// HTTP on this address (e.g. 0.0.0.0:9090) [default: off].
    #[arg(long, value_name = "ADDR")]
    pub metrics_listen: Option<String>,
}

#[derive(Debug, Args)]
pub struct CertsArgs {
    /// Folder for ca.pem, HOST.pem/HOST.key per server name,
    /// client-ROLE.pem/.key and a random token per role (token: admin,
    /// token-ROLE) (keys and tokens mode 0600).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Server names, comma-separated. Each name gets a certificate; IP
    /// addresses and `localhost` are added to every certificate instead,
    /// so any server is reachable as 127.0.0.1.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "learner,policy-server,evaluator,localhost,127.0.0.1"
    )]
    pub hosts: Vec<String>,
    /// DNS domains, comma-separated: each server certificate also names
    /// its server under each (`--domains nudge.svc,nudge.svc.cluster.local`
    /// gives `learner` the names `learner.nudge.svc` and
    /// `learner.nudge.svc.cluster.local`, as Kubernetes resolves a service).
    #[arg(long, value_delimiter = ',')]
    pub domains: Vec<String>,
    /// Days the certificates are valid.
    #[arg(long, default_value_t = 365, value_parser = clap::value_parser!(u32).range(1..=3650))]
    pub days: u32,
    /// Replace files already in DIR.
    #[arg(long)]
    pub force: bool,
}
