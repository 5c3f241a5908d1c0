continuity: jacobian
# the power iteration costs several network passes: evaluate it on a quarter of each batch
power_iterations: 1
penalty_fraction: 0.25
