"""Inverse kinematics with self-collision avoidance.

- :mod:`.solve`: :func:`~.solve.solve_ik`, the one entry point, and its :class:`~.solve.IKResult`;
- :mod:`.nlp`: what every IPOPT problem shares (collision constraints, normalised errors);
- :mod:`.polish`: the gradient polish (least squares, exact position, epigraph stages);
- :mod:`.multistart`: the ``fast`` method (least-squares screening of seeded starts);
- :mod:`.nearest`: among equally accurate solutions, the one nearest a start configuration.
"""
