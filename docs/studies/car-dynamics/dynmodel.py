"""Data-driven one-step model of the Car's planar motion (library used by
fit.py, evaluate.py and pursuit.py).

State s = (v_forward, v_left, yaw_rate) at the end of an env step (body
origin, driving frame), optionally with latents. Command u = clip(a / 0.02,
-1, 1): car.xml's motors have gear 1 and forcerange +-0.02, so the torque is
exactly 0.02 * u and a beyond |0.02| changes nothing.

The model predicts s_{t+1} - s_t = W^T phi(s_t, [s_{t-1}], u_t, [u_{t-1}]) by
ridge least squares. Pose: midpoint integration of (s_t + s_{t+1}) / 2 over
dt = 0.04 s (frameskip 10 x 0.004 s).
"""

import itertools
import json
import math

import numpy as np

DT = 0.04
FORCE = 0.02
# scales that bring the variables to O(1)
SCALE = {"vf": 0.8, "vl": 0.1, "w": 1.5, "wl": 20.0, "wr": 20.0, "af": 0.8, "al": 0.1, "aw": 1.5}
# columns of a run row; af/al/aw (step-average velocity of the step that
# ended at the row: displacement / dt in the mid-step heading frame, yaw
# change / dt) are added by add_stepavg().
COLS = {"vf": 3, "vl": 4, "w": 5, "wl": 6, "wr": 7, "af": 9, "al": 10, "aw": 11}
LINEAR = ["vf", "vl", "w"]
# The mirror image of a state (vf, vl, w): side speed and yaw rate flip.
MIRROR = np.array([1.0, -1.0, -1.0])


def add_stepavg(r):
    """Appends step-average velocity columns to a (T+1, 9) run."""
    dx, dy = np.diff(r[:, 0]), np.diff(r[:, 1])
    dh = np.diff(np.unwrap(r[:, 2]))
    hm = r[:-1, 2] + dh / 2
    sa = np.zeros((len(r), 3))
    sa[1:, 0] = (dx * np.cos(hm) + dy * np.sin(hm)) / DT
    sa[1:, 1] = (-dx * np.sin(hm) + dy * np.cos(hm)) / DT
    sa[1:, 2] = dh / DT
    return np.hstack([r[:, :9], sa])


def sat(a):
    return np.clip(np.asarray(a, dtype=np.float64) / FORCE, -1.0, 1.0)


