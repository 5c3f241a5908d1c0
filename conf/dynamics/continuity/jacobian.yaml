# JacobianPenalty (ccil_rl.objectives.continuity): λ·max(‖J_g(x)‖₂ − L, 0) at data points, by power iteration
# (dynamics.continuity.{lipschitz,weight,power_iterations,fraction})
defaults:
  - /continuity_defaults/jacobian@_here_
  - _self_

# the power iteration costs several network passes: evaluate it on a quarter of each batch
power_iterations: 1
fraction: 0.25
