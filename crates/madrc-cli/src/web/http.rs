//! The tuning server's HTTP/1.1 subset, on `std::io` alone: one request per connection
//! (`Connection: close`), a head of at most [`Limits::head`] bytes, a body only with
//! `Content-Length` and at most [`Limits::body`] bytes, read in chunks of [`CHUNK`] bytes
//! against a deadline.
//!
//! Written by hand rather than taken from a crate: with tiny_http (used before) the process
//! aborted after answering a request of `Content-Length: 99999999999` (an allocation of that
//! size), every connection had a thread of its own and reads had no deadline; hyper would bring an async runtime to a server whose
//! work is synchronous and CPU-bound. What is parsed here is small and fuzzed
//! (`fuzz/fuzz_targets/http_request.rs`). The file depends on `std` only, so that the fuzz
//! target can include it as it is.

use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// Bytes read from the socket at a time.
pub const CHUNK: usize = 8192;

/// What a request may be.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Largest request line and headers [bytes].
    pub head: usize,
    /// Largest body [bytes].
    pub body: usize,
    /// Time to receive the whole request, from the connection's start [s].
    pub deadline: Duration,
}

/// A request as read: method, path (without the query), headers, body.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Request {
    /// `GET`, `POST`, ...
    pub method: String,
    /// The target up to `?`.
    pub path: String,
    /// Header names as sent, values trimmed.
    pub headers: Vec<(String, String)>,
    /// The body (`Content-Length` bytes).
    pub body: Vec<u8>,
}

impl Request {
    /// The first header of that name (ASCII case-insensitive).
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
}

/// A request that cannot be served: the status to answer and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Refusal {
    /// HTTP status (4xx).
    pub status: u16,
    /// One sentence for the client.
    pub message: String,
}

fn refuse(status: u16, message: impl Into<String>) -> Refusal {
    Refusal {
        status,
        message: message.into(),
    }
}

/// The head of a request: everything but the body.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Head {
    /// `GET`, `POST`, ...
    pub method: String,
    /// The target up to `?`.
    pub path: String,
    /// Header names as sent, values trimmed.
    pub headers: Vec<(String, String)>,
    /// The body's length from `Content-Length` (0 without one).
    pub content_length: usize,
    /// The client sent `Expect: 100-continue`.
    pub expects_continue: bool,
}

/// Where the head ends in `buf` (the index after its blank line), if it has ended.
pub fn head_end(buf: &[u8]) -> Option<usize> {
    buf.windows(4).position(|w| w == b"\r\n\r\n").map(|i| i + 4)
}

/// Parses a complete head (`buf` up to and including its blank line) under `limits`.
pub fn parse_head(buf: &[u8], limits: &Limits) -> Result<Head, Refusal> {
    let text =
        std::str::from_utf8(buf).map_err(|_| refuse(400, "the request head is not UTF-8"))?;
    let mut lines = text.split("\r\n");
    let line = lines.next().unwrap_or("");
    let mut parts = line.split(' ');
    let (method, target, version) = match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(m), Some(t), Some(v), None) if !m.is_empty() && !t.is_empty() => (m, t, v),
        _ => {
            return Err(refuse(
                400,
                "malformed request line (allowed: METHOD TARGET HTTP/1.x)",
            ))
        }
    };
    if version != "HTTP/1.1" && version != "HTTP/1.0" {
        return Err(refuse(505, "HTTP version: allowed HTTP/1.0 and HTTP/1.1"));
    }
    if !method.bytes().all(|b| b.is_ascii_uppercase()) {
        return Err(refuse(400, "malformed method"));
    }
    let path = target.split('?').next().unwrap_or("").to_string();
    let mut headers = Vec::new();
    for l in lines {
        if l.is_empty() {
            continue;
        }
        let (k, v) = l
            .split_once(':')
            .ok_or_else(|| refuse(400, "malformed header line (allowed: Name: value)"))?;
        if k.is_empty() || k.bytes().any(|b| b <= b' ' || b == 0x7f) {
            return Err(refuse(400, "malformed header name"));
        }
        if headers.len() >= 100 {
            return Err(refuse(431, "more than 100 headers"));
        }
        headers.push((k.to_string(), v.trim().to_string()));
    }
    let find = |name: &str| {
        headers
            .iter()
            .filter(|(k, _): &&(String, String)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
            .collect::<Vec<_>>()
    };
    if !find("Transfer-Encoding").is_empty() {
        return Err(refuse(
            411,
            "Transfer-Encoding: not accepted; send the body with a Content-Length",
        ));
    }
    let content_length = match find("Content-Length").as_slice() {
        [] => 0,
        [v] => {
            // Parsed as a u64 and compared: the client's number is never an allocation size.
            let n: u64 = v.parse().map_err(|_| {
                refuse(
                    400,
                    format!(
                        "Content-Length `{}`: allowed a whole number of bytes",
                        clip(v)
                    ),
                )
            })?;
            if n > limits.body as u64 {
                return Err(refuse(
                    413,
                    format!(
                        "Content-Length {n}: the body may have at most {} bytes",
                        limits.body
                    ),
                ));
            }
            n as usize
        }
        _ => return Err(refuse(400, "Content-Length given more than once")),
    };
    let expects_continue = find("Expect")
        .iter()
        .any(|v| v.eq_ignore_ascii_case("100-continue"));
    Ok(Head {
        method: method.to_string(),
        path,
        headers,
        content_length,
        expects_continue,
    })
}

