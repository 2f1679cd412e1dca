//! The accept loop ([`serve`]: axum::serve's, plus hyper's header-read timeout) and its
//! connections: the client address reaches the handlers ([`ClientAddr`]), and the responses
//! hyper makes itself (a request it cannot parse: 400,
//! a URI over 64 KiB: 414, headers too large or too many: 431) are problem+json like every
//! other error, not an empty body.
//!
//! Those answers are written by hyper before any handler or middleware runs, so the only
//! place to change them is the bytes on the wire: a response head with an error status, no
//! content type and an empty body can only come from hyper (the app's own errors are all
//! problem+json), and is replaced by the same status with a problem body.

use crate::error::problem;
use axum::Router;
use axum::extract::ConnectInfo;
use axum::http::{Request, StatusCode};
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, ready};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};

/// The connection's peer address, for handlers (`ConnectInfo<ClientAddr>`).
#[derive(Debug, Clone, Copy)]
pub struct ClientAddr(pub SocketAddr);

pub struct Listener(pub TcpListener);

impl Listener {
    async fn accept(&mut self) -> (ProblemIo<TcpStream>, SocketAddr) {
        loop {
            match self.0.accept().await {
                Ok((s, a)) => return (ProblemIo::new(s), a),
                Err(e) if matches!(e.kind(), io::ErrorKind::ConnectionAborted | io::ErrorKind::ConnectionReset | io::ErrorKind::ConnectionRefused) => {}
                // Out of file descriptors and the like: wait instead of spinning.
                Err(e) => {
                    tracing::error!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_secs(1)).await;
                }
            }
        }
    }
}

/// How many connections are served, and how long a request head may take.
#[derive(Debug, Clone)]
pub struct Limits {
    pub header_read_timeout: Duration,
    /// A request body that sends nothing for this long ends with an error (408 for uploads).
    pub body_read_timeout: Duration,
    /// Connections served as usual.
    pub max: usize,
    /// Past `max`, this many more are let in for `/healthz` and `/metrics` only (anything
    /// else: 503), with a short head timeout and no keep-alive; when they are all taken the
    /// oldest goes, so a stalled sender cannot keep a health probe out. Past both, a
    /// connection is closed as soon as it is accepted.
    pub reserve: usize,
    /// Connections open now (shared with `/metrics`).
    pub open: Arc<AtomicUsize>,
}

/// What stays free of the open-file limit for the database, spool files and the like.
const FDS_KEPT: u64 = 192;
const RESERVE: usize = 32;
const OVERFLOW_HEAD_TIMEOUT: Duration = Duration::from_secs(2);

impl Limits {
    /// `max` connections, or as many as the open-file limit leaves room for.
    pub fn new(header_read_timeout: Duration, body_read_timeout: Duration, max: Option<usize>, open: Arc<AtomicUsize>) -> Self {
        let max = max.unwrap_or_else(|| {
            let fds = raise_fd_limit();
            (fds.saturating_sub(FDS_KEPT) as usize).saturating_sub(RESERVE).max(16)
        });
        Limits { header_read_timeout, body_read_timeout, max, reserve: RESERVE, open }
    }
}

/// Raise the soft open-file limit to the hard one (at most 65,536), as servers do, and say
/// what it is now.
fn raise_fd_limit() -> u64 {
    let mut lim = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit/setrlimit only read and write the struct passed.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) != 0 {
            return 1024;
        }
        let want = lim.rlim_max.min(65_536);
        if lim.rlim_cur < want {
            let raised = libc::rlimit { rlim_cur: want, rlim_max: lim.rlim_max };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &raised) == 0 {
                lim.rlim_cur = want;
            }
        }
    }
    lim.rlim_cur
}

/// Paths an overflow connection is answered on.
fn always_answered(path: &str) -> bool {
    path == "/healthz" || path == "/metrics"
}

/// Connections past the usual limit, oldest first: their ids and what closes them.
#[derive(Default)]
struct Overflow {
    next: u64,
    open: std::collections::VecDeque<(u64, tokio::sync::oneshot::Sender<()>)>,
}

