"""The paper's network-size study (its third experiment): the standard policy and the hypernetwork with
Bias-HyperInit at every base size, on Cheetah-Dir and Walker.

Names: `size_<task>_<arch>_<size>` with task in cheetah_dir, walker; arch `standard` or `bias`
(hypernetwork, Bias-HyperInit); size XS, S, M, L, XL, and XXL for the standard policy only (the standard
model with about as many parameters as the XL hypernetwork). `size_<task>_bias_<size>_h<width>` (size L
and XL, width 16 or 32) are the two-layer hypernetworks the paper found not to help. Every other setting
is the task's Table 1 experiment (`experiments/mujoco.py`), so the XL runs are the Table 1 rows.

Sizes differ in parameter shapes, so each (task, arch, size) is its own compiled program; its seeds are
vmapped members of it.
"""

from __future__ import annotations

from hyperjax_experiments.mujoco import EXPERIMENTS as TABLE1
from hyperjax_experiments.mujoco import TITLES

from hyperjax.config import Config

TASKS = ("cheetah_dir", "walker")
SIZES = {"standard": ("XS", "S", "M", "L", "XL", "XXL"), "bias": ("XS", "S", "M", "L", "XL")}
TWO_LAYER = {"sizes": ("L", "XL"), "hidden": (16, 32)}
ARCH_NAMES = {"standard": "standard policy", "bias": "HN, Bias-HyperInit"}

EXPERIMENTS: dict[str, Config] = {}
for task in TASKS:
    for arch, sizes in SIZES.items():
        base = TABLE1[f"{task}_{arch}"]
        for size in sizes:
            EXPERIMENTS[f"size_{task}_{arch}_{size}"] = base.replace(
                base_size=size, description=f"size study, {TITLES[task]}: {ARCH_NAMES[arch]} at base size {size}")
    for size in TWO_LAYER["sizes"]:
        for hidden in TWO_LAYER["hidden"]:
            EXPERIMENTS[f"size_{task}_bias_{size}_h{hidden}"] = TABLE1[f"{task}_bias"].replace(
                base_size=size, hyper_hidden=hidden,
                description=f"size study, {TITLES[task]}: HN, Bias-HyperInit, base size {size}, two-layer "
                            f"hypernetwork (hidden {hidden})")
