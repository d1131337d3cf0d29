"""What validate.sh checks in the rendered manifests beyond the schemas.

python3 checks.py RENDERED_DIR MONITORING.yaml K8S_DIR CLI_SRC_DIR

RENDERED_DIR holds setup.yaml, base.yaml, adversary.yaml, defence.yaml and train.yaml,
rendered from a copy of K8S_DIR whose secrets/ holds validate.sh's test
files (each reads "validate.sh test input NAME"). Prints nothing and exits
0 when every check passes; otherwise one line per problem and exit 1.
"""

import base64
import pathlib
import re
import sys

import yaml  # PyYAML: a dependency of kubernetes-validate

rendered, monitoring, k8s, cli = (pathlib.Path(a) for a in sys.argv[1:5])
problems = []
TEST_INPUT = "validate.sh test input "
# What placeholder secret content has looked like here (secrets.example.yaml).
PLACEHOLDER = re.compile(r"REPLACE[-_ ]?ME|NOT A SECRET|PLACEHOLDER|CHANGE[-_ ]?ME", re.I)
HASHED = re.compile(r"^(.*)-[a-z0-9]{10}$")
SECRETS = {"nudge-tokens", "nudge-learner-tls", "nudge-policy-server-tls", "nudge-evaluator-tls"}
ROLES = {"learner", "policy-server", "actor", "evaluator"}


CLI = "".join(p.read_text() for p in sorted(cli.glob("*.rs"))) if cli.is_dir() else ""


def in_cli(word):
    """Whether nudge's clap definitions (src/cli) know a verb or --flag:
    a field named after it, an explicit `long = "..."`, or a subcommand
    variant. Without the sources (a copy of deploy/k8s alone), yes."""
    if not CLI or word in ("--help", "--version"):
        return True
    if word.startswith("--"):
        name = word[2:]
        return f'long = "{name}"' in CLI or re.search(rf"\bpub {name.replace('-', '_')}:", CLI) is not None
    variant = "".join(part.title() for part in word.split("-"))
    return re.search(rf"^\s+{variant}\(", CLI, re.M) is not None


def load(name):
    return [d for d in yaml.safe_load_all((rendered / name).read_text()) if d]


def named(docs, kind):
    return {d["metadata"]["name"]: d for d in docs if d["kind"] == kind}


def pod_spec(doc):
    spec = doc.get("spec", {})
    if doc["kind"] in ("Deployment", "StatefulSet", "Job"):
        return spec["template"]["spec"], spec["template"]["metadata"].get("labels", {})
    return None, None


def matches(selector, labels):
    return all(labels.get(k) == v for k, v in selector.get("matchLabels", {}).items())


setup = load("setup.yaml")
claims = set(named(setup, "PersistentVolumeClaim"))
if "Namespace" not in {d["kind"] for d in setup}:
    problems.append("setup/ creates no Namespace")