class Spec:
    """Feature definition.
    state: names of the state variables carried by the model (first three are
      always vf, vl, w; 'wl','wr' add the wheel hinge speeds as modelled latents)
    history: 0 or 1 (previous state and command as extra inputs)
    degree: polynomial degree of the monomials of the scaled inputs
    tanh_eps: list of epsilons; adds tanh(v/eps) of vf, vl, w and their
      products with every linear input (Coulomb-like friction / saturation)
    absprod: adds v_i*|v_i| and |u_j| terms
    """

    def __init__(self, state=("vf", "vl", "w"), history=0, degree=2, tanh_eps=(), absprod=False, ridge=1e-6,
                 slip=(), clip=True, tensor=None, mirror=False):
        self.state = list(state)
        # mirror: the Car is its own mirror image (swapping the wheel commands
        # flips v_left and the yaw rate). Fit on every transition and its
        # mirror image, and predict the mean of the fit and its mirror
        # image's (exactly symmetric; nudge's sim/src/car_model.rs does so).
        self.mirror = mirror
        self.avg = self.state[0] == "af"
        self.slip = [list(x) for x in slip]  # (gain, eps) pairs: tanh((gain*u_j - v_wheel_j/0.8)/eps)
        self.clip = clip
        # tensor: {"u": "biquad"|"bicubic", "s": degree}: features are every product of a
        # command basis (1, u0, u0^2[, u0^3]) x (1, u1, u1^2[, u1^3]) with the monomials
        # of the scaled state (and history deltas) up to degree s; replaces degree.
        self.tensor = tensor
        self.history = history
        self.degree = degree
        self.tanh_eps = list(tanh_eps)
        self.absprod = absprod
        self.ridge = ridge

    def to_json(self):
        return dict(state=self.state, history=self.history, degree=self.degree, tanh_eps=self.tanh_eps,
                    absprod=self.absprod, ridge=self.ridge, slip=self.slip, clip=self.clip,
                    tensor=self.tensor, mirror=self.mirror)

    def inputs(self, S, U, Sp=None, Up=None):
        """Scaled linear inputs (n, k) and their names."""
        cols, names = [], []
        for i, n in enumerate(self.state):
            cols.append(S[:, i] / SCALE[n]); names.append(n)
        cols += [U[:, 0], U[:, 1]]; names += ["u0", "u1"]
        if self.history:
            for i, n in enumerate(self.state[:3]):
                cols.append((S[:, i] - Sp[:, i]) / SCALE[n]); names.append("d" + n)
            cols += [U[:, 0] - Up[:, 0], U[:, 1] - Up[:, 1]]; names += ["du0", "du1"]
        return np.stack(cols, 1), names

    def features(self, S, U, Sp=None, Up=None):
        X, names = self.inputs(S, U, Sp, Up)
        n, k = X.shape
        F, fn = [np.ones(n)], ["1"]
        if self.tensor:
            pu = {"biquad": 2, "bicubic": 3}[self.tensor["u"]]
            ub, un = [], []
            for p0 in range(pu + 1):
                for p1 in range(pu + 1):
                    ub.append(U[:, 0] ** p0 * U[:, 1] ** p1); un.append(f"u0^{p0}*u1^{p1}")
            sk = [i for i, nm in enumerate(names) if nm not in ("u0", "u1", "du0", "du1")]
            sb, sn = [np.ones(n)], ["1"]
            for d in range(1, self.tensor["s"] + 1):
                for combo in itertools.combinations_with_replacement(sk, d):
                    sb.append(np.prod(X[:, combo], axis=1)); sn.append("*".join(names[c] for c in combo))
            if self.history:
                for j in (names.index("du0"), names.index("du1")):
                    sb.append(X[:, j]); sn.append(names[j])
            F, fn = [], []
            for a, an in zip(ub, un):
                for b, bn in zip(sb, sn):
                    F.append(a * b); fn.append(an + "*" + bn)
        for d in range(1, (0 if self.tensor else self.degree) + 1):
            for combo in itertools.combinations_with_replacement(range(k), d):
                F.append(np.prod(X[:, combo], axis=1)); fn.append("*".join(names[c] for c in combo))
        lin = X
        for eps in self.tanh_eps:
            for i, nm in enumerate(self.state[:3]):
                t = np.tanh(S[:, i] / eps)
                F.append(t); fn.append(f"tanh({nm}/{eps})")
                for j in range(k):
                    F.append(t * lin[:, j]); fn.append(f"tanh({nm}/{eps})*{names[j]}")
        for gain, eps in self.slip:
            # forward speed of each wheel's contact (wheels 0.1 m either side)
            for j, sgn in enumerate((1.0, -1.0)):
                vw = (S[:, 0] + sgn * 0.1 * S[:, 2]) / 0.8
                t = np.tanh((gain * U[:, j] - vw) / eps)
                F.append(t); fn.append(f"slip{j}({gain},{eps})")
                for i in range(k):
                    F.append(t * lin[:, i]); fn.append(f"slip{j}({gain},{eps})*{names[i]}")
        if self.absprod:
            for j in range(k):
                F.append(lin[:, j] * np.abs(lin[:, j])); fn.append(f"{names[j]}|{names[j]}|")
                for i in range(k):
                    if i != j:
                        F.append(lin[:, i] * np.abs(lin[:, j])); fn.append(f"{names[i]}|{names[j]}|")
        return np.stack(F, 1), fn


