"""A learned controller, flown behind the APF law: ``--law learned:MODEL``.

The policy is a small multilayer perceptron (``apf-gcs train`` fits it, by behaviour cloning and DAgger, on
the law's own flights: ``apf-gcs dataset``). It learns what the field commands, V_C (eq. 14), from what the
law sees; everything after V_C is the law's own (eqs. 15-20, or the multirotor stage), so the policy can
neither tilt nor climb in a way the law could not. It runs on numpy alone: its weights, the inputs' scaling and
the range its training data covered are one ``.npz`` file.

**The net.** Each period the teacher (the APF law the policy learned from) is evaluated too (6.8 us). Its V_C
flies instead of the policy's, counted with its reason, when:

* an input is outside the range the training data covered (each feature's, widened by ``input_margin`` of
  its span);
* the policy's V_C is not finite, or longer than the longest of the training data's (times 1.2);
* the tracking error is above ``max_error_m``;
* the teacher's own V_C was shaped by an obstacle (the field and its filter are the law's to fly).

Once it has taken over, the teacher keeps control for ``hold_s`` and until the reason has gone. The fence
holds on the policy's V_C as on the law's.
"""

from __future__ import annotations

import functools
import math
from collections import Counter, deque
from dataclasses import dataclass
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .frames import Vec3

# what the law tracked, its reference (the paper's law: the target, its acceleration estimated from its
# velocities; the preview law: its look-ahead of a known path, or that estimate of a feed), less the vehicle
FEATURES = ("ref_e_m", "ref_n_m", "ref_u_m", "ref_ve_m_s", "ref_vn_m_s", "ref_vu_m_s",
            "ref_ae_m_s2", "ref_an_m_s2", "ref_au_m_s2", "vehicle_ve_m_s", "vehicle_vn_m_s", "vehicle_vu_m_s")
TARGETS = ("vc_e_m_s", "vc_n_m_s", "vc_u_m_s")
ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {"tanh": np.tanh, "relu": lambda z: np.maximum(z, 0.0)}


