"""One RHS evaluation in compiled code, for the tree this interpreter imports propdyn from:
the depletion case of bench_engine.py (both burns on) and the gps-slosh built-in.

Run it with two venvs (two trees) one after the other to compare them (issue 10: RHS cost
within 5 % of the tree before); on this shared machine two trees side by side still differ
by 10-15 % from one run to the next, so a difference of a few per cent needs the instruction
count: under callgrind, `--callgrind N` instruments only the N evaluations (a tiny C shim,
built with gcc from valgrind's callgrind.h, switches instrumentation on and off around them;
the rest of the process runs uninstrumented) and prints nothing; the count divided by N is
the instructions of one evaluation, exactly repeatable:

    python bench/bench_rhs_side_by_side.py [--repeat 15]
    valgrind --tool=callgrind --instr-atstart=no --callgrind-out-file=cg.out python \
        bench/bench_rhs_side_by_side.py --callgrind 1000 --case depletion
    callgrind_annotate cg.out | head      # "PROGRAM TOTALS" / 1000

`--allocations` counts numba's heap allocations per evaluation instead (NUMBA_NRT_STATS):
an exact, load-independent figure.
"""

from __future__ import annotations

import argparse
import os
import sys

if "--allocations" in sys.argv:
    os.environ["NUMBA_NRT_STATS"] = "1"  # before numba is imported
import time
from pathlib import Path

import numpy as np
from numba import njit

import propdyn

sys.path.insert(0, str(Path(propdyn.__file__).resolve().parents[1] / "tests" / "engine"))
sys.path.insert(0, str(Path(propdyn.__file__).resolve().parents[1] / "bench"))
from bench_engine import depletion_case  # noqa: E402
from builders import build  # noqa: E402

try:  # the effector orchestrator (issue 10), or the single kernel before it
    from propdyn.engine.dynamics import dynamics
except ImportError:  # pragma: no cover - the tree before issue 10
    from propdyn.engine.rhs import dynamics
from propdyn.engine.simulate import _Run, compile_model  # noqa: E402
from propdyn.scenarios.load import load_scenario  # noqa: E402


@njit(cache=False)
def _rhs_loop(n, t, x, m, seg):
    xdot = np.empty_like(x)
    acc = 0.0
    for _ in range(n):
        x[9] += 1e-15  # a changing input: nothing is hoisted out of the loop
        dynamics(t, x, m, seg, xdot, np.empty(0), np.bool_(False))  # as the steppers call it
        acc += xdot[9]
    return acc


def cases():
    dep = compile_model(build(depletion_case(0.01, "dop853")))
    gps = compile_model(load_scenario("gps-slosh").scenario)
    return {"depletion": (dep, 1.5, 2.0), "gps-slosh": (gps, 0.0, 10.0)}


_SHIM = """#include <valgrind/callgrind.h>
void start(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; }
void stop(void) { CALLGRIND_STOP_INSTRUMENTATION; }
"""


def _callgrind_switches():
    """start(), stop(): callgrind's client requests (no-ops outside valgrind)."""
    import ctypes
    import subprocess
    import tempfile

    folder = Path(tempfile.mkdtemp())
    (folder / "shim.c").write_text(_SHIM)
    subprocess.run(["gcc", "-O1", "-shared", "-fPIC", "-o", str(folder / "shim.so"),
                    str(folder / "shim.c")], check=True)
    shim = ctypes.CDLL(str(folder / "shim.so"))
    return shim.start, shim.stop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--callgrind", type=int, default=None, metavar="N")
    parser.add_argument("--case", default=None)
    parser.add_argument("--allocations", action="store_true")
    args = parser.parse_args()
    all_cases = cases()
    for name, (model, t0, t1) in all_cases.items():
        if args.case and name != args.case:
            continue
        seg = _Run(model).segment(t0, t1)
        x = model.x0.copy()
        t = 0.5 * (t0 + t1)
        _rhs_loop(10, t, x, model.kernel, seg)
        if args.allocations:
            from numba.core.runtime import rtsys
            n = 1000
            before = rtsys.get_allocation_stats().alloc
            _rhs_loop(n, t, x, model.kernel, seg)
            per = (rtsys.get_allocation_stats().alloc - before) / n
            print(f"{propdyn.__file__}: {name}: {per:.1f} heap allocations per evaluation")
            continue
        if args.callgrind is not None:
            start, stop = _callgrind_switches()
            start()
            _rhs_loop(args.callgrind, t, x, model.kernel, seg)
            stop()
            continue
        n, runs = 20000, []
        for _ in range(args.repeat):
            start = time.thread_time()
            _rhs_loop(n, t, x, model.kernel, seg)
            runs.append((time.thread_time() - start) / n)
        print(f"{propdyn.__file__}: {name}: min {min(runs) * 1e6:.3f} us, median "
              f"{float(np.median(runs)) * 1e6:.3f} us (CPU time, {args.repeat} rounds of {n}); "
              f"load {open('/proc/loadavg').read().split()[:3]}")


if __name__ == "__main__":
    main()
