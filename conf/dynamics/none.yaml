# the continuity option none (conf/dynamics/continuity/none.yaml); `dynamics/continuity=<name>` picks any registered one
defaults:
  - continuity: none
