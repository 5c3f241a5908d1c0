# the continuity option spectral (conf/dynamics/continuity/spectral.yaml); `dynamics/continuity=<name>` picks any registered one
defaults:
  - continuity: spectral
