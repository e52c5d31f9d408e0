"""The chain in other tools' formats: :mod:`smsrs_plan.export.urdf` (URDF for RViz, Drake, pinocchio)."""
