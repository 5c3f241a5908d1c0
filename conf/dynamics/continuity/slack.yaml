# Slack (ccil_rl.objectives.continuity), paper Eq. 3: a slack network may skip samples at β per skip
# (dynamics.continuity.cost) and the Lipschitz penalty applies to the kept ones (dynamics.continuity.penalty: a
# sampling node by default; penalty.name=jacobian or none switches it)
defaults:
  - /continuity_defaults/slack@_here_
  - _self_
