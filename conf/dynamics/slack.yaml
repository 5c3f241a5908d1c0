# the continuity option slack (conf/dynamics/continuity/slack.yaml); `dynamics/continuity=<name>` picks any registered one
defaults:
  - continuity: slack
