# Algorithm 2: the same solvers on the task's true one-step map (tasks with true_dynamics only)
dynamics: "true"
solver: fixed_point
