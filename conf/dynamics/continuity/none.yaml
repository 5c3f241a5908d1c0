# NoContinuity (ccil_rl.objectives.continuity): plain MSE
defaults:
  - /continuity_defaults/none@_here_
  - _self_
