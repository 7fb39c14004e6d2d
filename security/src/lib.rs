//! Secure zenoh deployments for SPINE-HT: a certificate authority, per-robot TLS certificates
//! and passwords, and zenoh configs whose access control lets only the basestation publish
//! subtasks and each agent only its own robot's deltas.
//!
//! The loopback demo runs open (`agent::link::default_config`: plain TCP on 127.0.0.1). On a
//! real network every link is:
//!
//! - **TLS with mutual authentication** (mTLS): one certificate authority per deployment signs
//!   the basestation's server certificate (common name `basestation`, its host names and
//!   addresses as subject alternative names) and one client certificate per robot (common name
//!   = the robot's name). A node whose certificate the CA did not sign cannot open a link.
//! - **user/password authentication** (zenoh `usrpwd`): each robot has a random password; the
//!   basestation holds the dictionary. A robot's certificate and username must both be its own.
//! - **access control** (zenoh `access_control`, default deny) on the basestation, which is the
//!   zenoh router every agent connects to: robot `r` (matched by certificate common name *and*
//!   username) may publish only `spine/r/{deltas,outcomes,heartbeat,snapshot}`, subscribe only
//!   to `spine/r/{subtasks,acks,labels,requests}`, and is sent only those. Nobody but the
//!   basestation's own session (local to the router, not subject to the link rules) publishes
//!   subtasks, acks, labels or requests.
//!
//! [`Deployment::generate`] makes the keys and certificates; [`Deployment::write`] writes
//! them with one zenoh JSON5 config for the basestation and one per agent (the agent configs
//! are self-contained: certificates inline, base64). The `secure-config` binary is the command
//! line. The rules themselves are [`access_control`], derived from [`protocol::Topic`].

#![warn(missing_docs)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use base64::Engine;
use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa,
    Issuer, KeyPair, KeyUsagePurpose, SanType,
};
use serde_json::{Value, json};
use thiserror::Error;

/// The basestation's listen endpoint in a generated deployment unless told otherwise.
pub const DEFAULT_LISTEN: &str = "tls/0.0.0.0:7447";
/// The endpoint agents connect to unless told otherwise.
pub const DEFAULT_CONNECT: &str = "tls/localhost:7447";
/// Common name of the basestation's certificate (and a name no robot may take).
pub const BASESTATION: &str = "basestation";
/// Longest certificate validity accepted, days.
pub const MAX_DAYS: u32 = 3650;

/// Failures, each naming what it was about.
#[derive(Debug, Error)]
pub enum SecurityError {
    /// A robot name that cannot be used.
    #[error("robot {name:?}: {problem}")]
    Robot {
        /// The name given.
        name: String,
        /// What is wrong.
        problem: String,
    },
    /// An endpoint that is not `tls/HOST:PORT`.
    #[error("endpoint {endpoint:?}: {problem}")]
    Endpoint {
        /// The endpoint given.
        endpoint: String,
        /// What is wrong.
        problem: String,
    },
    /// A host name or address that cannot go into a certificate.
    #[error("certificate host {host:?}: {problem}")]
    Host {
        /// The name given.
        host: String,
        /// What is wrong.
        problem: String,
    },
    /// Certificate generation failed.
    #[error("certificate for {subject}: {source}")]
    Certificate {
        /// Whose certificate.
        subject: String,
        /// The generator's error.
        source: rcgen::Error,
    },
    /// Validity out of range.
    #[error("validity of {days} days: must be 1 to {MAX_DAYS}")]
    Days {
        /// The value given.
        days: u32,
    },
    /// No robots.
    #[error("no robots: name at least one (--robots spot,husky,...)")]
    NoRobots,
    /// The system's random number source failed.
    #[error("random number source: {0}")]
    Random(String),
    /// A file could not be written or read.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SecurityError + '_ {
    move |source| SecurityError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What a deployment is made of.
#[derive(Debug, Clone)]
pub struct DeploymentSpec {
    /// Robot names (`protocol::keys::validate_robot`), distinct, not `basestation`.
    pub robots: Vec<String>,
    /// Endpoints the basestation listens on (`tls/HOST:PORT`).
    pub listen: Vec<String>,
    /// Endpoints the agents connect to (`tls/HOST:PORT`); their hosts go into the
    /// basestation certificate.
    pub connect: Vec<String>,
    /// More host names or IP addresses of the basestation for its certificate.
    pub hosts: Vec<String>,
    /// Certificate validity from now, days.
    pub days: u32,
}

impl Default for DeploymentSpec {
    fn default() -> Self {
        DeploymentSpec {
            robots: Vec::new(),
            listen: vec![DEFAULT_LISTEN.to_string()],
            connect: vec![DEFAULT_CONNECT.to_string()],
            hosts: Vec::new(),
            days: 365,
        }
    }
}

/// A certificate and its private key, PEM.
#[derive(Clone)]
pub struct Identity {
    /// The certificate's common name.
    pub name: String,
    /// The certificate, PEM.
    pub cert_pem: String,
    /// The private key (PKCS#8), PEM.
    pub key_pem: String,
}

impl std::fmt::Debug for Identity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Identity")
            .field("name", &self.name)
            .field("key_pem", &"<secret>")
            .finish()
    }
}

