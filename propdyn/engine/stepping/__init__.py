"""Integration over one segment (an interval with no discontinuity inside).

A method is its tableau plus one stepper (scipy's `_ivp/rk.py` is the model):
- `dop853.py`: the compiled adaptive DOP853 loop (tableau: `dop853_coefficients.py`, scipy's
  tables copied);
- `rk4.py`: the compiled fixed-step RK4 loop;
- `scipy_rk45.py`: scipy's own RK45 (or DOP853) stepper driven from Python, the independent
  implementation to compare with (scipy imported only when a run uses it);
- `segment.py`: what they share: the settings, status codes and counters, the right-hand
  side and sample-row wrappers;
- `switches.py`: the changes of coordinates applied between steps (MRP shadow set, eq. 66;
  pendulum frame, seed 002 eqs. 73-74), when and where; the geometry itself stays with its
  owner (`gnc/mrp.short_in_place`, `effectors/pendulums.frame_switch`).
"""
