"""What the command line shows before it imports the library, so that ``import thetaplan.cli`` stays light (no
numpy): the registered algorithms' names in registration order (the optimisers, then the composed pipelines: the
seeded variants ``graph+X``) and the default cruise speed. ``tests/test_lazy_imports.py`` checks them against
:func:`thetaplan.pipelines.pipeline_names`."""

ALGORITHMS = ("theta-pso+cma-polish", "theta-pso-paper", "pso", "spso-paper", "spso", "qpso", "graph+theta-pso+cma-polish",
              "cma-es", "de", "ga", "abc", "pyswarms", "graph+theta-pso-paper", "graph+pso", "graph+qpso", "graph+de",
              "graph+ga", "graph+abc", "graph+pyswarms")
CRUISE_SPEED = 5.0  # m/s on the longest UAV path: the default of the exported missions and of the simulation
