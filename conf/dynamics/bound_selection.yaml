# appendix D.3: train the sweep (dynamics.selection.{lipschitz,penalty_weight,sampling_sigma} plus an
# unconstrained model) and label with the one of smallest theorem error bound on validation data
defaults:
  - continuity: sampling

selection:
  mode: bound
