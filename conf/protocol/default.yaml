# The selection protocol (docs/protocol.md). The candidate set is declared here, before any result is seen; a
# task's YAML may replace protocol.candidates with its own. Axes are decided in order, each option judged by the
# mean development return of one method, with the earlier axes' winners fixed (python -m ccil_rl.protocol.select).
development_seeds: [0, 1, 2, 3, 4]
development_seed_offset: 50000
held_out_seeds: [100, 101, 102, 103, 104, 105, 106, 107, 108, 109]
records: null
allow_override: false
candidates:
  # the policy class, judged by BC and then used by all three methods
  - name: policy
    judge: bc
    options: [[policy=release], [policy=mlp64]]
  # NoiseBC's σ (units of the data's per-dimension std)
  - name: noisebc
    judge: noisebc
    options: [[noisebc.sigma=0.003], [noisebc.sigma=0.01], [noisebc.sigma=0.03]]
  # CCIL's labels: the task's own settings, either label type, the exact root, the label-error filter of the
  # authors' label-filtering follow-up (the better-estimated half of the labels). The exact root by Broyden's
  # method (Newton's labels at 2.5-2.7x the speed on trained models: results/benchmarks/broyden_*.json); the
  # selections started before it (pendulum_cont, hopper on the paper's data) ran Newton
  - name: labels
    judge: ccil
    options: [[], [labels=backtrack], [labels=disturbed_action], [labels.solver=broyden], [labels.error_quantile=0.5]]
