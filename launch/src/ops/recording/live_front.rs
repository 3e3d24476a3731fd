//! Foxglove's WebSocket protocol v1 under both its names. The foxglove SDK's server answers only
//! the new name, `foxglove.sdk.v1`; viewers from before the rename (older Foxglove releases,
//! Lichtblick before its 1.22) offer only `foxglove.websocket.v1`, the same protocol. The live
//! view listens here, in front of the SDK's server on a loopback port of its own: a handshake
//! that offers only the old name is passed on offering the new one, and its answer is given back
//! under the old one; every other byte is copied through unchanged (the accept key does not
//! depend on the subprotocol).

use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The protocol's name in the SDK's server.
pub const NEW_NAME: &str = "foxglove.sdk.v1";
/// Its name before the rename.
pub const OLD_NAME: &str = "foxglove.websocket.v1";
/// Longest handshake head read (bytes).
const MAX_HEAD: usize = 16 * 1024;

/// The listening front; dropping it stops accepting (open connections end with the server).
pub struct Front {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Front {
    /// Accept on `l` for the server at `backend`.
    pub fn start(l: TcpListener, backend: SocketAddr) -> io::Result<Self> {
        let addr = l.local_addr()?;
        l.set_nonblocking(true)?;
        let stop = Arc::new(AtomicBool::new(false));
        let stopping = stop.clone();
        let thread = std::thread::Builder::new()
            .name("ws-front".into())
            .spawn(move || {
                while !stopping.load(Ordering::Relaxed) {
                    match l.accept() {
                        Ok((client, _)) => {
                            let _ = client.set_nonblocking(false);
                            let _ = std::thread::Builder::new()
                                .name("ws-front-conn".into())
                                .spawn(move || {
                                    if let Err(e) = relay(client, backend) {
                                        tracing::debug!("live view connection: {e}");
                                    }
                                });
                        }
                        Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                            std::thread::sleep(Duration::from_millis(20));
                        }
                        Err(e) => {
                            tracing::warn!("live view: accepting: {e}");
                            std::thread::sleep(Duration::from_millis(200));
                        }
                    }
                }
            })?;
        Ok(Self {
            addr,
            stop,
            thread: Some(thread),
        })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
}

impl Drop for Front {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Read up to the end of an HTTP head (`\r\n\r\n`): the head and any bytes after it.
fn read_head(s: &mut TcpStream) -> io::Result<(Vec<u8>, Vec<u8>)> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 2048];
    loop {
        if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let rest = buf.split_off(i + 4);
            return Ok((buf, rest));
        }
        if buf.len() > MAX_HEAD {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "handshake too long",
            ));
        }
        let n = s.read(&mut chunk)?;
        if n == 0 {
            return Err(io::Error::new(
                io::ErrorKind::UnexpectedEof,
                "closed in the handshake",
            ));
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// The offered subprotocols of a request head, when it has the header.
fn offered(head: &str) -> Option<Vec<String>> {
    let mut found: Option<Vec<String>> = None;
    for line in head.split("\r\n") {
        if let Some((k, v)) = line.split_once(':')
            && k.trim().eq_ignore_ascii_case("sec-websocket-protocol")
        {
            found
                .get_or_insert_with(Vec::new)
                .extend(v.split(',').map(|p| p.trim().to_string()));
        }
    }
    found
}

/// `head` with every subprotocol header replaced by one line naming `name`.
fn with_protocol(head: &str, name: &str) -> String {
    let mut out = String::with_capacity(head.len());
    let mut done = false;
    for line in head.split_inclusive("\r\n") {
        let is_proto = line
            .split_once(':')
            .is_some_and(|(k, _)| k.trim().eq_ignore_ascii_case("sec-websocket-protocol"));
        if !is_proto {
            out.push_str(line);
        } else if !done {
            out.push_str(&format!("Sec-WebSocket-Protocol: {name}\r\n"));
            done = true;
        }
    }
    out
}

/// A request head as the server takes it, and whether the answer must be renamed back.
pub fn translate_request(head: &str) -> (String, bool) {
    match offered(head) {
        Some(p)
            if !p.iter().any(|x| x.starts_with(NEW_NAME)) && p.iter().any(|x| x == OLD_NAME) =>
        {
            (with_protocol(head, NEW_NAME), true)
        }
        _ => (head.to_string(), false),
    }
}

/// A response head with the protocol renamed back to the old name (when the server took it).
pub fn translate_response(head: &str) -> String {
    match offered(head) {
        Some(p) if p.iter().any(|x| x == NEW_NAME) => with_protocol(head, OLD_NAME),
        _ => head.to_string(),
    }
}

fn relay(mut client: TcpStream, backend: SocketAddr) -> io::Result<()> {
    client.set_read_timeout(Some(Duration::from_secs(10)))?;
    let (head, rest) = read_head(&mut client)?;
    client.set_read_timeout(None)?;
    let head = String::from_utf8_lossy(&head).into_owned();
    let (head, rename) = translate_request(&head);
    let mut server = TcpStream::connect(backend)?;
    server.set_nodelay(true)?;
    client.set_nodelay(true)?;
    server.write_all(head.as_bytes())?;
    server.write_all(&rest)?;
    let (answer, more) = read_head(&mut server)?;
    let answer = String::from_utf8_lossy(&answer).into_owned();
    let answer = if rename {
        translate_response(&answer)
    } else {
        answer
    };
    client.write_all(answer.as_bytes())?;
    client.write_all(&more)?;
    let (mut c_in, mut s_out) = (client.try_clone()?, server.try_clone()?);
    let up = std::thread::spawn(move || {
        let _ = io::copy(&mut c_in, &mut s_out);
        let _ = s_out.shutdown(Shutdown::Write);
    });
    let _ = io::copy(&mut server, &mut client);
    let _ = client.shutdown(Shutdown::Both);
    let _ = up.join();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const REQ: &str = "GET / HTTP/1.1\r\nHost: x\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\nSec-WebSocket-Key: k\r\n\r\n";

    #[test]
    fn only_a_handshake_with_the_old_name_alone_is_renamed() {
        let (r, rename) = translate_request(REQ);
        assert!(rename);
        assert!(
            r.contains("\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n"),
            "{r}"
        );
        assert!(r.ends_with("Sec-WebSocket-Key: k\r\n\r\n"), "{r}");
        // Both names offered (current Foxglove): passed on as it is.
        let both = REQ.replace(
            "foxglove.websocket.v1",
            "foxglove.websocket.v1, foxglove.sdk.v1",
        );
        assert_eq!(translate_request(&both), (both.clone(), false));
        // No subprotocol, or another one: the server decides (it refuses).
        let none = "GET / HTTP/1.1\r\nHost: x\r\n\r\n";
        assert_eq!(translate_request(none), (none.to_string(), false));
        let other = REQ.replace("foxglove.websocket.v1", "chat");
        assert!(!translate_request(&other).1);
        let answer = "HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\nsec-websocket-accept: a\r\n\r\n";
        let back = translate_response(answer);
        assert!(
            back.contains("Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n"),
            "{back}"
        );
        assert!(back.contains("sec-websocket-accept: a\r\n\r\n"));
    }
}
