"""The launcher behind ``scripts/launch.py``: run a scenario with every node, then report.

Modules, in the order a run uses them (each imports only those before it, and rclpy only
inside the functions that need it):

* :mod:`.plan`: command line and scenario file -> :class:`~.plan.Plan` (pure).
* :mod:`.commands`: each node's command line and environment (pure).
* :mod:`.supervisor`: child processes: start, die with the parent, watch, stop, log tails
  (no ROS; the benchmarks use it too).
* :mod:`.conductor`: this process's ROS side: the ``/run_launcher`` node that records,
  calls services and sets parameters; the executor and its spin thread.
* :mod:`.progress`: the progress line.
* :mod:`.phases`: wait for the graph, activate, run the scenario's schedule.
* :mod:`.results`: the results table, results.md/json and the plots.
* :mod:`.run`: :func:`~.run.execute` and :func:`~.run.main` (exit statuses).

See docs/launcher.md.
"""
