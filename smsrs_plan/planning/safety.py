"""The clearance margin a plan keeps by default (no imports: the command line reads it for --help).

The margin is the gap every pair of modules that the joints move relative to each other
(``kinematics(chain).moving``) keeps in every stage of a plan: the goal's IK, the nearest
solution, the path optimisation and the certified motion check.

Why 5 mm: the bounding sphere of a module is tight along the cube's body diagonal, so two
spheres touching can mean two corners touching, and the margin is the only allowance for what
the model does not see (the joint tracking error of the controller, the tolerances of the
modules). 5 mm is how far a 0.1 deg error of one joint moves a point 2.9 m from its axis (the
outer modules of smsrs9 are up to 3.2 m from the base); it is small beside the 107.18 mm gap of
neighbouring modules, and the paper's cases 1 and 3 are still met exactly with it.
"""

__all__ = ["DEFAULT_CLEARANCE_MARGIN_M"]

DEFAULT_CLEARANCE_MARGIN_M = 0.005
