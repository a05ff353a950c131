"""Report benchmark: wall time of `propdyn report RESULT.h5` (the whole command, as a user
runs it: start-up, reading, every figure, every PNG and the PDF) and of the in-process
`write_report` alone, for result files of the built-ins. Prints min and median of repeats,
the PDF size, the machine's load average and its busiest other processes (this VM is
shared: say what else ran).

    python bench/bench_reports.py [--repeats 5] [--cases rocket-centrifugal leo-to-geo]
                                  [--results DIR] [--code DIR] [--callgrind]

Result files are made once in --results (default /tmp/propdyn-bench-reports) with
`propdyn run CASE -q` when missing (their simulation is not timed).
`--code DIR` times another copy of the package instead (a folder holding `propdyn/`, e.g.
`git archive REV propdyn | tar -x -C DIR`): the "before" of a before/after.
`--callgrind` adds the instruction count of one `propdyn report` per case (valgrind; minutes):
on a shared machine the figure that compares, where CPU and wall time move with the load.
Targets (issue 12): <= 2 s for the 6001-sample rocket result, <= 4 s for leo-to-geo.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_startup import callgrind_instructions, load_line  # same folder

PROPDYN = [sys.executable, "-m", "propdyn"]
ENV = dict(os.environ)
TARGETS = {"rocket-centrifugal": 2.0, "leo-to-geo": 4.0}


def ensure_result(case: str, folder: Path) -> Path:
    path = folder / f"{case}.h5"
    if not path.exists():
        print(f"(running {case} once to make {path}; not timed)", flush=True)
        subprocess.run([*PROPDYN, "run", case, "-o", str(path), "-q"], check=True)
    return path


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def time_cli(result: Path, repeats: int) -> tuple[list[float], list[float], int]:
    """Wall and CPU seconds of each `propdyn report` (CPU: less sensitive to the other load
    of a shared machine than wall time), and the PDF's size."""
    walls, cpus, pdf_bytes = [], [], 0
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as out:
            start, cpu = time.perf_counter(), _children_cpu()
            subprocess.run([*PROPDYN, "report", str(result.resolve()), "-o", out], check=True,
                           stdout=subprocess.DEVNULL, env=ENV,
                           cwd=out)  # not the repository: `-m` puts the cwd first on sys.path
            walls.append(time.perf_counter() - start)
            cpus.append(_children_cpu() - cpu)
            pdf_bytes = (Path(out) / "report.pdf").stat().st_size
    return walls, cpus, pdf_bytes


def time_in_process(result: Path, repeats: int) -> tuple[list[float], list[float]]:
    from propdyn.reports.document import write_report
    from propdyn.results.hdf5 import read_result

    walls, cpus = [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as out:
            start, cpu = time.perf_counter(), time.process_time()
            write_report(read_result(result, allow_failed=True), out)
            walls.append(time.perf_counter() - start)
            cpus.append(time.process_time() - cpu)
    return walls, cpus


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cases", nargs="+", default=list(TARGETS))
    parser.add_argument("--results", type=Path, default=Path(tempfile.gettempdir())
                        / "propdyn-bench-reports")
    parser.add_argument("--code", type=Path, help="time the package found in this folder")
    parser.add_argument("--callgrind", action="store_true", help="instruction counts too")
    args = parser.parse_args()
    if args.code:
        sys.path.insert(0, str(args.code.resolve()))
        ENV["PYTHONPATH"] = os.pathsep.join([str(args.code.resolve()),
                                             *filter(None, [ENV.get("PYTHONPATH")])])
    import propdyn
    print(f"propdyn from {Path(propdyn.__file__).parent}")
    args.results.mkdir(parents=True, exist_ok=True)
    print(f"before: {load_line()} ({os.cpu_count()} CPUs)")
    print(f"{'case':<20} {'samples':>8} {'what':<22} {'wall min':>9} {'median':>7} "
          f"{'CPU min':>8} {'median':>7} {'target':>7} {'PDF kB':>7}   (seconds)")
    for case in args.cases:
        result = ensure_result(case, args.results)
        import h5py
        with h5py.File(result, "r") as handle:
            samples = handle["time"].shape[0]
        cli_wall, cli_cpu, pdf_bytes = time_cli(result, args.repeats)
        own_wall, own_cpu = time_in_process(result, args.repeats)
        target = TARGETS.get(case)
        for what, walls, cpus, extra in (
                ("propdyn report (CLI)", cli_wall, cli_cpu, f"{pdf_bytes / 1024:.0f}"),
                ("write_report only", own_wall, own_cpu, "")):
            print(f"{case:<20} {samples:>8} {what:<22} {min(walls):9.2f} "
                  f"{statistics.median(walls):7.2f} {min(cpus):8.2f} "
                  f"{statistics.median(cpus):7.2f} "
                  f"{(f'{target:.1f}' if target and what.startswith('propdyn') else ''):>7} "
                  f"{extra:>7}", flush=True)
        if args.callgrind:
            with tempfile.TemporaryDirectory() as out:
                count = callgrind_instructions(
                    [*PROPDYN, "report", str(result.resolve()), "-o", out, "-q"], ENV, Path(out))
            print(f"{case:<20} {samples:>8} {'instructions (CLI)':<22} "
                  + (f"{count / 1e9:9.2f} G" if count else "(valgrind failed)"), flush=True)
    print(f"after: {load_line()}")


if __name__ == "__main__":
    main()
