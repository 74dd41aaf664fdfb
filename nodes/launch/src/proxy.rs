//! A user-space TCP proxy that adds a fixed delay to every byte in each
//! direction: a slow link on loopback, for `run --link-delay-ms` and
//! `bench --latency` (the kernel here has no netem). Throughput is not
//! limited: each direction is a reader that stamps what it reads and a
//! writer that sends it when its stamp is `one_way` old.

use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

/// A running proxy; it stops accepting when dropped (open links end with
/// this process).
pub struct DelayProxy {
    /// Where to connect instead of the target (`tcp/127.0.0.1:PORT`).
    pub endpoint: String,
    stop: Arc<AtomicBool>,
}

impl Drop for DelayProxy {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// `tcp/HOST:PORT` → a socket address.
pub fn socket_of(endpoint: &str) -> Result<SocketAddr, String> {
    let hp = endpoint
        .strip_prefix("tcp/")
        .ok_or_else(|| format!("`{endpoint}` is not a tcp/HOST:PORT endpoint"))?;
    hp.parse().map_err(|e| format!("`{endpoint}`: {e}"))
}

/// Listen on a free loopback port and forward every connection to `target`,
/// `round_trip / 2` later each way.
pub fn start(target: SocketAddr, round_trip: Duration) -> std::io::Result<DelayProxy> {
    let listener = TcpListener::bind("127.0.0.1:0")?;
    listener.set_nonblocking(true)?;
    let endpoint = format!("tcp/{}", listener.local_addr()?);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let one_way = round_trip / 2;
    std::thread::spawn(move || {
        while !flag.load(Ordering::Relaxed) {
            match listener.accept() {
                Ok((down, _)) => {
                    let _ = down.set_nonblocking(false);
                    if let Ok(up) = TcpStream::connect(target) {
                        link(down, up, one_way);
                    }
                }
                Err(_) => std::thread::sleep(Duration::from_millis(5)),
            }
        }
    });
    Ok(DelayProxy { endpoint, stop })
}

/// Both directions of one connection.
fn link(a: TcpStream, b: TcpStream, one_way: Duration) {
    let _ = a.set_nodelay(true);
    let _ = b.set_nodelay(true);
    for (from, to) in [(&a, &b), (&b, &a)] {
        if let (Ok(from), Ok(to)) = (from.try_clone(), to.try_clone()) {
            pump(from, to, one_way);
        }
    }
}

/// Copy `from` to `to`, each chunk sent `delay` after it was read.
fn pump(mut from: TcpStream, mut to: TcpStream, delay: Duration) {
    let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
    std::thread::spawn(move || {
        let mut buf = vec![0u8; 64 * 1024];
        loop {
            match from.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    if tx
                        .send((Instant::now() + delay, buf[..n].to_vec()))
                        .is_err()
                    {
                        break;
                    }
                }
            }
        }
    });
    std::thread::spawn(move || {
        for (due, bytes) in rx {
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
            if to.write_all(&bytes).is_err() {
                break;
            }
        }
        let _ = to.shutdown(Shutdown::Write);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An echo server behind the proxy: the round trip takes at least the
    /// added delay, and the bytes come back unchanged (an event-driven check:
    /// only a lower bound on time, which a busy machine cannot break).
    #[test]
    fn the_proxy_delays_and_keeps_the_bytes() {
        let echo = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = echo.local_addr().unwrap();
        std::thread::spawn(move || {
            let (mut s, _) = echo.accept().unwrap();
            let mut buf = [0u8; 1024];
            loop {
                match s.read(&mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(n) => s.write_all(&buf[..n]).unwrap(),
                }
            }
        });
        let p = start(addr, Duration::from_millis(40)).unwrap();
        let mut c = TcpStream::connect(socket_of(&p.endpoint).unwrap()).unwrap();
        let t0 = Instant::now();
        c.write_all(b"railcosim").unwrap();
        let mut got = [0u8; 9];
        c.read_exact(&mut got).unwrap();
        assert_eq!(&got, b"railcosim");
        assert!(t0.elapsed() >= Duration::from_millis(40));
    }
}
