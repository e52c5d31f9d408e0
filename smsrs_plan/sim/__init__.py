"""Plans checked by a physics engine: :mod:`smsrs_plan.sim.mujoco` replays a plan folder in
MuJoCo (the optional extra ``smsrs-plan[sim]``) and compares the base's motion with the plan's.

The tolerances live here (no numpy, no MuJoCo imported), so the command line's help can say them.
"""

ATTITUDE_TOL_DEG = 0.05  # the base's attitude, MuJoCo against the plan
POSITION_TOL_M = 1e-3  # the base's final position
TRACKING_TOL_DEG = 0.05  # every joint at every sample: the replay is the plan's motion
EXCURSION_TOL_DEG = 0.05  # a hold plan: the base's largest angle from its start beyond the band
