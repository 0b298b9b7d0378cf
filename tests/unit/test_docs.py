"""The docs say what is true now: the reference's option tables are the ones the
option classes make, the README stays a front page, and every page it indexes
exists."""

import re
from pathlib import Path

import pytest

from apf_gcs.testing.reference import DOC, in_doc, options_reference

ROOT = Path(__file__).resolve().parents[2]


def test_that_the_reference_tables_are_the_ones_made_from_the_option_classes():
    assert in_doc(DOC.read_text(encoding="utf-8")) == options_reference(), \
        "docs/reference.md is stale: python -m apf_gcs.testing.reference --write"


def test_that_the_readme_is_a_front_page_whose_links_all_lead_somewhere():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert 150 <= len(readme.splitlines()) <= 400
    links = re.findall(r"\]\(((?:docs/)?[\w/.-]+\.md)(?:#[\w-]+)?\)", readme)
    assert len({link for link in links if link.startswith("docs/")}) >= 6
    for link in links:
        assert (ROOT / link).exists(), link


def test_that_every_test_the_safety_page_names_exists():
    page = (ROOT / "docs" / "safety.md").read_text(encoding="utf-8")
    named = set(re.findall(r"`(test_\w+)`", page))
    defined = set()
    for path in (ROOT / "tests").rglob("test_*.py"):
        defined |= set(re.findall(r"^def (test_\w+)", path.read_text(encoding="utf-8"), re.M))
    assert len(named) >= 20 and named <= defined, sorted(named - defined)


def test_that_the_exit_code_table_is_the_one_made_from_errors_and_names_every_error_class():
    import inspect

    from apf_gcs.core import errors
    from apf_gcs.testing.reference import EXIT_BEGIN, EXIT_END, exit_codes_reference

    assert in_doc(DOC.read_text(encoding="utf-8"), EXIT_BEGIN, EXIT_END) == exit_codes_reference(), \
        "docs/reference.md is stale: python -m apf_gcs.testing.reference --write"
    codes = {cls.exit_code for _, cls in inspect.getmembers(errors, inspect.isclass)
             if issubclass(cls, errors.ApfError)}
    assert codes <= set(errors.EXIT_CODES), sorted(codes - set(errors.EXIT_CODES))


def test_that_the_docs_hold_no_history_no_issues_ci_runs_dates_or_today():
    # the pages say how things are; how they came to be is the commit log's
    said = {}
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = path.read_text(encoding="utf-8")
        for pattern in (r"\bCI\b", r"\btoday\b", r"\b[Ii]ssues? #?\d+", r"\b20\d\d-[01]\d-[0-3]\d\b"):
            if (m := re.search(pattern, text)) is not None:
                said[path.name] = text[max(0, m.start() - 40):m.end() + 40]
    assert not said, said


def test_that_every_measured_table_is_the_one_its_benchmarks_json_renders_to():
    from apf_gcs.testing import tables

    found = tables.tables()
    assert found, "no page holds a table written from a benchmark's JSON"
    assert not tables.stale(), "stale tables (python -m apf_gcs.testing.tables --write): " + ", ".join(tables.stale())


def test_that_a_table_whose_json_changed_is_found_stale_and_written_again(tmp_path):
    import json

    from apf_gcs.testing import tables

    results = tmp_path / "results"
    results.mkdir()
    random = {"paths": 2, "teacher": "preview", "teacher_worse": 1, "policies": [
        {"key": "policy", "label": "DAgger policy", "median": 1.0, "p90": 1.1, "max": 1.2, "worse": 1,
         "both_worse": 1, "net_median": 0.05, "net_mean": 0.1}]}
    (results / "learned-random.json").write_text(json.dumps(random))
    page = tmp_path / "page.md"
    page.write_text("Before.\n\n<!-- table learned-random: from its JSON -->\n| old |\n<!-- table end -->\n\nAfter.\n")
    assert tables.stale([page], results) == ["page.md: learned-random"]
    tables.write([page], results)
    assert tables.stale([page], results) == []
    text = page.read_text()
    assert text.startswith("Before.") and text.endswith("After.\n")
    assert "| DAgger policy | 1.00 | 1.10 | 1.20 | 1 of 2 (1) | 5.0 % (10.0 %) |" in text


