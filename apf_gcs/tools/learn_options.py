"""The learning commands' options: ``apf-gcs dataset`` (the law's flights as a data set) and ``apf-gcs train``
(a policy learned from them)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from apf_gcs.core.argtypes import in_range, whole
from apf_gcs.core.options import option


def workers_option():
    """Where the work runs (``tune``, ``dataset``): local processes..."""
    return option("--workers", None, "local processes", parse=lambda t: whole(1, 256, t), default_doc="one per core")


def dask_option():
    """... or a Dask scheduler's workers."""
    return option("--dask", None, "run on this Dask scheduler (tcp://HOST:8786) instead of local processes; "
                  "local: on a Dask LocalCluster of --workers processes, started here (pip install 'apf-gcs[dask]')")


def dask_timeout_option():
    return option("--dask-timeout", 10.0, "how long to try to reach the scheduler", parse=in_range(0.1, 600.0, "s"),
                  unit="s")


@dataclass(frozen=True)
class DatasetOptions:
    """``apf-gcs dataset OUT``: randomised offline flights of the law (or flown log folders) as Parquet shards."""

    out: Path | None = option(None, None, "the data set's folder: shard-NNNNN.parquet, dataset.json, README.md",
                              parse=Path)
    scenarios: int = option("--scenarios", 200, "randomised flights (scenario seeds from --seed on)",
                            parse=lambda t: whole(1, 10_000_000, t))
    seed: int = option("--seed", 0, "the first scenario's seed", parse=lambda t: whole(0, 2 ** 31 - 1, t))
    shard_size: int = option("--shard-size", 25, "scenarios per shard (one worker task, one file)",
                             parse=lambda t: whole(1, 100_000, t))
    paper_share: float = option("--paper-share", 0.2, "the share of scenarios that fly one of the paper's four "
                                "shapes (the rest: random paths)", parse=in_range(0.0, 1.0))
    from_logs: Path | None = option("--from-logs", None, "turn the flown log folders under this folder (each a "
                                    "CSV of apf-gcs's and its flight.tlog) into the same schema, instead",
                                    parse=Path, default_doc="none: randomised offline flights")
    workers: int | None = workers_option()
    dask: str | None = dask_option()
    dask_timeout_s: float = dask_timeout_option()
    quiet: bool = option("--quiet", False, "no progress bar (it shows on a terminal's stderr)", switch=True)


def _hidden(text: str) -> tuple[int, ...]:
    """Hidden layers' widths, N[,N...]: 1 to 3 layers of 2 to 128."""
    import argparse

    try:
        widths = tuple(int(w) for w in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not widths N[,N...]: {text!r}") from None
    if not 1 <= len(widths) <= 3 or not all(2 <= w <= 128 for w in widths):
        raise argparse.ArgumentTypeError(f"1 to 3 layers of 2 to 128, got {text!r}")
    return widths


@dataclass(frozen=True)
class TrainOptions:
    """``apf-gcs train DATASET OUT``: a policy of V_C, by behaviour cloning then DAgger."""

    dataset: Path | None = option(None, None, "a data set of apf-gcs dataset", parse=Path)
    out: Path | None = option(None, None, "the folder for policy.npz, train.json and train.png", parse=Path)
    teacher: str = option("--teacher", "preview", "the law whose rows are learned, and which flies behind the "
                          "policy as its net", choices=("paper", "preview"))
    rounds: int = option("--rounds", 3, "DAgger rounds after the behaviour cloning (0: cloning alone)",
                         parse=lambda t: whole(0, 50, t))
    dagger_scenarios: int = option("--dagger-scenarios", 8, "training scenarios the policy flies each round",
                                   parse=lambda t: whole(1, 10_000, t))
    hidden: tuple[int, ...] = option("--hidden", (32, 32), "the hidden layers' widths", parse=_hidden,
                                     show=lambda v: ",".join(str(w) for w in v))
    epochs: int = option("--epochs", 60, "passes over the rows at most, each fit", parse=lambda t: whole(1, 10_000, t))
    heldout_flights: int = option("--heldout-flights", 8, "held-out scenarios flown each round, by the policy and "
                                  "by the teacher", parse=lambda t: whole(1, 10_000, t))
    seed: int = option("--seed", 0, "of the fits and of DAgger's choice of scenarios",
                       parse=lambda t: whole(0, 2 ** 31 - 1, t))
