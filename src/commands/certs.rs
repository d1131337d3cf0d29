//! `nudge certs`: development certificates and a token, for trying TLS,
//! the tests and the compose cluster.

use crate::output::outln;

use super::CommandResult;
use crate::cli::CertsArgs;
use nudge_service::certs::DevCerts;

pub fn certs(args: CertsArgs) -> CommandResult {
    let certs = DevCerts::generate(&args.hosts, &args.domains, args.days)?;
    let written = certs.write(&args.out, args.force)?;
    let hosts: Vec<&str> = certs.servers.iter().map(|(h, _)| h.as_str()).collect();
    outln!(
        "wrote {} files to {}: ca.pem, a server certificate and key for {}, a client certificate and key per role (client-ROLE.pem/.key), a token per role (token for admin, token-ROLE) (valid {} days; for development: use your own CA in production)",
        written.len(),
        args.out.display(),
        hosts.join(", "),
        args.days
    );
    Ok(())
}
