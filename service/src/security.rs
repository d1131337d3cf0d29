//! Who may talk to a nudge server, and how a client proves it: TLS
//! (optionally mutual, with client certificates) and bearer tokens.
//!
//! Both are read from files named on the command line, never from argv
//! itself, and neither is ever printed: [`Token`]'s `Debug` says
//! "redacted". A server with tokens answers every `nudge.v1` call (and
//! reflection) without a known `authorization: Bearer <token>` header
//! with `UNAUTHENTICATED`, and a call its credential's role does not allow
//! with `PERMISSION_DENIED`, before the call reaches its handler
//! (`roles`), so a refused call changes nothing. The gRPC health service
//! stays open: probes carry no token.
//!
//! The token check hashes the presented token and compares SHA-256
//! digests byte by byte without an early exit, so the time it takes says
//! nothing about how much of a guess was right.
//!
//! Secret files are read with a cap whatever their size claims (a device
//! such as `/dev/zero` claims 0 bytes), and a token file or private key
//! that group or others may read is taken with a warning, not refused
//! (Kubernetes mounts Secrets 0644 unless `defaultMode` says otherwise).
//! A token sent in plaintext (`http://`) to a host that is not this
//! machine's loopback is warned about once per process, and a server whose
//! certificate has expired says so when it starts.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Once};
use std::time::Duration;

use sha2::{Digest, Sha256};
use tonic::metadata::{Ascii, MetadataValue};
use tonic::service::Interceptor;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint, Identity};
use tonic::{Request, Status};

use super::KEEPALIVE;
use crate::certificate_fields;
use crate::error::{ServiceError, invalid, io};
use crate::roles::{Credentials, Role};
use crate::server_tls::{ServerTls, TlsFiles};
use crate::token_source::TokenSource;

/// Installs rustls's ring provider as the process default, once. tonic
/// names ring itself, but a dependency that enables another provider would
/// otherwise leave rustls unable to choose, and the first handshake would
/// panic.
pub fn install_crypto_provider() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Err: a provider is installed already (ours, by an earlier call).
        // rustls deprecates ring's provider for lacking post-quantum key
        // exchange (only aws-lc has it); ring builds with nothing but a C
        // compiler, which is why nudge uses it.
        #[allow(deprecated)]
        let provider = rustls::crypto::ring::default_provider();
        let _ = provider.install_default();
    });
}

/// Longest token file the servers and clients read.
const MAX_TOKEN_BYTES: u64 = 4096;
/// Longest PEM file (certificate chain, key, CA) the servers and clients
/// read.
const MAX_PEM_BYTES: u64 = 1 << 20;

/// Reads `path` (named `what` in errors) up to `cap` bytes: a file with
/// more is refused without reading past the cap, whatever its metadata
/// says its size is.
fn read_capped(path: &Path, cap: u64, what: &str) -> Result<Vec<u8>, ServiceError> {
    let shown = path.display();
    let file = std::fs::File::open(path).map_err(io(format!("{what} {shown}")))?;
    let mut bytes = Vec::new();
    file.take(cap + 1)
        .read_to_end(&mut bytes)
        .map_err(io(format!("{what} {shown}")))?;
    if bytes.len() as u64 > cap {
        return Err(invalid(format!(
            "{what} {shown}: more than {cap} bytes; not a {what}"
        )));
    }
    Ok(bytes)
}

/// Warns when a secret file (`what`: "token file", "--tls-key") may be read
/// by group or others; the content is never logged.
fn warn_if_readable_by_others(path: &Path, what: &str) {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        if let Ok(metadata) = std::fs::metadata(path) {
            let mode = metadata.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                tracing::warn!(
                    "{what} {} is readable by group or others (mode {mode:03o}): chmod 600 it \
                     (a Kubernetes Secret: set defaultMode: 0400)",
                    path.display()
                );
            }
        }
    }
}

/// A shared secret: its header value for clients, its digest for servers.
#[derive(Clone)]
pub struct Token {
    header: MetadataValue<Ascii>,
    digest: [u8; 32],
}

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(redacted)")
    }
}

