"""``apf-gcs train DATASET OUT``: a small policy learned from the APF law's flights, flown behind it.

* **Behaviour cloning**: scikit-learn's MLP (``--hidden``, tanh) fitted on the data set's rows of the teacher
  (``--teacher``: the preview law by default, the paper's with ``--teacher paper``), from what the law saw
  (``core.learned.FEATURES``: the target relative to the vehicle, its velocity and acceleration, the vehicle's
  velocity; world ENU) to what it commanded, V_C (eq. 14).
* **DAgger** (Ross, Gordon and Bagnell, AISTATS 2011), ``--rounds`` times: the policy flies the training
  scenarios offline, behind its net; every state it visits is labelled with what the teacher commands there;
  the rows are added and the policy fitted again. Cloning alone learns only the teacher's own states, and
  its errors take the vehicle where it never learned; DAgger learns those too.
* **Held out**: a tenth of the scenarios (by seed) never trains. Each round reports the policy's V_C error on
  their rows, and their closed-loop tracking RMS flown by the policy and by the teacher.

Writes ``OUT/policy.npz`` (``--law learned:OUT/policy.npz`` flies it), ``OUT/train.json`` (every round's
figures) and ``OUT/train.png``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from apf_gcs import __version__
from apf_gcs.core import options
from apf_gcs.core.errors import ConfigError
from apf_gcs.core.learned import FEATURES, TARGETS, Policy
from apf_gcs.core.preview import PreviewParams, TrackingLaw

from .learn_options import TrainOptions
from .scenarios import Scenario, scenario


def _learn_deps():
    try:
        import pyarrow.parquet as pq
        from sklearn.neural_network import MLPRegressor
    except ImportError:
        raise ConfigError("apf-gcs train needs pyarrow and scikit-learn: pip install 'apf-gcs[learn]'") from None
    return pq, MLPRegressor


def load_rows(dataset: Path, teacher: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(features, V_C, scenario seed) of the teacher's rows of a data set."""
    pq, _ = _learn_deps()
    data = dataset / "data"
    if not data.is_dir():
        raise ConfigError(f"{dataset}: no data/ folder (a data set of apf-gcs dataset)")
    try:
        table = pq.read_table(data, columns=[*FEATURES, *TARGETS, "law", "scenario"])
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{dataset}: not a data set of apf-gcs dataset ({str(exc).splitlines()[0]})") from None
    law = np.asarray(table.column("law").to_pylist())
    keep = law == teacher
    if not keep.any():
        raise ConfigError(f"{dataset}: no rows of the {teacher} law (--teacher)")
    x = np.column_stack([table.column(c).to_numpy() for c in FEATURES]).astype(float)[keep]
    y = np.column_stack([table.column(c).to_numpy() for c in TARGETS]).astype(float)[keep]
    seeds = table.column("scenario").to_numpy()[keep]
    ok = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
    return x[ok], y[ok], seeds[ok]


def fit(x: np.ndarray, y: np.ndarray, teacher: str, hidden: tuple[int, ...], seed: int, epochs: int) -> Policy:
    """An MLP policy fitted by least squares (Adam) on standardised inputs."""
    _, MLPRegressor = _learn_deps()
    mean, scale = x.mean(axis=0), np.maximum(x.std(axis=0), 1e-6)
    mlp = MLPRegressor(hidden_layer_sizes=hidden, activation="tanh", solver="adam", batch_size=256,
                       learning_rate_init=2e-3, max_iter=epochs, tol=1e-6, n_iter_no_change=8, random_state=seed)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "did not converge within max_iter": the epochs are the budget
        mlp.fit((x - mean) / scale, y)
    return Policy(teacher, "tanh", tuple(np.asarray(w) for w in mlp.coefs_),
                  tuple(np.asarray(b) for b in mlp.intercepts_), mean, scale, x.min(axis=0), x.max(axis=0),
                  float(np.linalg.norm(y, axis=1).max()))


def flown(sc: Scenario, teacher: str, policy: Policy | None):
    """A scenario flown offline by the policy behind its net (or by the teacher alone: ``policy`` None)."""
    from .offline import Disturbances, simulate

    return simulate(sc.trajectory(), output=sc.output, model=sc.model, law=teacher, policy=policy,
                    disturbances=Disturbances(wind_m_s=sc.wind_m_s, wind_from_deg=sc.wind_from_deg,
                                              gust_m_s=sc.gust_m_s, seed=sc.seed))


def teacher_labels(sc: Scenario, teacher: str, log: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(features, the teacher's V_C) at every state of a flown log: what the teacher commands where the policy
    took the vehicle (DAgger's labels)."""
    from apf_gcs.core.law import LawParams, VehicleScales
    from apf_gcs.core.learned import Features
    from apf_gcs.core.metrics import COL

    from .dataset_schema import references

    traj = sc.trajectory()
    law = TrackingLaw(teacher, LawParams(), PreviewParams(), VehicleScales())
    refs = references(teacher, traj, log[:, COL["t_s"]])
    features = Features()
    xs, ys = [], []
    for k, row in enumerate(log):
        t = float(row[COL["t_s"]])
        pos = (float(row[COL["drone_e_m"]]), float(row[COL["drone_n_m"]]), float(row[COL["drone_u_m"]]))
        vel = (float(row[COL["drone_ve_m_s"]]), float(row[COL["drone_vn_m_s"]]), float(row[COL["drone_vu_m_s"]]))
        tgt, tgt_v = traj.at(t)

        def ahead(dt: float, t: float = t):
            return traj.at(t + dt)
        out, _ = law(t, pos, vel, float(row[COL["drone_yaw_enu_rad"]]), tgt, tgt_v, ahead)
        if refs is None:  # the paper's law: the target, its acceleration estimated
            xs.append(features(t, pos, vel, tgt, tgt_v))
        else:
            r = refs[k]
            xs.append(features(t, pos, vel, (r[0], r[1], r[2]), (r[3], r[4], r[5]), (r[6], r[7], r[8])))
        ys.append(out.v_cmd_enu_m_s)
    return np.asarray(xs), np.asarray(ys)


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(a * a, axis=1)))) if len(a) else float("nan")


