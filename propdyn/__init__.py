"""propdyn: spacecraft whose mass moves and leaves.

Multi-tank, multi-thruster variable-mass 6-DOF dynamics (Panicucci & Schaub 2016) and
spherical-pendulum propellant slosh (Cappuccio, Allard & Schaub), driven from TOML scenarios.
"""

import sys as _sys

if _sys.argv and _sys.argv[0].endswith("propdyn"):  # the console script, from its first import:
    from propdyn.run_control import exit_on_signals as _exit_on_signals

    _exit_on_signals()  # a signal before a command handles its own exits 130/143, no traceback

from propdyn import _jit_cache  # noqa: E402

_jit_cache.configure()  # before any numba import

__version__ = "0.1.0"
