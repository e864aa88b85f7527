"""The experiment behind the ``sonarsift`` command.

Presets and the survey drive (:mod:`.survey`), the paper's experiment
(:mod:`.reproduce`), the sweep over scenes and seeds (:mod:`.sweep`),
recordings and replays (:mod:`.record`, ROS bags in :mod:`.bag`), the
comparison of two sweeps (:mod:`.compare`), reports (:mod:`.report`) and
figures (:mod:`.figures`). It drives :mod:`sonarsift.sim` and the libraries;
nothing in :mod:`sonarsift.fusion` or :mod:`sonarsift.planner` imports it.
"""
