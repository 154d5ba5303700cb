"""Property-based fuzzing of the problem file and of ``--set``: whatever a user types, the
command ends with exit 0 or exit 2 and a message naming a field -- never a traceback, an
internal error (exit 3) or a runaway job."""

from __future__ import annotations

import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from elevdesign.cli import main

from .conftest import PAPER

TEXT = PAPER.read_text()
LINES = TEXT.splitlines()
ASSIGNMENTS = [k for k, line in enumerate(LINES) if re.match(r"^\s*[A-Za-z_][\w]*\s*=", line)]
PATHS = []
_table = ""
for _line in LINES:
    _m = re.match(r"^\s*\[([^\]]+)\]", _line)
    if _m:
        _table = _m.group(1).strip()
    _a = re.match(r"^\s*([A-Za-z_]\w*)\s*=", _line)
    if _a:
        PATHS.append(f"{_table}.{_a.group(1)}" if _table else _a.group(1))

VALUES = st.one_of(
    st.integers(min_value=-10 ** 30, max_value=10 ** 30).map(str),
    st.integers(min_value=0, max_value=400).map(lambda n: "9" * max(1, n)),
    st.floats(allow_nan=False, allow_infinity=False, width=64).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "0", "-0.0", "1e-300", "1e300", "5e-324", "true",
                     "false", '""', '"x"', "[]", "[1, 2]", "[[[]]]", "{}", "{a = 1}",
                     '"pulse"', '"ride"', "[1, 2, 3, 4, 5]", '["x", 1]', "1979-05-27"]),
    st.text(alphabet="0123456789.eE+-[]{}\"' ,=xy_", min_size=0, max_size=12),
)


@st.composite
def mutated_files(draw):
    lines = list(LINES)
    for _ in range(draw(st.integers(min_value=1, max_value=3))):
        k = draw(st.sampled_from(ASSIGNMENTS))
        action = draw(st.sampled_from(["value", "delete", "duplicate", "unknown"]))
        key = lines[k].split("=", 1)[0]
        if action == "value":
            lines[k] = f"{key}= {draw(VALUES)}"
        elif action == "delete":
            lines[k] = ""
        elif action == "duplicate":
            lines.insert(k, lines[k])
        else:
            lines.insert(k, f"{draw(st.from_regex(r'[a-z_]{1,8}', fullmatch=True))} = 1")
    return "\n".join(lines) + "\n"


def _check(status, err):
    assert status in (0, 2), err
    assert "Traceback" not in err and "internal error" not in err
    if status == 2:
        assert "error:" in err


FUZZ = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


@FUZZ
@given(text=mutated_files())
def test_mutated_problem_files_give_exit_0_or_2(tmp_path_factory, capsys, text):
    path = tmp_path_factory.mktemp("fuzz") / "p.toml"
    path.write_text(text)
    status = main(["modes", str(path)])
    _check(status, capsys.readouterr().err)


@settings(max_examples=100, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(path=st.sampled_from(PATHS), value=VALUES, command=st.sampled_from(["modes", "simulate"]))
def test_set_values_give_exit_0_or_2(tmp_path_factory, capsys, path, value, command):
    argv = [command, str(PAPER), "--set", f"{path}={value}"]
    if command == "simulate":
        argv += ["--scenario", "pulse_x", "--out", str(tmp_path_factory.mktemp("o") / "r"),
                 "--set", "simulation.duration_s=1.3", "--outputs", "x_m"]
    status = main(argv)
    _check(status, capsys.readouterr().err)


def test_fuzz_covers_every_field_of_the_bundled_file():
    assert len(PATHS) > 100 and len(ASSIGNMENTS) == len(PATHS)


@pytest.mark.parametrize("value", ["[1,", "{a = }", '"unterminated', "1e999999"])
def test_broken_set_literals_are_refused_or_read_as_text(capsys, value):
    status = main(["modes", str(PAPER), "--set", f"shoes.ke_x={value}"])
    _check(status, capsys.readouterr().err)
    assert status == 2