impl Token {
    /// Reads a token file: printable ASCII without spaces, surrounding
    /// whitespace (a trailing newline) ignored. The error names the file,
    /// never its content.
    pub fn from_file(path: &Path) -> Result<Self, ServiceError> {
        let token = Self::read(path)?;
        warn_if_readable_by_others(path, "token file");
        Ok(token)
    }

    /// [`Token::from_file`] without the warning about its mode (what a
    /// reload reads).
    pub(crate) fn read(path: &Path) -> Result<Self, ServiceError> {
        let shown = path.display();
        let text = read_capped(path, MAX_TOKEN_BYTES, "token file").map_err(|_| {
            invalid(format!(
                "token file {shown}: unreadable, or more than {MAX_TOKEN_BYTES} bytes (a token has at most {MAX_TOKEN_BYTES})"
            ))
        })?;
        let text = String::from_utf8(text).map_err(|_| {
            invalid(format!(
                "token file {shown}: not text (printable ASCII expected)"
            ))
        })?;
        Self::new(text.trim()).map_err(|e| invalid(format!("token file {shown}: {e}")))
    }

    /// A token from its text.
    pub fn new(token: &str) -> Result<Self, ServiceError> {
        if token.is_empty() {
            return Err(invalid("the token is empty"));
        }
        if !token.bytes().all(|b| b.is_ascii_graphic()) {
            return Err(invalid("a token is printable ASCII without spaces"));
        }
        let header = format!("Bearer {token}")
            .parse()
            .map_err(|_| invalid("the token cannot be sent as a header"))?;
        Ok(Token {
            header,
            digest: Sha256::digest(token.as_bytes()).into(),
        })
    }

    /// Whether two tokens are the same secret.
    pub(crate) fn same_as(&self, other: &Token) -> bool {
        self.digest == other.digest
    }

    /// The `authorization` header value that carries it.
    pub(crate) fn header(&self) -> &MetadataValue<Ascii> {
        &self.header
    }

    /// Whether an `authorization` header value carries this token.
    pub(crate) fn admits(&self, presented: Option<&[u8]>) -> bool {
        let token = presented
            .and_then(|h| h.strip_prefix(b"Bearer "))
            .unwrap_or(b"");
        let digest: [u8; 32] = Sha256::digest(token).into();
        // No early exit: every byte is compared whatever the first differ.
        let difference = digest
            .iter()
            .zip(self.digest.iter())
            .fold(0u8, |acc, (a, b)| acc | (a ^ b));
        difference == 0 && !token.is_empty()
    }
}

/// A server's TLS identity and the credentials it admits, from the files
/// its flags name.
#[derive(Clone, Debug, Default)]
pub struct ServerSecurity {
    tls: Option<Arc<ServerTls>>,
    credentials: Arc<Credentials>,
}

/// The files a server's security comes from (its command-line flags).
#[derive(Clone, Debug, Default)]
pub struct ServerFiles {
    /// PEM certificate chain (`--tls-cert`).
    pub tls_cert: Option<PathBuf>,
    /// PEM private key (`--tls-key`).
    pub tls_key: Option<PathBuf>,
    /// PEM CA whose client certificates are required (`--tls-client-ca`).
    pub tls_client_ca: Option<PathBuf>,
    /// The `admin` bearer token (`--token-file`).
    pub token_file: Option<PathBuf>,
    /// Each role's bearer token (`--role-token ROLE=FILE`).
    pub role_tokens: Vec<(Role, PathBuf)>,
}

/// Reads a PEM file named by `flag` (capped), refusing what is not PEM.
pub(crate) fn read_pem(path: &Path, flag: &str) -> Result<Vec<u8>, ServiceError> {
    let bytes = read_capped(path, MAX_PEM_BYTES, flag)?;
    if !bytes.starts_with(b"-----BEGIN") && !String::from_utf8_lossy(&bytes).contains("-----BEGIN")
    {
        return Err(invalid(format!(
            "{flag} {}: not a PEM file",
            path.display()
        )));
    }
    Ok(bytes)
}

impl ServerSecurity {
    /// Plaintext, no token.
    pub fn open() -> Self {
        Self::default()
    }