def test_that_a_table_with_no_json_or_a_wrong_one_is_a_one_line_error(tmp_path, capsys):
    from apf_gcs.testing import tables

    page = tmp_path / "page.md"
    page.write_text("<!-- table learned-random: from its JSON -->\n| old |\n<!-- table end -->\n")
    assert tables.main(["--write"], [page], tmp_path) == 2
    said = capsys.readouterr().err
    assert said.count("\n") == 1 and "learned-random.json: No such file" in said, said
    (tmp_path / "learned-random.json").write_text('{"paths": 1}')
    assert tables.main(["--write"], [page], tmp_path) == 2
    said = capsys.readouterr().err
    assert said.count("\n") == 1 and "not what the table reads" in said, said
    assert page.read_text().count("| old |") == 1  # the page left as it was


def test_that_a_benchmarks_two_runs_saved_under_their_keys_make_one_table(tmp_path):
    # bench_gcs.py runs once per output: each run's figures go under its own key of controller.json, the other's
    # kept, and the table has both columns
    from apf_gcs.testing import tables

    results = tmp_path / "results"
    figures = {"latency_ms_median": 0.2, "latency_ms_p99": 0.4, "jitter_ms_p99": 0.7, "jitter_ms_median": 0.04,
               "cpu_core_fraction": 0.03}
    tables.save("controller", figures, results, merge_key="velocity")
    with pytest.raises(tables.TableError, match="not what the table reads"):  # one output of two
        tables.rendered("controller", results)
    tables.save("controller", {**figures, "latency_ms_median": 0.3}, results, merge_key="attitude")
    body = tables.rendered("controller", results)
    assert "| latency, LOCAL_POSITION_NED in → setpoint out | median ≤ 1 ms, p99 ≤ 3 ms | median 0.200 ms, p99 " \
           "0.400 ms | median 0.300 ms, p99 0.400 ms |" in body, body
    assert "| apf-gcs CPU | < 15 % of a core | 3.0 % | 3.0 % |" in body, body


def test_that_the_indoor_matrixs_two_tables_come_from_its_one_json_each_configuration_under_its_label(tmp_path):
    # indoor_matrix.py saves each configuration it flew under its --label; the summary and the every-corner table
    # are both written from indoor-matrix.json
    from apf_gcs.testing import tables

    results = tmp_path / "results"

    def flown(kind, corner, rc, truth, rms, apart):
        return {"kind": kind, "corner": corner, "feed": f"feed {corner}", "truth_rms": [truth],
                "passed": int(rc == 0 and truth <= 0.15),
                "runs": [{"rc": rc, "end": "mission complete" if rc == 0 else "estimate jumping", "rms": rms,
                          "rms_truth": truth, "apart_median": apart}]}
    setup = {"stand_in": "second", "speedup": 5, "duration_s": 50.0, "goal_m": 0.15}
    tables.save("indoor-matrix", {**setup, "label": "documented", "params": {}, "match_delay": False, "corners": [
        flown("ardupilot", 0, 0, 0.03, 0.015, 0.012), flown("px4", 0, 0, 0.2, 0.08, 0.12),
        flown("px4", 1, 15, 0.5, 0.3, 0.2)]}, results, merge_key="documented")
    tables.save("indoor-matrix", {**setup, "label": "tuned", "params": {"EKF2_EVP_NOISE": 0.02}, "match_delay": True,
                                  "corners": [flown("px4", 0, 0, 0.1, 0.08, 0.05)]}, results, merge_key="tuned")
    page = tmp_path / "page.md"
    page.write_text("<!-- table indoor-matrix: its JSON -->\n<!-- table end -->\n\n"
                    "<!-- table indoor-matrix-corners: the same JSON -->\n<!-- table end -->\n")
    tables.write([page], results)
    text = page.read_text()
    assert tables.stale([page], results) == []
    assert ("| ArduCopter SITL | the documented file | 1 × 1 | 1 | **1** | 0.030–0.030 m | 0.015–0.015 m | "
            "0.012–0.012 m |") in text, text
    assert "| PX4 SIH | the documented file | 2 × 1 | 1 | **0** | 0.200–0.500 m |" in text, text
    assert ("| PX4 SIH | the documented file, `EKF2_EVP_NOISE 0.02`, the delay at the feed's latency | 1 × 1 | 1 | "
            "**1** |") in text, text
    assert "| PX4 SIH | the documented file | 1 | feed 1 | 0/1 (exit 15: estimate jumping) | 0.500 | 0.300 | " \
           "0.200 |" in text, text
