# SpectralCap (ccil_rl.objectives.continuity): after every optimiser step each layer is projected to
# ‖W‖₂ ≤ cap (dynamics.continuity.cap), so the network is cap^layers-Lipschitz
defaults:
  - /continuity_defaults/spectral@_here_
  - _self_