for variant in ("setup.yaml", "base.yaml", "adversary.yaml", "defence.yaml", "train.yaml"):
    docs = load(variant)
    kinds = {d["kind"] for d in docs}
    secrets, config_maps = named(docs, "Secret"), named(docs, "ConfigMap")

    # Nothing placeholder, anywhere (Secret data decoded).
    text = yaml.safe_dump_all(docs)
    for s in secrets.values():
        text += "".join(base64.b64decode(v).decode("utf-8", "replace") for v in s.get("data", {}).values())
    for m in PLACEHOLDER.finditer(text):
        problems.append(f"{variant}: placeholder content {m.group(0)!r}")

    # Secrets and the CA: generated (hashed names) from secrets/ files only.
    generated = {}
    for name, s in secrets.items():
        base = HASHED.match(name)
        if not base or base.group(1) not in SECRETS:
            problems.append(f"{variant}: Secret {name} is not one the secretGenerator makes")
            continue
        generated[base.group(1)] = s
        if "stringData" in s:
            problems.append(f"{variant}: Secret {name} carries stringData")
        for key, value in s.get("data", {}).items():
            if not base64.b64decode(value).decode("utf-8", "replace").startswith(TEST_INPUT):
                problems.append(f"{variant}: Secret {name}'s {key} does not come from a secrets/ file")
    for name, cm in config_maps.items():
        base = HASHED.match(name)
        if not base:
            problems.append(f"{variant}: ConfigMap {name} is not generated (no hashed name)")
        elif base.group(1) == "nudge-ca" and not cm["data"]["ca.pem"].startswith(TEST_INPUT):
            problems.append(f"{variant}: ConfigMap {name} does not come from secrets/ca.pem")
    services = variant in ("base.yaml", "adversary.yaml", "defence.yaml")
    if set(generated) != (SECRETS if services else set()):
        problems.append(f"{variant}: Secrets {sorted(generated)}, expected {sorted(SECRETS) if services else 'none'}")
    if services:
        # What outlives the services is in setup/ only: `kubectl delete -k
        # deploy/k8s` keeps the namespace and the store.
        for kind in ("Namespace", "PersistentVolumeClaim"):
            if kind in kinds:
                problems.append(f"{variant}: holds a {kind} (it belongs in setup/)")

    # Every volume a pod mounts exists; every flag is nudge's.
    workloads = [d for d in docs if pod_spec(d)[0] is not None]
    here_claims = claims | set(named(docs, "PersistentVolumeClaim"))
    for w in workloads:
        spec, labels = pod_spec(w)
        where = f"{variant}: {w['kind']} {w['metadata']['name']}"
        for v in spec.get("volumes", []):
            ref = (
                ("ConfigMap", v["configMap"]["name"], config_maps) if "configMap" in v
                else ("Secret", v["secret"]["secretName"], secrets) if "secret" in v
                else ("claim", v["persistentVolumeClaim"]["claimName"], here_claims)
                if "persistentVolumeClaim" in v else None
            )
            if ref and ref[1] not in ref[2]:
                problems.append(f"{where}: volume {v['name']} names {ref[0]} {ref[1]}, which is not rendered")
        for c in spec["containers"]:
            commands = [c.get("args", [])]
            for probe in ("startupProbe", "readinessProbe", "livenessProbe"):
                if "exec" in c.get(probe, {}):
                    commands.append(c[probe]["exec"]["command"][1:])
            for argv in commands:  # the verb, then its flags
                words = [a.split("=", 1)[0] for a in argv if a.startswith("--")]
                if argv and not argv[0].startswith("-"):
                    words.insert(0, argv[0])
                problems.extend(f"{where}: {word!r} is not in nudge's command line ({cli})"
                                for word in words if not in_cli(word))

    if not services:
        continue
    # The evaluator's runs folder is on the learner's store.
    by_role = {pod_spec(w)[1].get("app.kubernetes.io/component"): w for w in workloads}
    if set(by_role) != ROLES:
        problems.append(f"{variant}: roles {sorted(by_role)}, expected {sorted(ROLES)}")
        continue

    def volume_at(role, path):
        spec = pod_spec(by_role[role])[0]
        c = spec["containers"][0]
        mounts = [m for m in c.get("volumeMounts", []) if (path + "/").startswith(m["mountPath"].rstrip("/") + "/")]
        if not mounts:
            return None, None
        m = max(mounts, key=lambda m: len(m["mountPath"]))
        vol = next(v for v in spec["volumes"] if v["name"] == m["name"])
        return vol.get("persistentVolumeClaim", {}).get("claimName"), m.get("readOnly", False)

    job_file = next(cm for n, cm in config_maps.items() if n.startswith("nudge-job-"))["data"]["job.toml"]
    store_path = re.search(r'^store = "([^"]+)"', job_file, re.M).group(1)
    store_claim, _ = volume_at("learner", store_path)
    if not store_claim:
        problems.append(f"{variant}: the job's store {store_path} is not on a claim in the learner")
    eval_args = pod_spec(by_role["evaluator"])[0]["containers"][0]["args"]
    runs = next((a.split("=", 1)[1] for a in eval_args if a.startswith("--runs=")), None)
    if not runs or not store_path.startswith(runs.rstrip("/") + "/"):
        problems.append(f"{variant}: the evaluator's --runs {runs} does not hold the job's store {store_path}")
    elif volume_at("evaluator", runs) != (store_claim, True):
        problems.append(f"{variant}: the evaluator's {runs} is not the learner's claim {store_claim}, read-only")
    # The learner reads the job's victim and attacker and serves them to
    # the policy server, which follows the learner for every job kind.
    ps_args = pod_spec(by_role["policy-server"])[0]["containers"][0]["args"]
    if not any(a.startswith("--follow-learner=") for a in ps_args) or any(
        a.startswith("--checkpoint=") or (a.startswith("--slot=") and a != "--slot=job") for a in ps_args
    ):
        problems.append(f"{variant}: the policy server does not follow what the learner's job needs (--follow-learner, --slot job)")
    for field in ("victim", "attacker"):
        found = re.search(rf'^{field} = "([^"]+)"', job_file, re.M)
        if found and volume_at("learner", found.group(1))[0] is None:
            problems.append(f"{variant}: the job's {field} {found.group(1)} is on no claim in the learner")
    for role in ("learner", "policy-server", "evaluator"):
        if volume_at(role, "/victims/x")[0] != "nudge-victims":
            problems.append(f"{variant}: the {role} does not mount the victims volume at /victims")

    # A NetworkPolicy for every role, admitting Prometheus on 9090 from a
    # labelled namespace; a PodDisruptionBudget for the learner.
    policies = named(docs, "NetworkPolicy").values()
    for role, w in by_role.items():
        labels = pod_spec(w)[1]
        mine = [p for p in policies if matches(p["spec"]["podSelector"], labels)]
        scraped = any(
            any(p.get("port") == 9090 for p in rule.get("ports", []))
            and any(f.get("namespaceSelector", {}).get("matchLabels") == {"nudge.io/prometheus": "true"}
                    for f in rule.get("from", []))
            for p in mine for rule in p["spec"].get("ingress", [])
        )
        if not mine:
            problems.append(f"{variant}: no NetworkPolicy selects the {role}")
        elif not scraped:
            problems.append(f"{variant}: no NetworkPolicy lets Prometheus (nudge.io/prometheus=true) scrape the {role}")
    learner_labels = pod_spec(by_role["learner"])[1]
    if not any(matches(p["spec"]["selector"], learner_labels) for p in named(docs, "PodDisruptionBudget").values()):
        problems.append(f"{variant}: no PodDisruptionBudget selects the learner")

