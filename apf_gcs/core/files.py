"""Reading what a user gives: a regular file of bounded size, and a YAML document
through the safe loader. Each failure is a ValueError naming the problem in one
line, for the caller to put its file's name on."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import yaml

SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_bounded(path: Path, max_bytes: int) -> bytes:
    """A regular file's bytes, at most ``max_bytes`` of them; ValueError saying why not."""
    try:
        # non-blocking: a FIFO opens at once (and is refused below) instead of waiting for a writer
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as f:
            st = os.fstat(f.fileno())
            if not stat.S_ISREG(st.st_mode):
                raise ValueError("not a regular file")
            if st.st_size > max_bytes:
                raise ValueError(f"larger than {max_bytes >> 20} MB")
            data = f.read(max_bytes + 1)
    except FileNotFoundError:
        raise ValueError("no such file") from None
    except IsADirectoryError:
        raise ValueError("not a regular file") from None
    except OSError as exc:
        raise ValueError(f"cannot read: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise ValueError(f"larger than {max_bytes >> 20} MB")
    return data


def parse_yaml(text: str):
    """YAML's safe loader (libyaml's, where PyYAML has it: fast, and bounded in nesting);
    ValueError naming the problem (and its line) for any bad document."""
    try:
        return yaml.load(text, Loader=SAFE_LOADER)  # noqa: S506 - a safe loader
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark else ""
        raise ValueError(f"{where}invalid YAML: {getattr(exc, 'problem', None) or 'invalid YAML'}") from None
    except RecursionError:
        raise ValueError("invalid YAML: nested too deeply") from None
    except (ValueError, OverflowError) as exc:  # an integer past Python's digit limit, and the like
        raise ValueError(f"invalid YAML: {str(exc).splitlines()[0][:80]}") from None
