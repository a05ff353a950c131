"""The signal window of the console script (issue 14): how long after `exec` a SIGINT or
SIGTERM still meets Python's defaults (SIGTERM: killed, -15; SIGINT: KeyboardInterrupt
traceback) instead of propdyn's handling (exit 130/143, one line, no traceback).

    python bench/bench_signal_window.py [--trials 4]

For delays of 10 ms steps after starting `propdyn validate gps-slosh`, sends the signal and
classifies the outcome; prints, per signal, the first delay at which every trial was
propdyn's own, and where the tracebacks came from (Python's start-up and site, or propdyn's
code). Also the start-up of a bare interpreter, for scale. Timings depend on the machine's
load: run it twice and say what else was running.
"""

from __future__ import annotations

import argparse
import shutil
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path


def propdyn_script() -> str:
    beside = Path(sys.executable).with_name("propdyn")
    return str(beside) if beside.exists() else shutil.which("propdyn")


def trial(exe: str, signum: int, delay: float) -> str:
    p = subprocess.Popen([exe, "validate", "gps-slosh"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < delay:  # busy wait: sleep's granularity is too coarse
        pass
    p.send_signal(signum)
    _, err = p.communicate()
    text = err.decode(errors="replace")
    if "Traceback" in text:
        return "traceback in propdyn" if "propdyn/" in text.replace("bin/propdyn", "") \
            else "traceback before propdyn"
    if text.startswith("propdyn:"):
        return "own"
    return f"exit {p.returncode}"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--trials", type=int, default=4)
    args = parser.parse_args()
    exe = propdyn_script()
    for signum in (signal.SIGINT, signal.SIGTERM):
        seen: dict[str, int] = {}
        for ms in range(0, 400, 10):
            outcomes = [trial(exe, signum, ms / 1000) for _ in range(args.trials)]
            for o in outcomes:
                seen[o] = seen.get(o, 0) + 1
            if all(o == "own" for o in outcomes):
                print(f"{signal.Signals(signum).name}: propdyn's own from {ms} ms on; "
                      f"outcomes before: {seen}")
                break
    bare = []
    for _ in range(10):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        bare.append(time.perf_counter() - t0)
    print(f"bare interpreter start-up (python -c pass): min {min(bare) * 1e3:.0f} ms, "
          f"median {statistics.median(bare) * 1e3:.0f} ms")


if __name__ == "__main__":
    main()
