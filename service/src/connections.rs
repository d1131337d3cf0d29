//! Bounds on a server's connections before anyone is authenticated: how
//! many it holds, and how long one may stay open before it is of use.
//!
//! Nothing in tonic bounds a connection that never speaks: a socket that
//! sends nothing (or a TLS handshake a byte at a time) holds a file
//! descriptor for ever, and a few hundred of them leave the learner no
//! descriptor to write its store with. So every accepted socket is wrapped
//! in a [`Guarded`] stream that
//!
//! - holds one of the server's [`ConnectionLimits::max_connections`] places
//!   (a socket accepted beyond them is closed at once and counted): the
//!   places are sized from the process's open-file limit so that
//!   [`RESERVED_FILES`] descriptors always stay free for the store, logs
//!   and the other server of the process;
//! - is closed when it has not carried a useful request within
//!   [`ConnectionLimits::first_request_timeout`] of being accepted: on the
//!   gRPC port an authenticated call (or a health check), which the token
//!   gate marks ([`FirstRequest`]); on the metrics port, where every
//!   request is short, any connection older than that.
//!
//! A failed accept (out of descriptors) pauses the accept loop briefly
//! instead of spinning on it.

use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::task::{Context, Poll};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio::time::Sleep;
use tokio_stream::Stream;

/// Open files the places of a process's servers leave free.
pub const RESERVED_FILES: u64 = 64;
/// Most connections one server holds unless told otherwise.
pub const DEFAULT_MAX_CONNECTIONS: usize = 512;
/// How long a connection may go without a useful request, by default.
pub const DEFAULT_FIRST_REQUEST_TIMEOUT: Duration = Duration::from_secs(10);
/// Pause after a failed accept (no descriptor left).
pub const ACCEPT_BACKOFF: Duration = Duration::from_millis(50);

/// How many connections a server holds and how long one may be idle
/// before its first request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConnectionLimits {
    /// Connections held at once; one more is closed as soon as accepted.
    pub max_connections: usize,
    /// How long a connection may stay open without a useful request.
    pub first_request_timeout: Duration,
}

impl Default for ConnectionLimits {
    /// [`DEFAULT_MAX_CONNECTIONS`], lowered so that the two servers a
    /// process runs (gRPC and metrics) leave [`RESERVED_FILES`] of its
    /// open-file limit free; [`DEFAULT_FIRST_REQUEST_TIMEOUT`].
    fn default() -> Self {
        let by_files = open_file_limit()
            .map(|files| (files.saturating_sub(RESERVED_FILES) / 2).max(1) as usize);
        ConnectionLimits {
            max_connections: by_files
                .map_or(DEFAULT_MAX_CONNECTIONS, |n| n.min(DEFAULT_MAX_CONNECTIONS)),
            first_request_timeout: DEFAULT_FIRST_REQUEST_TIMEOUT,
        }
    }
}

/// The process's soft open-file limit, when it has one.
fn open_file_limit() -> Option<u64> {
    // /proc/self/limits: "Max open files  <soft>  <hard>  files".
    let limits = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = limits.lines().find(|l| l.starts_with("Max open files"))?;
    line.split_whitespace().nth(3)?.parse().ok()
}

/// Counts what a server's connection bounds did.
pub trait ConnectionCounter: Send + Sync + 'static {
    /// A connection was accepted and holds a place (`open` now held).
    fn opened(&self, open: usize);
    /// A connection ended (`open` now held).
    fn closed(&self, open: usize);
    /// A connection was refused: no place left.
    fn refused(&self);
    /// A connection was closed for carrying no useful request in time.
    fn timed_out(&self);
}

/// Set by the server when a connection carried a useful request; until
/// then the connection's first-request deadline runs.
#[derive(Clone, Debug, Default)]
pub struct FirstRequest(Arc<AtomicBool>);

