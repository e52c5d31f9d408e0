"""The satellite and its task: files, the chain, the one symbolic model, the paper's fitness.

- :mod:`.files`: reading TOML/JSON files with one-line errors (:class:`~.files.InputError`),
  finding bundled files by name, writing outputs atomically;
- :mod:`.chain`: the chain file (modified D-H rows, modules, limits);
- :mod:`.kinematics`: the one symbolic CasADi model of a chain (frames, distances, topology);
- :mod:`.cases`: tasks (case files) and joint states (state files);
- :mod:`.fitness`: the paper's fitness (Eqs. 5-19), batched and compiled (:mod:`.compiled`).
"""
