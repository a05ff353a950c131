"""Discrete flight software: attitude references, MRP feedback, thruster mapping, held commands.

spec.py: what it is asked to do, compiled once from the scenario (and what it means: its
module note); runtime.py: what it does during a run. The names are re-exported here.
"""

from propdyn.engine.flight_software.runtime import (  # noqa: F401 - re-exported
    DETUMBLE_RATE, FlightSoftware, HeldOutputWriter, _RateWatch,
)
from propdyn.engine.flight_software.spec import (  # noqa: F401 - re-exported
    CONTROL_SERIES, ControlLaw, FlightSoftwareSpec, Pointing, compile_flight_software,
    thrust_alignment,
)
