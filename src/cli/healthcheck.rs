//! `fusion-nav healthcheck`: one blocking HTTP/1.1 `GET` of the service's health endpoint,
//! exit status 0 on `200` and 1 otherwise. It is the Docker `HEALTHCHECK` (slim and
//! distroless images have no curl), so it uses nothing but `std::net::TcpStream`.

use std::io::{Read as _, Write as _};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs as _};
use std::time::{Duration, Instant};

/// The URL probed when neither `--url` nor `FUSION_NAV_ADDR` says otherwise.
pub const DEFAULT_URL: &str = "http://127.0.0.1:8080/healthz";

/// Largest response head read, bytes (the status line is all that matters).
const MAX_HEAD_BYTES: usize = 8 << 10;

/// Arguments of `fusion-nav healthcheck`.
#[derive(Clone, Debug, clap::Args)]
pub struct HealthcheckArgs {
    /// URL to GET (`http://` only). Default: `/healthz` on the port of `FUSION_NAV_ADDR`
    /// (on loopback when that address is unspecified), else http://127.0.0.1:8080/healthz.
    #[arg(long, env = "FUSION_NAV_HEALTHCHECK_URL")]
    pub url: Option<String>,
    /// Timeout of the whole probe (connect, send, read), milliseconds.
    #[arg(long, default_value_t = 2_000)]
    pub timeout_ms: u64,
}

/// Why a probe failed.
#[derive(Debug, thiserror::Error)]
pub enum HealthcheckError {
    /// The URL is not `http://host[:port][/path]`.
    #[error("bad URL `{0}`: expected http://host[:port][/path]")]
    BadUrl(String),
    /// The host did not resolve.
    #[error("cannot resolve `{0}`")]
    Resolve(String),
    /// Connecting, writing or reading failed or timed out.
    #[error("cannot reach {url}")]
    Io {
        /// The URL probed.
        url: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The answer is not an HTTP/1.x status line.
    #[error("{0}: not an HTTP response")]
    NotHttp(String),
    /// The server answered with another status than 200.
    #[error("{url}: status {status}")]
    Status {
        /// The URL probed.
        url: String,
        /// The status code received.
        status: u16,
    },
}

/// A parsed `http://` URL.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HttpUrl {
    /// Host name or IP literal (IPv6 without brackets).
    pub host: String,
    /// TCP port (80 when absent).
    pub port: u16,
    /// Path and query, starting with `/`.
    pub path: String,
}

impl HttpUrl {
    /// Parses `http://host[:port][/path]`; IPv6 hosts go in brackets.
    pub fn parse(url: &str) -> Result<Self, HealthcheckError> {
        let bad = || HealthcheckError::BadUrl(url.to_owned());
        let rest = url.strip_prefix("http://").ok_or_else(bad)?;
        let (authority, path) = match rest.find('/') {
            Some(i) => (&rest[..i], &rest[i..]),
            None => (rest, "/"),
        };
        let (host, port) = if let Some(bracketed) = authority.strip_prefix('[') {
            let (host, after) = bracketed.split_once(']').ok_or_else(bad)?;
            let port = match after.strip_prefix(':') {
                Some(port) => port.parse().map_err(|_| bad())?,
                None if after.is_empty() => 80,
                None => return Err(bad()),
            };
            (host, port)
        } else {
            match authority.rsplit_once(':') {
                Some((host, port)) => (host, port.parse().map_err(|_| bad())?),
                None => (authority, 80),
            }
        };
        if host.is_empty() || path.chars().any(|c| c.is_whitespace() || c.is_control()) {
            return Err(bad());
        }
        Ok(Self { host: host.to_owned(), port, path: path.to_owned() })
    }

    fn host_header(&self) -> String {
        let host = if self.host.contains(':') { format!("[{}]", self.host) } else { self.host.clone() };
        if self.port == 80 { host } else { format!("{host}:{}", self.port) }
    }
}

/// The default probe URL for a service configured to listen on `addr` (a
/// `FUSION_NAV_ADDR` value): `/healthz` on that port, on loopback when the address is
/// unspecified (`0.0.0.0` or `[::]`). `None` when `addr` is not a socket address.
pub fn url_for_addr(addr: &str) -> Option<String> {
    let mut addr: SocketAddr = addr.trim().parse().ok()?;
    if addr.ip().is_unspecified() {
        addr.set_ip(if addr.is_ipv4() {
            [127, 0, 0, 1].into()
        } else {
            std::net::Ipv6Addr::LOCALHOST.into()
        });
    }
    Some(format!("http://{addr}/healthz"))
}

/// GETs `url` and returns the status code, all within `timeout`.
pub fn probe(url: &str, timeout: Duration) -> Result<u16, HealthcheckError> {
    let parsed = HttpUrl::parse(url)?;
    let deadline = Instant::now() + timeout;
    let io = |source| HealthcheckError::Io { url: url.to_owned(), source };
    let remaining = || {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            Err(std::io::Error::new(std::io::ErrorKind::TimedOut, "timed out"))
        } else {
            Ok(left)
        }
    };
    let addrs: Vec<SocketAddr> = (parsed.host.as_str(), parsed.port)
        .to_socket_addrs()
        .map_err(|_| HealthcheckError::Resolve(parsed.host.clone()))?
        .collect();
    let mut last_error = std::io::Error::new(std::io::ErrorKind::NotFound, "no address");
    let mut stream = None;
    for addr in addrs {
        match TcpStream::connect_timeout(&addr, remaining().map_err(io)?) {
            Ok(s) => {
                stream = Some(s);
                break;
            }
            Err(error) => last_error = error,
        }
    }
    let mut stream = stream.ok_or_else(|| io(last_error))?;
    stream.set_write_timeout(Some(remaining().map_err(io)?)).map_err(io)?;
    let request = format!(
        "GET {} HTTP/1.1\r\nHost: {}\r\nUser-Agent: fusion-nav-healthcheck\r\nAccept: */*\r\nConnection: close\r\n\r\n",
        parsed.path,
        parsed.host_header()
    );
    stream.write_all(request.as_bytes()).map_err(io)?;
    let mut head = Vec::with_capacity(256);
    let mut buf = [0u8; 512];
    while !head.windows(2).any(|w| w == b"\r\n") && head.len() < MAX_HEAD_BYTES {
        stream.set_read_timeout(Some(remaining().map_err(io)?)).map_err(io)?;
        let n = stream.read(&mut buf).map_err(io)?;
        if n == 0 {
            break;
        }
        head.extend_from_slice(&buf[..n]);
    }
    parse_status(&head).ok_or_else(|| HealthcheckError::NotHttp(url.to_owned()))
}

