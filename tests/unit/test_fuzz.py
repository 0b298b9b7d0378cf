"""Every input path against hostile input (tests/fuzzing.py): a short run of each
in CI, the 100,000 of benchmarks/fuzz.py with APF_LONG=1."""

import os

import pytest

from apf_gcs.testing import fuzzing

N = 100_000 if os.environ.get("APF_LONG") else 3_000


@pytest.mark.slow
@pytest.mark.parametrize("path", list(fuzzing.PATHS))
def test_no_input_raises_hangs_or_leaks_and_each_is_counted(path):
    rep = fuzzing.PATHS[path](N)
    assert (rep.tracebacks, rep.slow, rep.non_finite_out) == (0, 0, 0), rep.examples
    assert rep.counted == rep.inputs == N
    assert rep.memory_growth_kb < 1024, rep  # flat: the counters are bounded, nothing is kept