    /// Reads the files; every mistake is a one-line error naming the flag.
    pub fn from_files(files: &ServerFiles) -> Result<Self, ServiceError> {
        install_crypto_provider();
        let tls = match (&files.tls_cert, &files.tls_key) {
            (Some(cert), Some(key)) => {
                warn_if_readable_by_others(key, "--tls-key");
                warn_if_expired(cert, &read_pem(cert, "--tls-cert")?);
                // Built once now, so a bad certificate or key fails at
                // start-up with its flag's name; followed from then on.
                Some(Arc::new(ServerTls::from_files(TlsFiles {
                    cert: cert.clone(),
                    key: key.clone(),
                    client_ca: files.tls_client_ca.clone(),
                })?))
            }
            (None, None) if files.tls_client_ca.is_some() => {
                return Err(invalid("--tls-client-ca needs --tls-cert and --tls-key"));
            }
            (None, None) => None,
            _ => return Err(invalid("give both --tls-cert and --tls-key")),
        };
        let mut tokens = Vec::new();
        if let Some(path) = &files.token_file {
            tokens.push((Role::Admin, Arc::new(TokenSource::from_file(path.clone())?)));
        }
        for (role, path) in &files.role_tokens {
            tokens.push((*role, Arc::new(TokenSource::from_file(path.clone())?)));
        }
        let credentials = Credentials {
            tokens,
            certificates: tls.is_some() && files.tls_client_ca.is_some(),
        };
        Ok(ServerSecurity {
            tls,
            credentials: Arc::new(credentials),
        })
    }

    /// Adds an `admin` token to these settings.
    pub fn with_token(self, token: Token) -> Self {
        self.with_role_token(Role::Admin, token)
    }

    /// Adds a token for `role` to these settings.
    pub fn with_role_token(mut self, role: Role, token: Token) -> Self {
        let mut credentials = Credentials {
            tokens: self.credentials.tokens.clone(),
            certificates: self.credentials.certificates,
        };
        credentials
            .tokens
            .push((role, Arc::new(TokenSource::fixed(token))));
        self.credentials = Arc::new(credentials);
        self
    }

    /// Whether the server speaks TLS.
    pub fn tls(&self) -> bool {
        self.tls.is_some()
    }

    /// Refuses to serve `listen` (a `host:port` to bind) beyond loopback
    /// without both TLS and a token, unless `insecure` says to: anyone
    /// who reaches such a server can push rollouts, read checkpoints and
    /// run evaluations. With `insecure`, serves with a WARN.
    pub fn check_exposure(
        &self,
        listen: &str,
        server: &str,
        insecure: bool,
    ) -> Result<(), ServiceError> {
        let credentials = !self.credentials.open();
        if is_loopback(listen) || (self.tls.is_some() && credentials) {
            return Ok(());
        }
        let missing = match (self.tls.is_some(), credentials) {
            (false, false) => "TLS and a token",
            (false, true) => "TLS (its token would cross the network in plaintext)",
            _ => "a token (or client certificates)",
        };
        if insecure {
            tracing::warn!(
                "the {server} listens on {listen} without {missing} (--insecure): anyone who reaches it may use it"
            );
            return Ok(());
        }
        Err(invalid(format!(
            "refusing to listen on {listen} without {missing}: anyone who reaches the {server} could push rollouts, read checkpoints and run evaluations. Give --tls-cert/--tls-key and --token-file, listen on 127.0.0.1, or pass --insecure to serve it so anyway"
        )))
    }

    /// The credentials the gate in front of the server's `nudge.v1`
    /// services and reflection admits (`roles`).
    pub fn credentials(&self) -> Arc<Credentials> {
        self.credentials.clone()
    }

    /// The server's TLS, which follows its files (`server_tls`), when set.
    pub(crate) fn server_tls(&self) -> Option<Arc<ServerTls>> {
        self.tls.clone()
    }
}

/// Warns when a server's certificate chain has expired: it serves, and
/// every client refuses the handshake.
fn warn_if_expired(path: &Path, chain: &[u8]) {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64);
    if let Some(not_after) = certificate_fields::chain_not_after(chain)
        && not_after < now
    {
        tracing::warn!(
            "--tls-cert {}: expired on {}: every client will refuse the handshake",
            path.display(),
            certificate_fields::date(not_after)
        );
    }
}

