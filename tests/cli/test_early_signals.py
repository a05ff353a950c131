"""A signal in the console script's first milliseconds (issue 14): propdyn's own handling is
installed by the first statement of propdyn/__init__.py, before any import that takes time,
so a SIGINT/SIGTERM arriving while propdyn's modules load exits 130/143 without a traceback.
(What remains before it is Python's start-up and site: bench/README.md, "signal window".)"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

# a console script named `propdyn`, watching the import of propdyn.run_control (the first
# module propdyn imports): the SIGINT handler in force then, and optionally a real signal
SCRIPT = """import importlib.abc, os, signal, sys
class Watch(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == "propdyn.run_control":
            print("handler", getattr(signal.getsignal(signal.SIGINT), "__name__", "?"), flush=True)
            if {signum}:
                os.kill(os.getpid(), {signum})
        return None
sys.meta_path.insert(0, Watch())
import propdyn
print("loaded", flush=True)
"""


def run_script(tmp_path: Path, signum: int = 0) -> subprocess.CompletedProcess:
    script = tmp_path / "propdyn"
    script.write_text(SCRIPT.format(signum=int(signum)))
    # SIGINT as a foreground command gets it (a job started with & or nohup, e.g. a CI
    # runner, passes it on ignored, and propdyn rightly leaves an ignored signal ignored)
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def test_the_handler_is_in_place_before_propdyn_imports_anything(tmp_path):
    done = run_script(tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["handler", "_exit_early", "loaded"]


@pytest.mark.parametrize("signum, code, words", [
    (signal.SIGINT, 130, "propdyn: interrupted by SIGINT (Ctrl-C); nothing was written"),
    (signal.SIGTERM, 143, "propdyn: terminated by SIGTERM; nothing was written")])
def test_a_signal_while_propdyn_loads_exits_without_a_traceback(tmp_path, signum, code, words):
    done = run_script(tmp_path, signum)
    assert done.returncode == code, done.stderr
    assert done.stderr.strip() == words
    assert "loaded" not in done.stdout
