//! # nudge-service: the gRPC edge
//!
//! The learner, policy-server, actor and evaluator roles as services over
//! the transport-free cores of `nudge-learner` and `nudge-actor`, and
//! [`embedded::train`], which runs them all in one process over loopback
//! (the same code as the separate services). Transport only: what a job
//! is, how PPO updates and how an evaluation runs live in the crates that
//! own them; [`convert`] is the one place wire messages meet core types.

pub mod actor;
pub mod convert;
pub mod embedded;
pub mod evaluator;
pub mod learner;
pub mod policy_server;

use std::net::SocketAddr;

use tokio::net::TcpListener;
use tokio::sync::watch;
use tonic::transport::Server;

/// Serves `service` plus health and reflection on `listener` until `stop`
/// turns true.
pub async fn serve<S>(
    listener: TcpListener,
    service: S,
    name: &'static str,
    mut stop: watch::Receiver<bool>,
) -> Result<(), String>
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
    let (health_reporter, health_service) = tonic_health::server::health_reporter();
    health_reporter.set_serving::<S>().await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(nudge_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .map_err(|e| format!("reflection: {e}"))?;
    // Small request/response messages: without TCP_NODELAY, Nagle's
    // algorithm and delayed ACKs add ~40 ms to every Act round trip.
    let incoming = tokio_stream::StreamExt::map(
        tokio_stream::wrappers::TcpListenerStream::new(listener),
        |s| {
            if let Ok(stream) = &s {
                let _ = stream.set_nodelay(true);
            }
            s
        },
    );
    Server::builder()
        .add_service(health_service)
        .add_service(reflection)
        .add_service(service)
        .serve_with_incoming_shutdown(incoming, async move {
            while !*stop.borrow() {
                if stop.changed().await.is_err() {
                    break;
                }
            }
        })
        .await
        .map_err(|e| format!("{name} server: {e}"))
}

/// Binds a listener, with a one-line error naming the address.
pub async fn bind(address: &str) -> Result<(TcpListener, SocketAddr), String> {
    let listener = TcpListener::bind(address)
        .await
        .map_err(|e| format!("cannot listen on {address}: {e}"))?;
    let local = listener.local_addr().map_err(|e| e.to_string())?;
    Ok((listener, local))
}
