//! Caps on what HTTP clients can hold (issue #16, scenario 8): connections
//! (`[http].max_connections`, [`CappedListener`]), requests in flight
//! (`[http].max_concurrent_requests`, [`limit_concurrency`]) and event streams
//! (`[http].max_event_streams`, in [`super::events`]). Past a cap a request is answered 503 with
//! `Retry-After` and counted in `cartomatic_http_refused_total{limit}`; a connection past the
//! cap waits in the kernel's accept queue until one closes. `/api/v1/health` and `/metrics`,
//! which answer from snapshots, are not capped, so that probes keep answering under load.

use super::*;
use axum::extract::connect_info::Connected;
use axum::serve::{IncomingStream, Listener};
use std::task::{Context, Poll};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

/// The semaphores of the caps, shared by the middleware and the event stream handler.
#[derive(Debug, Clone)]
pub(super) struct Caps {
    pub(super) requests: Arc<Semaphore>,
    pub(super) event_streams: Arc<Semaphore>,
}

impl Caps {
    pub(super) fn new(cfg: &HttpConfig) -> Self {
        Self {
            requests: Arc::new(Semaphore::new(cfg.max_concurrent_requests.max(1))),
            event_streams: Arc::new(Semaphore::new(cfg.max_event_streams)),
        }
    }
}

/// The peer's address (`ConnectInfo<PeerAddr>`) of a connection accepted by a
/// [`CappedListener`]. (axum's `ConnectInfo<SocketAddr>` is only implemented for its own
/// listener, and the orphan rule forbids adding it for ours.)
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerAddr(pub SocketAddr);

impl Connected<IncomingStream<'_, CappedListener>> for PeerAddr {
    fn connect_info(stream: IncomingStream<'_, CappedListener>) -> Self {
        PeerAddr(*stream.remote_addr())
    }
}

/// A TCP listener that holds at most `max` connections open: each accepted connection holds a
/// permit until it closes, and `accept` waits for one (the kernel's backlog holds the rest).
#[derive(Debug)]
pub struct CappedListener {
    inner: tokio::net::TcpListener,
    permits: Arc<Semaphore>,
}

impl CappedListener {
    /// Caps `inner` at `max` simultaneous connections (at least 1).
    pub fn new(inner: tokio::net::TcpListener, max: usize) -> Self {
        Self {
            inner,
            permits: Arc::new(Semaphore::new(max.clamp(1, Semaphore::MAX_PERMITS))),
        }
    }
}

impl Listener for CappedListener {
    type Io = CappedStream;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (Self::Io, Self::Addr) {
        // The semaphore is never closed: `acquire_owned` cannot fail.
        let permit = Arc::clone(&self.permits).acquire_owned().await.ok();
        // axum's accept retries on errors (a full fd table: it waits a second).
        let (io, addr) = Listener::accept(&mut self.inner).await;
        (
            CappedStream {
                io,
                _permit: permit,
            },
            addr,
        )
    }

    fn local_addr(&self) -> std::io::Result<Self::Addr> {
        self.inner.local_addr()
    }
}

/// A connection of a [`CappedListener`]: its permit goes back when it is dropped.
#[derive(Debug)]
pub struct CappedStream {
    io: tokio::net::TcpStream,
    _permit: Option<OwnedSemaphorePermit>,
}

impl AsyncRead for CappedStream {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_read(cx, buf)
    }
}

impl AsyncWrite for CappedStream {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.io).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.io).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }
}

/// Routes that answer from snapshots and must keep answering probes: not capped.
const UNCAPPED: [&str; 2] = ["/api/v1/health", "/metrics"];

/// Answers 503 (`Retry-After: 1`) when `[http].max_concurrent_requests` requests are in
/// flight; a request holds its permit until its answer's head is ready.
pub(super) async fn limit_concurrency(
    State(shared): State<Arc<Shared>>,
    Extension(caps): Extension<Caps>,
    req: Request,
    next: Next,
) -> Response {
    if UNCAPPED.contains(&req.uri().path()) {
        return next.run(req).await;
    }
    let Ok(_permit) = caps.requests.try_acquire_owned() else {
        shared.metrics.http_refused("requests");
        return busy("too many requests in flight");
    };
    next.run(req).await
}

/// The 503 answer of a cap.
pub(super) fn busy(message: &str) -> Response {
    let mut r = ApiError::new(StatusCode::SERVICE_UNAVAILABLE, message).into_response();
    r.headers_mut().insert(
        axum::http::header::RETRY_AFTER,
        HeaderValue::from_static("1"),
    );
    r
}
