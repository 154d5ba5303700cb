"""Start-up cost: ``import elevdesign`` (and the command line's import) in a fresh process.

Target (issue: one house a newcomer can read): under 1 s, with no plotting library and no
solver loaded. Peer in the same run: ``import numpy``, the floor any numerical package pays,
and ``import casadi`` (what the first model evaluation pays on top). Median of 7 fresh
processes each.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

HEAVY = ("matplotlib", "cvxpy", "clarabel", "casadi", "control", "scipy")


def _fresh(code: str, repeats: int = 7) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    """Print the median start-up times and which heavy packages each import loads."""
    empty = _fresh("pass")
    rows = {"python -c pass": empty,
            "import numpy": _fresh("import numpy"),
            "import casadi": _fresh("import casadi"),
            "import elevdesign": _fresh("import elevdesign"),
            "import elevdesign.cli": _fresh("import elevdesign.cli")}
    print(f"{'what':<24} {'median wall [s]':>16} {'ratio to import numpy':>22}")
    for what, t in rows.items():
        print(f"{what:<24} {t:>16.3f} {t / rows['import numpy']:>22.2f}")
    code = ("import sys, elevdesign, elevdesign.cli; "
            "print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))")
    loaded = set(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                check=True).stdout.split())
    heavy = sorted(loaded & set(HEAVY))
    print(f"heavy packages loaded by `import elevdesign`: {', '.join(heavy) or 'none'}")
    ok = rows["import elevdesign"] < 1.0 and not heavy
    print(f"target (< 1 s, nothing heavy): {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
