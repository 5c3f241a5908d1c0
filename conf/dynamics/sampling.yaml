# the continuity option sampling (conf/dynamics/continuity/sampling.yaml); `dynamics/continuity=<name>` picks any registered one
defaults:
  - continuity: sampling
