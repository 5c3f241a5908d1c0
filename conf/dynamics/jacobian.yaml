# the continuity option jacobian (conf/dynamics/continuity/jacobian.yaml); `dynamics/continuity=<name>` picks any registered one
defaults:
  - continuity: jacobian
