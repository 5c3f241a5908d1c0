# The MetaWorld tasks' protocol: the default candidate set on 3 development seeds instead of 5. Eight tasks of
# 0.2-0.6 core-hours a development seed and candidate axis make these the costliest selections; declared before
# any MetaWorld selection was run (docs/protocol.md).
defaults:
  - default
  - _self_

development_seeds: [0, 1, 2]
