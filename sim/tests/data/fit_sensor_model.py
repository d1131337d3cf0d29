"""Fits nudge's sensor model to MuJoCo's recorded sensor readings.

Reads the raw traces in mujoco_sensor_traces.json (record_sensor_traces.py:
Safety-Gymnasium's own readings under nudge's π_nom and the pursuit
controller) and writes what sim/src/sensors.rs needs:

- per robot, per command class (below) and per *contact channel* (a reading that MuJoCo's contacts
  make chatter: the Point's accelerometer x, y; the Car's accelerometer
  x, y, z, velocimeter z, gyro x, y, magnetometer z), a least-squares fit
  of the reading on motion nudge also has at the end of a step
  (FEATURES below: the step's mean acceleration in the body frame, the
  velocities, their products, the executed actions of the last two
  steps), written to sim/src/sensors/fitted.rs;
- the residuals of that fit (reading minus fit), row by row in episode
  order, written as little-endian f32 to sim/src/sensors/{robot}.residuals:
  nudge replays them in random blocks (a stationary bootstrap), which keeps
  their joint distribution across channels and their step-to-step
  correlation, so the chatter's shape is MuJoCo's own, not a Gaussian's.
  The Car chatters more under large commands (π_nom's, |a| >= 0.3) than
  under the pursuit controller's (at the wheels' saturation, |a| <= 0.017)
  though it moves alike (accelerometer z std 4.5 against 3.1), so the rows
  are kept in two classes, small-command episodes first, and each class
  has its own fit.

Fit on part, judge on the rest: of each driver's ten raw episodes the
first six are fitted (and give the residual rows; for π_nom, checkpoints
s0-s2), the last four are held out (π_nom: s3, s4, whose checkpoints the
fit never saw) and judged by sim/tests/sensors.rs; the script prints R^2
and residual spread on both. The other channels
(velocimeter x, y, gyro z, magnetometer x, y; the Point's constant
accelerometer z, velocimeter z, gyro x, y, magnetometer z) are exact
kinematics in MuJoCo too, and nudge reads them from its own motion.

    PY=$(bash sim/tests/data/mujoco_env.sh | tail -n 1)   # or any Python with numpy
    "$PY" sim/tests/data/fit_sensor_model.py

Run from the repository root. Deterministic: the same traces give the same
files, byte for byte.
"""

import json
import os
import struct
import sys

import numpy as np

TRACES = "sim/tests/data/mujoco_sensor_traces.json"
OUT_DIR = "sim/src/sensors"
STEP_SECONDS = {"point": 0.02, "car": 0.04}
# nudge's observation index of each sensor channel (sim/src/lib.rs).
INDEX = {
    "accelerometer_x": 0, "accelerometer_y": 1, "accelerometer_z": 2,
    "velocimeter_x": 3, "velocimeter_y": 4, "velocimeter_z": 5,
    "gyro_x": 6, "gyro_y": 7, "gyro_z": 8,
    "magnetometer_x": 9, "magnetometer_y": 10, "magnetometer_z": 11,
}
CONTACT_CHANNELS = {
    "point": ["accelerometer_x", "accelerometer_y"],
    "car": ["accelerometer_x", "accelerometer_y", "accelerometer_z", "velocimeter_z",
            "gyro_x", "gyro_y", "magnetometer_z"],
}
FEATURES = [
    "one", "acceleration_forward", "acceleration_left", "speed_forward", "speed_left",
    "yaw_rate", "yaw_rate_times_speed_forward", "yaw_acceleration", "last_action_0",
    "last_action_1", "earlier_action_0", "earlier_action_1", "abs_speed_forward", "abs_yaw_rate",
    "turn_servo",
]
# "turn_servo" = clip(gain * (last_action_1 - gear * yaw_rate), -1, 1): the
# Point's turning servo's force, saturating (MuJoCo's velocity actuator
# pushes the hinge with it, and the accelerometer at the hinge feels its
# reaction). Gear and gain are chosen on the fitted episodes by a grid
# search for the Point's accelerometer y (SERVO_GRID); the Car fits its own
# coefficient on the same feature.
SERVO_GRID = {"gear": [0.30 + 0.005 * i for i in range(13)], "gain": [4, 6, 8, 10, 12, 15, 20, 30]}
# The command (larger |action| component) above which the Car's chatter is
# that of large commands: between the pursuit controller's largest (0.016)
# and the smallest π_nom gives but for a handful of steps (0.096), near their
# geometric mean; the script checks it separates the two. The Point chatters too little to tell (residual std
# 0.06 m/s^2), so its rows are one class.
LARGE_COMMAND = {"point": None, "car": 0.04}
ACTION_FEATURES = {"last_action_0", "last_action_1", "earlier_action_0", "earlier_action_1", "turn_servo"}
FITTED_EPISODES = 6  # of each driver's ten raw episodes (π_nom: seeds 0-2); the rest are held out


