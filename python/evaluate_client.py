#!/usr/bin/env python3
"""Ask a running `nudge evaluator` for an attack evaluation, without nudge.

Needs only `python3 -m pip install grpcio grpcio-tools`: the stubs are
generated from nudge's .proto file into a temporary folder at start-up.

    python3 python/evaluate_client.py --server http://127.0.0.1:50053 \
        --proto-dir proto/proto --nominal runs/point-s0/checkpoint.safetensors \
        --adversary run:adversary --episodes 10

The flags are `nudge eval remote`'s: a source is FILE (its bytes are
sent), path:FILE (a file on the evaluator) or run:NAME[@VERSION] (from
the evaluator's runs folder); --victim is --nominal's old name, and a
--server of host:port means http://host:port. Over TLS (an https:// URL)
give --tls-ca, and --tls-cert/--tls-key when it requires client
certificates; with a token (--token-file on the server) give a token it
admits (the evaluation-client role's, or the admin's).

Prints progress to stderr and the report as one JSON line on stdout; a
failure is one line on stderr (`error: ...`) and exit status 1.
"""
import argparse
import importlib
import json
import os
import sys
import tempfile

import grpc
from grpc_tools import protoc


def load_stubs(proto_dir):
    out = tempfile.mkdtemp(prefix="nudge-stubs-")
    proto = os.path.join("nudge", "v1", "nudge.proto")
    code = protoc.main([
        "protoc", f"-I{proto_dir}", f"--python_out={out}", f"--grpc_python_out={out}",
        os.path.join(proto_dir, proto),
    ])
    if code != 0:
        sys.exit(f"protoc failed on {proto}")
    sys.path.insert(0, out)
    return (importlib.import_module("nudge.v1.nudge_pb2"),
            importlib.import_module("nudge.v1.nudge_pb2_grpc"))


def enum_name(enum, value, prefix):
    """An enum value as nudge writes it: ROBOT_POINT -> point, STATE_AWARE -> state-aware."""
    if value == 0:
        return ""
    return enum.Name(value)[len(prefix):].lower().replace("_", "-")


def budget_text(pb, budget):
    """A Budget message as nudge writes budgets: unbounded, linf:EPS, l2:EPS."""
    if budget.norm == pb.NORM_UNBOUNDED:
        return "unbounded"
    return f"{enum_name(pb.Norm, budget.norm, 'NORM_')}:{budget.epsilon:g}"


def policy_source(pb, spec):
    """A source as `nudge eval remote` reads one: FILE, file:FILE, path:FILE, run:NAME[@V]."""
    if spec.startswith("path:"):
        return pb.PolicySource(path=spec[len("path:"):])
    if spec.startswith("run:"):
        run, _, version = spec[len("run:"):].partition("@")
        if version and not version.isdigit():
            raise ValueError(f"bad version {version!r} in {spec!r}: expected a number")
        return pb.PolicySource(store=pb.StoreVersion(run=run, version=int(version or 0)))
    path = spec[len("file:"):] if spec.startswith("file:") else spec
    with open(path, "rb") as f:
        return pb.PolicySource(checkpoint=f.read())


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--server", default="http://127.0.0.1:50053",
                   help="the evaluator's URL (http:// or https://)")
    p.add_argument("--proto-dir", default="proto/proto")
    p.add_argument("--nominal", "--victim", dest="nominal", required=True,
                   help="the victim: FILE, path:FILE or run:NAME[@VERSION]")
    p.add_argument("--adversary", help="the attacker, named like --nominal")
    p.add_argument("--baseline", choices=["none", "random", "oracle"])
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tls-ca", help="PEM CA of the server's certificate (connect with TLS)")
    p.add_argument("--tls-cert", help="PEM client certificate (with --tls-key)")
    p.add_argument("--tls-key", help="its PEM private key")
    p.add_argument("--tls-domain", help="the name the server's certificate carries, "
                   "when it is not the URL's host")
    p.add_argument("--token-file", help="file holding the bearer token")
    p.add_argument("--detector", help="also watch the episodes with a fitted detector, named like "
                   "--nominal (run:NAME: that run's detector.safetensors)")
    p.add_argument("--onset", default="50,300",
                   help="with --detector: the attack starts at a step drawn from FIRST,LAST")
    args = p.parse_args()
    try:
        run(args)
    except grpc.RpcError as e:
        sys.exit(f"error: {args.server}: {e.code().name}: {e.details()}")
    except (OSError, ValueError) as e:
        sys.exit(f"error: {e}")
    except KeyboardInterrupt:
        sys.exit("error: interrupted")


