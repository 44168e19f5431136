"""The control bound: what any controller could achieve on a scenario within the rig's limits.

* :mod:`~ppcdm_ctrl.tools.bound.world`: the scenario's deck motion, the hold geometry and the
  limits (tensions, vertical pull, the lifting cable's slack-sling floor, the winches);
* :mod:`~ppcdm_ctrl.tools.bound.feasibility`: at every instant, can the cables give the force
  that holds the payload still relative to the deck, and if not, how much force is missing;
* :mod:`~ppcdm_ctrl.tools.bound.preview`: an ideal-actuator controller that knows the ship's
  motion ahead (a receding-horizon QP on the linearised swing, run on the nonlinear pendulum),
  and the η figures it reaches.

Offline only (``benchmarks/control_bound.py``, docs/control.md); needs the ``bound`` extra.
"""