/// Whether `url`'s host is this machine's loopback (`localhost`, 127.x,
/// `[::1]`), where plaintext never crosses a network.
fn is_loopback(url: &str) -> bool {
    let rest = url.split("://").nth(1).unwrap_or(url);
    let authority = rest.split('/').next().unwrap_or("");
    let host = match authority.strip_prefix('[') {
        Some(v6) => v6.split(']').next().unwrap_or(""),
        None => authority.rsplit_once(':').map_or(authority, |(h, _)| h),
    };
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// The client side: adds the bearer token (if any) to every call.
#[derive(Clone, Debug, Default)]
pub struct Bearer {
    token: Option<Arc<TokenSource>>,
}

impl Interceptor for Bearer {
    fn call(&mut self, mut request: Request<()>) -> Result<Request<()>, Status> {
        if let Some(token) = &self.token {
            request
                .metadata_mut()
                .insert("authorization", token.current().header().clone());
        }
        Ok(request)
    }
}

/// A channel whose calls carry the client's token.
pub type AuthChannel = InterceptedService<Channel, Bearer>;

/// The files a client's security comes from (its command-line flags).
#[derive(Clone, Debug, Default)]
pub struct ClientFiles {
    /// PEM CA that signed the servers' certificates (`--tls-ca`).
    pub tls_ca: Option<PathBuf>,
    /// PEM client certificate, for servers that require one (`--tls-cert`).
    pub tls_cert: Option<PathBuf>,
    /// Its private key (`--tls-key`).
    pub tls_key: Option<PathBuf>,
    /// The name the servers' certificates must carry, when it is not the
    /// URL's host (`--tls-domain`).
    pub tls_domain: Option<String>,
    /// The bearer token (`--token-file`).
    pub token_file: Option<PathBuf>,
}

/// How a client reaches servers: TLS settings, token, keepalive.
#[derive(Clone, Debug, Default)]
pub struct ClientSecurity {
    tls: Option<ClientTlsConfig>,
    /// The TLS files, read again at each connection (a rotated CA or
    /// client certificate is used from the next one on).
    tls_files: Option<Arc<ClientFiles>>,
    token: Option<Arc<TokenSource>>,
    /// Whether the TLS settings carry a client certificate.
    client_certificate: bool,
}

impl ClientSecurity {
    /// Plaintext, no token.
    pub fn open() -> Self {
        Self::default()
    }

    /// Reads the files; every mistake is a one-line error naming the flag.
    pub fn from_files(files: &ClientFiles) -> Result<Self, ServiceError> {
        install_crypto_provider();
        if let (Some(_), Some(key)) = (&files.tls_ca, &files.tls_key) {
            warn_if_readable_by_others(key, "--tls-key");
        }
        let tls = Self::tls_config(files)?;
        let token = match &files.token_file {
            Some(path) => Some(Arc::new(TokenSource::from_file(path.clone())?)),
            None => None,
        };
        Ok(ClientSecurity {
            tls_files: tls.is_some().then(|| Arc::new(files.clone())),
            tls,
            token,
            client_certificate: files.tls_cert.is_some(),
        })
    }

    /// The TLS settings `files` give (none without `--tls-ca`).
    fn tls_config(files: &ClientFiles) -> Result<Option<ClientTlsConfig>, ServiceError> {
        let wants_tls =
            files.tls_cert.is_some() || files.tls_key.is_some() || files.tls_domain.is_some();
        let Some(ca) = &files.tls_ca else {
            if wants_tls {
                return Err(invalid(
                    "--tls-cert, --tls-key and --tls-domain need --tls-ca FILE",
                ));
            }
            return Ok(None);
        };
        let mut config =
            ClientTlsConfig::new().ca_certificate(Certificate::from_pem(read_pem(ca, "--tls-ca")?));
        match (&files.tls_cert, &files.tls_key) {
            (Some(cert), Some(key)) => {
                config = config.identity(Identity::from_pem(
                    read_pem(cert, "--tls-cert")?,
                    read_pem(key, "--tls-key")?,
                ));
            }
            (None, None) => {}
            _ => return Err(invalid("give both --tls-cert and --tls-key")),
        }
        if let Some(domain) = &files.tls_domain {
            config = config.domain_name(domain.clone());
        }
        Ok(Some(config))
    }

    /// The TLS settings for a new connection: the files as they are now,
    /// or, when they cannot be read, those read before (said at WARN).
    fn current_tls(&self) -> Option<ClientTlsConfig> {
        let files = self.tls_files.as_ref()?;
        match Self::tls_config(files) {
            Ok(Some(config)) => Some(config),
            Ok(None) => self.tls.clone(),
            Err(e) => {
                crate::warn_limited!("{e}; the TLS files read before are used");
                self.tls.clone()
            }
        }
    }

    /// Adds a token to these settings.
    pub fn with_token(mut self, token: Token) -> Self {
        self.token = Some(Arc::new(TokenSource::fixed(token)));
        self
    }

    /// Whether connections use TLS.
    pub fn tls(&self) -> bool {
        self.tls.is_some()
    }

    /// Checks that `url` suits these settings: `https://` with TLS,
    /// `http://` without. tonic would otherwise connect in plaintext to an
    /// `http://` URL without a word, TLS flags or not.
    pub fn check_url(&self, url: &str) -> Result<(), ServiceError> {
        let scheme = url.split("://").next().unwrap_or("");
        if scheme == "http" && self.token.is_some() && !is_loopback(url) {
            static WARNED: AtomicBool = AtomicBool::new(false);
            if !WARNED.swap(true, Ordering::Relaxed) {
                tracing::warn!(
                    "{url}: the bearer token goes in plaintext (http://): anyone on the path \
                     can read and replay it; use https:// with --tls-ca"
                );
            }
        }
        match (scheme, self.tls.is_some()) {
            ("http", true) => Err(invalid(format!(
                "{url}: TLS options given for an http:// URL (plaintext); use https://"
            ))),
            ("https", false) => Err(invalid(format!(
                "{url}: an https:// URL needs --tls-ca FILE"
            ))),
            ("http" | "https", _) => Ok(()),
            _ => Err(invalid(format!(
                "{url}: expected an http:// or https:// URL (http://host:port)"
            ))),
        }
    }

    /// An endpoint for `url` with TLS (when set), HTTP/2 keepalive pings
    /// (also while idle: a stopped server is noticed) and TCP keepalive.
    pub fn endpoint(&self, url: &str) -> Result<Endpoint, ServiceError> {
        self.check_url(url)?;
        let mut endpoint = Endpoint::from_shared(url.to_string())
            .map_err(|e| invalid(format!("bad URL {url:?}: {e}")))?
            .tcp_nodelay(true)
            .tcp_keepalive(Some(KEEPALIVE))
            .http2_keep_alive_interval(KEEPALIVE)
            .keep_alive_timeout(KEEPALIVE)
            .keep_alive_while_idle(true);
        if let Some(tls) = self.current_tls() {
            endpoint = endpoint
                .tls_config(tls)
                .map_err(|e| invalid(format!("{url}: TLS: {}", source_chain(&e))))?;
        }
        Ok(endpoint)
    }

    /// Connects once, within `timeout`.
    pub async fn connect(&self, url: &str, timeout: Duration) -> Result<AuthChannel, ServiceError> {
        let channel = self
            .endpoint(url)?
            .connect_timeout(timeout)
            .connect()
            .await
            .map_err(|e| invalid(format!("{url}: unreachable ({})", source_chain(&e))))?;
        Ok(self.wrap(channel))
    }

    /// `channel` with this client's token on every call.
    pub fn wrap(&self, channel: Channel) -> AuthChannel {
        InterceptedService::new(
            channel,
            Bearer {
                token: self.token.clone(),
            },
        )
    }
}

impl ClientSecurity {
    /// A failed call's message on one line ([`call_error`]), with a hint
    /// when it failed in transport over TLS without a client certificate:
    /// a server that requires one refuses after TLS 1.3's handshake has
    /// completed, so the client sees the refusal as the alert itself, a
    /// closed connection or a broken pipe, whichever comes first.
    pub fn call_error(&self, status: &Status) -> String {
        let text = call_error(status);
        let transport = matches!(
            status.code(),
            tonic::Code::Unavailable | tonic::Code::Unknown | tonic::Code::Cancelled
        );
        if self.tls.is_some() && !self.client_certificate && transport {
            format!(
                "{text} (if the server requires client certificates: give --tls-cert and --tls-key)"
            )
        } else if self.tls.is_none() && plaintext_to_tls(status, &text) {
            format!("{text} (is the server using TLS? try https:// with --tls-ca)")
        } else {
            text
        }
    }
}

/// Whether a plaintext call's failure looks like a TLS server's answer: a
/// TLS server reads the HTTP/2 preface as a broken handshake and answers
/// with an alert (which h2 reads as a frame of invalid size) or hangs up,
/// so the call fails in transport, though the connection was made.
fn plaintext_to_tls(status: &Status, text: &str) -> bool {
    let transport = matches!(
        status.code(),
        tonic::Code::Unavailable
            | tonic::Code::Unknown
            | tonic::Code::Cancelled
            | tonic::Code::Internal
    );
    let never_connected = ["Connection refused", "dns error", "No route to host"]
        .iter()
        .any(|reason| text.contains(reason));
    transport && !never_connected
}

/// A failed call's message on one line, with the transport's reasons
/// when it has them (tonic says only "transport error" for a refused
/// handshake).
pub fn call_error(status: &Status) -> String {
    with_causes(
        status.message().to_string(),
        std::error::Error::source(status),
    )
}

/// An error and its causes on one line (tonic's transport errors say
/// "transport error" and keep the reason in their sources).
pub fn source_chain(error: &dyn std::error::Error) -> String {
    with_causes(error.to_string(), error.source())
}

/// `text`, then each cause not already in it, joined by ": ".
fn with_causes(mut text: String, mut source: Option<&(dyn std::error::Error + 'static)>) -> String {
    while let Some(s) = source {
        let more = s.to_string();
        if !text.contains(&more) {
            text.push_str(": ");
            text.push_str(&more);
        }
        source = s.source();
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_never_printed_and_must_be_plain() {
        let token = Token::new("abc").unwrap();
        assert_eq!(format!("{token:?}"), "Token(redacted)");
        assert!(Token::new("").is_err());
        assert!(Token::new("has space").is_err());
        assert!(Token::new("é").is_err());
    }

    #[test]
    fn urls_must_match_the_tls_settings() {
        let plain = ClientSecurity::open();
        assert!(plain.check_url("http://127.0.0.1:1").is_ok());
        assert!(plain.check_url("https://127.0.0.1:1").is_err());
        assert!(plain.check_url("127.0.0.1:1").is_err());
        let tls = ClientSecurity {
            tls: Some(ClientTlsConfig::new()),
            tls_files: None,
            token: None,
            client_certificate: false,
        };
        let e = tls.check_url("http://127.0.0.1:1").unwrap_err().to_string();
        assert!(e.contains("https://"), "{e}");
        assert!(tls.check_url("https://learner:50051").is_ok());
    }

    #[test]
    fn loopback_hosts_are_told_apart() {
        for url in [
            "http://127.0.0.1:1",
            "http://127.3.4.5:50051/x",
            "http://localhost:9",
            "http://[::1]:9",
        ] {
            assert!(is_loopback(url), "{url}");
        }
        for url in [
            "http://10.0.0.1:1",
            "http://learner:50051",
            "http://[2001:db8::1]:9",
            "http://128.0.0.1",
        ] {
            assert!(!is_loopback(url), "{url}");
        }
    }

    #[test]
    fn secret_files_are_read_up_to_their_cap_whatever_they_claim() {
        // /dev/zero claims 0 bytes and never ends.
        let started = std::time::Instant::now();
        let e = Token::from_file(Path::new("/dev/zero"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("at most 4096"), "{e}");
        let e = read_pem(Path::new("/dev/zero"), "--tls-key")
            .unwrap_err()
            .to_string();
        assert!(e.contains("more than 1048576 bytes"), "{e}");
        assert!(started.elapsed() < Duration::from_secs(5));
    }
}
