"""Where a cold compile goes: one built-in compiled and simulated in this process on an empty
kernel cache, with numba's compile events timed per function (issue 12).

Prints the whole compile (wall and CPU), the time LLVM held its lock, then each compiled
function's own time (its callees' compiles subtracted), the time including them, its LLVM
share and how many specialisations were compiled, largest first; then the top-level
compiles in order. Point PROPDYN_CACHE_DIR at an empty folder (the default is a fresh
temporary one); run two trees side by side to compare them (`PYTHONPATH=TREE`), since
this machine's speed varies from hour to hour:

    python bench/bench_compile.py rocket-centrifugal [--top 40]
"""

from __future__ import annotations

import argparse
import collections
import os
import tempfile
import time

if not os.environ.get("PROPDYN_CACHE_DIR"):  # before propdyn configures numba's cache
    os.environ["PROPDYN_CACHE_DIR"] = tempfile.mkdtemp(prefix="propdyn-bench-compile-")
os.environ.pop("NUMBA_CACHE_DIR", None)

import propdyn  # noqa: E402  (sets NUMBA_CACHE_DIR before numba is imported)
from numba.core import event  # noqa: E402

from propdyn.engine.compile import compile_model  # noqa: E402
from propdyn.engine.simulate import simulate  # noqa: E402
from propdyn.scenarios.load import load_scenario  # noqa: E402


class _Recorder(event.Listener):
    def __init__(self):
        self.events = []

    def on_start(self, ev):
        self.events.append((time.perf_counter(), True, ev.kind, ev.data))

    def on_end(self, ev):
        self.events.append((time.perf_counter(), False, ev.kind, ev.data))


def _name(data) -> str:
    function = getattr(data.get("dispatcher"), "py_func", None)
    if function is None:
        return str(data)
    return f"{function.__module__.split('.')[-1]}.{function.__qualname__}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", help="a built-in's name or a scenario file")
    parser.add_argument("--top", type=int, default=40)
    args = parser.parse_args()
    recorder = _Recorder()
    for kind in ("numba:compile", "numba:llvm_lock"):
        event.register(kind, recorder)
    scenario = load_scenario(args.scenario).scenario
    wall, cpu = time.perf_counter(), time.process_time()
    simulate(compile_model(scenario))
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu

    own, total, llvm, count = (collections.Counter() for _ in range(4))
    stack, llvm_started, top = [], [], []
    for t, start, kind, data in recorder.events:
        if kind == "numba:llvm_lock":
            if start:
                llvm_started.append(t)
            elif stack:
                stack[-1][3] += t - llvm_started.pop()
            else:
                llvm_started.pop()
        elif start:
            stack.append([_name(data), t, 0.0, 0.0])  # name, start, callees, llvm
        else:
            name, t0, callees, in_llvm = stack.pop()
            own[name] += (t - t0) - callees
            total[name] += t - t0
            llvm[name] += in_llvm
            count[name] += 1
            if stack:
                stack[-1][2] += t - t0
            else:
                top.append((name, t - t0))
    print(f"{args.scenario} (propdyn from {os.path.dirname(propdyn.__file__)}): compile and "
          f"simulate {wall:.1f} s wall, {cpu:.1f} s CPU; compiling {sum(own.values()):.1f} s, "
          f"of which LLVM {sum(llvm.values()):.1f} s; load {open('/proc/loadavg').read().split()[0]}")
    print(f"{'own s':>7} {'with callees':>12} {'LLVM s':>7}  n  function")
    for name, seconds in own.most_common(args.top):
        print(f"{seconds:7.2f} {total[name]:12.2f} {llvm[name]:7.2f} {count[name]:2d}  {name}")
    print("top-level compiles, in order:", ", ".join(f"{n} {s:.1f} s" for n, s in top))


if __name__ == "__main__":
    main()