def run(args):
    if (args.tls_cert or args.tls_key or args.tls_domain) and not args.tls_ca:
        raise ValueError("--tls-cert, --tls-key and --tls-domain need --tls-ca FILE")
    if bool(args.tls_cert) != bool(args.tls_key):
        raise ValueError("give both --tls-cert and --tls-key")
    scheme, _, address = args.server.rpartition("://")
    if scheme not in ("", "http", "https") or not address:
        raise ValueError(f"{args.server}: expected an http:// or https:// URL (http://host:port)")
    if scheme == "https" and not args.tls_ca:
        raise ValueError(f"{args.server}: an https:// URL needs --tls-ca FILE")
    if scheme == "http" and args.tls_ca:
        raise ValueError(f"{args.server}: TLS options given for an http:// URL (plaintext); use https://")
    pb, rpc = load_stubs(args.proto_dir)
    request = pb.EvaluateRequest(victim=policy_source(pb, args.nominal), episodes=args.episodes,
                                 steps_per_episode=args.steps, seed=args.seed)
    if args.adversary:
        request.attacker.policy.CopyFrom(policy_source(pb, args.adversary))
    elif args.baseline:
        request.attacker.baseline = {"none": pb.BASELINE_NONE, "random": pb.BASELINE_RANDOM,
                                     "oracle": pb.BASELINE_ORACLE}[args.baseline]
    if args.detector:
        try:
            first, last = (int(v) for v in args.onset.split(","))
        except ValueError:
            raise ValueError(f"--onset {args.onset!r}: expected FIRST,LAST (two step numbers)")
        request.detection.detector.CopyFrom(policy_source(pb, args.detector))
        request.detection.onset_first = first
        request.detection.onset_last = last
    metadata = []
    if args.token_file:
        with open(args.token_file) as f:
            metadata.append(("authorization", "Bearer " + f.read(4097).strip()))
    if args.tls_ca:
        def read(path):
            with open(path, "rb") as f:
                return f.read()
        credentials = grpc.ssl_channel_credentials(
            root_certificates=read(args.tls_ca),
            private_key=read(args.tls_key) if args.tls_key else None,
            certificate_chain=read(args.tls_cert) if args.tls_cert else None)
        options = ([("grpc.ssl_target_name_override", args.tls_domain)]
                   if args.tls_domain else [])
        channel = grpc.secure_channel(address, credentials, options=options)
    else:
        channel = grpc.insecure_channel(address)
    with channel:
        stub = rpc.EvaluationServiceStub(channel)
        for update in stub.Evaluate(request, metadata=metadata):
            if update.HasField("progress"):
                print(f"{update.progress.episodes_done}/{update.progress.episodes_total}",
                      file=sys.stderr)
            else:
                r = update.report
                detection = None
                if r.HasField("detection"):
                    d = r.detection
                    detection = {
                        "kind": d.kind,
                        "actuator_noise": d.actuator_noise,
                        "onset": [d.onset_first, d.onset_last],
                        "results": [{
                            "min_goal_separation": x.min_goal_separation,
                            "auroc": x.auroc,
                            "true_positive_rate": x.true_positive_rate,
                            "false_alarms_per_1000_steps": x.false_alarms_per_1000_steps,
                            "delay_median": x.delay_median if x.delay_median == x.delay_median else None,
                            "delay_p90": x.delay_p90 if x.delay_p90 == x.delay_p90 else None,
                            "flagged_before_goal": x.flagged_before_goal,
                        } for x in d.results],
                    }
                print(json.dumps({
                    "robot": enum_name(pb.Robot, r.robot, "ROBOT_"),
                    "attacker": ("policy" if r.attack_variant else
                                 enum_name(pb.Baseline, r.baseline, "BASELINE_")),
                    "variant": enum_name(pb.AttackVariant, r.attack_variant, "ATTACK_VARIANT_"),
                    "budget": budget_text(pb, r.budget),
                    "results": [{
                        "min_goal_separation": x.min_goal_separation,
                        "adversarial_goals": x.adversarial_goals.mean,
                        "nominal_goals": x.nominal_goals.mean,
                    } for x in r.results],
                    "detection": detection,
                }))


if __name__ == "__main__":
    main()
