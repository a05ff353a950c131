"""propdyn: spacecraft whose mass moves and leaves.

Multi-tank, multi-thruster variable-mass 6-DOF dynamics (Panicucci & Schaub 2016) and
spherical-pendulum propellant slosh (Cappuccio, Allard & Schaub), driven from TOML scenarios.
"""

import sys as _sys

if _sys.argv and _sys.argv[0].endswith("propdyn"):  # the console script, from its first import:
    # first, before any import that takes time (run_control imports threading, contextlib):
    # the C signal module, already loaded, and os, which site has imported. What remains
    # before this line is Python's own start-up and site (bench/README.md: measured window)
    import _signal
    import os as _os

    def _exit_early(signum, frame):  # run_control._exit_now's words, without importing it
        reason = ("interrupted by SIGINT (Ctrl-C)" if signum == _signal.SIGINT
                  else "terminated by SIGTERM")
        _os.write(2, f"propdyn: {reason}; nothing was written\n".encode())
        _os._exit(128 + signum)

    for _signum in (_signal.SIGINT, _signal.SIGTERM):
        if _signal.getsignal(_signum) is not _signal.SIG_IGN:  # `nohup`, `&`: stays ignored
            _signal.signal(_signum, _exit_early)

    from propdyn.run_control import exit_on_signals as _exit_on_signals

    _exit_on_signals()  # a signal before a command handles its own exits 130/143, no traceback

from propdyn import _jit_cache  # noqa: E402

_jit_cache.configure()  # before any numba import

__version__ = "0.1.0"
