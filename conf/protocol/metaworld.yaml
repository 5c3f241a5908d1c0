# The MetaWorld tasks' protocol: the default candidate set on 3 development seeds instead of 5. Eight tasks of
# 0.2-0.6 core-hours a development seed and candidate axis make these the costliest selections; declared before
# any MetaWorld selection was run (docs/protocol.md).
defaults:
  - default
  - _self_

development_seeds: [0, 1, 2]
candidates:
  - name: policy
    judge: bc
    options: [[policy=release], [policy=mlp64]]
  - name: noisebc
    judge: noisebc
    options: [[noisebc.sigma=0.003], [noisebc.sigma=0.01], [noisebc.sigma=0.03]]
  # CCIL's input standardisation, fitted on its own training set (the release's rule) or on the demonstrations as
  # BC's: 26 of drawer_close's 39 observation dimensions are constant in the demonstrations, the labels give them
  # a spread of about 1e-4, and the evaluation's observation noise of 3e-4 is then 2-4 units of the policy's
  # input. Added after drawer_close's first labels candidate, from its trained policies, before the other
  # candidates of its labels axis and before any other MetaWorld selection (docs/protocol.md)
  - name: ccil_scaler
    judge: ccil
    options: [[], [policy.obs_scaler_on=expert_data]]
  - name: labels
    judge: ccil
    options: [[], [labels=backtrack], [labels=disturbed_action], [labels.solver=broyden], [labels.error_quantile=0.5]]
