"""What the command line shows before it imports the library, so that ``import thetaplan.cli`` stays light (no
numpy): the registered algorithms' names in registration order and the default cruise speed.
``tests/test_structure.py`` checks them against :data:`thetaplan.optimizers.REGISTRY`."""

ALGORITHMS = ("theta-pso+cma-polish", "theta-pso-paper", "pso", "spso-paper", "spso", "qpso", "graph+theta-pso+cma-polish",
              "cma-es", "de", "ga", "abc", "pyswarms")
CRUISE_SPEED = 5.0  # m/s on the longest UAV path: the default of the exported missions and of the simulation