/// Serve `router` on `listener` until `shutdown` resolves, then finish the requests in
/// flight (as `axum::serve` does, plus hyper's header-read timeout, which it does not set,
/// and the connection limits).
pub async fn serve(mut listener: Listener, router: Router, limits: Limits, shutdown: impl std::future::Future<Output = ()> + Send) -> io::Result<()> {
    // Connections watch `stop` for the shutdown and hold `alive` while they run.
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(());
    let (alive_tx, alive_rx) = tokio::sync::watch::channel(());
    let live = limits.open.clone();
    let overflow = Arc::new(Mutex::new(Overflow::default()));
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let (io, remote) = tokio::select! {
            a = listener.accept() => a,
            () = &mut shutdown => break,
        };
        let n = live.fetch_add(1, SeqCst);
        let counted = Counted(live.clone());
        // The usual connection, or one let in for the health endpoints (which may push the
        // oldest such out), or none.
        let mut kill = None;
        if n >= limits.max {
            let Ok(mut o) = overflow.lock() else { continue };
            if o.open.len() >= limits.reserve {
                match o.open.pop_front() {
                    Some((_, k)) => drop(k.send(())),
                    None => continue,
                }
            }
            let (tx, rx) = tokio::sync::oneshot::channel();
            o.next += 1;
            let id = o.next;
            o.open.push_back((id, tx));
            kill = Some((id, rx));
        }
        let limited = kill.is_some();
        let router = router.clone();
        let svc = tower::service_fn(move |mut req: Request<hyper::body::Incoming>| {
            req.extensions_mut().insert(ConnectInfo(ClientAddr(remote)));
            let router = router.clone();
            async move {
                if limited && !always_answered(req.uri().path()) {
                    return Ok::<_, std::convert::Infallible>(at_capacity());
                }
                let body_timeout = limits.body_read_timeout;
                tower::ServiceExt::oneshot(router, req.map(|b| axum::body::Body::new(tower_http::timeout::TimeoutBody::new(body_timeout, b)))).await
            }
        });
        let (mut stop, alive) = (stop_rx.clone(), alive_rx.clone());
        let overflow = overflow.clone();
        tokio::spawn(async move {
            let _counted = counted;
            // HTTP/1.1 only, as axum::serve is without its http2 feature.
            let mut builder = hyper::server::conn::http1::Builder::new();
            builder.timer(TokioTimer::new());
            if limited {
                builder.header_read_timeout(OVERFLOW_HEAD_TIMEOUT).keep_alive(false);
            } else {
                builder.header_read_timeout(limits.header_read_timeout);
            }
            let conn = builder.serve_connection(TokioIo::new(io), TowerToHyperService::new(svc)).with_upgrades();
            let mut conn = std::pin::pin!(conn);
            let (id, mut kill) = match kill {
                Some((id, rx)) => (Some(id), Some(rx)),
                None => (None, None),
            };
            let mut stopping = false;
            loop {
                tokio::select! {
                    r = conn.as_mut() => {
                        if let Err(e) = r {
                            tracing::trace!("connection ended: {e}");
                        }
                        break;
                    }
                    _ = stop.changed(), if !stopping => {
                        stopping = true;
                        conn.as_mut().graceful_shutdown();
                    }
                    // Pushed out by a newer health probe.
                    _ = async { if let Some(k) = kill.as_mut() { let _ = k.await; } }, if kill.is_some() => break,
                }
            }
            if let (Some(id), Ok(mut o)) = (id, overflow.lock()) {
                o.open.retain(|(i, _)| *i != id);
            }
            drop(alive);
        });
    }
    drop(listener);
    drop(alive_rx);
    let _ = stop_tx.send(());
    // Every connection has finished when the last `alive` is gone.
    alive_tx.closed().await;
    Ok(())
}

/// Decrements the live-connection count when the connection ends (or is never served).
struct Counted(Arc<AtomicUsize>);

impl Drop for Counted {
    fn drop(&mut self) {
        self.0.fetch_sub(1, SeqCst);
    }
}

/// What an overflow connection gets for anything but the health endpoints.
fn at_capacity() -> axum::response::Response {
    use axum::response::IntoResponse;
    let mut r = crate::error::ApiError::Unavailable { detail: "the server has as many connections as it serves; retry shortly".into(), retry_after_s: 1 }
        .into_response();
    r.headers_mut().insert(axum::http::header::CONNECTION, axum::http::HeaderValue::from_static("close"));
    r
}

/// A connection whose hyper-made error responses are rewritten (see the module).
pub struct ProblemIo<T> {
    inner: T,
    /// A replacement response still to be written, and how much of it is.
    pending: Option<(Vec<u8>, usize)>,
}

impl<T> ProblemIo<T> {
    pub fn new(inner: T) -> Self {
        ProblemIo { inner, pending: None }
    }
}

