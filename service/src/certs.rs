//! Development certificates and tokens (`nudge certs`): a CA, a server
//! certificate per host name (for server authentication only), a client
//! certificate and a random token per role (`roles`: the certificate's
//! subject says `OU=<role>`), so TLS, tokens and roles can be tried,
//! tested and used in the compose cluster without outside tools. For
//! production, bring certificates from your own CA: the servers and
//! clients read any PEM files, and a client certificate's OU names its
//! roles.

use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};

use crate::error::{ServiceError, invalid, io};
use crate::roles::{ROLES, Role};

/// One certificate and its private key, PEM.
#[derive(Clone)]
pub struct Pem {
    pub cert: String,
    pub key: String,
}

/// What `nudge certs` writes.
pub struct DevCerts {
    /// The CA's certificate (its key is not kept).
    pub ca: String,
    /// One server certificate per host name.
    pub servers: Vec<(String, Pem)>,
    /// One client certificate per role (`OU=<role>`).
    pub clients: Vec<(Role, Pem)>,
    /// One random bearer token (64 hex digits) per role.
    pub tokens: Vec<(Role, String)>,
}

impl std::fmt::Debug for DevCerts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let hosts: Vec<&str> = self.servers.iter().map(|(h, _)| h.as_str()).collect();
        f.debug_struct("DevCerts")
            .field("servers", &hosts)
            .finish_non_exhaustive()
    }
}

