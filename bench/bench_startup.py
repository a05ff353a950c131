"""Start-up costs of the `propdyn` command: warm fast commands, a warm run's fixed cost, and
(with --cold) a first run on an empty kernel cache.

    python bench/bench_startup.py                    # this tree, 7 repeats
    python bench/bench_startup.py --tree /tmp/before # another checkout, same interpreter:
        git archive <commit> | tar -x -C /tmp/before
    python bench/bench_startup.py --cold             # + a cold first run (minutes)
    python bench/bench_startup.py --callgrind        # + instruction counts (valgrind)

Each command runs in a fresh interpreter the way the console script starts it. Wall time and
CPU time (user + system of the child, from wait4) are given as min and median over the
repeats; on a shared machine the CPU time and callgrind's instruction count are the figures
to compare, wall time is what a user waits. The load average and the busiest other processes
are printed before and after. Bytecode caching is on (PYTHONDONTWRITEBYTECODE removed), as
for an installed package; one untimed call first fills the caches (kernels, schema, .pyc).

The run's fixed cost is the wall time of `propdyn run gps-slosh` at 1 s output minus the
`wall_seconds` the result file records for simulating (docs/results.md). --breakdown adds
where that fixed cost goes, phase by phase in one process, and how long loading the cached
kernels takes (the first simulate minus a second, identical one), which kernels the first
simulate loads and how long each load takes.
"""

from __future__ import annotations

import argparse
import json
import os
import pty
import re
import select
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = "import sys; sys.argv[0] = 'propdyn'; from propdyn.cli.app import main; main()"
FAST = (["--help"], ["--version"], ["list"], ["show", "gps-slosh"], ["schema"],
        ["validate", "gps-slosh"])
RUN = ["run", "gps-slosh", "--set", "simulation.output_interval=1.0", "-q"]


