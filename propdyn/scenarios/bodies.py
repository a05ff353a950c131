"""The table of central bodies (`environment.central_body`), in a module of its own so that
readers of a result (reports) get mu and radius without importing the pydantic schema
(about 0.3 s); propdyn.scenarios.schema re-exports both names."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CentralBody:
    mu: float  # [m^3/s^2]
    radius: float  # [m] equatorial
    j2: float  # the body's own J2, for reference; a scenario switches J2 on with `j2`


CENTRAL_BODIES = {  # the one table: the engine reads mu and radius from the validated Environment
    "earth": CentralBody(mu=3.986004418e14, radius=6378137.0, j2=1.08262668e-3),
    "moon": CentralBody(mu=4.9028e12, radius=1738100.0, j2=2.027e-4),
    "mars": CentralBody(mu=4.282837e13, radius=3396200.0, j2=1.96045e-3),
    "sun": CentralBody(mu=1.32712440018e20, radius=695700000.0, j2=0.0),
}