impl FirstRequest {
    /// Marks the connection as used: its deadline no longer applies.
    pub fn mark(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    fn marked(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Marks the connection a request came on as used (the gRPC servers'
/// role gate calls it for every admitted call), over TLS or not.
pub fn mark_first_request(extensions: &tonic::codegen::http::Extensions) {
    if let Some(info) = extensions.get::<crate::server_tls::ConnectionInfo>() {
        info.first_request.mark();
    } else if let Some(first) = extensions.get::<FirstRequest>() {
        first.mark();
    }
}

/// What a guarded connection waits for before its deadline is lifted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Deadline {
    /// A request marked through [`FirstRequest`] (the gRPC port).
    FirstRequest,
    /// None: the connection is closed when the deadline passes (the
    /// metrics port, whose requests are short and whose scrapers
    /// reconnect).
    Lifetime,
}

/// An accepted socket under its server's bounds (see the module docs).
pub struct Guarded {
    stream: TcpStream,
    first_request: FirstRequest,
    deadline: Option<Pin<Box<Sleep>>>,
    kind: Deadline,
    place: Option<OwnedSemaphorePermit>,
    places: Arc<Semaphore>,
    max_connections: usize,
    counter: Arc<dyn ConnectionCounter>,
}

impl Guarded {
    /// Whether the deadline has passed (then the connection ends).
    fn expired(&mut self, cx: &mut Context<'_>) -> bool {
        if self.kind == Deadline::FirstRequest && self.first_request.marked() {
            self.deadline = None;
        }
        let passed = self
            .deadline
            .as_mut()
            .is_some_and(|deadline| deadline.as_mut().poll(cx).is_ready());
        if passed {
            self.deadline = None;
            self.counter.timed_out();
        }
        passed
    }
}

fn timed_out() -> io::Error {
    io::Error::new(
        io::ErrorKind::TimedOut,
        "no useful request in time: connection closed",
    )
}

impl Drop for Guarded {
    fn drop(&mut self) {
        drop(self.place.take());
        let open = self.max_connections - self.places.available_permits();
        self.counter.closed(open);
    }
}

impl AsyncRead for Guarded {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        if this.expired(cx) {
            return Poll::Ready(Err(timed_out()));
        }
        Pin::new(&mut this.stream).poll_read(cx, buf)
    }
}

impl AsyncWrite for Guarded {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        if this.expired(cx) {
            return Poll::Ready(Err(timed_out()));
        }
        Pin::new(&mut this.stream).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        if this.expired(cx) {
            return Poll::Ready(Err(timed_out()));
        }
        Pin::new(&mut this.stream).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }
}

impl Guarded {
    /// The mark its first admitted request sets.
    pub fn first_request(&self) -> FirstRequest {
        self.first_request.clone()
    }
}

/// A listener whose accepted sockets are [`Guarded`] under `limits`:
/// sockets beyond its places are closed at once, and accept errors pause
/// it for [`ACCEPT_BACKOFF`] instead of being passed on (a server runs
/// until it is stopped, whatever its peers do).
pub struct GuardedListener {
    listener: TcpListener,
    limits: ConnectionLimits,
    kind: Deadline,
    places: Arc<Semaphore>,
    counter: Arc<dyn ConnectionCounter>,
    tune: fn(&TcpStream),
}

impl GuardedListener {
    /// Guards `listener`'s sockets; `tune` is applied to each accepted one
    /// (no-delay, keepalive).
    pub fn new(
        listener: TcpListener,
        limits: ConnectionLimits,
        kind: Deadline,
        counter: Arc<dyn ConnectionCounter>,
        tune: fn(&TcpStream),
    ) -> Self {
        let limits = ConnectionLimits {
            max_connections: limits.max_connections.max(1),
            ..limits
        };
        GuardedListener {
            listener,
            places: Arc::new(Semaphore::new(limits.max_connections)),
            limits,
            kind,
            counter,
            tune,
        }
    }

