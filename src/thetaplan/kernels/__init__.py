"""The bottom layer of the cost: the obstacle table both cost kernels read, the numba policy, the compiled kernels.

Nothing here imports the cost, the problem, the optimisers or the planner: ``scenario → geometry/formation →
kernels → cost → problem → optimizers → planner → apps`` reads top-down with no arrow back up.
"""
