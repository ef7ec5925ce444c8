"""Steppers: how a stage's load factor moves from 0 to 1 around the Newton solve.

Every stepper has one signature, ``step(system, q, run) -> StageOutcome``: the stage's system
(``solver.fem.system.StageSystem``), the reduced unknowns it starts from and the ``SolveRun``
(reports so far, limit points, the report callback, the increment counter). ``adaptive``
(the default) cuts and grows increments; ``arc_length`` traces load-driven stages past their
limit points; ``time`` steps a stage with time loading (viscoelastic history, step control
on the internal variables); ``dynamic`` integrates a stage with time loading and inertia
(generalized-alpha or Newmark). ``solver.fem.solve`` picks one per stage.
"""
