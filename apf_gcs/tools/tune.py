"""``apf-gcs tune MISSION``: the law's parameters that minimise a tracking
metric on the offline model.

A search (random or grid) over the law's parameters, then a local
refinement from its best point (scipy's Nelder-Mead, bounded); every
evaluation is an offline run of the mission (``offline.simulate``),
averaged over Monte Carlo seeds of wind, gusts, target noise and telemetry
loss when those are asked for. The best parameters are written as a
``--params`` YAML that ``apf-gcs`` and ``apf-gcs simulate`` take unchanged.

The evaluations run in local processes (``--workers``, default one per
core), or with ``--dask ADDRESS`` on a Dask distributed cluster (the
``dask`` extra: ``pip install 'apf-gcs[dask]'``). One unit of work is one
run: a parameter point and a seed. The search hands out all its runs at
once; the refinement, being sequential, hands out one point's seeds at a
time, so it gains from workers only as many times as there are seeds.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from apf_gcs import __version__
from apf_gcs.core import options
from apf_gcs.core.errors import ConfigError
from apf_gcs.core.mission import Trajectory, load_mission

from .config import OfflineOptions, TuneOptions, elsewhere
from .offline import simulate_options

METRICS = {"rms": "rms_error_m", "p95": "p95_error_m", "peak": "max_horizontal_error_m"}


@dataclass(frozen=True)
class Dim:
    """One searched parameter: an option's key and its bounds."""

    key: str
    lo: float
    hi: float


SPACES: dict[str, tuple[Dim, ...]] = {
    "paper": (Dim("v_max_m_s", 0.5, 3.78), Dim("k_yaw", 0.2, 2.5), Dim("k_vh", 0.1, 2.0),
              Dim("vcr_limit_m_s", 0.5, 3.78)),
    "preview": (Dim("lookahead_s", 0.0, 2.0), Dim("k_v_1_s", 0.5, 6.0), Dim("v_max_m_s", 0.5, 3.78),
                Dim("k_yaw", 0.2, 2.5)),
}


@dataclass(frozen=True)
class Problem:
    """What every run needs (picklable: it travels to the workers)."""

    traj: Trajectory
    opts: OfflineOptions  # the configuration, the searched keys overwritten per run
    dims: tuple[Dim, ...]
    metric: str  # a Metrics field


def problem_of(traj: Trajectory, opts: OfflineOptions, metric: str) -> Problem:
    """The problem of a configuration (its disturbances included: each run replaces their seed): its
    law's space, the law's own K_v made explicit, and every starting value inside the bounds (one
    outside starts at the nearest bound)."""
    dims = SPACES[opts.law.name()]
    values = {"k_v_1_s": opts.stage.k_v(opts.law.name())}
    current = options.flat(opts)
    for dim in dims:
        values[dim.key] = min(dim.hi, max(dim.lo, float(values.get(dim.key, current[dim.key]))))
    return Problem(traj, options.with_values(opts, **values), dims, metric)


def start_point(problem: Problem) -> tuple[float, ...]:
    current = options.flat(problem.opts)
    return tuple(float(current[d.key]) for d in problem.dims)


def run_one(problem: Problem, x: Sequence[float], seed: int) -> float:
    """One offline run at parameter point x (in the dims' units) and seed: the metric."""
    opts = options.with_values(problem.opts, **{d.key: float(xi) for d, xi in zip(problem.dims, x, strict=True)})
    res = simulate_options(problem.traj, options.with_values(opts, disturbance_seed=seed))
    return float(getattr(res.metrics, problem.metric))


def _run_job(job: tuple[Problem, tuple[float, ...], int]) -> float:
    return run_one(*job)