    /// The next socket that gets a place.
    pub async fn accept_guarded(&mut self) -> Guarded {
        loop {
            let stream = match self.listener.accept().await {
                Ok((stream, _)) => stream,
                Err(e) => {
                    tracing::debug!("accept: {e}; pausing");
                    tokio::time::sleep(ACCEPT_BACKOFF).await;
                    continue;
                }
            };
            let Ok(place) = self.places.clone().try_acquire_owned() else {
                self.counter.refused();
                drop(stream);
                continue;
            };
            (self.tune)(&stream);
            let max_connections = self.limits.max_connections;
            self.counter
                .opened(max_connections - self.places.available_permits());
            return Guarded {
                stream,
                first_request: FirstRequest::default(),
                deadline: Some(Box::pin(tokio::time::sleep(
                    self.limits.first_request_timeout,
                ))),
                kind: self.kind,
                place: Some(place),
                places: self.places.clone(),
                max_connections,
                counter: self.counter.clone(),
            };
        }
    }

    /// The guarded sockets as a stream, for tonic's `serve_with_incoming`.
    pub fn into_incoming(self) -> impl Stream<Item = io::Result<Guarded>> + Send + 'static {
        futures_util::stream::unfold(self, |mut listener| async move {
            let guarded = listener.accept_guarded().await;
            Some((Ok(guarded), listener))
        })
    }
}

impl axum::serve::Listener for GuardedListener {
    type Io = Guarded;
    type Addr = std::net::SocketAddr;

    async fn accept(&mut self) -> (Guarded, std::net::SocketAddr) {
        let guarded = self.accept_guarded().await;
        let peer = guarded
            .stream
            .peer_addr()
            .unwrap_or_else(|_| std::net::SocketAddr::from(([0, 0, 0, 0], 0)));
        (guarded, peer)
    }

    fn local_addr(&self) -> io::Result<std::net::SocketAddr> {
        self.listener.local_addr()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    use tokio_stream::StreamExt;

    #[derive(Default)]
    struct Counts {
        refused: AtomicUsize,
        timed_out: AtomicUsize,
    }

    impl ConnectionCounter for Counts {
        fn opened(&self, _: usize) {}
        fn closed(&self, _: usize) {}
        fn refused(&self) {
            self.refused.fetch_add(1, Ordering::Relaxed);
        }
        fn timed_out(&self) {
            self.timed_out.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Beyond its places a server closes new sockets at once; a silent
    /// one is closed at its deadline, a marked one is not.
    #[tokio::test]
    async fn places_are_bounded_and_silent_sockets_closed_at_their_deadline() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let counts = Arc::new(Counts::default());
        let limits = ConnectionLimits {
            max_connections: 2,
            first_request_timeout: Duration::from_millis(300),
        };
        let mut incoming = Box::pin(
            GuardedListener::new(
                listener,
                limits,
                Deadline::FirstRequest,
                counts.clone(),
                |_| {},
            )
            .into_incoming(),
        );
        let mut silent = TcpStream::connect(addr).await.unwrap();
        let mut used = TcpStream::connect(addr).await.unwrap();
        let mut first = incoming.next().await.unwrap().unwrap();
        let mut second = incoming.next().await.unwrap().unwrap();
        second.first_request.mark();
        // A third is closed as soon as it is accepted.
        let mut third = TcpStream::connect(addr).await.unwrap();
        let accept_more = tokio::spawn(async move {
            let _ = incoming.next().await;
        });
        let mut byte = [0u8; 1];
        assert_eq!(third.read(&mut byte).await.unwrap(), 0, "closed");
        assert_eq!(counts.refused.load(Ordering::Relaxed), 1);
        // The server side reads: the silent one ends at its deadline.
        let server_first = tokio::spawn(async move {
            let mut buf = [0u8; 8];
            first.read(&mut buf).await
        });
        let read = server_first.await.unwrap();
        assert_eq!(read.unwrap_err().kind(), io::ErrorKind::TimedOut);
        assert_eq!(counts.timed_out.load(Ordering::Relaxed), 1);
        // The marked one carries on past it.
        used.write_all(b"hello").await.unwrap();
        tokio::time::sleep(Duration::from_millis(400)).await;
        let mut buf = [0u8; 5];
        second.read_exact(&mut buf).await.unwrap();
        assert_eq!(&buf, b"hello");
        drop(silent.write_all(b"x").await);
        accept_more.abort();
    }
}
