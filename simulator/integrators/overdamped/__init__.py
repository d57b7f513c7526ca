"""The overdamped (St → 0) integrator in four layers: the resistance operator R
(:mod:`.resistance`), its block preconditioners (:mod:`.preconditioners`), the conjugate-gradient
solve (:mod:`.cg`) and the stepper with its :class:`~.stepper.OverdampedImplicit` (:mod:`.stepper`)."""
