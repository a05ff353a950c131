"""`propdyn run SCENARIO --compare-mass-models`: the scenario run twice, with the full
variable-mass model and with the quasi-static (parameter-update) one, both results written,
and the comparison report of the two (the seeds' "vs a parameter-update model" results).

For OUT.h5 (default `<name>.h5`) the results are `OUT-full.h5` and `OUT-quasi-static.h5`, the
report goes to `--report DIR` (default `OUT-mass-models/`), and the key figures that the
mass model changes are printed side by side.
"""

from __future__ import annotations

import time
from pathlib import Path

import typer

MODELS = ("full", "quasi-static")


def result_paths(out: Path) -> dict[str, Path]:
    """The two result files beside OUT.h5."""
    return {model: out.with_name(f"{out.stem}-{model}{out.suffix or '.h5'}") for model in MODELS}


def run_both(scenario: str, overrides: list[str], output: Path | None, report: Path | None,
             quiet: bool, mc_run: int | None) -> None:
    """Run both models, write both results and the comparison report; exit 1 if a run
    failed (its result says why), 2 on bad input (before anything is run)."""
    from propdyn.campaigns.single import select_mc_run
    from propdyn.cli.errors import fail_bad_input
    from propdyn.cli.run import FAILED_RUN_EXIT, RunProgress, output_path, simulate_into
    from propdyn.results.hdf5 import STATUS_COMPLETE, HDF5Sink, read_result
    from propdyn.scenarios.errors import ScenarioError
    from propdyn.scenarios.load import load_scenario

    try:  # both validated before either runs
        loaded = {model: select_mc_run(load_scenario(
            scenario, [*overrides, f'simulation.mass_model="{model}"']), mc_run)
            for model in MODELS}
    except ScenarioError as err:
        fail_bad_input(err)
    out = output_path(output, loaded["full"])
    paths = result_paths(out)
    started = time.perf_counter()
    failed = []
    for model in MODELS:
        sink = HDF5Sink(paths[model], loaded[model].toml_text, loaded[model].sha256,
                        {"scenario_source": loaded[model].source})
        with RunProgress(enabled=not quiet) as progress:
            simulate_into(loaded[model], sink, progress)
        if sink.status != STATUS_COMPLETE:
            failed.append(f"{model}: {sink.message}")
    report_dir = report if report is not None else out.with_name(f"{out.stem}-mass-models")
    from propdyn.reports.comparison import write_comparison_report

    results = [read_result(paths[model], allow_failed=True) for model in MODELS]
    written = write_comparison_report(results, report_dir, labels=list(MODELS),
                                      title=f"{loaded['full'].scenario.name}: full vs "
                                            "quasi-static mass model")
    if not quiet:
        typer.echo("\n".join(comparison_lines(results)))
        typer.echo(f"results         {paths['full']}, {paths['quasi-static']}")
        typer.echo(f"report          {report_dir}/ ({len(written) - 1} figures + "
                   f"{written[-1].name})")
        typer.echo(f"wall time       {time.perf_counter() - started:.3g} s in all")
    if failed:
        typer.echo("run failed: " + "; ".join(failed), err=True)
        raise typer.Exit(FAILED_RUN_EXIT)


def what_changes(results) -> list[tuple[str, str, float, float]]:
    """(figure, unit, full, quasi-static) for the quantities the mass model changes: final
    spin and transverse rate (about b3), final attitude to reference and rate, detumble time,
    propellant, final orbit; the key figures both runs have, in that order."""
    import numpy as np

    full, quasi = results
    rows = []
    if "hub/omega_BN_B" in full and "hub/omega_BN_B" in quasi and len(full.time) and len(quasi.time):
        for name, pick in (("final spin rate omega_z", lambda w: w[-1, 2]),
                           ("final transverse rate", lambda w: np.hypot(w[-1, 0], w[-1, 1])),
                           ("final |omega_BN|", lambda w: np.linalg.norm(w[-1]))):
            rows.append((name, "deg/s", float(np.degrees(pick(full["hub/omega_BN_B"]))),
                         float(np.degrees(pick(quasi["hub/omega_BN_B"])))))
    from propdyn.results.units import summary_unit

    for key in ("detumble_time", "final_angle_to_reference_deg", "final_rate_to_reference_deg_s",
                "propellant_used", "final_mass", "final_a", "final_e", "final_i_deg",
                "delta_v_burns", "finite_burn_loss"):
        if key in full.summary and key in quasi.summary:
            rows.append((key, summary_unit(key), full.summary[key], quasi.summary[key]))
    return rows


def comparison_lines(results) -> list[str]:
    rows = what_changes(results)
    if not rows:
        return []
    width = max(len(name) for name, *_ in rows)
    lines = [f"{'':<{width}}  {'full':>14}  {'quasi-static':>14}  {'full - q-s':>12}  unit"]
    for name, unit, full, quasi in rows:
        lines.append(f"{name:<{width}}  {full:>14.7g}  {quasi:>14.7g}  {full - quasi:>12.4g}  "
                     f"{unit}")
    return lines