/// One robot's credentials.
#[derive(Clone)]
pub struct RobotCredentials {
    /// Certificate (common name = robot name) and key.
    pub identity: Identity,
    /// The robot's zenoh `usrpwd` password (username = robot name).
    pub password: String,
}

impl std::fmt::Debug for RobotCredentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotCredentials")
            .field("identity", &self.identity)
            .field("password", &"<secret>")
            .finish()
    }
}

/// A generated deployment: CA, basestation and robot credentials.
#[derive(Debug, Clone)]
pub struct Deployment {
    /// What it was generated from.
    pub spec: DeploymentSpec,
    /// The certificate authority (keep its key offline: it signs new robots).
    pub ca: Identity,
    /// The basestation's server identity.
    pub basestation: Identity,
    /// Per robot, in the order given.
    pub robots: Vec<RobotCredentials>,
}

/// What [`Deployment::write`] wrote.
#[derive(Debug, Clone)]
pub struct Written {
    /// The basestation's zenoh config.
    pub basestation_config: PathBuf,
    /// The basestation's password dictionary.
    pub users_file: PathBuf,
    /// Per robot: (name, zenoh config).
    pub agent_configs: Vec<(String, PathBuf)>,
    /// The CA certificate and key.
    pub ca: (PathBuf, PathBuf),
}

fn cert_error(subject: &str) -> impl FnOnce(rcgen::Error) -> SecurityError + '_ {
    move |source| SecurityError::Certificate {
        subject: subject.to_string(),
        source,
    }
}

/// Validates one robot name for a deployment.
pub fn validate_robot(name: &str) -> Result<(), SecurityError> {
    protocol::keys::validate_robot(name).map_err(|e| SecurityError::Robot {
        name: name.to_string(),
        problem: e.to_string(),
    })?;
    if name == BASESTATION {
        return Err(SecurityError::Robot {
            name: name.to_string(),
            problem: "reserved for the basestation's certificate".into(),
        });
    }
    Ok(())
}

/// The host of a `tls/HOST:PORT` endpoint (brackets of an IPv6 address removed).
pub fn endpoint_host(endpoint: &str) -> Result<String, SecurityError> {
    let bad = |problem: &str| SecurityError::Endpoint {
        endpoint: endpoint.to_string(),
        problem: problem.to_string(),
    };
    let rest = endpoint
        .strip_prefix("tls/")
        .ok_or_else(|| bad("must start with tls/ (a secure deployment has no plain links)"))?;
    let rest = rest.split('#').next().unwrap_or(rest);
    let (host, port) = rest.rsplit_once(':').ok_or_else(|| bad("no :PORT"))?;
    port.parse::<u16>()
        .map_err(|_| bad("the port is not a number 0-65535"))?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() {
        return Err(bad("no host"));
    }
    Ok(host.to_string())
}

fn random_hex(bytes: usize) -> Result<String, SecurityError> {
    let mut buf = vec![0u8; bytes];
    getrandom::fill(&mut buf).map_err(|e| SecurityError::Random(e.to_string()))?;
    Ok(buf.iter().map(|b| format!("{b:02x}")).collect())
}

fn validity(params: &mut CertificateParams, days: u32) {
    let now = time::OffsetDateTime::now_utc();
    // An hour of slack for robots whose clocks lag.
    params.not_before = now - time::Duration::hours(1);
    params.not_after = now + time::Duration::days(i64::from(days));
}