/// The status code of an HTTP/1.x status line at the start of `head`.
fn parse_status(head: &[u8]) -> Option<u16> {
    let line_end = head.windows(2).position(|w| w == b"\r\n")?;
    let line = std::str::from_utf8(&head[..line_end]).ok()?;
    let mut parts = line.split(' ');
    let version = parts.next()?;
    if !version.starts_with("HTTP/1.") {
        return None;
    }
    let code = parts.next()?;
    if code.len() != 3 {
        return None;
    }
    code.parse().ok()
}

/// Probes the service; an error (exit status 1) unless it answers 200.
pub fn run(args: HealthcheckArgs) -> anyhow::Result<()> {
    let url = args
        .url
        .filter(|url| !url.is_empty())
        .or_else(|| std::env::var("FUSION_NAV_ADDR").ok().and_then(|addr| url_for_addr(&addr)))
        .unwrap_or_else(|| DEFAULT_URL.to_owned());
    let status = probe(&url, Duration::from_millis(args.timeout_ms))?;
    if status != 200 {
        return Err(HealthcheckError::Status { url, status }.into());
    }
    println!("{url}: ok");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::TcpListener;

    /// Serves one connection with `response`, returning what the client sent.
    fn serve_once(response: &'static [u8]) -> (String, std::thread::JoinHandle<String>) {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let url = format!("http://{}/healthz", listener.local_addr().expect("addr"));
        let handle = std::thread::spawn(move || {
            let (mut stream, _) = listener.accept().expect("accept");
            let mut request = Vec::new();
            let mut buf = [0u8; 256];
            while !request.ends_with(b"\r\n\r\n") {
                let n = stream.read(&mut buf).expect("read");
                if n == 0 {
                    break;
                }
                request.extend_from_slice(&buf[..n]);
            }
            stream.write_all(response).expect("write");
            String::from_utf8(request).expect("utf8")
        });
        (url, handle)
    }

    #[test]
    fn parses_urls() {
        let url = HttpUrl::parse("http://127.0.0.1:8080/healthz").expect("parses");
        assert_eq!(url, HttpUrl { host: "127.0.0.1".into(), port: 8080, path: "/healthz".into() });
        let url = HttpUrl::parse("http://example").expect("parses");
        assert_eq!((url.port, url.path.as_str()), (80, "/"));
        let url = HttpUrl::parse("http://[::1]:9/x?y=1").expect("parses");
        assert_eq!((url.host.as_str(), url.port, url.path.as_str()), ("::1", 9, "/x?y=1"));
        for bad in ["https://a/", "http://", "http://a:x/", "http://a:99999/", "http://[::1/", "http://a/b c"]
        {
            assert!(HttpUrl::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn default_url_follows_the_listen_address() {
        assert_eq!(url_for_addr("0.0.0.0:9000").as_deref(), Some("http://127.0.0.1:9000/healthz"));
        assert_eq!(url_for_addr("[::]:81").as_deref(), Some("http://[::1]:81/healthz"));
        assert_eq!(url_for_addr("10.0.0.2:8080").as_deref(), Some("http://10.0.0.2:8080/healthz"));
        assert_eq!(url_for_addr("nonsense"), None);
    }

    #[test]
    fn status_200_is_healthy_and_the_request_is_well_formed() {
        let (url, server) = serve_once(b"HTTP/1.1 200 OK\r\ncontent-length: 15\r\n\r\n{\"status\":\"ok\"}");
        assert_eq!(probe(&url, Duration::from_secs(5)).expect("probe"), 200);
        let request = server.join().expect("server");
        assert!(request.starts_with("GET /healthz HTTP/1.1\r\n"), "{request}");
        assert!(request.contains("\r\nHost: 127.0.0.1:"), "{request}");
    }

    #[test]
    fn other_statuses_and_garbage_are_reported() {
        let (url, server) = serve_once(b"HTTP/1.1 503 Service Unavailable\r\n\r\n");
        assert_eq!(probe(&url, Duration::from_secs(5)).expect("probe"), 503);
        server.join().expect("server");
        let (url, server) = serve_once(b"SSH-2.0-OpenSSH\r\n");
        assert!(matches!(probe(&url, Duration::from_secs(5)), Err(HealthcheckError::NotHttp(_))));
        server.join().expect("server");
    }

    #[test]
    fn a_closed_port_fails() {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let url = format!("http://{}/healthz", listener.local_addr().expect("addr"));
        drop(listener);
        assert!(matches!(probe(&url, Duration::from_secs(2)), Err(HealthcheckError::Io { .. })));
    }

    #[test]
    fn a_silent_server_times_out() {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let url = format!("http://{}/healthz", listener.local_addr().expect("addr"));
        let error = probe(&url, Duration::from_millis(200)).expect_err("times out");
        assert!(matches!(error, HealthcheckError::Io { .. }), "{error}");
        drop(listener);
    }
}
