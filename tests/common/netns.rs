//! "Hosts" for process tests: Linux network namespaces joined by a bridge,
//! each with its own address, made by the test (as root) and removed when
//! dropped. Where namespaces cannot be made (not root, no `ip`), every host
//! is this machine's loopback, and the test says so in its output.

use std::process::Command;

pub struct Hosts {
    /// (namespace, address) per host; namespace None: loopback.
    hosts: Vec<(Option<String>, String)>,
    switch: Option<String>,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

impl Hosts {
    /// `n` hosts; `tag` keeps parallel tests apart.
    pub fn new(tag: &str, n: usize) -> Hosts {
        match Self::namespaces(tag, n) {
            Ok(h) => {
                eprintln!("hosts: {n} network namespaces on a bridge");
                h
            }
            Err(e) => {
                eprintln!("hosts: network namespaces unavailable ({e}); every host is loopback");
                Hosts {
                    hosts: (0..n).map(|_| (None, "127.0.0.1".to_string())).collect(),
                    switch: None,
                }
            }
        }
    }

    fn namespaces(tag: &str, n: usize) -> Result<Hosts, String> {
        // SAFETY: geteuid(2) has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            return Err("not root".into());
        }
        let id = std::process::id() % 100_000;
        let sw = format!("rcs{id}{tag}sw");
        // A subnet per test process and tag.
        let (a, b) = (
            (id % 200) as u8 + 20,
            tag.bytes()
                .fold(0u8, |h, c| h.wrapping_mul(31).wrapping_add(c)),
        );
        let mut h = Hosts {
            hosts: Vec::new(),
            switch: None,
        };
        ip(&["netns", "add", &sw])?;
        h.switch = Some(sw.clone());
        ip(&["-n", &sw, "link", "add", "br0", "type", "bridge"])?;
        ip(&["-n", &sw, "link", "set", "br0", "up"])?;
        for i in 0..n {
            let ns = format!("rcs{id}{tag}{i}");
            ip(&["netns", "add", &ns])?;
            h.hosts.push((Some(ns.clone()), String::new()));
            let (outer, inner) = (format!("rc{id}{tag}{i}o"), format!("rc{id}{tag}{i}i"));
            ip(&[
                "link", "add", &outer, "type", "veth", "peer", "name", &inner,
            ])?;
            ip(&["link", "set", &outer, "netns", &sw])?;
            ip(&["link", "set", &inner, "netns", &ns])?;
            ip(&["-n", &sw, "link", "set", &outer, "master", "br0", "up"])?;
            let addr = format!("10.{a}.{b}.{}", i + 1);
            ip(&[
                "-n",
                &ns,
                "addr",
                "add",
                &format!("{addr}/24"),
                "dev",
                &inner,
            ])?;
            ip(&["-n", &ns, "link", "set", &inner, "up"])?;
            ip(&["-n", &ns, "link", "set", "lo", "up"])?;
            h.hosts[i].1 = addr;
        }
        Ok(h)
    }

    /// Host `i`'s address.
    pub fn addr(&self, i: usize) -> &str {
        &self.hosts[i].1
    }

    /// A command for `bin` on host `i`.
    pub fn cmd(&self, i: usize, bin: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = match &self.hosts[i].0 {
            Some(ns) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", ns]).arg(bin);
                c
            }
            None => Command::new(bin),
        };
        c.current_dir(std::env::temp_dir());
        c
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        // Deleting a namespace deletes the veth ends in it.
        for (ns, _) in &self.hosts {
            if let Some(ns) = ns {
                let _ = ip(&["netns", "del", ns]);
            }
        }
        if let Some(sw) = &self.switch {
            let _ = ip(&["netns", "del", sw]);
        }
    }
}