fn name(cn: &str) -> DistinguishedName {
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, cn);
    dn.push(DnType::OrganizationName, "SPINE-HT deployment");
    dn
}

/// A certificate authority of its own: what an intruder who made up a CA has. Used to build
/// a deployment's CA, and by tests to play the intruder.
pub fn new_ca(
    common_name: &str,
    days: u32,
) -> Result<(Identity, KeyPair, CertificateParams), SecurityError> {
    let key = KeyPair::generate().map_err(cert_error(common_name))?;
    let mut params = CertificateParams::default();
    params.distinguished_name = name(common_name);
    params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    params.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    validity(&mut params, days);
    let cert = params.self_signed(&key).map_err(cert_error(common_name))?;
    let identity = Identity {
        name: common_name.to_string(),
        cert_pem: cert.pem(),
        key_pem: key.serialize_pem(),
    };
    Ok((identity, key, params))
}

/// A certificate for `common_name` signed by the CA (`ca_key`, `ca_params`): a server
/// certificate for `hosts` (DNS names or IP addresses) when `server`, else a client one.
pub fn issue(
    common_name: &str,
    hosts: &[String],
    server: bool,
    days: u32,
    ca_key: &KeyPair,
    ca_params: &CertificateParams,
) -> Result<Identity, SecurityError> {
    let key = KeyPair::generate().map_err(cert_error(common_name))?;
    let mut params = CertificateParams::default();
    params.distinguished_name = name(common_name);
    for h in hosts {
        let san = match h.parse::<std::net::IpAddr>() {
            Ok(ip) => SanType::IpAddress(ip),
            Err(_) => SanType::DnsName(h.clone().try_into().map_err(|e: rcgen::Error| {
                SecurityError::Host {
                    host: h.clone(),
                    problem: e.to_string(),
                }
            })?),
        };
        params.subject_alt_names.push(san);
    }
    params.is_ca = IsCa::ExplicitNoCa;
    params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    params.extended_key_usages = vec![if server {
        ExtendedKeyUsagePurpose::ServerAuth
    } else {
        ExtendedKeyUsagePurpose::ClientAuth
    }];
    params.use_authority_key_identifier_extension = true;
    validity(&mut params, days);
    let issuer = Issuer::from_params(ca_params, ca_key);
    let cert = params
        .signed_by(&key, &issuer)
        .map_err(cert_error(common_name))?;
    Ok(Identity {
        name: common_name.to_string(),
        cert_pem: cert.pem(),
        key_pem: key.serialize_pem(),
    })
}

fn b64(pem: &str) -> String {
    base64::engine::general_purpose::STANDARD.encode(pem.as_bytes())
}

fn upward() -> Vec<protocol::Topic> {
    protocol::Topic::ALL
        .into_iter()
        .filter(|t| t.direction() == protocol::keys::Direction::ToBasestation)
        .collect()
}

fn downward() -> Vec<protocol::Topic> {
    protocol::Topic::ALL
        .into_iter()
        .filter(|t| t.direction() == protocol::keys::Direction::ToAgent)
        .collect()
}

fn keys(robot: &str, topics: &[protocol::Topic]) -> Vec<String> {
    topics
        .iter()
        .map(|t| format!("{}/{robot}/{}", protocol::keys::PREFIX, t.as_str()))
        .collect()
}

