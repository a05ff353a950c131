"""Units of the summary key figures, from their names."""

from propdyn.results.units import COUNT, is_count, summary_unit


def test_units_follow_the_naming_conventions():
    expected = {
        "final_mass": "kg", "propellant_used": "kg", "burn_0_tsiolkovsky_propellant": "kg",
        "burn_1_delta_v": "m/s", "finite_burn_loss": "m/s", "final_time": "s",
        "detumble_time": "s", "final_angle_to_reference_deg": "deg",
        "final_rate_to_reference_deg_s": "deg/s", "burn_0_plane_change_deg": "deg",
        "final_i_deg": "deg", "final_a": "m", "final_e": "-",
        "rel_error_closed_angular_momentum": "-", "tanks_empty": COUNT,
        "control_ticks": COUNT, "mystery": "",
    }
    assert {key: summary_unit(key) for key in expected} == expected
    assert is_count("tanks_empty") and not is_count("final_mass")
