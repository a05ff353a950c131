"""Units of the key figures in `/summary`, from their names (the engine decides the list; the
names follow fixed conventions: `_deg`, `_deg_s`, `_mass`, `_propellant`, `delta_v`, ...).

Counts (`tanks_empty`, `control_ticks`, ...) are integers: the writer stores them as such and
gives them the unit `count`. No heavy imports: the CLI's start-up and the reports use this.
"""

from __future__ import annotations

import re

COUNT = "count"
COUNT_KEYS = ("tanks_empty", "control_ticks", "pendulum_frame_switches", "control_saturated_ticks")

# (pattern, unit): the first that matches the key wins; order matters.
_RULES = (
    (r"^rel_error_", "-"),
    (r"_deg_s$", "deg/s"),
    (r"(_deg$|_deg_)", "deg"),
    (r"(^|_)time$|_seconds$", "s"),
    (r"delta_v|finite_burn_loss", "m/s"),
    (r"mass$|propellant", "kg"),
    (r"^final_a$", "m"),
    (r"^final_e$", "-"),
    (r"angular_rate$", "rad/s"),
)


def is_count(key: str) -> bool:
    return key in COUNT_KEYS or key.endswith("_count")


def summary_unit(key: str) -> str:
    """The unit of a summary key ("" when the name says nothing)."""
    if is_count(key):
        return COUNT
    for pattern, unit in _RULES:
        if re.search(pattern, key):
            return unit
    return ""