/// The basestation's `access_control` section: default deny; per robot `r`, a subject
/// matching certificate common name `r` and username `r` together, allowed to
///
/// - put (ingress) on `spine/r/{deltas,outcomes,heartbeat,snapshot}`;
/// - declare subscribers (ingress) on `spine/r/{subtasks,acks,labels,requests}`;
/// - be sent (egress) puts on those four keys;
/// - learn (egress) of subscribers on `spine/*/{deltas,...}` and `spine/r/{deltas,...}`
///   (the basestation's subscriptions, so the agent's publishers know where to send).
///
/// Anything else from or to a link — a put on `spine/*/subtasks`, another robot's keys,
/// queries, liveliness — is denied.
pub fn access_control(robots: &[String]) -> Value {
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for r in robots {
        let up = keys(r, &upward());
        let down = keys(r, &downward());
        let mut up_decl = keys("*", &upward());
        up_decl.extend(up.iter().cloned());
        rules.push(json!({
            "id": format!("{r}_publish"), "permission": "allow", "flows": ["ingress"],
            "messages": ["put"], "key_exprs": up,
        }));
        rules.push(json!({
            "id": format!("{r}_subscribe"), "permission": "allow", "flows": ["ingress"],
            "messages": ["declare_subscriber"], "key_exprs": down,
        }));
        rules.push(json!({
            "id": format!("{r}_receive"), "permission": "allow", "flows": ["egress"],
            "messages": ["put"], "key_exprs": down,
        }));
        rules.push(json!({
            "id": format!("{r}_subscribers"), "permission": "allow", "flows": ["egress"],
            "messages": ["declare_subscriber"], "key_exprs": up_decl,
        }));
        subjects.push(json!({
            "id": format!("robot_{r}"),
            "cert_common_names": [r],
            "usernames": [r],
        }));
        policies.push(json!({
            "id": format!("policy_{r}"),
            "rules": [format!("{r}_publish"), format!("{r}_subscribe"),
                      format!("{r}_receive"), format!("{r}_subscribers")],
            "subjects": [format!("robot_{r}")],
        }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// A zenoh config for the basestation's router: TLS listener on `listen` with mutual
/// authentication against `ca_pem`, passwords from `users_file`, scouting off, and the
/// [`access_control`] rules for `robots`.
pub fn basestation_config(
    ca_pem: &str,
    server: &Identity,
    users_file: &Path,
    listen: &[String],
    robots: &[String],
) -> Value {
    json!({
        "mode": "router",
        "listen": { "endpoints": listen },
        "connect": { "endpoints": [] },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "adminspace": { "enabled": false },
        "transport": {
            "link": { "tls": {
                "root_ca_certificate_base64": b64(ca_pem),
                "listen_certificate_base64": b64(&server.cert_pem),
                "listen_private_key_base64": b64(&server.key_pem),
                "enable_mtls": true,
                "close_link_on_expiration": true,
            } },
            "auth": { "usrpwd": { "dictionary_file": users_file.display().to_string() } },
        },
        "access_control": access_control(robots),
    })
}

/// A zenoh config for an agent (or any client): a peer that connects to `connect`, listens
/// nowhere, scouting off, retrying a dropped link every 0.25–1 s; TLS trusting `ca_pem` and
/// checking the basestation's name; `client` is its certificate for mutual TLS (none: no
/// client certificate), `credentials` its `(user, password)` (none: no usrpwd).
pub fn agent_config(
    ca_pem: &str,
    client: Option<&Identity>,
    credentials: Option<(&str, &str)>,
    connect: &[String],
) -> Value {
    let mut tls = json!({
        "root_ca_certificate_base64": b64(ca_pem),
        "verify_name_on_connect": true,
        "close_link_on_expiration": true,
    });
    if let Some(id) = client {
        tls["enable_mtls"] = json!(true);
        tls["connect_certificate_base64"] = json!(b64(&id.cert_pem));
        tls["connect_private_key_base64"] = json!(b64(&id.key_pem));
    }
    let mut transport = json!({ "link": { "tls": tls } });
    if let Some((user, password)) = credentials {
        transport["auth"] = json!({ "usrpwd": { "user": user, "password": password } });
    }
    json!({
        "mode": "peer",
        "connect": {
            "endpoints": connect,
            "retry": { "period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2.0 },
        },
        "listen": { "endpoints": [] },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": transport,
    })
}

/// JSON5 text of a config (JSON is JSON5), with a comment line on top.
pub fn to_json5(comment: &str, config: &Value) -> String {
    let body = serde_json::to_string_pretty(config).unwrap_or_else(|_| "{}".into());
    let mut out = String::new();
    for line in comment.lines() {
        out.push_str("// ");
        out.push_str(line);
        out.push('\n');
    }
    out.push_str(&body);
    out.push('\n');
    out
}

impl Deployment {
    /// Makes a CA, the basestation's certificate and each robot's certificate and password.
    pub fn generate(spec: &DeploymentSpec) -> Result<Deployment, SecurityError> {
        if spec.robots.is_empty() {
            return Err(SecurityError::NoRobots);
        }
        if spec.days == 0 || spec.days > MAX_DAYS {
            return Err(SecurityError::Days { days: spec.days });
        }
        let mut seen = BTreeSet::new();
        for r in &spec.robots {
            validate_robot(r)?;
            if !seen.insert(r.as_str()) {
                return Err(SecurityError::Robot {
                    name: r.clone(),
                    problem: "named twice".into(),
                });
            }
        }
        if spec.listen.is_empty() {
            return Err(SecurityError::Endpoint {
                endpoint: String::new(),
                problem: "the basestation needs at least one listen endpoint".into(),
            });
        }
        for e in &spec.listen {
            endpoint_host(e)?;
        }
        let mut hosts: Vec<String> = Vec::new();
        for e in &spec.connect {
            hosts.push(endpoint_host(e)?);
        }
        hosts.extend(spec.hosts.iter().cloned());
        let mut unique = BTreeSet::new();
        hosts.retain(|h| unique.insert(h.clone()));
        if hosts.is_empty() {
            return Err(SecurityError::Host {
                host: String::new(),
                problem: "no host name for the basestation certificate: give --connect or --host"
                    .into(),
            });
        }
        let (ca, ca_key, ca_params) = new_ca("SPINE-HT deployment CA", spec.days)?;
        let basestation = issue(BASESTATION, &hosts, true, spec.days, &ca_key, &ca_params)?;
        let mut robots = Vec::new();
        for r in &spec.robots {
            robots.push(RobotCredentials {
                identity: issue(r, &[], false, spec.days, &ca_key, &ca_params)?,
                password: random_hex(24)?,
            });
        }
        Ok(Deployment {
            spec: spec.clone(),
            ca,
            basestation,
            robots,
        })
    }

    /// Robot names.
    pub fn robot_names(&self) -> Vec<String> {
        self.robots
            .iter()
            .map(|r| r.identity.name.clone())
            .collect()
    }

    /// The basestation's password dictionary (`user:password` lines).
    pub fn users_dictionary(&self) -> String {
        self.robots
            .iter()
            .map(|r| format!("{}:{}\n", r.identity.name, r.password))
            .collect()
    }

    /// The basestation's router config, reading passwords from `users_file`.
    pub fn basestation_config(&self, users_file: &Path) -> Value {
        basestation_config(
            &self.ca.cert_pem,
            &self.basestation,
            users_file,
            &self.spec.listen,
            &self.robot_names(),
        )
    }

    /// Robot `robot`'s agent config (`None` for a robot not in the deployment).
    pub fn agent_config(&self, robot: &str) -> Option<Value> {
        let r = self.robots.iter().find(|r| r.identity.name == robot)?;
        Some(agent_config(
            &self.ca.cert_pem,
            Some(&r.identity),
            Some((robot, &r.password)),
            &self.spec.connect,
        ))
    }

    /// Writes the deployment under `out`:
    ///
    /// - `ca/ca.pem`, `ca/ca-key.pem` (keep the key offline);
    /// - `basestation/zenoh.json5`, `basestation/users.txt` (the config names the users
    ///   file by its absolute path: `basestation_dir` if given — where the folder will be
    ///   installed — else where it is written), `basestation/{cert,key,ca}.pem`;
    /// - `agents/<robot>/zenoh.json5` (self-contained), `agents/<robot>/{cert,key,ca}.pem`.
    ///
    /// Keys, passwords and configs holding them are mode 0600. Existing files are replaced.
    pub fn write(
        &self,
        out: &Path,
        basestation_dir: Option<&Path>,
    ) -> Result<Written, SecurityError> {
        std::fs::create_dir_all(out).map_err(io(out))?;
        let out = out.canonicalize().map_err(io(out))?;
        let ca_dir = out.join("ca");
        let bs_dir = out.join(BASESTATION);
        let agents_dir = out.join("agents");
        for d in [&ca_dir, &bs_dir, &agents_dir] {
            std::fs::create_dir_all(d).map_err(io(d))?;
        }
        write_file(&ca_dir.join("ca.pem"), &self.ca.cert_pem, false)?;
        write_file(&ca_dir.join("ca-key.pem"), &self.ca.key_pem, true)?;
        let users_file = bs_dir.join("users.txt");
        write_file(&users_file, &self.users_dictionary(), true)?;
        write_file(&bs_dir.join("cert.pem"), &self.basestation.cert_pem, false)?;
        write_file(&bs_dir.join("key.pem"), &self.basestation.key_pem, true)?;
        write_file(&bs_dir.join("ca.pem"), &self.ca.cert_pem, false)?;
        let installed_users = match basestation_dir {
            Some(d) => d.join("users.txt"),
            None => users_file.clone(),
        };
        let bs_config = bs_dir.join("zenoh.json5");
        write_file(
            &bs_config,
            &to_json5(
                &format!(
                    "SPINE-HT basestation (zenoh router): TLS + mTLS + usrpwd + access control.\n\
                     Robots: {}. Generated by secure-config; keep this file private.",
                    self.robot_names().join(", ")
                ),
                &self.basestation_config(&installed_users),
            ),
            true,
        )?;
        let mut agent_configs = Vec::new();
        for r in &self.robots {
            let name = &r.identity.name;
            let dir = agents_dir.join(name);
            std::fs::create_dir_all(&dir).map_err(io(&dir))?;
            write_file(&dir.join("cert.pem"), &r.identity.cert_pem, false)?;
            write_file(&dir.join("key.pem"), &r.identity.key_pem, true)?;
            write_file(&dir.join("ca.pem"), &self.ca.cert_pem, false)?;
            let path = dir.join("zenoh.json5");
            let config = self.agent_config(name).unwrap_or(Value::Null);
            write_file(
                &path,
                &to_json5(
                    &format!(
                        "SPINE-HT agent {name}: connects to {} over TLS (mTLS, usrpwd).\n\
                         Copy to the robot; run `agent --zenoh-config zenoh.json5 ...`. Keep private.",
                        self.spec.connect.join(", ")
                    ),
                    &config,
                ),
                true,
            )?;
            agent_configs.push((name.clone(), path));
        }
        Ok(Written {
            basestation_config: bs_config,
            users_file,
            agent_configs,
            ca: (ca_dir.join("ca.pem"), ca_dir.join("ca-key.pem")),
        })
    }
}

/// The command line of `secure-config` and `basestation secure-config`.
#[derive(clap::Args, Debug, Clone)]
pub struct SecureConfigArgs {
    /// Robot names, comma-separated (each gets a certificate, a password and a config).
    #[arg(long, value_delimiter = ',', required = true)]
    pub robots: Vec<String>,
    /// Output folder (created; files in it are replaced).
    #[arg(long)]
    pub out: PathBuf,
    /// Endpoints the basestation listens on.
    #[arg(long, default_values_t = [DEFAULT_LISTEN.to_string()])]
    pub listen: Vec<String>,
    /// Endpoints the agents connect to (the basestation's address; its host goes into the
    /// basestation certificate).
    #[arg(long, default_values_t = [DEFAULT_CONNECT.to_string()])]
    pub connect: Vec<String>,
    /// More host names or IP addresses of the basestation for its certificate.
    #[arg(long)]
    pub host: Vec<String>,
    /// Certificate validity, days.
    #[arg(long, default_value_t = 365)]
    pub days: u32,
    /// Where the basestation/ folder will be installed (the config names its users.txt by
    /// absolute path); default: where it is written.
    #[arg(long)]
    pub basestation_dir: Option<PathBuf>,
}

/// Runs `secure-config`: generates and writes the deployment; returns what to print.
pub fn run_command(args: &SecureConfigArgs) -> Result<String, SecurityError> {
    let spec = DeploymentSpec {
        robots: args.robots.clone(),
        listen: args.listen.clone(),
        connect: args.connect.clone(),
        hosts: args.host.clone(),
        days: args.days,
    };
    let deployment = Deployment::generate(&spec)?;
    let written = deployment.write(&args.out, args.basestation_dir.as_deref())?;
    let mut out = format!(
        "basestation: {} (users {})\n",
        written.basestation_config.display(),
        written.users_file.display()
    );
    for (robot, path) in &written.agent_configs {
        out.push_str(&format!("agent {robot}: {}\n", path.display()));
    }
    out.push_str(&format!(
        "CA: {} (keep {} offline)\n",
        written.ca.0.display(),
        written.ca.1.display()
    ));
    Ok(out)
}

fn write_file(path: &Path, text: &str, private: bool) -> Result<(), SecurityError> {
    use std::io::Write;
    let _ = std::fs::remove_file(path);
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(if private { 0o600 } else { 0o644 });
    }
    #[cfg(not(unix))]
    let _ = private;
    let mut f = options.open(path).map_err(io(path))?;
    f.write_all(text.as_bytes()).map_err(io(path))?;
    f.sync_all().map_err(io(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(robots: &[&str]) -> DeploymentSpec {
        DeploymentSpec {
            robots: robots.iter().map(|s| s.to_string()).collect(),
            ..DeploymentSpec::default()
        }
    }

    #[test]
    fn bad_specs_are_named() {
        let e = Deployment::generate(&spec(&[])).unwrap_err();
        assert!(matches!(e, SecurityError::NoRobots), "{e}");
        let e = Deployment::generate(&spec(&["spot", "spot"])).unwrap_err();
        assert!(e.to_string().contains("named twice"), "{e}");
        let e = Deployment::generate(&spec(&["basestation"])).unwrap_err();
        assert!(e.to_string().contains("reserved"), "{e}");
        let e = Deployment::generate(&spec(&["a/b"])).unwrap_err();
        assert!(e.to_string().contains("\"a/b\""), "{e}");
        let mut s = spec(&["spot"]);
        s.connect = vec!["tcp/10.0.0.1:7447".into()];
        let e = Deployment::generate(&s).unwrap_err();
        assert!(e.to_string().contains("tls/"), "{e}");
        let mut s = spec(&["spot"]);
        s.days = 0;
        assert!(matches!(
            Deployment::generate(&s).unwrap_err(),
            SecurityError::Days { .. }
        ));
    }

    #[test]
    fn endpoint_hosts() {
        assert_eq!(endpoint_host("tls/localhost:7447").unwrap(), "localhost");
        assert_eq!(endpoint_host("tls/[::1]:7447").unwrap(), "::1");
        assert_eq!(endpoint_host("tls/10.1.2.3:7447").unwrap(), "10.1.2.3");
        assert!(endpoint_host("tls/host").is_err());
        assert!(endpoint_host("tls/host:x").is_err());
    }

    #[test]
    fn acl_covers_each_robot_and_nothing_downward_is_publishable() {
        let robots = vec!["spot".to_string(), "husky".to_string()];
        let acl = access_control(&robots);
        assert_eq!(acl["default_permission"], "deny");
        let rules = acl["rules"].as_array().unwrap();
        assert_eq!(rules.len(), 8);
        for rule in rules {
            let ingress_put =
                rule["flows"] == json!(["ingress"]) && rule["messages"] == json!(["put"]);
            if ingress_put {
                for k in rule["key_exprs"].as_array().unwrap() {
                    let k = k.as_str().unwrap();
                    assert!(!k.contains('*'), "{k}");
                    for down in ["subtasks", "acks", "labels", "requests"] {
                        assert!(!k.ends_with(down), "{k}");
                    }
                }
            }
        }
        assert_eq!(acl["subjects"][0]["cert_common_names"], json!(["spot"]));
        assert_eq!(acl["subjects"][0]["usernames"], json!(["spot"]));
    }

    #[test]
    fn writes_private_files() {
        let dir = tempfile::tempdir().unwrap();
        let d = Deployment::generate(&spec(&["spot", "husky"])).unwrap();
        let w = d.write(dir.path(), None).unwrap();
        assert_eq!(w.agent_configs.len(), 2);
        let users = std::fs::read_to_string(&w.users_file).unwrap();
        assert_eq!(users.lines().count(), 2);
        assert!(users.starts_with("spot:"));
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&w.ca.1).unwrap().permissions().mode();
            assert_eq!(mode & 0o077, 0, "CA key must be private");
        }
        let text = std::fs::read_to_string(&w.agent_configs[0].1).unwrap();
        assert!(text.starts_with("// SPINE-HT agent spot"));
        let v: Value = serde_json::from_str(
            &text
                .lines()
                .filter(|l| !l.starts_with("//"))
                .collect::<Vec<_>>()
                .join("\n"),
        )
        .unwrap();
        assert_eq!(v["transport"]["auth"]["usrpwd"]["user"], "spot");
        assert_eq!(v["mode"], "peer");
    }
}
