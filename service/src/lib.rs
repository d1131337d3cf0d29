//! # nudge-service: the gRPC edge
//!
//! The learner, policy-server, actor and evaluator roles as services over
//! the transport-free cores of `nudge-learner` and `nudge-actor`, and
//! [`embedded::train`], which runs them all in one process over loopback
//! (the same code as the separate services). Transport only: what a job
//! is, how PPO updates and how an evaluation runs live in the crates that
//! own them; [`convert`] is the one place wire messages meet core types.

pub mod actor;
mod certificate_fields;
pub mod certs;
pub mod client;
pub mod connections;
pub mod convert;
pub mod embedded;
mod error;
pub mod evaluator;
pub mod learner;
pub mod leases;
pub mod log_limit;
pub mod memory;
pub mod metrics;
pub mod policy_server;
pub mod roles;
pub mod security;
pub mod server_tls;
pub mod token_source;

pub use error::ServiceError;

use std::net::SocketAddr;

use tokio::net::TcpListener;
use tokio::sync::watch;

use security::ServerSecurity;

use crate::error::{invalid, io, unavailable};

/// Serves `service` plus health and reflection on `listener` until `stop`
/// turns true, with `security`'s TLS and credentials: the role gate
/// (`roles`) guards `service` and reflection, never health (probes carry
/// no credentials).
pub async fn serve<S>(
    listener: TcpListener,
    service: S,
    name: &'static str,
    security: ServerSecurity,
    limits: connections::ConnectionLimits,
    counter: std::sync::Arc<dyn connections::ConnectionCounter>,
    stop: watch::Receiver<bool>,
) -> Result<(), ServiceError>
where
    S: tonic::codegen::Service<
            tonic::codegen::http::Request<tonic::body::Body>,
            Response = tonic::codegen::http::Response<tonic::body::Body>,
            Error = std::convert::Infallible,
        > + tonic::server::NamedService
        + Clone
        + Send
        + Sync
        + 'static,
    S::Future: Send + 'static,
{
    // Memory a burst took goes back to the system (`memory`).
    memory::spawn_trimmer(stop.clone());
    let (health_reporter, health_service) = tonic_health::server::health_reporter();
    health_reporter.set_serving::<S>().await;
    // Reflection in both versions: many clients still speak only v1alpha
    // (grpcio-reflection, older grpcurl, Postman, Evans).
    let reflection = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(nudge_proto::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    let reflection_v1 = reflection()
        .build_v1()
        .map_err(|e| invalid(format!("reflection: {e}")))?;
    let reflection_v1alpha = reflection()
        .build_v1alpha()
        .map_err(|e| invalid(format!("reflection: {e}")))?;
    // Small request/response messages: without TCP_NODELAY, Nagle's
    // algorithm and delayed ACKs add ~40 ms to every Act round trip. TCP
    // keepalive is set here because tonic ignores `Server::tcp_keepalive`
    // for a stream of accepted sockets: it finds peers whose host vanished.
    // Every socket holds one of the server's places and is closed if it
    // carries no admitted call (or health check) in time
    // (`connections`).
    fn tune(stream: &tokio::net::TcpStream) {
        let _ = stream.set_nodelay(true);
        let keepalive = socket2::TcpKeepalive::new()
            .with_time(KEEPALIVE)
            .with_interval(KEEPALIVE);
        let _ = socket2::SockRef::from(stream).set_tcp_keepalive(&keepalive);
    }
    let incoming = connections::GuardedListener::new(
        listener,
        limits,
        connections::Deadline::FirstRequest,
        counter,
        tune,
    )
    .into_incoming();
    // TLS handshakes beside one another, each with the configuration its
    // files hold then (`server_tls`).
    let incoming = server_tls::connections(incoming, security.server_tls());
    let credentials = security.credentials();
    // HTTP/2 pings tell a live peer from a stopped one (a paused container
    // still answers TCP keepalive from its kernel).
    let server = tonic::transport::Server::builder()
        .http2_keepalive_interval(Some(KEEPALIVE))
        // One connection cannot open streams without bound (an actor uses
        // a watch, a push and a unary call at a time).
        .max_concurrent_streams(Some(MAX_STREAMS_PER_CONNECTION))
        .http2_keepalive_timeout(Some(KEEPALIVE))
        .add_service(roles::Gated::open(health_service))
        .add_service(roles::Gated::new(reflection_v1, credentials.clone()))
        .add_service(roles::Gated::new(reflection_v1alpha, credentials.clone()))
        .add_service(roles::Gated::new(service, credentials))
        .serve_with_incoming_shutdown(incoming, stopped(stop.clone()));
    tokio::pin!(server);
    tokio::select! {
        done = &mut server => return done.map_err(|e| unavailable(format!("{name} server: {e}"))),
        _ = stopped(stop) => {}
    }
    // Asked to stop: tonic refuses new calls and lets open ones finish. A
    // call that does not (a stream that runs for ever, a client that reads
    // nothing) is cut when the grace period ends, so the process exits.
    match tokio::time::timeout(SHUTDOWN_GRACE, server).await {
        Ok(done) => done.map_err(|e| unavailable(format!("{name} server: {e}"))),
        Err(_) => {
            tracing::info!("{name} server: open calls cut after {SHUTDOWN_GRACE:?}");
            Ok(())
        }
    }
}

/// Most HTTP/2 streams (calls) open at once on one connection.
pub const MAX_STREAMS_PER_CONNECTION: u32 = 32;

/// Interval and timeout of the servers' HTTP/2 keepalive pings.
pub const KEEPALIVE: std::time::Duration = std::time::Duration::from_secs(10);

/// How long a stopping server waits for open calls before it cuts them.
pub const SHUTDOWN_GRACE: std::time::Duration = std::time::Duration::from_secs(3);

/// Resolves when `stop` turns true (or its sender is gone).
pub async fn stopped(mut stop: watch::Receiver<bool>) {
    let _ = stop.wait_for(|s| *s).await;
}

/// Binds a listener, with a one-line error naming the address.
pub async fn bind(address: &str) -> Result<(TcpListener, SocketAddr), ServiceError> {
    let listener = TcpListener::bind(address)
        .await
        .map_err(|e| unavailable(format!("cannot listen on {address}: {e}")))?;
    let local = listener
        .local_addr()
        .map_err(io(format!("the address of {address}")))?;
    Ok((listener, local))
}
