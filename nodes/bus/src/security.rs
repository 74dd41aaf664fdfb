//! Who may join a run and what each may say: node roles, TLS with mutual
//! authentication, and Zenoh's access control (ACL) keyed on the role.
//!
//! A node's role is its identity on the bus: the common name of its TLS
//! certificate (`railcosim certs`), or its user name under the per-run secret
//! of `railcosim run`. The ACL lets each role publish only its own keys
//! (a vehicle on `vehicle_to_master/…`, the master on `master_to_vehicle/…`,
//! `control/…`, …) and lets everyone subscribe; everything else is denied.
//! Every node applies it to what it receives (`ingress`); a router applies it
//! to its clients, and its nodes trust what it forwards.

use crate::BusError;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// A node's role on the bus (its certificate's common name, its user name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Role {
    /// track-bridge-node: the coupling master.
    Master,
    /// A vehicle participant (vehicle-node, an external vehicle).
    Vehicle,
    /// comfort-monitor.
    Monitor,
    /// mcap-logger.
    Logger,
    /// `railcosim router`: forwards for its clients.
    Router,
}

impl Role {
    pub const ALL: [Role; 5] = [
        Role::Master,
        Role::Vehicle,
        Role::Monitor,
        Role::Logger,
        Role::Router,
    ];

    /// The identity's name: a certificate's common name, a user name, the
    /// stem of its files in a `certs` directory.
    pub fn name(self) -> &'static str {
        match self {
            Role::Master => "track-bridge",
            Role::Vehicle => "vehicle",
            Role::Monitor => "comfort-monitor",
            Role::Logger => "mcap-logger",
            Role::Router => "router",
        }
    }

    /// The role of a node binary (`track-bridge-node`, `vehicle-node`, …).
    pub fn of_node(node: &str) -> Option<Role> {
        Some(match node {
            "track-bridge-node" | "track-bridge" => Role::Master,
            "vehicle-node" | "vehicle" | "rust-vehicle" | "bench-echo" => Role::Vehicle,
            "comfort-monitor" => Role::Monitor,
            "mcap-logger" => Role::Logger,
            "router" => Role::Router,
            _ => return None,
        })
    }

    /// What this role may send: (ACL messages, key expressions). Everyone
    /// may also subscribe and query (`LISTEN`).
    fn sends(self) -> Vec<(&'static [&'static str], Vec<&'static str>)> {
        const PUT: &[&str] = &["put", "delete"];
        const TOKEN: &[&str] = &["liveliness_token"];
        match self {
            Role::Master => vec![
                (
                    PUT,
                    vec![
                        "railcosim/*/master_to_vehicle/**",
                        "railcosim/*/master_to_logger/**",
                        "railcosim/*/to_monitor/**",
                        "railcosim/*/control/**",
                    ],
                ),
                (
                    &["declare_queryable", "reply"],
                    vec!["railcosim/*/master/scenario"],
                ),
                (TOKEN, vec!["railcosim/*/alive/track-bridge"]),
            ],
            Role::Vehicle => vec![
                (PUT, vec!["railcosim/*/vehicle_to_master/**"]),
                (TOKEN, vec!["railcosim/*/alive/vehicle-$*"]),
            ],
            Role::Monitor => vec![
                (PUT, vec!["railcosim/*/monitor/**"]),
                (TOKEN, vec!["railcosim/*/alive/comfort-monitor"]),
            ],
            Role::Logger => vec![
                (PUT, vec!["railcosim/*/logger/**"]),
                (TOKEN, vec!["railcosim/*/alive/mcap-logger"]),
            ],
            Role::Router => vec![(ALL_MESSAGES, vec!["railcosim/**"])],
        }
    }
}

const ALL_MESSAGES: &[&str] = &[
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
];

/// What every identity may do: listen to anything of a run, ask the scenario.
const LISTEN: &[&str] = &[
    "declare_subscriber",
    "declare_liveliness_subscriber",
    "liveliness_query",
    "query",
];

/// How a peer's role is told: the common name of its certificate (TLS) or
/// its user name (user/password authentication).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IdentifiedBy {
    CertCommonName,
    Username,
}

