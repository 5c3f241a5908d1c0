"""The CCIL paper's published results, which the report's tables print beside ours.

From the authors' project page and the paper (``ccil-method`` §8): 10 seeds each, trained on D4RL expert-v2
data with gym MuJoCo v3 and MetaWorld v2 environments, so they compare with our ``data=d4rl_paper`` rows
more closely than with our own experts'. ``PUBLISHED``: per task, the expert's return and per method the
(mean, std across seeds) of the return. ``PUBLISHED_SUCCESS``: per task, success rates (F1TENTH racing).
"""
from __future__ import annotations

PUBLISHED: dict[str, dict[str, float | tuple[float, float]]] = {
    "hopper": {"expert": 3234.30, "bc": (1983.98, 672.66), "noisebc": (1563.56, 1012.02), "ccil": (2631.25, 303.86)},
    "walker2d": {"expert": 4592.30, "bc": (1922.55, 1410.09), "noisebc": (2893.21, 1076.89), "ccil": (3538.48, 573.23)},
    "ant": {"expert": 3879.70, "bc": (2965.20, 202.71), "noisebc": (3776.65, 442.13), "ccil": (3338.35, 474.17)},
    "halfcheetah": {"expert": 12135.00, "bc": (8309.31, 795.30), "noisebc": (8468.98, 738.83), "ccil": (8757.38, 379.12)},
    "metaworld_coffee_pull": {"expert": 4409.95, "bc": (3552.59, 233.41), "noisebc": (3072.86, 785.91), "ccil": (4168.46, 192.98)},
    "metaworld_button_press_topdown": {"expert": 3895.82, "bc": (3693.02, 104.99), "noisebc": (3663.44, 63.10), "ccil": (3775.22, 91.24)},
    "metaworld_coffee_push": {"expert": 4488.29, "bc": (1288.19, 746.37), "noisebc": (2551.11, 857.79), "ccil": (2484.19, 976.03)},
    "metaworld_drawer_close": {"expert": 4329.34, "bc": (3247.06, 468.73), "noisebc": (4226.71, 18.90), "ccil": (4145.45, 76.23)},
}
PUBLISHED_SUCCESS: dict[str, dict[str, float]] = {"f1tenth": {"expert": 1.0, "bc": 0.319, "noisebc": 0.393, "ccil": 0.564}}
