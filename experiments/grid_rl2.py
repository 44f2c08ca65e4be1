"""RL2 with hypernetwork policies on Grid-World (the RL2 rows of the paper's setting, SPEC 4)."""

from __future__ import annotations

from hyperjax_experiments.grid import EXPERIMENTS as _GRID

_RL2 = _GRID["grid_rl2"]

EXPERIMENTS = {
    f"grid_rl2_{init}": _RL2.replace(
        architecture="hypernetwork", init=init, lr=1e-4,
        description=f"RL2 (GRU 64) + hypernetwork (XS), {title}, lr 1e-4, 4e6 frames")
    for init, title in (("bias", "Bias-HyperInit"), ("hfi", "HFI"), ("kaiming", "naive Kaiming"),
                        ("weight", "Weight-HyperInit"), ("normc", "naive Normc"))
}