def child_env(tree: Path | None, **extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
    env.update(extra)
    return env


def timed(argv: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float, str]:
    """(wall, cpu, stdout) of one child process; cpu = its user + system time (wait4)."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        child = subprocess.Popen(argv, env=env, cwd=cwd, stdout=out, stderr=err)
        _, status, usage = os.wait4(child.pid, 0)
        wall = time.perf_counter() - t0
        child.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
        out.seek(0)
        err.seek(0)
        if child.returncode != 0:
            raise RuntimeError(f"{argv[3:]} exited {child.returncode}: "
                               f"{err.read().decode()[-2000:]}")
        return wall, usage.ru_utime + usage.ru_stime, out.read().decode()


def stats(values: list[float]) -> str:
    return f"min {min(values):7.3f}  median {statistics.median(values):7.3f}"


def load_line() -> str:
    one, five, _ = os.getloadavg()
    top = subprocess.run(["ps", "-eo", "pcpu,comm,args", "--sort=-pcpu", "--no-headers"],
                         capture_output=True, text=True).stdout.splitlines()
    others = [line.split(None, 2) for line in top[:8]]
    busy = [f"{p[1]}({p[0]}%)" for p in others if len(p) > 1 and float(p[0]) >= 5.0]
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min); busiest: {', '.join(busy)}"


def callgrind_instructions(argv: list[str], env: dict[str, str], cwd: Path) -> int | None:
    done = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
                           *argv], env=env, cwd=cwd, capture_output=True, text=True)
    found = re.search(r"Collected\s*:\s*(\d+)", done.stderr)
    return int(found.group(1)) if found else None


def fast_commands(python: str, env, cwd: Path, repeat: int, callgrind: bool) -> None:
    print(f"\nwarm commands ({repeat} repeats; seconds)")
    print(f"  {'command':<22} {'wall':>28}   {'cpu':>28}" + ("   instructions" if callgrind else ""))
    for args in FAST:
        argv = [python, "-c", LAUNCH, *args]
        timed(argv, env, cwd)  # untimed: caches filled
        walls, cpus = zip(*[timed(argv, env, cwd)[:2] for _ in range(repeat)])
        line = f"  {' '.join(args):<22} {stats(list(walls))}   {stats(list(cpus))}"
        if callgrind:
            count = callgrind_instructions(argv, env, cwd)
            line += f"   {count / 1e6:,.0f} M" if count else "   (valgrind failed)"
        print(line)


def run_fixed_cost(python: str, env, cwd: Path, repeat: int) -> None:
    import h5py

    out = cwd / "gps-slosh.h5"
    argv = [python, "-c", LAUNCH, *RUN, "-o", str(out)]
    timed(argv, env, cwd)  # untimed: kernels compiled or loaded once
    rows = []
    for _ in range(repeat):
        wall, cpu, _ = timed(argv, env, cwd)
        with h5py.File(out, "r") as f:
            simulating = float(f.attrs["wall_seconds"])
        rows.append((wall, cpu, simulating, wall - simulating))
    walls, cpus, sims, fixed = map(list, zip(*rows))
    print(f"\nwarm `propdyn {' '.join(RUN)}` ({repeat} repeats; seconds)")
    print(f"  wall in all        {stats(walls)}")
    print(f"  cpu in all         {stats(cpus)}")
    print(f"  simulating         {stats(sims)}   (result attribute wall_seconds)")
    print(f"  fixed cost         {stats(fixed)}   (wall in all minus simulating)")


BREAKDOWN = r"""
import json, sys, time
t = [("start", time.perf_counter(), time.process_time())]
def mark(name): t.append((name, time.perf_counter(), time.process_time()))
import propdyn.cli.app; mark("import propdyn.cli.app")
import propdyn.cli.run as cli_run; mark("import propdyn.cli.run (h5py, rich, schema)")
from propdyn import _jit_cache
if hasattr(_jit_cache, "cache_status"):
    _jit_cache.cache_status(); mark("kernel-cache check (_jit_cache.cache_status)")
from propdyn.scenarios.load import load_scenario
loaded = load_scenario("gps-slosh", ["simulation.output_interval=1.0"]); mark("load_scenario")
import numba; mark("import numba")
from numba.core import base as nb_base, dispatcher as nb_dispatcher
kernels, context = [], [0.0, 0.0]
def _loading(original, into):  # wall and CPU of each first call of a kernel (its cache load)
    def timed(*args, **kwargs):
        w, c = time.perf_counter(), time.process_time()
        try:
            return original(*args, **kwargs)
        finally:
            into(args[0], time.perf_counter() - w, time.process_time() - c)
    return timed
nb_dispatcher.Dispatcher._compile_for_args = _loading(
    nb_dispatcher.Dispatcher._compile_for_args,
    lambda d, w, c: kernels.append((d.py_func.__module__ + "." + d.py_func.__qualname__, w, c)))
def _context(_, w, c):
    context[0] += w; context[1] += c
nb_base.BaseContext.refresh = _loading(nb_base.BaseContext.refresh, _context)
from propdyn.engine.simulate import compile_model, simulate; mark("import propdyn.engine")
model = compile_model(loaded.scenario, source=loaded.source); mark("compile_model")
from propdyn.results.hdf5 import HDF5Sink
sink = HDF5Sink(sys.argv[1], loaded.toml_text, loaded.sha256, {}); mark("HDF5Sink")
simulate(model, sink); mark("simulate (first: loads the cached kernels)")
sink = HDF5Sink(sys.argv[1] + ".2", loaded.toml_text, loaded.sha256, {})
simulate(model, sink); mark("simulate again, same model (kernels in memory)")
print(json.dumps([(name, b - a, d - c) for (_, a, c), (name, b, d) in zip(t, t[1:])]))
print(json.dumps({"kernels": kernels, "context": context}))
"""


def run_breakdown(python: str, env, cwd: Path, repeat: int) -> None:
    out = cwd / "breakdown.h5"
    argv = [python, "-c", BREAKDOWN, str(out)]
    timed(argv, env, cwd)
    outputs = [timed(argv, env, cwd)[2].splitlines() for _ in range(repeat)]
    runs = [json.loads(lines[0]) for lines in outputs]
    loads = [json.loads(lines[1]) for lines in outputs]
    print(f"\nwhere a warm run's time goes, in one process ({repeat} repeats; seconds)")
    print(f"  {'phase':<48} {'wall':>28}   {'cpu (process_time)':>28}")
    for i, (name, _, _) in enumerate(runs[0]):
        print(f"  {name:<48} {stats([r[i][1] for r in runs])}   "
              f"{stats([r[i][2] for r in runs])}")
    kernels = loads[0]["kernels"]
    print(f"\nkernels loaded from the cache by the first simulate: {len(kernels)} "
          "(first call of each: numba loads it and what it calls)")
    for i, (name, _, _) in enumerate(kernels):
        print(f"  {name:<68} {stats([run['kernels'][i][1] for run in loads])}   "
              f"{stats([run['kernels'][i][2] for run in loads])}")
    print(f"  {'of which numba target-context set-up (BaseContext.refresh)':<68} "
          f"{stats([run['context'][0] for run in loads])}   "
          f"{stats([run['context'][1] for run in loads])}")


def cold_run(python: str, tree: Path | None, cwd: Path, args: list[str]) -> None:
    """A first run on an empty kernel cache, on a pseudo-terminal: wall, CPU and the time to
    the first byte on the console."""
    with tempfile.TemporaryDirectory(prefix="propdyn-cold-") as cache:
        env = child_env(tree, PROPDYN_CACHE_DIR=cache, NUMBA_CACHE_DIR=f"{cache}/numba")
        t0 = time.perf_counter()
        pid, fd = pty.fork()
        if pid == 0:
            os.chdir(cwd)
            os.execve(python, [python, "-c", LAUNCH, *args], env)
        first, output = None, b""
        while True:
            ready, _, _ = select.select([fd], [], [], 1.0)
            if not ready:
                continue
            try:
                data = os.read(fd, 65536)
            except OSError:
                break
            if not data:
                break
            first = first if first is not None else time.perf_counter() - t0
            output += data
        _, status, usage = os.wait4(pid, 0)
        wall = time.perf_counter() - t0
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", output.decode(errors="replace"))
    notice = [line for line in text.splitlines() if "compiling numerical kernels" in line]
    print(f"\ncold `propdyn {' '.join(args)}` (empty kernel cache, on a terminal)")
    print(f"  wall {wall:.1f} s, cpu {usage.ru_utime + usage.ru_stime:.1f} s, first console byte "
          f"after {first:.2f} s, exit {os.waitstatus_to_exitcode(status)}")
    print(f"  notice: {notice[0].strip() if notice else '(none)'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tree", type=Path, help="propdyn source tree to measure (PYTHONPATH)")
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--run-repeat", type=int, default=3)
    parser.add_argument("--cold", action="store_true", help="also a cold first run (minutes)")
    parser.add_argument("--cold-args", default="run gps-slosh",
                        help="the cold command's arguments (default: %(default)s)")
    parser.add_argument("--callgrind", action="store_true", help="instruction counts too")
    parser.add_argument("--breakdown", action="store_true", help="where a run's time goes")
    parser.add_argument("--skip-run", action="store_true", help="no `propdyn run`")
    parser.add_argument("--skip-fast", action="store_true", help="no fast commands")
    opts = parser.parse_args()
    python = sys.executable
    tree = opts.tree.resolve() if opts.tree else None
    env = child_env(tree)
    probe = subprocess.run([python, "-c", "import propdyn, numba, sys; print(propdyn.__file__, "
                            "numba.__version__, sys.version.split()[0])"],
                           env=env, cwd=tempfile.gettempdir(), capture_output=True, text=True,
                           check=True).stdout.split()
    print(f"propdyn from {Path(probe[0]).parent}; Python {probe[2]}, numba {probe[1]}; "
          f"{os.cpu_count()} cores")
    print(f"before: {load_line()}")
    with tempfile.TemporaryDirectory(prefix="propdyn-bench-") as work:
        cwd = Path(work)
        if not opts.skip_fast:
            fast_commands(python, env, cwd, opts.repeat, opts.callgrind)
        if not opts.skip_run:
            run_fixed_cost(python, env, cwd, opts.run_repeat)
        if opts.breakdown:
            run_breakdown(python, env, cwd, opts.run_repeat)
        if opts.cold:
            cold_run(python, tree, cwd, opts.cold_args.split())
    print(f"\nafter: {load_line()}")


if __name__ == "__main__":
    main()