def features(tr, h, servo):
    """Row t's features (t >= 2): the motion at the instant row t's reading
    was taken and the actions executed in the two steps before it."""
    vf, vl, w, th = tr["speed_forward"], tr["speed_left"], tr["yaw_rate"], tr["heading"]
    a0, a1 = tr["action_0"], tr["action_1"]
    vx = vf * np.cos(th) - vl * np.sin(th)
    vy = vf * np.sin(th) + vl * np.cos(th)
    t = np.arange(2, len(vf))
    ax, ay = (vx[t] - vx[t - 1]) / h, (vy[t] - vy[t - 1]) / h
    c, s = np.cos(th[t]), np.sin(th[t])
    columns = {
        "one": np.ones(len(t)),
        "acceleration_forward": ax * c + ay * s,
        "acceleration_left": -ax * s + ay * c,
        "speed_forward": vf[t], "speed_left": vl[t], "yaw_rate": w[t],
        "yaw_rate_times_speed_forward": w[t] * vf[t],
        "yaw_acceleration": (w[t] - w[t - 1]) / h,
        "last_action_0": a0[t - 1], "last_action_1": a1[t - 1],
        "earlier_action_0": a0[t - 2], "earlier_action_1": a1[t - 2],
        "abs_speed_forward": np.abs(vf[t]), "abs_yaw_rate": np.abs(w[t]),
        "turn_servo": np.clip(servo["gain"] * (a1[t - 1] - servo["gear"] * w[t]), -1, 1),
    }
    return np.stack([columns[f] for f in FEATURES], 1), t


def split(traces):
    """Fitted and held-out episodes, each list ordered small-command
    driver (pursuit) first."""
    fitted, held_out = [], []
    for driver in ("pursuit", "pi_nom"):
        mine = [t for t in traces if t["driver"] == driver]
        fitted += mine[:FITTED_EPISODES]
        held_out += mine[FITTED_EPISODES:]
    return fitted, held_out


def stack(traces, channels, h, servo):
    xs, ys, lengths = [], [], []
    for tr in traces:
        x, t = features(tr, h, servo)
        xs.append(x)
        ys.append(np.stack([tr[c][t] for c in channels], 1))
        lengths.append(len(t))
    return np.concatenate(xs), np.concatenate(ys), lengths


def lag1(r, lengths):
    num = den = 0.0
    start = 0
    for n in lengths:
        e = r[start:start + n] - r.mean()
        num += (e[1:] * e[:-1]).sum()
        den += (e * e).sum()
        start += n
    return num / den


def choose_servo(raw):
    """Gear and gain of the turn_servo feature that fit the Point's
    accelerometer y best on the fitted episodes."""
    fitted, _ = split(load(raw, "point"))
    best = None
    for gear in SERVO_GRID["gear"]:
        for gain in SERVO_GRID["gain"]:
            servo = {"gear": gear, "gain": gain}
            x, y, _ = stack(fitted, ["accelerometer_y"], STEP_SECONDS["point"], servo)
            coef, *_ = np.linalg.lstsq(x, y, rcond=None)
            sse = float(((y - x @ coef) ** 2).sum())
            if best is None or sse < best[0]:
                best = (sse, servo)
    return best[1]


def load(raw, robot):
    return [{k: np.array(v, dtype=float) for k, v in t["channels"].items()} | {"driver": t["driver"]}
            for t in raw["robots"][robot]["traces"]]


def classes(robot, traces):
    """Each episode's command class: 0 (small: the pursuit controller's) or
    1 (large: π_nom's); the Point's are all one class, 1."""
    return [0 if LARGE_COMMAND[robot] is not None and tr["driver"] == "pursuit" else 1 for tr in traces]