def closed_loop(scenarios: list[Scenario], teacher: str, policy: Policy) -> dict:
    """The held-out scenarios flown by the policy and by the teacher: tracking RMS of each, and the net."""
    pol, tea, share = [], [], []
    for sc in scenarios:
        a, b = flown(sc, teacher, policy), flown(sc, teacher, None)
        pol.append(a.metrics.rms_error_m)
        tea.append(b.metrics.rms_error_m)
        share.append((a.net or {}).get("teacher_share", 0.0))
    p, t = float(np.median(pol)), float(np.median(tea))
    return {"scenarios": len(scenarios), "policy_rms_m": round(p, 4), "teacher_rms_m": round(t, 4),
            "ratio": round(p / t, 3) if t > 0 else None, "worst_ratio": round(max(
                (x / y for x, y in zip(pol, tea, strict=True) if y > 0), default=float("nan")), 3),
            "net_share": round(float(np.mean(share)), 4)}


def figure(rounds: list[dict], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.4))
    k = [r["round"] for r in rounds]
    a.plot(k, [r["heldout_vc_rms_m_s"] for r in rounds], "o-")
    a.set(xlabel="round (0: behaviour cloning; then DAgger)", ylabel="held-out V_C error, RMS [m/s]")
    b.plot(k, [r["closed_loop"]["ratio"] for r in rounds], "o-", label="policy / teacher")
    b.axhline(1.25, color="grey", ls="--", label="1.25")
    b.set(xlabel="round", ylabel="held-out tracking RMS ratio")
    b.legend()
    fig.tight_layout()
    path = out / "train.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str]) -> int:
    p = options.parser(TrainOptions, "apf-gcs train", "Learn a policy of V_C from a data set of the law's flights "
                       "(behaviour cloning, then DAgger).", __version__)
    opts = options.resolve(TrainOptions, p.parse_args(argv), "train")
    assert opts.dataset is not None and opts.out is not None  # positional: argparse asked for them
    teacher, t0 = opts.teacher, time.monotonic()
    x, y, seeds = load_rows(opts.dataset, teacher)
    held = np.unique(seeds)[::10]  # a tenth of the scenarios, by seed, never trains
    test = np.isin(seeds, held)
    x_tr, y_tr, x_te, y_te = x[~test], y[~test], x[test], y[test]
    if not len(x_tr) or not len(x_te):
        raise ConfigError(f"{opts.dataset}: too few scenarios of the {teacher} law to hold a tenth out")
    train_seeds = [int(s) for s in np.unique(seeds[~test])]
    held_sc = [sc for sc in (scenario(int(s)) for s in held) if sc.law == teacher]
    opts.out.mkdir(parents=True, exist_ok=True)
    rounds = []
    policy = fit(x_tr, y_tr, teacher, opts.hidden, opts.seed, opts.epochs)
    rng = np.random.default_rng(opts.seed)
    for k in range(opts.rounds + 1):
        if k:  # DAgger: the policy flies, the teacher labels where it went
            fly = rng.choice(train_seeds, size=min(opts.dagger_scenarios, len(train_seeds)), replace=False)
            for s in fly:
                sc = scenario(int(s))
                if sc.law != teacher:
                    continue
                xs, ys = teacher_labels(sc, teacher, flown(sc, teacher, policy).log)
                x_tr, y_tr = np.vstack([x_tr, xs]), np.vstack([y_tr, ys])
            policy = fit(x_tr, y_tr, teacher, opts.hidden, opts.seed + k, opts.epochs)
        vc_rms, loop = rms(policy(x_te) - y_te), closed_loop(held_sc[:opts.heldout_flights], teacher, policy)
        kind = "behaviour cloning" if k == 0 else "DAgger"
        rounds.append({"round": k, "kind": kind, "train_rows": len(x_tr), "heldout_vc_rms_m_s": round(vc_rms, 4),
                       "closed_loop": loop})
        print(f"round {k} ({kind}): {len(x_tr)} rows; held out: V_C error {vc_rms:.4f} m/s RMS, tracking "
              f"{loop['policy_rms_m']} m against the teacher's {loop['teacher_rms_m']} m ({loop['ratio']}x), "
              f"the net in {100 * loop['net_share']:.1f} % of periods", file=sys.stderr)
    policy.save(opts.out / "policy.npz")
    record = {"generator": f"apf-gcs train {__version__}", "command": ["apf-gcs", "train", *argv],
              "teacher": teacher, "hidden": list(opts.hidden), "weights": policy.weight_count,
              "features": list(FEATURES), "targets": list(TARGETS), "heldout_seeds": [int(s) for s in held],
              "rounds": rounds, "wall_s": round(time.monotonic() - t0, 1)}
    (opts.out / "train.json").write_text(json.dumps(record, indent=1))
    figure(rounds, opts.out)
    print(f"policy ({policy.weight_count} weights) in {opts.out / 'policy.npz'}: fly it with --law learned:"
          f"{opts.out / 'policy.npz'}")
    return 0