/// The problem+json response for a bodiless error head hyper wrote, if `buf` is one.
fn replacement(buf: &[u8]) -> Option<Vec<u8>> {
    let rest = buf.strip_prefix(b"HTTP/1.1 ")?;
    let code: u16 = std::str::from_utf8(rest.get(..3)?).ok()?.parse().ok()?;
    let status = StatusCode::from_u16(code).ok()?;
    if code < 400 {
        return None;
    }
    let end = buf.windows(4).position(|w| w == b"\r\n\r\n")? + 4;
    // Only a whole head with nothing after it: the body is empty.
    if end != buf.len() {
        return None;
    }
    let orig = String::from_utf8_lossy(&buf[..end]);
    let head = orig.to_ascii_lowercase();
    if head.contains("\r\ncontent-type:") || !head.contains("\r\ncontent-length: 0\r\n") {
        return None;
    }
    let detail = match status {
        StatusCode::URI_TOO_LONG => "the request's URI is too long (at most 64 KiB)",
        StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE => "the request's headers are too large or too many",
        StatusCode::BAD_REQUEST => "the request is not valid HTTP/1.1",
        _ => status.canonical_reason().unwrap_or("error"),
    };
    let body = serde_json::to_vec(&problem(status, detail.to_string(), None, None, None)).ok()?;
    let date = orig.lines().find(|l| l.to_ascii_lowercase().starts_with("date:")).map(|l| format!("{l}\r\n")).unwrap_or_default();
    let mut out = format!(
        "HTTP/1.1 {code} {}\r\ncontent-type: {}\r\ncontent-length: {}\r\nconnection: close\r\n{date}\r\n",
        status.canonical_reason().unwrap_or(""),
        crate::error::PROBLEM_JSON,
        body.len()
    )
    .into_bytes();
    out.extend_from_slice(&body);
    Some(out)
}

impl<T: AsyncWrite + Unpin> ProblemIo<T> {
    /// Write out a pending replacement; `Ready(Ok)` once it is all written.
    fn drive_pending(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        while let Some((buf, done)) = &mut self.pending {
            if *done >= buf.len() {
                self.pending = None;
                break;
            }
            let n = ready!(Pin::new(&mut self.inner).poll_write(cx, &buf[*done..]))?;
            if n == 0 {
                return Poll::Ready(Err(io::ErrorKind::WriteZero.into()));
            }
            *done += n;
        }
        Poll::Ready(Ok(()))
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for ProblemIo<T> {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for ProblemIo<T> {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        ready!(self.drive_pending(cx))?;
        if let Some(r) = replacement(buf) {
            // Hyper's bytes count as written; ours go out instead.
            self.pending = Some((r, 0));
            let _ = self.drive_pending(cx)?;
            return Poll::Ready(Ok(buf.len()));
        }
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }

    fn poll_write_vectored(mut self: Pin<&mut Self>, cx: &mut Context<'_>, bufs: &[io::IoSlice<'_>]) -> Poll<io::Result<usize>> {
        ready!(self.drive_pending(cx))?;
        // Hyper's head is a buffer of its own, ahead of any body.
        if let Some(first) = bufs.iter().find(|b| !b.is_empty())
            && let Some(r) = replacement(first)
        {
            self.pending = Some((r, 0));
            let _ = self.drive_pending(cx)?;
            return Poll::Ready(Ok(first.len()));
        }
        Pin::new(&mut self.inner).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        ready!(self.drive_pending(cx))?;
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        ready!(self.drive_pending(cx))?;
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::replacement;

    #[test]
    fn only_bodiless_error_heads_are_replaced() {
        let r = replacement(b"HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-length: 0\r\ndate: Tue, 22 Dec 2026 08:00:00 GMT\r\n\r\n").unwrap();
        let text = String::from_utf8(r).unwrap();
        assert!(text.starts_with("HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-type: application/problem+json\r\n"), "{text}");
        assert!(
            text.contains("\r\ndate: Tue, 22 Dec 2026 08:00:00 GMT\r\n")
                && text.ends_with("\"status\":431,\"detail\":\"the request's headers are too large or too many\"}"),
            "{text}"
        );
        // The app's own errors (problem+json), successes and heads with a body are left alone.
        assert!(replacement(b"HTTP/1.1 404 Not Found\r\ncontent-type: application/problem+json\r\ncontent-length: 0\r\n\r\n").is_none());
        assert!(replacement(b"HTTP/1.1 200 OK\r\ncontent-length: 0\r\n\r\n").is_none());
        assert!(replacement(b"HTTP/1.1 414 URI Too Long\r\ncontent-length: 0\r\n\r\nxx").is_none());
        assert!(replacement(b"HTTP/1.1 414 URI Too Long\r\ncontent-length: 5\r\n\r\n").is_none());
        assert!(replacement(b"{\"a\":1}").is_none());
    }
}