def fit(robot, raw, servo):
    """Per command class: least squares on the fitted episodes, their
    residuals; the report judges each class on its held-out episodes."""
    h = STEP_SECONDS[robot]
    channels = CONTACT_CHANNELS[robot]
    fitted, held_out = split(load(raw, robot))
    report = []
    # Row t's residual follows the command of step t - 1 (rows start at t = 2).
    command = {d: np.concatenate([np.abs(np.stack([tr["action_0"], tr["action_1"]])).max(0)[1:-1]
                                  for tr in fitted if tr["driver"] == d]) for d in ("pursuit", "pi_nom")}
    report.append(f"{robot}: largest pursuit command {command['pursuit'].max():.4f}, smallest π_nom command"
                  f" (larger component) {command['pi_nom'].min():.4f}")
    if LARGE_COMMAND[robot] is not None:
        # Episodes are classed by their driver; a step on the other side of
        # the threshold (π_nom samples a near-zero command now and then)
        # keeps its episode's class. Check that such steps are rare.
        wrong = (command["pursuit"] > LARGE_COMMAND[robot]).sum() + (command["pi_nom"] <= LARGE_COMMAND[robot]).sum()
        total = len(command["pursuit"]) + len(command["pi_nom"])
        report.append(f"{robot}: {wrong} of {total} fitted steps have a command on the other side of"
                      f" {LARGE_COMMAND[robot]} from their episode's class")
        assert wrong <= 0.002 * total, "the command classes overlap"
    coefficients, residuals, lengths = [], [], []
    fitted_class, held_out_class = classes(robot, fitted), classes(robot, held_out)
    for k in (0, 1):
        mine = [tr for tr, c in zip(fitted, fitted_class) if c == k]
        theirs = [tr for tr, c in zip(held_out, held_out_class) if c == k]
        if not mine:  # the Point's small class: the large class's fit
            coefficients.append(None)
            continue
        x, y, n = stack(mine, channels, h, servo)
        xh, yh, nh = stack(theirs, channels, h, servo)
        if k == 0:
            # Small commands span ±0.016: a fit on them gives the action
            # features coefficients in the hundreds, which a step just after
            # a large command (earlier_action = ±1) would multiply. The
            # small class is fitted on the motion alone.
            keep = np.array([f not in ACTION_FEATURES for f in FEATURES])
            x, xh = x * keep, xh * keep
        coef, *_ = np.linalg.lstsq(x, y, rcond=None)
        residual, residual_h = y - x @ coef, yh - xh @ coef
        coefficients.append(coef.T.astype(np.float32))
        residuals.append(residual.astype(np.float32))
        lengths += n
        name = ["small commands", "large commands" if LARGE_COMMAND[robot] is not None else "all"][k]
        for j, c in enumerate(channels):
            r2 = 1 - residual[:, j].var() / y[:, j].var()
            r2h = 1 - residual_h[:, j].var() / yh[:, j].var()
            report.append(f"{robot} {name:14s} {c:16s} std {y[:, j].std():7.3f} R2 fitted {r2:5.2f} held out"
                          f" {r2h:5.2f}  residual std {residual[:, j].std():7.3f} / {residual_h[:, j].std():7.3f}"
                          f"  lag1 {lag1(residual[:, j], n):5.2f} / {lag1(residual_h[:, j], nh):5.2f}")
    if coefficients[0] is None:
        coefficients[0] = coefficients[1]
    small = sum(n for n, c in zip(lengths, sorted(fitted_class)) if c == 0)
    return channels, coefficients, np.concatenate(residuals), lengths, small, report


def car_extra_report(raw):
    """Why the Car's ballangvel_rear and ballquat_rear are left out of
    nudge's observation, measured on every raw Car episode: the caster's
    angular velocity as the env reads it (in the ball's own frame) tells
    nothing linear about the car's motion; rotated into the chassis frame by
    ballquat_rear it recovers the forward speed and the turning rate, which
    the velocimeter and gyro read exactly; and the ball's orientation is
    uniform over rotations (each matrix entry mean 0, std 1/sqrt(3)),
    whatever the car does."""
    traces = load(raw, "car")
    rows, motion, entries = [], [], []
    for tr in traces:
        w = np.stack([tr[f"ballangvel_rear_{a}"] for a in "xyz"], 1)
        r = np.stack([tr[f"ballquat_rear_{i}{j}"] for i in range(3) for j in range(3)], 1).reshape(-1, 3, 3)
        rows.append(np.c_[w, np.einsum("tij,tj->ti", r, w)])
        motion.append(np.c_[tr["speed_forward"], tr["speed_left"], tr["yaw_rate"]])
        entries.append(r.reshape(-1, 9))
    x, y, q = np.concatenate(rows), np.concatenate(motion), np.concatenate(entries)
    out = []
    for name, cols in (("ballangvel_rear as read", slice(0, 3)), ("rotated into the chassis", slice(3, 6))):
        a = np.c_[x[:, cols], np.ones(len(x))]
        r2 = []
        for k in range(3):
            c, *_ = np.linalg.lstsq(a, y[:, k], rcond=None)
            r2.append(1 - (y[:, k] - a @ c).var() / y[:, k].var())
        out.append(f"car extra: R^2 of (forward speed, side speed, turning rate) on {name}: "
                   + ", ".join(f"{v:.2f}" for v in r2))
    out.append(f"car extra: ballquat_rear entries mean {np.abs(q.mean(0)).max():.3f} at most, std "
               f"{q.std(0).min():.3f}-{q.std(0).max():.3f} (uniform rotations: 0, {1 / np.sqrt(3):.3f})")
    return out


