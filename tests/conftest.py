"""Shared fixtures: the bundled paper problem and its plants."""

from __future__ import annotations

from pathlib import Path

import pytest

from elevdesign import build_plant, load_problem

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "problems" / "paper.toml"


@pytest.fixture(scope="session")
def paper():
    """The bundled problem file (Ren et al. 2024 car)."""
    return load_problem(PAPER)


@pytest.fixture(scope="session")
def paper_plant(paper):
    """The empty paper car, passive, all outputs."""
    return build_plant(paper, 0.0)


def process_group_ends(pgid: int, seconds: float) -> bool:
    """Whether every process of the group ``pgid`` is gone within ``seconds``."""
    import os
    import time

    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


def loop_map_error(plant, act, ctrl, x0, steps: int, sensors=None, delay_samples: int = 0):
    """Largest difference, relative to the largest state, between the closed-loop
    simulator's free response from ``x0`` (rails at rest for ``steps`` samples of the
    ``pulse_xy`` scenario of the paper problem) and the loop matrix of
    :func:`~elevdesign.control.linear_map.closed_loop_matrix` iterated from the same state."""
    import numpy as np

    from elevdesign import excitation_for
    from elevdesign.control.linear_map import closed_loop_matrix, linear_controller
    from elevdesign.sim.closed_loop import simulate_closed_loop

    problem = load_problem(PAPER, ["simulation.duration_s=1.5"])
    res = simulate_closed_loop(plant, excitation_for(problem, "pulse_xy"), ctrl, actuator=act,
                               initial_states=x0, store_states=True, sensors=sensors)
    X = res.states[0, 0, :steps]
    T = closed_loop_matrix(plant, act, linear_controller(ctrl), delay_samples=delay_samples)
    z = np.zeros(T.shape[0])
    z[:plant.n_states] = x0
    err = 0.0
    for k in range(steps):
        err = max(err, float(np.abs(z[:X.shape[1]] - X[k]).max()))
        z = T @ z
    return err / np.abs(X).max()


def stepped_under_random_rails(A, B, C, sample_time_s: float):
    """A discrete loop ``X+ = A X + B w``, ``z = C X`` (rails in mm) stepped for 1 s under a
    seeded random walk of the 8 rails: ``(t, w in m, z)``, for comparing with the simulator."""
    import numpy as np

    t = np.arange(0.0, 1.0, sample_time_s)
    w = np.cumsum(np.random.default_rng(1).normal(size=(t.size, 8)), axis=0) * 1e-5
    X, z = np.zeros(A.shape[0]), []
    for k in range(t.size):
        z.append(C @ X)
        X = A @ X + B @ (w[k] * 1e3)
    return t, w, np.asarray(z)


def short_problem(seconds: float = 5.0, extra: tuple[str, ...] = ()):
    """The paper problem with a shorter simulation (fast tests)."""
    return load_problem(PAPER, [f"simulation.duration_s={seconds}", *extra])


def pytest_collection_modifyitems(config, items):
    """Keep tests marked ``slow`` out of CI (CI=true) unless ``-m`` selects them."""
    import os

    if os.environ.get("CI", "").lower() != "true" or config.getoption("-m"):
        return
    skip = pytest.mark.skip(reason="slow: skipped when CI=true (run with -m slow)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
