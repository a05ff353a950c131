"""Campaign input checked at planning and the folder's identity (issue 14), through the real
console script. The robust tier."""

from __future__ import annotations

import csv
import time
from pathlib import Path

import pytest
from campaign_cases import depletion_doc, propdyn, write_scenario

pytestmark = pytest.mark.robust


def rows(out: Path) -> list[dict[str, str]]:
    with open(out / "campaign.csv", newline="") as handle:
        return list(csv.DictReader(handle))


def test_resume_of_another_campaign_is_refused_naming_both(tmp_path: Path):
    a = write_scenario(tmp_path, depletion_doc(3.0, runs=2, name="a"), "a.toml")
    b = write_scenario(tmp_path, depletion_doc(3.0, runs=2, name="b"), "b.toml")
    done = propdyn("batch", a, "-o", "c", "--workers", "1", "--no-report", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    before = sorted(p.name for p in (tmp_path / "c" / "runs").iterdir())
    done = propdyn("batch", b, "-o", "c", "--workers", "1", "--no-report", "--resume",
                   cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "a.toml" in done.stderr and "b.toml" in done.stderr and "another campaign" in \
        done.stderr
    assert sorted(p.name for p in (tmp_path / "c" / "runs").iterdir()) == before
    same = propdyn("batch", a, "-o", "c", "--workers", "1", "--no-report", "--resume",
                   cwd=tmp_path)
    assert same.returncode == 0 and "2 kept from before" in same.stdout, same.stderr
    other_set = propdyn("batch", a, "-o", "c", "--workers", "1", "--no-report", "--resume",
                        "--set", "thruster[0].isp=250", cwd=tmp_path)
    assert other_set.returncode == 2 and "--set thruster[0].isp=250" in other_set.stderr


def test_a_sweep_of_a_field_the_scenario_lacks_is_refused_at_planning(tmp_path: Path):
    done = propdyn("batch", "gps-slosh", "-o", "c", "--sweep", "tank[0].mass=20,30",
                   "--no-report", cwd=tmp_path)
    assert done.returncode == 2 and "--sweep tank[0].mass" in done.stderr, done.stderr
    assert not (tmp_path / "c").exists()
    done = propdyn("batch", "gps-slosh", "-o", "c", "--sweep", "simulation.durationn=1,2",
                   "--no-report", cwd=tmp_path)
    assert done.returncode == 2 and "did you mean 'duration'?" in done.stderr


def test_dispersions_that_cannot_give_a_valid_run_are_refused_at_validation(tmp_path: Path):
    doc = depletion_doc(3.0, runs=2)
    doc["montecarlo"]["dispersion"].append(
        {"field": "tank[0].dcm_TB[0]", "distribution": "uniform", "low": [0.99, -0.01, -0.01],
         "high": [1.0, 0.01, 0.01]})
    done = propdyn("batch", write_scenario(tmp_path, doc), "-o", "c", "--no-report",
                   cwd=tmp_path)
    assert done.returncode == 2 and "rotation matrix" in done.stderr, done.stderr


def test_a_defaulted_vector_can_be_dispersed_and_batch_takes_set(tmp_path: Path):
    doc = depletion_doc(3.0, runs=2)
    doc["initial"].pop("attitude")  # omega_BN_B left at its default
    doc["montecarlo"]["dispersion"] = [{"field": "initial.attitude.omega_BN_B[2]",
                                        "distribution": "uniform", "low": 0.1, "high": 0.2}]
    done = propdyn("batch", write_scenario(tmp_path, doc), "-o", "c", "--workers", "1",
                   "--no-report", "--set", "tank[0].mass=33", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    table = rows(tmp_path / "c")
    assert [r["status"] for r in table] == ["complete", "complete"]
    assert all(0.1 <= float(r["initial.attitude.omega_BN_B[2]"]) <= 0.2 for r in table)
    from propdyn.results.hdf5 import read_result
    stored = read_result(tmp_path / "c" / "runs" / "run-0000.h5")
    assert "mass = 33" in stored.scenario_toml


def test_a_billion_runs_are_refused_at_once_naming_what_they_would_take(tmp_path: Path):
    """Nothing is planned up front: the refusal comes from the disk, with the figures, in the
    time of a start-up, and nothing is written."""
    scenario = write_scenario(tmp_path, depletion_doc(3.0, runs=1_000_000_000))
    started = time.monotonic()
    done = propdyn("batch", scenario, "-o", "c", "--workers", "1", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert time.monotonic() - started < 60
    assert "1000000000 runs take at least" in done.stderr and "free" in done.stderr, done.stderr
    assert "TiB" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "c").exists()


def test_the_plan_is_built_run_by_run(tmp_path: Path):
    """A plan of 10^12 runs: its length, and any run, without building the others; run k is
    the run a plan of k + 1 runs gives (the draws are of the run index)."""
    from propdyn.campaigns.campaign import plan_campaign
    from propdyn.campaigns.sweeps import parse_sweep

    huge = write_scenario(tmp_path, depletion_doc(3.0, runs=10**12), "huge.toml")
    small = write_scenario(tmp_path, depletion_doc(3.0, runs=5), "small.toml")
    sweep = [parse_sweep("tank[0].density=800,900")]
    started = time.monotonic()
    plan = plan_campaign([str(huge)], sweep, tmp_path / "out")
    assert len(plan) == 2 * 10**12
    last = plan[-1]
    assert last.run_id == "run-1999999999999" and last.inputs["mc_run"] == 10**12 - 1
    assert last.inputs["tank[0].density"] == 900
    assert time.monotonic() - started < 30
    few = plan_campaign([str(small)], sweep, tmp_path / "out")
    assert len(few) == 10 and [r.inputs["mc_run"] for r in few] == [0, 1, 2, 3, 4] * 2
    for k in (0, 3, 4):
        assert plan[k].inputs == few[k].inputs  # same draws, whatever the run count
        assert few.inputs_of(k) == (few[k].run_id, few[k].inputs)
    assert plan[10**12 + 3].inputs["tank[0].mass"] == few[5 + 3].inputs["tank[0].mass"]


def test_the_number_of_runs_cannot_be_swept(tmp_path: Path):
    scenario = write_scenario(tmp_path, depletion_doc(3.0, runs=2))
    done = propdyn("batch", scenario, "-o", "c", "--sweep", "montecarlo.runs=2,3",
                   cwd=tmp_path)
    assert done.returncode == 2 and "cannot be swept" in done.stderr, done.stderr