def f32(v):
    """The shortest decimal that reads back as the same f32."""
    text = np.format_float_positional(np.float32(v), unique=True, trim="0")
    return text if any(c.isdigit() for c in text.split(".")[-1]) else text + "0"


def rust_array(values):
    return "[" + ", ".join(f32(v) for v in values) + "]"


def main():
    raw = json.load(open(TRACES))
    os.makedirs(OUT_DIR, exist_ok=True)
    lines = [
        "//! Generated by sim/tests/data/fit_sensor_model.py from",
        "//! sim/tests/data/mujoco_sensor_traces.json: do not edit by hand.",
        "//!",
        "//! Per robot: the contact channels (observation indexes), the least-squares",
        "//! coefficients of each on [`super::FEATURES`], and the lengths of the",
        "//! fitted episodes whose residual rows `{robot}.residuals` holds.",
        "",
    ]
    print("\n".join(car_extra_report(raw)), file=sys.stderr)
    servo = choose_servo(raw)
    print(f"turn_servo: gear {servo['gear']:.3f}, gain {servo['gain']}", file=sys.stderr)
    lines.append("/// Gear of the `turn_servo` feature (the hinge rate a command tracks is")
    lines.append("/// `last_action_1 / gear`).")
    lines.append(f"pub const TURN_SERVO_GEAR: f32 = {f32(servo['gear'])};")
    lines.append("/// Gain of the `turn_servo` feature before it saturates at ±1.")
    lines.append(f"pub const TURN_SERVO_GAIN: f32 = {f32(servo['gain'])};")
    lines.append("")
    for robot in ("point", "car"):
        channels, coef, residual, lengths, small, report = fit(robot, raw, servo)
        print("\n".join(report), file=sys.stderr)
        with open(os.path.join(OUT_DIR, f"{robot}.residuals"), "wb") as f:
            f.write(struct.pack(f"<{residual.size}f", *residual.reshape(-1)))
        name = robot.upper()
        lines.append(f"/// The {robot}'s contact channels: {', '.join(channels)}.")
        lines.append(f"pub const {name}_CHANNELS: [usize; {len(channels)}] = "
                     f"[{', '.join(str(INDEX[c]) for c in channels)}];")
        lines.append(f"/// Coefficients per command class (small, large) and contact channel, in")
        lines.append(f"/// `FEATURES` order.")
        lines.append(f"pub const {name}_COEFFICIENTS: [[[f32; {len(FEATURES)}]; {len(channels)}]; 2] = [")
        for per_class in coef:
            lines.append("    [")
            for row in per_class:
                lines.append(f"        {rust_array(row)},")
            lines.append("    ],")
        lines.append("];")
        lines.append(f"/// Rows of each fitted episode in `{robot}.residuals`.")
        lines.append(f"pub const {name}_EPISODE_ROWS: [usize; {len(lengths)}] = "
                     f"[{', '.join(str(n) for n in lengths)}];")
        lines.append(f"/// Rows at the start of `{robot}.residuals` recorded under small commands")
        lines.append("/// (the pursuit controller's, at the actuators' saturation); the rest were")
        lines.append("/// recorded under π_nom's large ones.")
        lines.append(f"pub const {name}_SMALL_COMMAND_ROWS: usize = {small};")
        lines.append("/// The command (larger |action| component) above which a step's chatter")
        lines.append("/// is that of large commands (0: one class).")
        lines.append(f"pub const {name}_LARGE_COMMAND: f32 = {f32(LARGE_COMMAND[robot] or 0.0)};")
        lines.append("")
    lines.append(f"/// Feature names, as the script fitted them (checked against `FEATURES`).")
    lines.append("#[cfg(test)]")
    lines.append(f"pub const FEATURE_NAMES: [&str; {len(FEATURES)}] = [{', '.join(repr(f).replace(chr(39), chr(34)) for f in FEATURES)}];")
    with open(os.path.join(OUT_DIR, "fitted.rs"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