/// At most 60 characters of a client's text, control characters escaped (the escaped text at
/// most 80 characters).
pub fn clip(s: &str) -> String {
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        let piece: String = c.escape_debug().collect();
        if i == 60 || out.len() + piece.len() > 80 {
            out.push_str("...");
            break;
        }
        out.push_str(&piece);
    }
    out
}

/// A source of bytes with a per-read timeout: the connection.
pub trait Conn: Read + Write {
    /// Sets how long one read may wait (at least 1 ms).
    fn set_read_wait(&mut self, wait: Duration) -> std::io::Result<()>;
}

impl Conn for std::net::TcpStream {
    fn set_read_wait(&mut self, wait: Duration) -> std::io::Result<()> {
        self.set_read_timeout(Some(wait.max(Duration::from_millis(1))))
    }
}

/// Reads one request from `conn`, started at `start`, in chunks of [`CHUNK`] bytes: the head
/// until its blank line (at most `limits.head` bytes), then `Content-Length` bytes of body, all
/// before `start + limits.deadline` (a client that sends slowly, or promises more than it sends,
/// is answered 408 at the deadline). `Expect: 100-continue` is answered once the head is accepted.
pub fn read_request<C: Conn>(
    conn: &mut C,
    limits: &Limits,
    start: Instant,
) -> Result<Request, Refusal> {
    let end = start + limits.deadline;
    let mut buf: Vec<u8> = Vec::with_capacity(CHUNK);
    let mut chunk = [0u8; CHUNK];
    let mut fill = |conn: &mut C, buf: &mut Vec<u8>, want: usize| -> Result<(), Refusal> {
        let now = Instant::now();
        if now >= end {
            return Err(refuse(
                408,
                format!(
                    "the request did not arrive within {} s",
                    limits.deadline.as_secs_f64()
                ),
            ));
        }
        conn.set_read_wait(end - now)
            .map_err(|e| refuse(400, format!("the connection: {e}")))?;
        match conn.read(&mut chunk[..want.clamp(1, CHUNK)]) {
            Ok(0) => Err(refuse(
                400,
                "the client closed the connection before the request ended",
            )),
            Ok(n) => {
                buf.extend_from_slice(&chunk[..n]);
                Ok(())
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Err(refuse(
                    408,
                    format!(
                        "the request did not arrive within {} s",
                        limits.deadline.as_secs_f64()
                    ),
                ))
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => Ok(()),
            Err(e) => Err(refuse(400, format!("the connection: {e}"))),
        }
    };
    let split = loop {
        if let Some(i) = head_end(&buf) {
            break i;
        }
        if buf.len() >= limits.head {
            return Err(refuse(
                431,
                format!("the request head exceeds {} bytes", limits.head),
            ));
        }
        let room = limits.head + 4 - buf.len();
        fill(conn, &mut buf, room)?;
    };
    if split > limits.head + 4 {
        return Err(refuse(
            431,
            format!("the request head exceeds {} bytes", limits.head),
        ));
    }
    let head = parse_head(&buf[..split], limits)?;
    let mut body = buf.split_off(split);
    if body.len() > head.content_length {
        // Bytes past the body (a pipelined request): one request per connection, so dropped.
        body.truncate(head.content_length);
    }
    if head.expects_continue && body.len() < head.content_length {
        conn.write_all(b"HTTP/1.1 100 Continue\r\n\r\n")
            .map_err(|e| refuse(400, format!("the connection: {e}")))?;
    }
    while body.len() < head.content_length {
        let want = head.content_length - body.len();
        fill(conn, &mut body, want)?;
    }
    Ok(Request {
        method: head.method,
        path: head.path,
        headers: head.headers,
        body,
    })
}

/// The reason phrase of the statuses the server answers.
pub fn reason(status: u16) -> &'static str {
    match status {
        100 => "Continue",
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        411 => "Length Required",
        413 => "Content Too Large",
        415 => "Unsupported Media Type",
        422 => "Unprocessable Content",
        431 => "Request Header Fields Too Large",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        504 => "Gateway Timeout",
        505 => "HTTP Version Not Supported",
        _ => "Status",
    }
}

