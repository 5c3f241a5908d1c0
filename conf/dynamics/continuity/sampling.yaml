# SamplingPenalty (ccil_rl.objectives.continuity): λ·E max(‖g(x+Δ) − g(x)‖/‖Δ‖ − L, 0), Δ ~ N(0, σ²I)
# (dynamics.continuity.{lipschitz,weight,sigma,num_samples,fraction})
defaults:
  - /continuity_defaults/sampling@_here_
  - _self_
