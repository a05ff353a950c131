"""Campaign input checked at planning and the folder's identity (issue 14), through the real
console script. The robust tier."""

from __future__ import annotations

import csv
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