/// A response: status, content type, body; written with `Connection: close`.
#[derive(Clone, Debug)]
pub struct Response {
    /// HTTP status.
    pub status: u16,
    /// The body's media type.
    pub content_type: &'static str,
    /// The body.
    pub body: Vec<u8>,
}

impl Response {
    /// Writes the response and its headers (no caching, no sniffing, the connection closed).
    pub fn write_to(&self, w: &mut impl Write) -> std::io::Result<()> {
        let head = format!(
            "HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
            self.status,
            reason(self.status),
            self.content_type,
            self.body.len()
        );
        w.write_all(head.as_bytes())?;
        w.write_all(&self.body)?;
        w.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A client whose bytes arrive `step` at a time; past them, reads time out.
    struct Client {
        data: Vec<u8>,
        at: usize,
        step: usize,
        written: Vec<u8>,
    }

    impl Read for Client {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            if self.at == self.data.len() {
                return Err(std::io::ErrorKind::TimedOut.into());
            }
            let n = buf.len().min(self.step).min(self.data.len() - self.at);
            buf[..n].copy_from_slice(&self.data[self.at..self.at + n]);
            self.at += n;
            Ok(n)
        }
    }

    impl Write for Client {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.written.extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Conn for Client {
        fn set_read_wait(&mut self, _: Duration) -> std::io::Result<()> {
            Ok(())
        }
    }

    const LIMITS: Limits = Limits {
        head: 1024,
        body: 64,
        deadline: Duration::from_secs(60),
    };

    fn read(raw: &[u8], step: usize) -> (Result<Request, Refusal>, Vec<u8>) {
        let mut c = Client {
            data: raw.to_vec(),
            at: 0,
            step,
            written: Vec::new(),
        };
        let r = read_request(&mut c, &LIMITS, Instant::now());
        (r, c.written)
    }

    #[test]
    fn a_request_read_a_byte_at_a_time_is_the_request_read_whole() {
        let raw =
            b"POST /api/simulate?x=1 HTTP/1.1\r\nHost: h\r\nContent-Length: 5\r\n\r\nhelloEXTRA";
        let (whole, _) = read(raw, 8192);
        let (bytes, _) = read(raw, 1);
        let whole = whole.unwrap();
        assert_eq!(whole, bytes.unwrap());
        assert_eq!(whole.path, "/api/simulate");
        // Bytes past Content-Length are not the body.
        assert_eq!(whole.body, b"hello");
        assert_eq!(whole.header("host"), Some("h"));
    }

    #[test]
    fn lengths_are_checked_before_anything_is_read_or_allocated() {
        let (r, _) = read(
            b"POST / HTTP/1.1\r\nContent-Length: 18446744073709551615\r\n\r\n",
            64,
        );
        assert_eq!(r.unwrap_err().status, 413);
        let (r, _) = read(
            b"POST / HTTP/1.1\r\nContent-Length: 99999999999999999999999\r\n\r\n",
            64,
        );
        assert_eq!(r.unwrap_err().status, 400);
        let (r, _) = read(
            b"POST / HTTP/1.1\r\nContent-Length: 1\r\nContent-Length: 2\r\n\r\n",
            64,
        );
        assert_eq!(r.unwrap_err().status, 400);
        let (r, _) = read(b"POST / HTTP/1.1\r\nContent-Length: -1\r\n\r\n", 64);
        assert_eq!(r.unwrap_err().status, 400);
        let long = format!("GET /{} HTTP/1.1\r\n\r\n", "a".repeat(2000));
        let (r, _) = read(long.as_bytes(), 64);
        assert_eq!(r.unwrap_err().status, 431);
    }

    #[test]
    fn a_short_body_times_out_and_continue_is_answered() {
        let (r, written) = read(
            b"POST / HTTP/1.1\r\nExpect: 100-continue\r\nContent-Length: 50\r\n\r\n12345678",
            64,
        );
        assert_eq!(r.unwrap_err().status, 408);
        assert_eq!(written, b"HTTP/1.1 100 Continue\r\n\r\n");
        let (r, _) = read(b"GET / HTTP/1.1\r\nHost: x\r\n", 64);
        assert_eq!(r.unwrap_err().status, 408);
        let (r, _) = read(b"GET / HTTP/2.0\r\n\r\n", 64);
        assert_eq!(r.unwrap_err().status, 505);
        let (r, _) = read(b"GET  / HTTP/1.1\r\n\r\n", 64);
        assert_eq!(r.unwrap_err().status, 400);
    }

    #[test]
    fn a_clipped_text_is_short_and_escaped() {
        assert_eq!(clip("a\u{1b}[31m"), "a\\u{1b}[31m");
        assert!(clip(&"x".repeat(1000)).len() < 70);
    }
}
