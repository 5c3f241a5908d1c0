# the published protocol (10 held-out seeds, 100 evaluation episodes) with training capped where the
# task's full epochs do not fit a 2-core machine; the caps are part of the results' config
name: paper_capped
seeds: [100, 101, 102, 103, 104, 105, 106, 107, 108, 109]
eval_episodes: 100
max_dynamics_steps: 5000
max_policy_steps: 10000
# the label certificates on a uniform sample of 4096 accepted labels (standard error under 0.8 points)
max_certificate_labels: 4096
# the labels' label_error estimated at a uniform sample of 4096 expert transitions (its power iterations are most
# of an explicit labelling's cost); the labels are unchanged
max_label_error_transitions: 4096
