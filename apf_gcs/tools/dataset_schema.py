"""The learning data set's rows: their schema (units, frames, meaning) and how a run's log becomes them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from apf_gcs.core.errors import ConfigError
from apf_gcs.core.metrics import COL
from apf_gcs.core.preview import AccelerationEstimator


@dataclass(frozen=True)
class Column:
    name: str
    kind: str  # "input", "output", "outcome" or "key"
    unit: str
    doc: str


ENU = "world ENU (east, north, up), the mission's frame"
SCHEMA: tuple[Column, ...] = (
    Column("scenario", "key", "", "the scenario's seed (tools/scenarios.py makes it again from this)"),
    Column("shape", "key", "", "random, or the paper's rectangle, triangle, circle, figure_eight"),
    Column("model", "key", "", "ardrone (the paper's identified model) or rigid-body"),
    Column("law", "key", "", "paper (eqs. 11-20) or preview"),
    Column("output", "key", "", "attitude or velocity"),
    Column("t_s", "key", "s", "time from the run's start (the target moves from the mission's start delay)"),
    *(Column(f"rel_{a}_m", "input", "m", f"the target less the vehicle, {ENU}") for a in "enu"),
    *(Column(f"target_v{a}_m_s", "input", "m/s", f"the target's velocity, {ENU}") for a in "enu"),
    *(Column(f"target_a{a}_m_s2", "input", "m/s^2", f"the target's acceleration, {ENU}, estimated from its "
             "velocities as a flight estimates it (core.preview.AccelerationEstimator)") for a in "enu"),
    *(Column(f"ref_{a}_m", "input", "m", f"what the law tracked, its reference, less the vehicle, {ENU}: the "
             "target (the paper's law), or the preview law's look-ahead of the mission's path (its window's mean)")
      for a in "enu"),
    *(Column(f"ref_v{a}_m_s", "input", "m/s", f"the reference's velocity, {ENU}") for a in "enu"),
    *(Column(f"ref_a{a}_m_s2", "input", "m/s^2", f"the reference's acceleration, {ENU} (the paper's law: the "
             "target's, estimated as above)") for a in "enu"),
    *(Column(f"vehicle_v{a}_m_s", "input", "m/s", f"the vehicle's velocity, {ENU}") for a in "enu"),
    Column("vehicle_yaw_rad", "input", "rad", "the vehicle's heading, counter-clockwise from east"),
    Column("vehicle_roll_left_rad", "input", "rad", "the vehicle's tilt: roll, FLU (> 0 flies left)"),
    Column("vehicle_pitch_forward_rad", "input", "rad", "the vehicle's tilt: pitch, FLU (> 0 flies forward)"),
    *(Column(f"v_{a}_m_s", "output", "m/s", f"V, the field's velocity (eq. 13), {ENU}") for a in "enu"),
    *(Column(f"vc_{a}_m_s", "output", "m/s", f"V_C, the commanded velocity (eq. 14, shaped by the fence and the "
             f"obstacles), {ENU}; velocity output sends it, its horizontal part limited") for a in "enu"),
    Column("cmd_roll", "output", "1", "the roll command (eq. 17), normalised to [-1, 1], > 0 left"),
    Column("cmd_pitch", "output", "1", "the pitch command (eq. 18), [-1, 1], > 0 forward"),
    Column("cmd_yaw_rate", "output", "1", "the yaw-rate command (eq. 20), [-1, 1], > 0 counter-clockwise"),
    Column("cmd_vertical", "output", "1", "the vertical command (eq. 19), [-1, 1], > 0 climbs"),
    Column("error_m", "outcome", "m", "the vehicle's 3-D distance from the target now"),
    Column("error_1s_m", "outcome", "m", "the same one second later (NaN in the run's last second)"),
)
KEYS = ("scenario", "shape", "model", "law", "output")


def _arrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ConfigError("apf-gcs dataset needs pyarrow: pip install 'apf-gcs[learn]'") from None
    return pa, pq


def references(law: str, traj, t_s: np.ndarray) -> np.ndarray | None:
    """(rows, 9): the preview law's reference of a known path at each time (position, velocity, acceleration,
    ENU; ``PreviewLaw.known`` with the default look-ahead, as the offline loop flies it); None for the paper's
    law (its reference is the target)."""
    if law != "preview":
        return None
    from apf_gcs.core.law import LawParams, VehicleScales
    from apf_gcs.core.preview import PreviewLaw, PreviewParams

    known = PreviewLaw(LawParams(), PreviewParams(), VehicleScales()).known
    out = []
    for t in t_s:
        def at(dt: float, t: float = float(t)):
            return traj.at(t + dt)
        r = known(at)
        out.append((*r.position_enu_m, *r.velocity_enu_m_s, *r.accel_enu_m_s2))
    return np.asarray(out, dtype=float).reshape(-1, 9)


def columns_of(log: np.ndarray, tilt_flu_rad: np.ndarray, dt_s: float,
               refs: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """A run's rows as the schema's columns (no keys): ``log`` of LOG_COLUMNS, ``tilt_flu_rad`` (rows, 2),
    ``refs`` the law's reference at each row (``references``; None: the target, its acceleration estimated)."""
    def c(name: str) -> np.ndarray:
        return log[:, COL[name]]

    acc = AccelerationEstimator()
    accel = np.array([acc.add(float(t), (float(ve), float(vn), float(vu))) for t, ve, vn, vu in
                      zip(c("t_s"), c("target_ve_m_s"), c("target_vn_m_s"), c("target_vu_m_s"), strict=True)])
    ahead = int(round(1.0 / dt_s))
    err = c("error_m")
    later = np.full_like(err, np.nan)
    later[:-ahead] = err[ahead:]
    out = {"t_s": c("t_s")}
    for a, name in zip("enu", ("e", "n", "u"), strict=True):
        out[f"rel_{a}_m"] = c(f"target_{name}_m") - c(f"drone_{name}_m")
    for a in "enu":
        out[f"target_v{a}_m_s"] = c(f"target_v{a}_m_s")
    for i, a in enumerate("enu"):
        out[f"target_a{a}_m_s2"] = accel[:, i] if len(accel) else np.zeros(0)
    if refs is None:
        refs = np.column_stack([c("target_e_m"), c("target_n_m"), c("target_u_m"), c("target_ve_m_s"),
                                c("target_vn_m_s"), c("target_vu_m_s"), accel if len(accel) else np.zeros((0, 3))])
    for i, (a, name) in enumerate(zip("enu", ("e", "n", "u"), strict=True)):
        out[f"ref_{a}_m"] = refs[:, i] - c(f"drone_{name}_m")
        out[f"ref_v{a}_m_s"], out[f"ref_a{a}_m_s2"] = refs[:, 3 + i], refs[:, 6 + i]
    for a in "enu":
        out[f"vehicle_v{a}_m_s"] = c(f"drone_v{a}_m_s")
    out["vehicle_yaw_rad"] = c("drone_yaw_enu_rad")
    out["vehicle_roll_left_rad"], out["vehicle_pitch_forward_rad"] = tilt_flu_rad[:, 0], tilt_flu_rad[:, 1]
    for a in "enu":
        out[f"v_{a}_m_s"], out[f"vc_{a}_m_s"] = c(f"v_{a}_m_s"), c(f"vc_{a}_m_s")
    for name in ("cmd_roll", "cmd_pitch", "cmd_yaw_rate", "cmd_vertical", "error_m"):
        out[name] = c(name)
    out["error_1s_m"] = later
    return out


def table_of(runs: list[tuple[dict, dict[str, np.ndarray]]]):
    """Rows of runs, each (keys, columns), as one pyarrow Table in the schema's order."""
    pa, _ = _arrow()
    n = [len(cols["t_s"]) for _, cols in runs]
    data: dict = {}
    for col in SCHEMA:
        if col.name in KEYS:
            values = [keys[col.name] for keys, _ in runs]
            if col.name == "scenario":
                data[col.name] = pa.array(np.repeat(np.asarray(values, dtype=np.int64), n))
            else:  # a few names, repeated: dictionary-encoded
                names = np.repeat(np.asarray(values, dtype=object), n)
                data[col.name] = pa.array(names, pa.string()).dictionary_encode()
        else:
            parts = [cols[col.name] for _, cols in runs]
            data[col.name] = pa.array(np.concatenate(parts).astype(np.float32) if parts else np.zeros(0, np.float32))
    return pa.table(data)