class LocalPool:
    """Runs in local processes (1 worker: in this process)."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._pool = ProcessPoolExecutor(workers) if workers > 1 else None

    def map(self, jobs: list, progress: Callable[[], None], fn: Callable = _run_job) -> list:
        """``fn(job)`` of every job (a module-level function: it goes to other processes), in order."""
        if self._pool is None:
            out = []
            for job in jobs:
                out.append(fn(job))
                progress()
            return out
        futures = [self._pool.submit(fn, job) for job in jobs]
        for f in futures:
            f.add_done_callback(lambda _: progress())
        return [f.result() for f in futures]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)


class DaskPool:
    """The same runs on a Dask distributed cluster: a scheduler's (``address``), or ``"local"``: a LocalCluster
    of ``workers`` single-threaded processes started here, and closed with the pool."""

    def __init__(self, address: str, timeout_s: float = 10.0, workers: int = 1) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ConfigError("--dask needs Dask distributed: pip install 'apf-gcs[dask]'") from None
        self.cluster = None
        try:
            if address == "local":
                import logging

                self.cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                                            dashboard_address=None, silence_logs=logging.ERROR)
                self.client = Client(self.cluster, timeout=f"{timeout_s:g}s")
            else:
                self.client = Client(address, timeout=f"{timeout_s:g}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--dask {address}: cannot reach the scheduler: {exc}") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def map(self, jobs: list, progress: Callable[[], None], fn: Callable = _run_job) -> list:
        from distributed import as_completed

        futures = self.client.map(fn, jobs, pure=False)
        for _ in as_completed(futures):
            progress()
        return list(self.client.gather(futures))

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


@dataclass
class Evaluations:
    """Every point scored, in order, and the runs they took."""

    points: list[tuple[float, ...]]
    scores: list[float]
    runs: int = 0

    def best(self) -> tuple[tuple[float, ...], float]:
        i = int(np.argmin(self.scores))
        return self.points[i], self.scores[i]


def score_points(problem: Problem, points: list[tuple[float, ...]], seeds: Sequence[int], pool,
                 progress: Callable[[], None]) -> list[float]:
    """The mean metric over the seeds of each point."""
    jobs = [(problem, p, s) for p in points for s in seeds]
    flat = pool.map(jobs, progress)
    k = len(seeds)
    return [float(np.mean(flat[i * k:(i + 1) * k])) for i in range(len(points))]


def candidates(dims: tuple[Dim, ...], start: tuple[float, ...], search: str, samples: int,
               rng: np.random.Generator) -> list[tuple[float, ...]]:
    """The search's points: the starting values first, then ``samples`` random points, or a grid of
    about ``samples`` points (levels per parameter: samples^(1/d), at least 2)."""
    lo, hi = np.array([d.lo for d in dims]), np.array([d.hi for d in dims])
    if search == "random":
        pts = lo + rng.random((samples, len(dims))) * (hi - lo)
    else:
        levels = max(2, int(round(samples ** (1.0 / len(dims)))))
        axes = [np.linspace(d.lo, d.hi, levels) for d in dims]
        pts = np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(dims), -1).T
    return [tuple(float(v) for v in start)] + [tuple(float(v) for v in p) for p in pts]


def refine(problem: Problem, best: tuple[float, ...], seeds: Sequence[int], pool, max_evals: int,
           ev: Evaluations, progress: Callable[[], None]) -> None:
    """Nelder-Mead from the search's best point, in coordinates scaled to the bounds."""
    from scipy.optimize import minimize

    dims = problem.dims
    lo, span = np.array([d.lo for d in dims]), np.array([d.hi - d.lo for d in dims])

    def f(u: np.ndarray) -> float:
        x = tuple(float(v) for v in np.clip(lo + u * span, lo, lo + span))
        score = score_points(problem, [x], seeds, pool, progress)[0]
        ev.points.append(x)
        ev.scores.append(score)
        ev.runs += len(seeds)
        return score

    u0 = (np.array(best) - lo) / span
    simplex = [u0] + [np.clip(u0 + 0.1 * np.eye(len(dims))[i] * (1 if u0[i] < 0.9 else -1), 0, 1)
                      for i in range(len(dims))]
    minimize(f, u0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * len(dims),
             options={"maxfev": max_evals, "initial_simplex": np.array(simplex), "xatol": 1e-3, "fatol": 1e-5})


def _progress_bar(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, unit="run", disable=not enabled, file=sys.stderr, leave=False)


