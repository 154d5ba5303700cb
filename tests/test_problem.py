"""Problem files: parsing, overrides, and a refusal for every class of bad input."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from elevdesign import load_problem
from elevdesign.cli import main
from elevdesign.errors import ProblemError

from .conftest import PAPER

TEXT = PAPER.read_text(encoding="utf-8")


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _refused(tmp_path: Path, text: str, field: str, capsys, *extra: str) -> str:
    """Assert that the CLI refuses the file with exit status 2, naming file and field."""
    path = _write(tmp_path, text)
    status = main(["modes", str(path), *extra])
    err = capsys.readouterr().err
    assert status == 2
    assert str(path) in err
    assert f"'{field}'" in err
    assert "Traceback" not in err
    with pytest.raises(ProblemError) as info:
        load_problem(path, list(extra[1::2]) if extra else ())
    assert info.value.field == field
    return err


def test_paper_problem_parses(paper):
    assert paper.car.mass_kg == 2384.0
    assert paper.shoes.ke_x == 4.0e4
    assert paper.load.rated_kg == 1600.0
    assert paper.simulation.n_steps == 30000
    assert {"pulse_x", "pulse_y", "pulse_xy", "step_xy", "ride_10"} <= set(paper.scenarios)


def test_override_sets_dotted_path():
    p = load_problem(PAPER, ["shoes.ke_x=5e4", "scenarios.pulse_x.shape=half_sine",
                             "shoes.shoe1.ke_y=6e4"])
    assert p.shoes.ke_x == 5e4
    assert p.scenarios["pulse_x"].shape == "half_sine"
    assert p.shoes.value("ke_y", 1) == 6e4 and p.shoes.value("ke_y", 2) == 4e4


def test_missing_field(tmp_path, capsys):
    err = _refused(tmp_path, TEXT.replace("mass_kg = 2384.0", ""), "car.mass_kg", capsys)
    assert "missing" in err


def test_unknown_field(tmp_path, capsys):
    err = _refused(tmp_path, TEXT.replace("[car]\n", "[car]\nmass_lbs = 12.0\n"),
                   "car.mass_lbs", capsys)
    assert "unknown" in err and "mass_kg" in err  # lists what is allowed


def test_negative_mass(tmp_path, capsys):
    err = _refused(tmp_path, TEXT.replace("mass_kg = 2384.0", "mass_kg = -2384.0"),
                   "car.mass_kg", capsys)
    assert "-2384.0" in err and "10 <= value" in err and "kg" in err


def test_nan_value(tmp_path, capsys):
    err = _refused(tmp_path, TEXT.replace("ke_x = 4.0e4", "ke_x = nan"), "shoes.ke_x", capsys)
    assert "not finite" in err and "N/m" in err


def test_infinite_value(tmp_path, capsys):
    err = _refused(tmp_path, TEXT.replace("ce_y = 400.0", "ce_y = inf"), "shoes.ce_y", capsys)
    assert "not finite" in err


def test_wrong_type(tmp_path, capsys):
    err = _refused(tmp_path, TEXT.replace("a_m = 2.5", 'a_m = "2.5"'), "car.a_m", capsys)
    assert "wrong type" in err and "'2.5'" in err


def test_bool_is_not_a_number(tmp_path, capsys):
    _refused(tmp_path, TEXT.replace("d_m = 1.5", "d_m = true"), "car.d_m", capsys)


def test_malformed_toml(tmp_path, capsys):
    path = _write(tmp_path, TEXT.replace("[car]", "[car"))
    status = main(["modes", str(path)])
    err = capsys.readouterr().err
    assert status == 2 and str(path) in err and "TOML" in err and "line" in err


def test_missing_file(tmp_path, capsys):
    status = main(["modes", str(tmp_path / "nope.toml")])
    err = capsys.readouterr().err
    assert status == 2 and "nope.toml" in err and "cannot read" in err


def test_bad_choice_and_bad_list_item(tmp_path, capsys):
    _refused(tmp_path, TEXT.replace('shape = "rectangular"', 'shape = "square"', 1),
             "scenarios.pulse_x.shape", capsys)
    _refused(tmp_path, TEXT.replace("shoes = [1]", "shoes = [5]", 1),
             "scenarios.pulse_x.shoes[0]", capsys)


def test_inconsistent_envelope(tmp_path, capsys):
    err = _refused(tmp_path, TEXT.replace("nominal_kg = 0.0", "nominal_kg = 2000.0"),
                   "load.nominal_kg", capsys)
    assert "1600" in err


def test_load_off_the_floor(tmp_path, capsys):
    _refused(tmp_path, TEXT.replace("offset_x_m = 0.0", "offset_x_m = 1.5"),
             "load.offset_x_m", capsys)


def test_pulse_past_the_end(tmp_path, capsys):
    # every run 1.1 s long but the ride protocol's (which the file requires >= 30 s)
    text = TEXT.replace("duration_s = 30.0", "duration_s = 1.1").replace(
        "[ride_evaluation]\nduration_s = 1.1", "[ride_evaluation]\nduration_s = 30.0")
    assert "[ride_evaluation]\nduration_s = 30.0" in text
    _refused(tmp_path, text, "scenarios.pulse_x.start_s", capsys)


def test_bad_override_names_the_argument(capsys):
    status = main(["modes", str(PAPER), "--set", "shoes.ke_x=-5"])
    err = capsys.readouterr().err
    assert status == 2 and "--set shoes.ke_x=-5" in err and "'shoes.ke_x'" in err
    status = main(["modes", str(PAPER), "--set", "shoes.kex=5"])
    err = capsys.readouterr().err
    assert status == 2 and "'shoes.kex'" in err and "unknown" in err
    status = main(["modes", str(PAPER), "--set", "noequals"])
    assert status == 2


@settings(max_examples=60, deadline=None)
@given(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**12, 10**12)))
def test_any_stiffness_is_accepted_iff_in_range(value):
    # Property: a value is accepted exactly when it is a finite number in (0, 1e9] N/m.
    valid = math.isfinite(value) and 0 < value <= 1e9
    literal = repr(float(value)) if isinstance(value, float) else str(value)
    literal = {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(literal, literal)
    try:
        p = load_problem(PAPER, [f"shoes.kr_x={literal}"])
    except ProblemError as exc:
        assert not valid
        assert exc.field == "shoes.kr_x"
        assert literal in str(exc) or "nan" in str(exc) or "inf" in str(exc)
    else:
        assert valid
        assert p.shoes.kr_x == pytest.approx(float(value))


def test_problem_file_reference_is_current():
    # docs/PROBLEM_FILE.md is generated from the schema; regenerate with
    # `python -m elevdesign.problem.docs > docs/PROBLEM_FILE.md`.
    from elevdesign.problem.docs import problem_file_reference

    committed = (PAPER.parents[1] / "docs" / "PROBLEM_FILE.md").read_text(encoding="utf-8")
    assert committed == problem_file_reference()


def test_preview_delay_is_the_shoe_spacing_over_the_ride_speed():
    # (a + b) / v, the one place every layer takes the bottom shoes' delay from (the design
    # ride, the rail preview, compare); a scenario without a speed is refused by name
    from elevdesign.control.factory import actuator_model, rail_preview
    from elevdesign.design.model import ride_delay_s
    from elevdesign.model.plant import build_plant
    p = load_problem(PAPER)
    assert p.car.shoe_spacing_m == p.car.a_m + p.car.b_m == pytest.approx(4.6, abs=1e-12)
    for name in ("ride_6", "ride_10", "ride_18"):
        assert p.preview_delay_s(name) == (p.car.a_m + p.car.b_m) / p.scenarios[name].speed_m_s
    assert ride_delay_s(p) == p.preview_delay_s(p.design.ride_scenario)
    act = actuator_model(p)
    preview = rail_preview(p, build_plant(p, 0.0, actuators=act.locations), "ride_18")
    assert preview.delay_s == p.preview_delay_s("ride_18")
    assert preview.lag == round(4.6 / 18 / p.actuator.sample_time_s)
    with pytest.raises(ProblemError, match=r"scenarios\.pulse_x\.kind"):
        p.preview_delay_s("pulse_x")