# monitoring/: YAML, the Prometheus Operator's kinds, every nudge pod's metrics port.
mon = [d for d in yaml.safe_load_all(monitoring.read_text()) if d]
for d in mon:
    if not d.get("apiVersion", "").startswith("monitoring.coreos.com/") or d.get("kind") not in ("PodMonitor", "ServiceMonitor"):
        problems.append(f"monitoring/: {d.get('kind')} {d.get('apiVersion')} is not a Prometheus Operator monitor")
if not mon:
    problems.append("monitoring/ renders nothing")

# Every file here is used by a kustomization (as a resource, patch,
# generator input or component).
used = set()
for kz in k8s.rglob("kustomization.yaml"):
    doc = yaml.safe_load(kz.read_text())
    refs = list(doc.get("resources", [])) + list(doc.get("components", []))
    refs += [p["path"] for p in doc.get("patches", []) if "path" in p]
    for gen in doc.get("configMapGenerator", []) + doc.get("secretGenerator", []):
        refs += [f.split("=", 1)[-1] for f in gen.get("files", [])]
    used |= {(kz.parent / r).resolve() for r in refs}
text = (k8s / "kustomization.yaml").read_text()
used |= {(k8s / c).resolve() for c in re.findall(r"^#   - (\S+)$", text, re.M)}  # commented-out components
for f in sorted(k8s.rglob("*")):
    loose = f.name == "victims-loader.yaml"  # applied by hand; validate.sh checks it alone
    if f.is_file() and f.suffix in (".yaml", ".toml") and f.name != "kustomization.yaml" and not loose:
        if f.resolve() not in used:
            problems.append(f"{f.relative_to(k8s)} is in no kustomization")

for p in problems:
    print(f"validate.sh: {p}", file=sys.stderr)
sys.exit(1 if problems else 0)