@dataclass(frozen=True)
class Policy:
    """An MLP from FEATURES (standardised) to TARGETS, and the range of its training data."""

    teacher: str  # the law it learned from: "paper" or "preview"
    activation: str
    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    x_mean: np.ndarray
    x_scale: np.ndarray
    x_lo: np.ndarray  # each feature's least and greatest in the training data
    x_hi: np.ndarray
    vc_max_m_s: float  # the longest V_C of the training data

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """V_C (ENU m/s) of one input (FEATURES) or of rows of them."""
        h = (np.asarray(x, dtype=float) - self.x_mean) / self.x_scale
        act = ACTIVATIONS[self.activation]
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            h = act(h @ w + b)
        return h @ self.weights[-1] + self.biases[-1]

    @property
    def weight_count(self) -> int:
        return sum(w.size for w in self.weights) + sum(b.size for b in self.biases)

    def save(self, path: Path) -> None:
        arrays: dict[str, Any] = {f"w{i}": w for i, w in enumerate(self.weights)}
        arrays |= {f"b{i}": b for i, b in enumerate(self.biases)}
        arrays |= {"teacher": np.array(self.teacher), "activation": np.array(self.activation), "x_mean": self.x_mean,
                   "x_scale": self.x_scale, "x_lo": self.x_lo, "x_hi": self.x_hi,
                   "vc_max_m_s": np.array(self.vc_max_m_s), "features": np.array(FEATURES)}
        np.savez(path, **arrays)

    @classmethod
    def read(cls, path: Path) -> Policy:
        """``load``, once for as long as the file is unchanged (a flight's start asks for its teacher, then for
        the policy)."""
        stat = path.stat()
        return _read(str(path), stat.st_mtime_ns, stat.st_size)

    @classmethod
    def load(cls, path: Path) -> Policy:
        """A saved policy; a file that is not one is a ValueError naming what is wrong."""
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError) as exc:
            raise ValueError(f"{path}: not a policy file of apf-gcs train ({str(exc).split('.')[0]})") from None
        try:
            features = tuple(str(f) for f in arrays["features"])
            layers = sum(1 for k in arrays if k.startswith("w"))
            p = cls(str(arrays["teacher"]), str(arrays["activation"]), tuple(arrays[f"w{i}"] for i in range(layers)),
                    tuple(arrays[f"b{i}"] for i in range(layers)), arrays["x_mean"], arrays["x_scale"],
                    arrays["x_lo"], arrays["x_hi"], float(arrays["vc_max_m_s"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: not a policy file of apf-gcs train (no {exc})") from None
        if features != FEATURES:
            raise ValueError(f"{path}: its inputs are not this version's ({', '.join(FEATURES)})")
        if p.teacher not in ("paper", "preview") or p.activation not in ACTIVATIONS or not layers:
            raise ValueError(f"{path}: not a policy file of apf-gcs train")
        numbers = (*p.weights, *p.biases, p.x_mean, p.x_scale, p.x_lo, p.x_hi)
        if not all(np.isfinite(a).all() for a in numbers) or not (p.x_scale > 0).all():
            raise ValueError(f"{path}: its weights or scaling are not finite")
        return p


@dataclass(frozen=True)
class NetParams:
    input_margin: float = 0.1  # of each feature's training span, beyond its range: outside
    max_error_m: float = 1.5  # tracking error above which, growing, the teacher flies
    growth_window_s: float = 1.0  # "growing": above what it was this long before (a vehicle closing in is not)
    hold_s: float = 2.0  # the teacher's least time in control once it took over
    vc_margin: float = 1.2  # the policy's V_C may be this many times the training data's longest


class Features:
    """What the policy sees (FEATURES) of one period: the law's reference less the vehicle, the reference's
    velocity and acceleration (where the law has none, as the paper's has not, estimated from the velocities as
    a flight estimates a target's: ``core.preview.AccelerationEstimator``), the vehicle's velocity."""

    def __init__(self) -> None:
        from .preview import AccelerationEstimator

        self.accel = AccelerationEstimator()

    def __call__(self, t_s: float, drone_enu_m: Vec3, drone_vel_enu_m_s: Vec3, ref_enu_m: Vec3,
                 ref_vel_enu_m_s: Vec3, ref_accel_enu_m_s2: Vec3 | None = None) -> np.ndarray:
        a = self.accel.add(t_s, ref_vel_enu_m_s) if ref_accel_enu_m_s2 is None else ref_accel_enu_m_s2
        rel = [ref_enu_m[i] - drone_enu_m[i] for i in range(3)]
        return np.array([*rel, *ref_vel_enu_m_s, *a, *drone_vel_enu_m_s], dtype=float)


class SafetyNet:
    """Each period: the policy's V_C, or (with the reason) the teacher's. ``stats``: periods, by who flew
    them, and takeovers by reason."""

    def __init__(self, policy: Policy, params: NetParams = NetParams()) -> None:
        self.policy, self.p = policy, params
        span = policy.x_hi - policy.x_lo
        self.lo, self.hi = policy.x_lo - params.input_margin * span, policy.x_hi + params.input_margin * span
        self.features: Callable[[float, Vec3, Vec3, Vec3, Vec3, Vec3 | None], np.ndarray] = Features()
        self.teacher_until_s = -math.inf
        self.stats: Counter = Counter()
        self._errors: deque[tuple[float, float]] = deque()  # (t_s, error_m) over the growth window

    def _growing_past(self, t_s: float, error_m: float) -> bool:
        """Is the error above the bound and above what it was ``growth_window_s`` ago (or at the window's start)?"""
        errors = self._errors
        errors.append((t_s, error_m))
        while len(errors) > 1 and errors[1][0] <= t_s - self.p.growth_window_s:
            errors.popleft()
        return error_m > self.p.max_error_m and (len(errors) == 1 or error_m > errors[0][1])

    def why_not(self, x: np.ndarray, vc: np.ndarray, growing: bool, obstacle: bool) -> str | None:
        """The reason the teacher flies this period, or None."""
        if obstacle:
            return "an obstacle shapes the command"
        if not np.isfinite(x).all():
            return "input outside the training data (not finite)"
        outside = np.flatnonzero((x < self.lo) | (x > self.hi))
        if len(outside):
            return f"input outside the training data ({FEATURES[int(outside[0])]})"
        if not np.isfinite(vc).all() or float(np.linalg.norm(vc)) > self.p.vc_margin * self.policy.vc_max_m_s:
            return "output out of bounds"
        if growing:
            return f"tracking error growing past {self.p.max_error_m:g} m"
        return None

    def choose(self, t_s: float, x: np.ndarray, error_m: float, obstacle: bool) -> Vec3 | None:
        """The policy's V_C for this period, or None: the teacher's."""
        vc = self.policy(x)
        why = self.why_not(x, vc, self._growing_past(t_s, error_m), obstacle)
        self.stats["periods"] += 1
        if why is not None:
            if t_s >= self.teacher_until_s:
                self.stats[f"takeover: {why}"] += 1
            self.teacher_until_s = t_s + self.p.hold_s
        if t_s < self.teacher_until_s:
            self.stats["teacher_periods"] += 1
            return None
        self.stats["policy_periods"] += 1
        return (float(vc[0]), float(vc[1]), float(vc[2]))

    def summary(self) -> dict:
        periods = self.stats["periods"]
        return {"periods": periods, "policy_periods": self.stats["policy_periods"],
                "teacher_periods": self.stats["teacher_periods"],
                "teacher_share": round(self.stats["teacher_periods"] / periods, 4) if periods else 0.0,
                "takeovers": {k.split(": ", 1)[1]: v for k, v in sorted(self.stats.items())
                              if k.startswith("takeover: ")},
                "weights": self.policy.weight_count, "teacher": self.policy.teacher}


@functools.lru_cache(maxsize=8)
def _read(path: str, mtime_ns: int, size: int) -> Policy:
    return Policy.load(Path(path))