def tune(problem: Problem, search: str, samples: int, refine_evals: int, seeds: Sequence[int], pool,
         rng_seed: int = 0, show_progress: bool = False) -> tuple[Evaluations, float]:
    """The search, then the refinement: (every evaluation, wall seconds)."""
    start = start_point(problem)
    points = candidates(problem.dims, start, search, samples, np.random.default_rng(rng_seed))
    t0 = time.perf_counter()
    with _progress_bar(len(points) * len(seeds) + refine_evals * len(seeds), show_progress) as bar:
        ev = Evaluations(points, score_points(problem, points, seeds, pool, lambda: bar.update()),
                         len(points) * len(seeds))
        if refine_evals > 0:
            refine(problem, ev.best()[0], seeds, pool, refine_evals, ev, lambda: bar.update())
    return ev, time.perf_counter() - t0


def params_yaml(problem: Problem, law: str, best: tuple[float, ...], header: list[str]) -> str:
    """The --params file: the law and the best point, with what produced it as comments."""
    lines = [f"# {h}" for h in header] + [f"law: {law}"]
    lines += [f"{d.key}: {round(x, 4):g}" for d, x in zip(problem.dims, best, strict=True)]
    return "\n".join(lines) + "\n"


def build_parser():
    return options.parser(TuneOptions, "apf-gcs tune", "Find the law's parameters that minimise a tracking metric "
                          "offline.", __version__)


def main(argv: list[str]) -> int:
    notes: list[str] = []
    opts = options.resolve(TuneOptions, build_parser().parse_args(argv), "tune", notes, elsewhere(TuneOptions))
    for note in notes:
        print(f"apf-gcs: note: {note}", file=sys.stderr)
    assert opts.mission is not None  # a positional argument: argparse asked for it
    traj = load_mission(opts.mission)
    law = opts.law.name()
    dims = SPACES[law]
    opts.disturbances.disturbances()  # a bad disturbance is a one-line error here
    problem = problem_of(traj, opts, METRICS[opts.metric])
    try:
        run_one(problem, start_point(problem), 0)  # a bad configuration fails here, once
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    base = int(opts.disturbances.disturbance_seed)
    seeds = list(range(base, base + opts.seeds))
    workers = opts.workers if opts.workers else (os.cpu_count() or 1)
    pool = DaskPool(opts.dask, opts.dask_timeout_s, workers) if opts.dask else LocalPool(workers)
    try:
        ev, wall_s = tune(problem, opts.search, opts.samples, opts.refine, seeds, pool, opts.seed,
                          sys.stderr.isatty() and not opts.json)
    finally:
        pool.close()
    best, best_score = ev.best()
    start_score = ev.scores[0]
    rate = ev.runs / wall_s if wall_s > 0 else math.inf
    where = f"Dask at {opts.dask} ({pool.workers} workers)" if opts.dask else f"{pool.workers} local processes"
    header = [f"apf-gcs tune {traj.name}: law {law}, metric {opts.metric} ({METRICS[opts.metric]}) over "
              f"{len(seeds)} seed(s), {opts.output or 'attitude'} output, model {opts.model}",
              f"best {best_score:.4f} m; the starting values {start_score:.4f} m",
              f"{ev.runs} runs ({len(ev.points)} points) in {wall_s:.1f} s on {where}: {rate:.2f} runs/s"]
    out = opts.out or Path("runs") / f"tune-{traj.name}"
    out.mkdir(parents=True, exist_ok=True)
    yaml_path = out / "params.yaml"
    yaml_path.write_text(params_yaml(problem, law, best, header))
    record = {"mission": traj.name, "law": law, "metric": METRICS[opts.metric], "seeds": len(seeds),
              "best": {dm.key: x for dm, x in zip(dims, best, strict=True)}, "best_score_m": best_score,
              "start_score_m": start_score, "runs": ev.runs, "wall_s": wall_s, "runs_per_s": rate,
              "workers": pool.workers, "params": str(yaml_path.resolve()),
              "evaluations": [{"x": list(p), "score_m": s} for p, s in zip(ev.points, ev.scores, strict=True)]}
    (out / "tune.json").write_text(json.dumps(record, indent=1))
    if opts.json:
        print(json.dumps({k: v for k, v in record.items() if k != "evaluations"}))
    else:
        print("\n".join(header[1:]))
        print("  " + ", ".join(f"{dm.key} {x:.4g}" for dm, x in zip(dims, best, strict=True)))
        print(f"  params {yaml_path}   (apf-gcs --params {yaml_path} ...)")
    return 0
