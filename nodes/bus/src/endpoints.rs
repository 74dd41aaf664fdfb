//! Listening on port 0: the kernel picks a free port, and the node reports
//! the one it got, so no one probes for a free port and races to bind it.
//! Zenoh's stable API does not report its listeners' ports, so they are read
//! back from the kernel: the TCP sockets in LISTEN state that this process
//! holds (Linux `/proc`).

use crate::BusError;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr};

/// The listening endpoints `requested` as bound: `tcp/HOST:0` becomes
/// `tcp/HOST:PORT` with the port this process listens on at HOST.
pub fn resolve_listening(requested: &[String]) -> Result<Vec<String>, BusError> {
    let ours = listening_sockets();
    requested
        .iter()
        .map(|e| {
            let (proto, addr) = e
                .split_once('/')
                .filter(|(p, _)| *p == "tcp" || *p == "tls")
                .ok_or_else(|| BusError::Endpoint(e.clone()))?;
            let (host, port) = addr
                .rsplit_once(':')
                .ok_or_else(|| BusError::Endpoint(e.clone()))?;
            if port != "0" {
                return Ok(e.clone());
            }
            let ip: IpAddr = host
                .trim_matches(|c| c == '[' || c == ']')
                .parse()
                .map_err(|_| BusError::Endpoint(e.clone()))?;
            let mut ports: Vec<u16> = ours
                .iter()
                .filter(|(a, _)| *a == ip || a.is_unspecified())
                .map(|(_, p)| *p)
                .collect();
            ports.sort_unstable();
            ports.dedup();
            match ports.as_slice() {
                [p] => Ok(format!("{proto}/{host}:{p}")),
                [] => Err(BusError::Zenoh(format!(
                    "{e}: no listening socket of this process found at {host}"
                ))),
                many => Err(BusError::Zenoh(format!(
                    "{e}: this process listens on several ports at {host} ({many:?}); give the port"
                ))),
            }
        })
        .collect()
}

/// (address, port) of every TCP socket in LISTEN state this process holds.
fn listening_sockets() -> Vec<(IpAddr, u16)> {
    let inodes: Vec<String> = std::fs::read_dir("/proc/self/fd")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| std::fs::read_link(e.path()).ok())
        .filter_map(|l| {
            let l = l.to_string_lossy().into_owned();
            l.strip_prefix("socket:[")
                .and_then(|r| r.strip_suffix(']'))
                .map(str::to_string)
        })
        .collect();
    let mut out = Vec::new();
    for (file, v6) in [("/proc/self/net/tcp", false), ("/proc/self/net/tcp6", true)] {
        let Ok(text) = std::fs::read_to_string(file) else {
            continue;
        };
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            // sl local rem st tx:rx tr:when retr uid timeout inode
            if f.len() < 10 || f[3] != "0A" || !inodes.iter().any(|i| i == f[9]) {
                continue;
            }
            if let Some(a) = parse_addr(f[1], v6) {
                out.push(a);
            }
        }
    }
    out
}

/// `0100007F:1F90` (IPv4, host-order words) → 127.0.0.1:8080.
fn parse_addr(s: &str, v6: bool) -> Option<(IpAddr, u16)> {
    let (a, p) = s.split_once(':')?;
    let port = u16::from_str_radix(p, 16).ok()?;
    let words: Vec<u32> = (0..a.len() / 8)
        .map(|i| u32::from_str_radix(&a[8 * i..8 * i + 8], 16))
        .collect::<Result<_, _>>()
        .ok()?;
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_ne_bytes()).collect();
    let ip = if v6 {
        let b: [u8; 16] = bytes.try_into().ok()?;
        IpAddr::V6(Ipv6Addr::from(b))
    } else {
        let b: [u8; 4] = bytes.try_into().ok()?;
        IpAddr::V4(Ipv4Addr::from(b))
    };
    Some((ip, port))
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_bound_port_zero_listener_is_found() {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = l.local_addr().unwrap().port();
        let got = super::resolve_listening(&["tcp/127.0.0.1:0".into()]).unwrap();
        assert_eq!(got, vec![format!("tcp/127.0.0.1:{port}")]);
        // An explicit port is kept as given.
        let kept = super::resolve_listening(&["tcp/127.0.0.1:7447".into()]).unwrap();
        assert_eq!(kept, vec!["tcp/127.0.0.1:7447".to_string()]);
    }
}
