# The drone tasks' candidate set: the protocol's axes (default.yaml) after two the drone data study asks for
# (results/ablations/drone-data/study.json, stages 1, 3 and 4, on development seeds 0-2):
# - the demonstrations: the release's count at its 0.1 RPM execution noise (as configured), or executed with
#   100 RPM of actuation noise (still labelled with the expert's clean command) at the release's count, at 500,
#   and at appendix Table 3's 5000 (whose CCIL labels a 240,000-transition sample, 50 hover demonstrations'
#   worth); the study found no learned hover policy succeeding at 0.1 RPM at any count, and BC succeeding at
#   100 RPM, so the axis is judged on the full development seeds before anything else is chosen;
# - the policy's input scaler (d3rlpy's std floor 1e-3), since the near-constant inputs put a fresh episode
#   tens of standard deviations from the demonstrations.
defaults:
  - default
  - _self_

candidates:
  - name: demonstrations
    judge: bc
    options:
      - []
      - [task.actuation_noise_rpm=100]
      - [task.demos=500, task.actuation_noise_rpm=100]
      - [task.demos=5000, task.actuation_noise_rpm=100, labels.max_transitions=240000]
  - name: policy
    judge: bc
    options: [[policy=release], [policy=mlp64]]
  - name: scaler
    judge: bc
    options: [[], [policy.obs_std_eps=1.0e-3]]
  - name: noisebc
    judge: noisebc
    options: [[noisebc.sigma=0.003], [noisebc.sigma=0.01], [noisebc.sigma=0.03]]
  - name: labels
    judge: ccil
    options: [[], [labels=backtrack], [labels=disturbed_action], [labels.solver=newton], [labels.error_quantile=0.5]]
