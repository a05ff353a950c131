"""CLI niceties of issue 14 through the real console script: help text, plausibility
warnings and --strict, benches that do not need the test suite. The robust tier."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from console import propdyn

pytestmark = pytest.mark.robust
BENCH = Path(__file__).resolve().parents[2] / "bench"
TUMBLE = "initial.attitude.omega_BN_B=[5.7, 2.9, 4.6]"  # deg/s typed as rad/s


@pytest.mark.parametrize("command", ["run", "batch", "validate", "report"])
def test_help_shows_no_bool_metavar(tmp_path, command):
    done = propdyn(command, "--help", cwd=tmp_path, env={"COLUMNS": "160", "TERM": "dumb"})
    assert done.returncode == 0
    flags = [line for line in done.stdout.splitlines() if "<bool>" in line]
    assert all("--help" in line for line in flags), flags  # --help itself: the app's (STARTUP)


def test_run_help_keeps_the_montecarlo_table_name(tmp_path):
    done = propdyn("run", "--help", cwd=tmp_path, env={"COLUMNS": "200"})
    assert "[montecarlo]" in done.stdout


def test_plausibility_warnings_and_strict(tmp_path):
    done = propdyn("validate", "detumble", "--set", TUMBLE, cwd=tmp_path)
    assert done.returncode == 0 and "warning:" in done.stderr and "deg/s" in done.stderr
    strict = propdyn("validate", "detumble", "--set", TUMBLE, "--strict", cwd=tmp_path)
    assert strict.returncode == 2 and "omega_BN_B" in strict.stderr
    stiff = propdyn("validate", "detumble", "--set", "control.K=1180591620717411303424",
                    "--strict", cwd=tmp_path)
    assert stiff.returncode == 2 and "control.K" in stiff.stderr
    run = propdyn("run", "detumble", "-q", "--strict", "--set", TUMBLE, cwd=tmp_path)
    assert run.returncode == 2 and not list(tmp_path.glob("*.h5"))
    plain = [propdyn("validate", name, cwd=tmp_path) for name in
             ("detumble", "gps-slosh", "leo-to-geo", "rocket-uniform", "rocket-centrifugal")]
    assert all(p.returncode == 0 and "warning" not in p.stderr for p in plain)


@pytest.mark.parametrize("bench", sorted(p.name for p in BENCH.glob("bench_slosh.py")))
def test_benches_import_no_test_module(bench):
    tree = ast.parse((BENCH / bench).read_text(encoding="utf-8"))
    imported = {alias.name.split(".")[0] for node in ast.walk(tree)
                if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module.split(".")[0] for node in ast.walk(tree)
                 if isinstance(node, ast.ImportFrom) and node.module}
    assert not imported & {"pytest", "builders", "conftest"}
    assert not [m for m in imported if m.startswith("test_")]
    assert "sys.path" not in (BENCH / bench).read_text(encoding="utf-8")
