# drone_circle's and drone_flythrough's protocol: drone_hover's candidate set (drone.yaml) narrowed by what hover's
# demonstrations axis found on its development seeds, on 3 development seeds (a drone selection's exact-root
# labels cost about a core-hour a seed). The demonstrations are executed with 100 RPM of actuation noise only, at
# the release's count or 500: at the release's 0.1 RPM no learned hover policy succeeded (BC from -1415 to
# -682547 per seed), and 5000 did no better than 500 (BC -1.23 against -1.16) at ten times the data. Declared
# before any circle or fly-through selection was run (docs/protocol.md).
defaults:
  - default
  - _self_

development_seeds: [0, 1, 2]
candidates:
  - name: demonstrations
    judge: bc
    options:
      - [task.actuation_noise_rpm=100]
      - [task.demos=500, task.actuation_noise_rpm=100]
  - name: policy
    judge: bc
    options: [[policy=release], [policy=mlp64]]
  - name: scaler
    judge: bc
    options: [[], [policy.obs_std_eps=1.0e-3]]
  - name: noisebc
    judge: noisebc
    options: [[noisebc.sigma=0.003], [noisebc.sigma=0.01], [noisebc.sigma=0.03]]
  # CCIL's dynamics: the release's slack (as configured), or the release's sampling penalty (L=2, λ=0.5) on every
  # transition without it. Added after drone_hover's development-seed diagnostic found its slack keeping no
  # transition (results/slack_costs/drone_hover.json: the actuation noise puts nearly every transition's error
  # above β), and before any circle or fly-through selection was run; judged with the task's own labels
  - name: dynamics
    judge: ccil
    options: [[], [dynamics=sampling, dynamics.continuity.lipschitz=2.0, dynamics.continuity.weight=0.5]]
  # CCIL's dynamics input scaler: the policy's floor (d3rlpy's 1e-3) on the model's state input too. Added after
  # drone_circle's selection had run, and before any of drone_flythrough's CCIL candidates: on circle's models the
  # attitude dimension the demonstrations hardly vary (std 6e-6) makes ∂f̂/∂s's column 2e3 in raw units,
  # cond(I + ∂f̂/∂s) 3e5-1e6, and Broyden finds 12-17% of the BackTrack roots (hover's: 100%;
  # results/root_conditioning/); drone_circle's record has no such axis
  - name: dynamics_scaler
    judge: ccil
    options: [[], [dynamics.obs_std_eps=1.0e-3]]
  # the exact root by Broyden's method: on drone_hover's trained model Newton's labels, within 4.6e-5, at one
  # Jacobian a label against Newton's 3.4 (results/benchmarks/broyden_drone_hover.json)
  - name: labels
    judge: ccil
    options: [[], [labels=backtrack], [labels=disturbed_action], [labels.solver=broyden], [labels.error_quantile=0.5]]
