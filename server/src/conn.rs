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

/// Serve `router` on `listener` until `shutdown` resolves, then finish the requests in
/// flight (as `axum::serve` does, plus hyper's header-read timeout, which it does not set).
pub async fn serve(mut listener: Listener, router: Router, header_read_timeout: Duration, shutdown: impl std::future::Future<Output = ()> + Send) -> io::Result<()> {
    // Connections watch `stop` for the shutdown and hold `alive` while they run.
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(());
    let (alive_tx, alive_rx) = tokio::sync::watch::channel(());
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let (io, remote) = tokio::select! {
            a = listener.accept() => a,
            () = &mut shutdown => break,
        };
        let svc = tower::ServiceExt::map_request(router.clone(), move |mut req: Request<hyper::body::Incoming>| {
            req.extensions_mut().insert(ConnectInfo(ClientAddr(remote)));
            req
        });
        let (mut stop, alive) = (stop_rx.clone(), alive_rx.clone());
        tokio::spawn(async move {
            // HTTP/1.1 only, as axum::serve is without its http2 feature.
            let conn = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(header_read_timeout)
                .serve_connection(TokioIo::new(io), TowerToHyperService::new(svc))
                .with_upgrades();
            let mut conn = std::pin::pin!(conn);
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
                }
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
        if let Some(first) = bufs.iter().find(|b| !b.is_empty()) {
            if let Some(r) = replacement(first) {
                self.pending = Some((r, 0));
                let _ = self.drive_pending(cx)?;
                return Poll::Ready(Ok(first.len()));
            }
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
        assert!(text.contains("\r\ndate: Tue, 22 Dec 2026 08:00:00 GMT\r\n") && text.ends_with("\"status\":431,\"detail\":\"the request's headers are too large or too many\"}"), "{text}");
        // The app's own errors (problem+json), successes and heads with a body are left alone.
        assert!(replacement(b"HTTP/1.1 404 Not Found\r\ncontent-type: application/problem+json\r\ncontent-length: 0\r\n\r\n").is_none());
        assert!(replacement(b"HTTP/1.1 200 OK\r\ncontent-length: 0\r\n\r\n").is_none());
        assert!(replacement(b"HTTP/1.1 414 URI Too Long\r\ncontent-length: 0\r\n\r\nxx").is_none());
        assert!(replacement(b"HTTP/1.1 414 URI Too Long\r\ncontent-length: 5\r\n\r\n").is_none());
        assert!(replacement(b"{\"a\":1}").is_none());
    }
}
