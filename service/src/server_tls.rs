//! A server's TLS, done here rather than by tonic so that it follows its
//! files: the certificate chain, its key and the client CA are read again
//! at most once every [`RELOAD_EVERY`] (at the handshake that finds it due)
//! and a change is used from the next handshake on, so a certificate is
//! rotated without a restart (reading follows symlinks: a Kubernetes
//! Secret's symlink swap is seen like an edit). Connections already open
//! keep the session they made. Files that turn unreadable or do not build
//! keep the configuration in use (said once, at WARN).
//!
//! Handshakes run beside one another ([`MAX_HANDSHAKES`] at most), never in
//! the accept loop, and each is bounded by its connection's first-request
//! deadline (`connections`): a client that stalls its handshake costs a
//! place until then, nothing more. A handshake that fails drops its
//! connection (logged at DEBUG).

use std::path::PathBuf;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use futures_util::{Stream, StreamExt};
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

use crate::connections::{FirstRequest, Guarded};
use crate::error::{ServiceError, invalid};

/// How often a server's TLS files are looked at again, at most.
pub const RELOAD_EVERY: Duration = Duration::from_secs(1);
/// Most TLS handshakes in progress at once; further connections wait in
/// the listen backlog.
pub const MAX_HANDSHAKES: usize = 128;

/// The files a server's TLS comes from.
#[derive(Clone, Debug)]
pub struct TlsFiles {
    /// PEM certificate chain (`--tls-cert`).
    pub cert: PathBuf,
    /// PEM private key (`--tls-key`).
    pub key: PathBuf,
    /// PEM CA whose client certificates are required (`--tls-client-ca`).
    pub client_ca: Option<PathBuf>,
}

/// A server's TLS configuration, following its files.
#[derive(Debug)]
pub struct ServerTls {
    files: TlsFiles,
    state: Mutex<State>,
}

#[derive(Debug)]
struct State {
    config: Arc<rustls::ServerConfig>,
    /// The files' bytes the configuration was built from.
    built_from: Vec<Vec<u8>>,
    checked: Instant,
    /// The files could not be used at the last look (said once).
    failing: bool,
}

/// The bytes of every file (cert, key, CA), capped; each error names its
/// flag.
fn read_all(files: &TlsFiles) -> Result<Vec<Vec<u8>>, ServiceError> {
    let mut read = vec![
        crate::security::read_pem(&files.cert, "--tls-cert")?,
        crate::security::read_pem(&files.key, "--tls-key")?,
    ];
    if let Some(ca) = &files.client_ca {
        read.push(crate::security::read_pem(ca, "--tls-client-ca")?);
    }
    Ok(read)
}

/// A rustls server configuration from PEM bytes (cert, key, CA if any),
/// speaking HTTP/2 (ALPN `h2`).
fn build(read: &[Vec<u8>]) -> Result<rustls::ServerConfig, ServiceError> {
    let chain: Vec<CertificateDer<'static>> = CertificateDer::pem_slice_iter(&read[0])
        .collect::<Result<_, _>>()
        .map_err(|e| invalid(format!("--tls-cert: {e}")))?;
    if chain.is_empty() {
        return Err(invalid("--tls-cert: no certificate in the file"));
    }
    let key =
        PrivateKeyDer::from_pem_slice(&read[1]).map_err(|e| invalid(format!("--tls-key: {e}")))?;
    // The process's provider (ring, installed at start: `security`).
    crate::security::install_crypto_provider();
    let provider = rustls::crypto::CryptoProvider::get_default()
        .cloned()
        .ok_or_else(|| invalid("TLS: no crypto provider installed"))?;
    let builder = rustls::ServerConfig::builder_with_provider(provider.clone())
        .with_safe_default_protocol_versions()
        .map_err(|e| invalid(format!("TLS: {e}")))?;
    let builder = match read.get(2) {
        Some(ca) => {
            let mut roots = rustls::RootCertStore::empty();
            for cert in CertificateDer::pem_slice_iter(ca) {
                let cert = cert.map_err(|e| invalid(format!("--tls-client-ca: {e}")))?;
                roots
                    .add(cert)
                    .map_err(|e| invalid(format!("--tls-client-ca: {e}")))?;
            }
            let verifier = rustls::server::WebPkiClientVerifier::builder_with_provider(
                Arc::new(roots),
                provider,
            )
            .build()
            .map_err(|e| invalid(format!("--tls-client-ca: {e}")))?;
            builder.with_client_cert_verifier(verifier)
        }
        None => builder.with_no_client_auth(),
    };
    let mut config = builder
        .with_single_cert(chain, key)
        .map_err(|e| invalid(format!("--tls-cert/--tls-key: {e}")))?;
    config.alpn_protocols = vec![b"h2".to_vec()];
    Ok(config)
}

impl ServerTls {
    /// Reads and builds the configuration once now, so a bad certificate
    /// or key fails at start-up with its flag's name.
    pub fn from_files(files: TlsFiles) -> Result<Self, ServiceError> {
        crate::security::install_crypto_provider();
        let read = read_all(&files)?;
        let config = Arc::new(build(&read)?);
        Ok(ServerTls {
            files,
            state: Mutex::new(State {
                config,
                built_from: read,
                checked: Instant::now(),
                failing: false,
            }),
        })
    }