/// Zenoh's `access_control` section: default deny; each role may send its
/// own keys, everyone may listen; what this node sends is not restricted
/// (its own role is the sender; the receiver checks).
pub fn access_control(by: IdentifiedBy) -> Value {
    let mut rules = vec![
        json!({"id": "listen", "messages": LISTEN, "key_exprs": ["railcosim/**"],
               "flows": ["ingress", "egress"], "permission": "allow"}),
        json!({"id": "send", "messages": ALL_MESSAGES, "key_exprs": ["railcosim/**"],
               "flows": ["egress"], "permission": "allow"}),
    ];
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for role in Role::ALL {
        let mut ids = vec!["listen".to_string(), "send".to_string()];
        for (i, (messages, keys)) in role.sends().into_iter().enumerate() {
            let id = format!("{}-{i}", role.name());
            rules.push(json!({"id": id, "messages": messages, "key_exprs": keys,
                              "flows": ["ingress"], "permission": "allow"}));
            ids.push(id);
        }
        let field = match by {
            IdentifiedBy::CertCommonName => "cert_common_names",
            IdentifiedBy::Username => "usernames",
        };
        subjects.push(json!({"id": role.name(), field: [role.name()]}));
        policies.push(json!({"id": role.name(), "rules": ids, "subjects": [role.name()]}));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// The files of one role in a certificates directory.
#[derive(Debug, Clone)]
pub struct TlsFiles {
    pub ca: PathBuf,
    pub certificate: PathBuf,
    pub private_key: PathBuf,
}

impl TlsFiles {
    /// `DIR/ca.pem`, `DIR/<role>.pem`, `DIR/<role>.key`, checked to exist.
    pub fn of(dir: &Path, role: Role) -> Result<TlsFiles, BusError> {
        let f = TlsFiles {
            ca: dir.join("ca.pem"),
            certificate: dir.join(format!("{}.pem", role.name())),
            private_key: dir.join(format!("{}.key", role.name())),
        };
        for p in [&f.ca, &f.certificate, &f.private_key] {
            if !p.is_file() {
                return Err(BusError::Tls(format!(
                    "{} is missing (make the directory with `railcosim certs --out {}`)",
                    p.display(),
                    dir.display()
                )));
            }
        }
        Ok(f)
    }

    /// Zenoh's `transport/link/tls` section: this role's certificate on both
    /// sides of a link, the peer's checked against the run's CA (mutual
    /// authentication). Role certificates name roles, not hosts, so host
    /// names are not verified: trust is the CA's signature, and what a peer
    /// may say is its role's (the ACL).
    pub fn zenoh_section(&self) -> Value {
        let s = |p: &Path| p.to_string_lossy().into_owned();
        json!({
            "root_ca_certificate": s(&self.ca),
            "listen_certificate": s(&self.certificate),
            "listen_private_key": s(&self.private_key),
            "connect_certificate": s(&self.certificate),
            "connect_private_key": s(&self.private_key),
            "enable_mtls": true,
            "verify_name_on_connect": false,
        })
    }
}

/// Make a CA and one certificate per role in `dir` (created; private keys
/// mode 0600). Returns the files written. Refuses to overwrite a CA.
pub fn make_certs(dir: &Path) -> Result<Vec<PathBuf>, BusError> {
    use rcgen::{
        BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair,
        KeyUsagePurpose,
    };
    let e = |e: rcgen::Error| BusError::Tls(e.to_string());
    let io = |p: &Path, e: std::io::Error| BusError::Tls(format!("{}: {e}", p.display()));
    if dir.join("ca.pem").exists() {
        return Err(BusError::Tls(format!(
            "{} already holds a CA (ca.pem): remove it or choose another directory",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir).map_err(|x| io(dir, x))?;
    let mut written = Vec::new();
    let mut write = |name: String, text: String, secret: bool| -> Result<(), BusError> {
        let p = dir.join(name);
        write_file(&p, text.as_bytes(), secret).map_err(|x| io(&p, x))?;
        written.push(p);
        Ok(())
    };
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).map_err(e)?;
    ca_params
        .distinguished_name
        .push(DnType::CommonName, "railcosim run CA");
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca_params.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    let ca_key = KeyPair::generate().map_err(e)?;
    let ca = ca_params.self_signed(&ca_key).map_err(e)?;
    write("ca.pem".into(), ca.pem(), false)?;
    write("ca.key".into(), ca_key.serialize_pem(), true)?;
    for role in Role::ALL {
        // The role as a DNS name too: rustls wants a subject alternative name.
        let mut p = CertificateParams::new(vec![role.name().to_string()]).map_err(e)?;
        p.distinguished_name.push(DnType::CommonName, role.name());
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        p.key_usages = vec![
            KeyUsagePurpose::DigitalSignature,
            KeyUsagePurpose::KeyEncipherment,
        ];
        let key = KeyPair::generate().map_err(e)?;
        let cert = p.signed_by(&key, &ca, &ca_key).map_err(e)?;
        write(format!("{}.pem", role.name()), cert.pem(), false)?;
        write(format!("{}.key", role.name()), key.serialize_pem(), true)?;
    }
    Ok(written)
}

/// Write a file; a secret one is created mode 0600 and never through an
/// existing file or symlink.
pub fn write_file(p: &Path, bytes: &[u8], secret: bool) -> std::io::Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut o = std::fs::OpenOptions::new();
    o.write(true);
    if secret {
        o.create_new(true).mode(0o600);
    } else {
        o.create(true).truncate(true);
    }
    o.open(p)?.write_all(bytes)
}

/// A random secret: 32 bytes from the operating system's generator, hex.
pub fn random_secret() -> String {
    use rand::TryRngCore;
    let mut b = [0u8; 32];
    rand::rngs::OsRng
        .try_fill_bytes(&mut b)
        .expect("the operating system's random source");
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// The per-run secret of `railcosim run` on one machine: a password per
/// role, so that no other process can join or publish (Zenoh's user/password
/// authentication; the master admits only these users, each for its role's
/// keys). Passed to the nodes in private configuration files, never on a
/// command line.
pub struct RunSecret {
    passwords: Vec<(Role, String)>,
}

impl Default for RunSecret {
    fn default() -> Self {
        Self::new()
    }
}

impl RunSecret {
    pub fn new() -> Self {
        RunSecret {
            passwords: [Role::Master, Role::Vehicle, Role::Monitor, Role::Logger]
                .into_iter()
                .map(|r| (r, random_secret()))
                .collect(),
        }
    }

    /// Zenoh's dictionary file: `user:password` per line.
    pub fn dictionary(&self) -> String {
        self.passwords
            .iter()
            .map(|(r, p)| format!("{}:{p}\n", r.name()))
            .collect()
    }

    /// The Zenoh configuration (JSON) of `role`: peer mode, no scouting, no
    /// listener unless given by flag, connecting to `connect`, with its user
    /// and password; the master (`dictionary`: the dictionary file) admits
    /// the users and applies the role ACL by user name.
    pub fn zenoh_config(&self, role: Role, connect: &[String], dictionary: Option<&Path>) -> Value {
        let password = self
            .passwords
            .iter()
            .find(|(r, _)| *r == role)
            .map(|(_, p)| p.clone())
            .unwrap_or_default();
        let mut usrpwd = json!({"user": role.name(), "password": password});
        let mut c = json!({
            "mode": "peer",
            "listen": {"endpoints": []},
            "connect": {"endpoints": connect},
            "scouting": {"multicast": {"enabled": false}, "gossip": {"enabled": false}},
            "transport": {"shared_memory": {"enabled": false}},
        });
        if let Some(d) = dictionary {
            usrpwd["dictionary_file"] = json!(d.to_string_lossy());
            c["access_control"] = access_control(IdentifiedBy::Username);
        }
        c["transport"]["auth"] = json!({"usrpwd": usrpwd});
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_role_sends_only_its_own_keys() {
        let acl = access_control(IdentifiedBy::CertCommonName);
        assert_eq!(acl["default_permission"], "deny");
        let rules = acl["rules"].as_array().unwrap();
        let policy = |role: &str| -> Vec<String> {
            acl["policies"]
                .as_array()
                .unwrap()
                .iter()
                .find(|p| p["id"] == role)
                .unwrap()["rules"]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| r.as_str().unwrap().to_string())
                .collect()
        };
        let ingress_puts = |role: &str| -> Vec<String> {
            let ids = policy(role);
            rules
                .iter()
                .filter(|r| ids.iter().any(|i| r["id"] == i.as_str()))
                .filter(|r| {
                    r["flows"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .any(|f| f == "ingress")
                })
                .filter(|r| r["messages"].as_array().unwrap().iter().any(|m| m == "put"))
                .flat_map(|r| r["key_exprs"].as_array().unwrap().clone())
                .map(|k| k.as_str().unwrap().to_string())
                .collect()
        };
        assert_eq!(
            ingress_puts("vehicle"),
            ["railcosim/*/vehicle_to_master/**"]
        );
        assert!(ingress_puts("track-bridge").contains(&"railcosim/*/control/**".to_string()));
        assert!(!ingress_puts("comfort-monitor")
            .iter()
            .any(|k| k.contains("control") || k.contains("to_monitor")));
        // The configuration is one Zenoh accepts.
        let mut c = zenoh::Config::default();
        c.insert_json5("access_control", &acl.to_string()).unwrap();
    }
}
