"""The experiment runner: recipes, their expansion into jobs, the job queue and its backends.

``minco run``, ``minco ablate``, ``minco status`` and ``minco bench runner`` are thin layers over
:mod:`minco_cli.runner.api`, which the tests call directly.
"""