    /// Whether clients must show a certificate.
    pub fn requires_client_certificates(&self) -> bool {
        self.files.client_ca.is_some()
    }

    /// The configuration for the next handshake (the files read again
    /// when due).
    pub fn current(&self) -> Arc<rustls::ServerConfig> {
        let mut state = self.state.lock().unwrap_or_else(|e| e.into_inner());
        if state.checked.elapsed() >= RELOAD_EVERY {
            state.checked = Instant::now();
            match read_all(&self.files) {
                Ok(read) if read == state.built_from => state.failing = false,
                Ok(read) => match build(&read) {
                    Ok(config) => {
                        tracing::info!(
                            "TLS files changed ({}): new handshakes use them",
                            self.files.cert.display()
                        );
                        state.config = Arc::new(config);
                        state.built_from = read;
                        state.failing = false;
                    }
                    Err(e) => {
                        if !state.failing {
                            tracing::warn!("{e}; the TLS configuration in use is kept");
                        }
                        state.failing = true;
                    }
                },
                Err(e) => {
                    if !state.failing {
                        tracing::warn!("{e}; the TLS configuration in use is kept");
                    }
                    state.failing = true;
                }
            }
        }
        state.config.clone()
    }
}

/// What a connection tells its requests: the mark of its first request
/// (`connections`) and, over TLS, the client's certificate chain.
#[derive(Clone, Debug)]
pub struct ConnectionInfo {
    pub first_request: FirstRequest,
    pub peer_certificates: Option<Arc<Vec<CertificateDer<'static>>>>,
}

/// An accepted connection, plaintext or after its TLS handshake.
pub enum Connection {
    Plain(Guarded),
    Tls(Box<tokio_rustls::server::TlsStream<Guarded>>),
}

impl tonic::transport::server::Connected for Connection {
    type ConnectInfo = ConnectionInfo;

    fn connect_info(&self) -> ConnectionInfo {
        match self {
            Connection::Plain(guarded) => ConnectionInfo {
                first_request: guarded.first_request(),
                peer_certificates: None,
            },
            Connection::Tls(stream) => {
                let (guarded, session) = stream.get_ref();
                ConnectionInfo {
                    first_request: guarded.first_request(),
                    peer_certificates: session.peer_certificates().map(|chain| {
                        Arc::new(chain.iter().map(|c| c.clone().into_owned()).collect())
                    }),
                }
            }
        }
    }
}

impl AsyncRead for Connection {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        match self.get_mut() {
            Connection::Plain(s) => Pin::new(s).poll_read(cx, buf),
            Connection::Tls(s) => Pin::new(s.as_mut()).poll_read(cx, buf),
        }
    }
}

impl AsyncWrite for Connection {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        match self.get_mut() {
            Connection::Plain(s) => Pin::new(s).poll_write(cx, buf),
            Connection::Tls(s) => Pin::new(s.as_mut()).poll_write(cx, buf),
        }
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        match self.get_mut() {
            Connection::Plain(s) => Pin::new(s).poll_flush(cx),
            Connection::Tls(s) => Pin::new(s.as_mut()).poll_flush(cx),
        }
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        match self.get_mut() {
            Connection::Plain(s) => Pin::new(s).poll_shutdown(cx),
            Connection::Tls(s) => Pin::new(s.as_mut()).poll_shutdown(cx),
        }
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        match self.get_mut() {
            Connection::Plain(s) => Pin::new(s).poll_write_vectored(cx, bufs),
            Connection::Tls(s) => Pin::new(s.as_mut()).poll_write_vectored(cx, bufs),
        }
    }

    fn is_write_vectored(&self) -> bool {
        match self {
            Connection::Plain(s) => s.is_write_vectored(),
            Connection::Tls(s) => s.is_write_vectored(),
        }
    }
}

/// `incoming`'s connections, through a TLS handshake each when `tls` is
/// set (handshakes side by side, failed ones dropped).
pub fn connections(
    incoming: impl Stream<Item = std::io::Result<Guarded>> + Send + 'static,
    tls: Option<Arc<ServerTls>>,
) -> impl Stream<Item = std::io::Result<Connection>> + Send + 'static {
    incoming
        .map(move |accepted| {
            let tls = tls.clone();
            async move {
                let guarded = accepted?;
                let Some(tls) = tls else {
                    return Ok(Some(Connection::Plain(guarded)));
                };
                let acceptor = tokio_rustls::TlsAcceptor::from(tls.current());
                match acceptor.accept(guarded).await {
                    Ok(stream) => Ok(Some(Connection::Tls(Box::new(stream)))),
                    Err(e) => {
                        tracing::debug!("TLS handshake failed: {e}");
                        Ok(None)
                    }
                }
            }
        })
        .buffer_unordered(MAX_HANDSHAKES)
        .filter_map(
            |connection: std::io::Result<Option<Connection>>| async move { connection.transpose() },
        )
}