class Model:
    def __init__(self, spec, W=None, mu=None, sd=None):
        self.spec, self.W, self.mu, self.sd = spec, W, mu, sd

    # ---- data -------------------------------------------------------------
    def transitions(self, runs, acts):
        """runs: list of (T+1, 9) arrays; acts: matching (T, 2) arrays."""
        idx = [COLS[n] for n in self.spec.state]
        S, Sn, Sp, U, Up = [], [], [], [], []
        for r, a in zip(runs, acts):
            st = r[:, idx].astype(np.float64)
            u = sat(a)
            S.append(st[:-1]); Sn.append(st[1:])
            Sp.append(np.vstack([st[:1], st[:-2]]))  # s_{t-1}, rest before t=0
            U.append(u); Up.append(np.vstack([np.zeros((1, 2)), u[:-1]]))
        return [np.concatenate(x) for x in (S, Sn, Sp, U, Up)]

    def fit(self, runs, acts):
        return self.fit_arrays(*self.transitions(runs, acts))

    def states(self, acts):
        """Open-loop model state trajectory from rest, (T+1, ds)."""
        u = sat(acts)
        ds = len(self.spec.state)
        s = np.zeros((1, ds)); sp = np.zeros((1, ds)); up = np.zeros((1, 2))
        out = [s[0]]
        for t in range(len(u)):
            sn = self.step(s, u[t:t + 1], sp, up)
            if self.spec.clip:
                sn = np.clip(sn, self.lo - 0.1 * (self.hi - self.lo), self.hi + 0.1 * (self.hi - self.lo))
            out.append(sn[0])
            sp, s, up = s, sn, u[t:t + 1]
        return np.array(out)

    def dad(self, runs, acts, iterations=3):
        """Data as Demonstrator (Venkatraman et al. 2015): roll the model open
        loop over the fitted sequences, add (model state at t, command) ->
        true state at t+1 to the training set, refit; repeat."""
        base = list(self.transitions(runs, acts))
        idx = [COLS[n] for n in self.spec.state]
        extra = [[] for _ in range(5)]
        for _ in range(iterations):
            for r, a in zip(runs, acts):
                st = self.states(a)
                true = r[:, idx]
                u = sat(a)
                extra[0].append(st[:-1]); extra[1].append(true[1:] - st[:-1] + st[:-1])
                extra[2].append(np.vstack([st[:1], st[:-2]]))
                extra[3].append(u); extra[4].append(np.vstack([np.zeros((1, 2)), u[:-1]]))
            arrays = [np.concatenate([b] + e) for b, e in zip(base, extra)]
            out = self.fit_arrays(*arrays)
        return out

    def fit_arrays(self, S, Sn, Sp, U, Up):
        if self.spec.mirror:
            m = MIRROR[:S.shape[1]]
            S, Sn, Sp = (np.concatenate([x, x * m]) for x in (S, Sn, Sp))
            U, Up = (np.concatenate([x, x[:, ::-1]]) for x in (U, Up))
        Phi, self.names = self.spec.features(S, U, Sp, Up)
        Y = (Sn - S) / np.array([SCALE[n] for n in self.spec.state])
        mu = Phi.mean(0); sd = Phi.std(0); mu[0] = 0; sd[0] = 1; sd[sd < 1e-9] = 1
        Z = (Phi - mu) / sd
        A = Z.T @ Z + self.spec.ridge * len(Z) * np.eye(Z.shape[1])
        self.W = np.linalg.solve(A, Z.T @ Y)
        self.mu, self.sd = mu, sd
        self.lo, self.hi = S.min(0), S.max(0)
        pred = Z @ self.W
        return float(np.sqrt(np.mean((pred - Y) ** 2))), float(np.sqrt(np.mean(Y ** 2)))

    def step(self, s, u, sp, up):
        """s, sp: (m, ds) batches; u, up: (m, 2) saturated commands."""
        Phi, _ = self.spec.features(s, u, sp, up)
        d = ((Phi - self.mu) / self.sd) @ self.W
        if self.spec.mirror:
            m = MIRROR[:s.shape[1]]
            Phi_m, _ = self.spec.features(s * m, u[:, ::-1], sp * m, up[:, ::-1])
            d = 0.5 * (d + m * (((Phi_m - self.mu) / self.sd) @ self.W))
        return s + d * np.array([SCALE[n] for n in self.spec.state])

    def rollout(self, acts):
        """Open loop from rest at the origin, heading 0. Returns (T+1, 6):
        x, y, heading, vf, vl, w."""
        u = sat(acts)
        ds = len(self.spec.state)
        s = np.zeros((1, ds)); sp = np.zeros((1, ds)); up = np.zeros((1, 2))
        x = y = h = 0.0
        out = [[0, 0, 0, 0, 0, 0]]
        for t in range(len(u)):
            sn = self.step(s, u[t:t + 1], sp, up)
            if self.spec.clip:
                sn = np.clip(sn, self.lo - 0.1 * (self.hi - self.lo), self.hi + 0.1 * (self.hi - self.lo))
            if self.spec.avg:
                x, y, h = integrate(x, y, h, sn[0, :3], sn[0, :3])
            else:
                x, y, h = integrate(x, y, h, s[0, :3], sn[0, :3])
            out.append([x, y, h, *sn[0, :3]])
            sp, s, up = s, sn, u[t:t + 1]
        return np.array(out)

    def to_json(self):
        return {"spec": self.spec.to_json(), "feature_names": self.names, "targets": [f"d{n}/{SCALE[n]}" for n in self.spec.state],
                "scale": {n: SCALE[n] for n in self.spec.state}, "feature_mean": self.mu.tolist(),
                "feature_std": self.sd.tolist(), "W": self.W.tolist(), "state_clip_lo": (self.lo - 0.1 * (self.hi - self.lo)).tolist(),
                "state_clip_hi": (self.hi + 0.1 * (self.hi - self.lo)).tolist(), "dt": DT, "force_saturation": FORCE}


def integrate(x, y, h, s0, s1):
    vf, vl, w = (s0 + s1) / 2
    hm = h + w * DT / 2
    x += (vf * math.cos(hm) - vl * math.sin(hm)) * DT
    y += (vf * math.sin(hm) + vl * math.cos(hm)) * DT
    return x, y, h + w * DT


def disp(traj):
    """(T+1, >=3) pose rows -> forward/left displacement in the initial
    frame and accumulated yaw, per row."""
    x, y, h = traj[:, 0] - traj[0, 0], traj[:, 1] - traj[0, 1], np.unwrap(traj[:, 2])
    c, s = math.cos(traj[0, 2]), math.sin(traj[0, 2])
    return np.stack([x * c + y * s, -x * s + y * c, h - h[0]], 1)


def path_turn(traj):
    return (float(np.sum(np.hypot(np.diff(traj[:, 0]), np.diff(traj[:, 1])))),
            float(np.sum(np.abs(np.diff(np.unwrap(traj[:, 2]))))))
