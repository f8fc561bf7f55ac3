"""Board specs, the records shared between the stages, synthetic scenes and simulation.

``data`` imports none of the project's other packages; ``detection``, ``routing`` and
``batch`` import from it. Modules: ``board`` (board specs), ``types`` (shared records),
``errors`` (the project's exceptions), ``synth`` (photo-like scenes with ground truth) and
``sim`` (the pymunk cable simulator).
"""

__all__: list[str] = []
