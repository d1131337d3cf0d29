//! Development certificates as `nudge certs` makes them, used by a real
//! TLS server.

mod common;

use common::{nudge, temp_dir};

/// `nudge certs --domains` names each server under a cluster's DNS
/// domains too (Kubernetes' `SERVICE.NAMESPACE.svc`): a client that dials
/// that name verifies the certificate; under another domain it does not.
#[test]
fn certificates_carry_the_names_of_their_domains() {
    let dir = temp_dir("cert-domains");
    let certs = dir.join("certs");
    let made = nudge(&[
        "certs",
        "--out",
        certs.to_str().unwrap(),
        "--hosts",
        "nudge-evaluator,127.0.0.1",
        "--domains",
        "nudge.svc,nudge.svc.cluster.local",
    ]);
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let file = |name: &str| certs.join(name).to_str().unwrap().to_string();
    let runs = dir.join("runs");
    std::fs::create_dir_all(&runs).unwrap();
    let (_evaluator, url) = common::start_server(&[
        "evaluator",
        "--listen",
        "127.0.0.1:0",
        "--runs",
        runs.to_str().unwrap(),
        "--tls-cert",
        &file("nudge-evaluator.pem"),
        "--tls-key",
        &file("nudge-evaluator.key"),
    ]);
    let ca = file("ca.pem");
    for (domain, serves) in [
        ("nudge-evaluator", true),
        ("nudge-evaluator.nudge.svc", true),
        ("nudge-evaluator.nudge.svc.cluster.local", true),
        ("nudge-evaluator.other.svc", false),
    ] {
        let out = nudge(&[
            "health",
            "--server",
            &url,
            "--tls-ca",
            &ca,
            "--tls-domain",
            domain,
        ]);
        assert_eq!(
            out.status.success(),
            serves,
            "{domain}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let bad = nudge(&[
        "certs",
        "--out",
        dir.join("bad").to_str().unwrap(),
        "--domains",
        "no spaces",
    ]);
    assert!(!bad.status.success());
}
