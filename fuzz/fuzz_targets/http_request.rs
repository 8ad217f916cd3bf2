//! Any byte string as what a client sends to `madrc tune`, delivered in reads of varying size
//! (the first byte sets them): the server's request reader (`crates/madrc-cli/src/web/http.rs`,
//! included as it is) never panics, never takes a body longer than its limit or than the
//! client's `Content-Length`, and refuses with a 4xx or 505.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::io::{Read, Write};
use std::time::{Duration, Instant};

#[path = "../../crates/madrc-cli/src/web/http.rs"]
#[allow(dead_code)]
mod http;

struct Client<'a> {
    data: &'a [u8],
    step: usize,
    written: Vec<u8>,
}

impl Read for Client<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.data.is_empty() {
            // A client that sends nothing more: the read times out.
            return Err(std::io::ErrorKind::TimedOut.into());
        }
        let n = buf.len().min(self.step).min(self.data.len());
        buf[..n].copy_from_slice(&self.data[..n]);
        self.data = &self.data[n..];
        Ok(n)
    }
}

impl Write for Client<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.written.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl http::Conn for Client<'_> {
    fn set_read_wait(&mut self, _: Duration) -> std::io::Result<()> {
        Ok(())
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&first, rest)) = data.split_first() else {
        return;
    };
    let limits = http::Limits {
        head: 512,
        body: 256,
        deadline: Duration::from_secs(3600),
    };
    let mut c = Client {
        data: rest,
        step: 1 + first as usize % 64,
        written: Vec::new(),
    };
    match http::read_request(&mut c, &limits, Instant::now()) {
        Ok(req) => {
            assert!(req.body.len() <= limits.body);
            assert!(!req.path.contains('?'));
            let declared = req.header("Content-Length").map_or(0, |v| v.parse::<usize>().unwrap());
            assert_eq!(req.body.len(), declared);
        }
        Err(r) => {
            assert!((400..=505).contains(&r.status), "{r:?}");
            assert!(!r.message.is_empty() && r.message.len() < 400, "{r:?}");
        }
    }
});