/// A random token: 32 bytes from the OS, as hex.
pub fn random_token() -> Result<String, ServiceError> {
    let mut bytes = [0u8; 32];
    getrandom::fill(&mut bytes)
        .map_err(|e| invalid(format!("no OS randomness for a token: {e}")))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

fn is_address(host: &str) -> bool {
    host == "localhost" || host.parse::<std::net::IpAddr>().is_ok()
}

/// Validity from yesterday for `days` days.
fn validity(params: &mut CertificateParams, days: u32) {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let day = 86_400;
    let at = |t: i64| rcgen::date_time_ymd(1970, 1, 1) + time_offset(t);
    params.not_before = at(now - day);
    params.not_after = at(now + days as i64 * day);
}

/// Seconds as the duration type rcgen's dates take.
fn time_offset(seconds: i64) -> std::time::Duration {
    std::time::Duration::from_secs(seconds.max(0) as u64)
}

impl DevCerts {
    /// A CA and certificates for `hosts`: each name gets a server
    /// certificate; `localhost` and IP addresses are added to every
    /// certificate instead (so any server answers as 127.0.0.1), and so is
    /// the name under each of `domains` (`nudge.svc` makes
    /// `learner.nudge.svc` for `learner`: a service's names in a cluster's
    /// DNS). Server certificates authenticate servers only; a client (a
    /// policy server following a learner, too) shows its role's client
    /// certificate.
    pub fn generate(hosts: &[String], domains: &[String], days: u32) -> Result<Self, ServiceError> {
        let err = |e: rcgen::Error| invalid(format!("certificate: {e}"));
        let (local, names): (Vec<&String>, Vec<&String>) =
            hosts.iter().partition(|h| is_address(h));
        if names.is_empty() {
            return Err(invalid(
                "--hosts names no server (localhost and IP addresses only go into certificates)",
            ));
        }
        for h in &names {
            if h.is_empty()
                || !h
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-.".contains(c))
            {
                return Err(invalid(format!(
                    "host name {h:?}: letters, digits, - and . only"
                )));
            }
        }
        for d in domains {
            let d = d.trim_matches('.');
            if d.is_empty()
                || d.split('.').any(|label| {
                    label.is_empty()
                        || !label.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
                })
            {
                return Err(invalid(format!(
                    "domain {d:?}: dot-separated labels of letters, digits and - only"
                )));
            }
        }
        let mut ca_params = CertificateParams::new(Vec::<String>::new()).map_err(err)?;
        ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        ca_params
            .distinguished_name
            .push(DnType::CommonName, "nudge development CA");
        ca_params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        validity(&mut ca_params, days);
        let ca_key = KeyPair::generate().map_err(err)?;
        let ca_cert = ca_params.self_signed(&ca_key).map_err(err)?;
        let issuer = Issuer::new(ca_params, ca_key);

        let leaf = |common_name: &str,
                    sans: Vec<String>,
                    role: Option<Role>|
         -> Result<Pem, ServiceError> {
            let server = role.is_none();
            let mut params = CertificateParams::new(sans).map_err(err)?;
            params
                .distinguished_name
                .push(DnType::CommonName, common_name);
            if let Some(role) = role {
                params
                    .distinguished_name
                    .push(DnType::OrganizationalUnitName, role.name());
            }
            params.use_authority_key_identifier_extension = true;
            params.key_usages = vec![
                KeyUsagePurpose::DigitalSignature,
                KeyUsagePurpose::KeyEncipherment,
            ];
            params.extended_key_usages = if server {
                vec![ExtendedKeyUsagePurpose::ServerAuth]
            } else {
                vec![ExtendedKeyUsagePurpose::ClientAuth]
            };
            validity(&mut params, days);
            let key = KeyPair::generate().map_err(err)?;
            let cert = params.signed_by(&key, &issuer).map_err(err)?;
            Ok(Pem {
                cert: cert.pem(),
                key: key.serialize_pem(),
            })
        };
        let mut servers = Vec::new();
        for name in &names {
            let sans = std::iter::once((*name).clone())
                .chain(
                    domains
                        .iter()
                        .map(|d| format!("{name}.{}", d.trim_matches('.'))),
                )
                .chain(local.iter().map(|h| (*h).clone()))
                .collect();
            servers.push(((*name).clone(), leaf(name, sans, None)?));
        }
        let mut clients = Vec::new();
        let mut tokens = Vec::new();
        for role in ROLES {
            let name = format!("nudge {role}");
            let san = format!("nudge-{role}");
            clients.push((role, leaf(&name, vec![san], Some(role))?));
            tokens.push((role, random_token()?));
        }
        Ok(DevCerts {
            ca: ca_cert.pem(),
            servers,
            clients,
            tokens,
        })
    }

    /// The file a role's token is written to: `token` for admin (what
    /// `--token-file` takes on every server), `token-<role>` for the others.
    pub fn token_file_name(role: Role) -> String {
        match role {
            Role::Admin => "token".to_string(),
            role => format!("token-{role}"),
        }
    }

    /// Writes ca.pem, HOST.pem and HOST.key, client-ROLE.pem and
    /// client-ROLE.key, and the tokens (`token` for admin, `token-ROLE`)
    /// into `dir` (keys and tokens readable by the owner only); refuses to
    /// replace files unless `force`. Returns the paths written.
    pub fn write(&self, dir: &Path, force: bool) -> Result<Vec<PathBuf>, ServiceError> {
        let mut files: Vec<(String, &str, bool)> = vec![("ca.pem".into(), &self.ca, false)];
        for (host, pem) in &self.servers {
            files.push((format!("{host}.pem"), &pem.cert, false));
            files.push((format!("{host}.key"), &pem.key, true));
        }
        for (role, pem) in &self.clients {
            files.push((format!("client-{role}.pem"), &pem.cert, false));
            files.push((format!("client-{role}.key"), &pem.key, true));
        }
        let tokens: Vec<(String, String)> = self
            .tokens
            .iter()
            .map(|(role, token)| (Self::token_file_name(*role), format!("{token}\n")))
            .collect();
        for (name, token) in &tokens {
            files.push((name.clone(), token, true));
        }
        std::fs::create_dir_all(dir).map_err(io(dir.display().to_string()))?;
        if !force && let Some((name, _, _)) = files.iter().find(|(n, _, _)| dir.join(n).exists()) {
            return Err(invalid(format!(
                "{} exists; pass --force to replace the files in {}",
                dir.join(name).display(),
                dir.display()
            )));
        }
        let mut written = Vec::new();
        for (name, content, secret) in &files {
            let path = dir.join(name);
            write_file(&path, content.as_bytes(), *secret)
                .map_err(|e| invalid(format!("{}: {e}", path.display())))?;
            written.push(path);
        }
        Ok(written)
    }
}

/// Writes a file; a secret one is created with mode 0600 (never readable
/// by others, not even for a moment).
fn write_file(path: &Path, content: &[u8], secret: bool) -> std::io::Result<()> {
    use std::io::Write;
    let _ = std::fs::remove_file(path);
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    if secret {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    #[cfg(not(unix))]
    let _ = secret;
    let mut file = options.open(path)?;
    file.write_all(content)?;
    file.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustls::pki_types::pem::PemObject;

    #[test]
    fn one_certificate_per_name_with_the_local_addresses() {
        let hosts: Vec<String> = ["learner", "evaluator", "localhost", "127.0.0.1"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let certs = DevCerts::generate(&hosts, &[], 30).unwrap();
        let names: Vec<&str> = certs.servers.iter().map(|(h, _)| h.as_str()).collect();
        assert_eq!(names, ["learner", "evaluator"]);
        assert_eq!(certs.tokens.len(), ROLES.len());
        assert!(certs.tokens.iter().all(|(_, t)| t.len() == 64));
        let clients: Vec<Role> = certs.clients.iter().map(|(r, _)| *r).collect();
        assert_eq!(clients, ROLES);
        let der =
            rustls::pki_types::CertificateDer::pem_slice_iter(certs.clients[0].1.cert.as_bytes())
                .next()
                .unwrap()
                .unwrap();
        assert_eq!(crate::certificate_fields::subject_units(&der), ["actor"]);
        assert!(certs.ca.starts_with("-----BEGIN CERTIFICATE-----"));
        assert!(certs.servers[0].1.key.contains("PRIVATE KEY"));
        assert!(format!("{certs:?}").find("PRIVATE").is_none());
        assert!(DevCerts::generate(&["127.0.0.1".to_string()], &[], 30).is_err());
        assert!(DevCerts::generate(&["bad name".to_string()], &[], 30).is_err());
    }
}
