"""The Meta-World v2 task classes of ML10 as `sawyer.Family`s, each reproducing metaworld 3.1.1's
`Sawyer<Name>EnvV3`: its scene, task vector, object placement at reset, observed objects, v2 reward and
success criterion (`evaluate_state`'s `info["success"]`). Quirks of the native code are kept and named where
they matter. `FAMILIES` maps metaworld's env name to the family.

Native `reset()` runs `reset_model` twice (once itself, once through gymnasium's `MujocoEnv.reset` after
`mj_resetData`); what a family reproduces is the state after the second, which starts from the freshly reset
simulator: the hand reset, then the placement, then the kinematics that `set_state` runs.

`objects`: classes whose objects move freely; `fixtures`: classes of an articulated fixture (door, drawer,
button, window, lever) that the task moves as a whole.
"""

from hyperjax_envs.metaworld.families import fixtures, objects
from hyperjax_envs.metaworld.sawyer import Family

FAMILIES: dict[str, Family] = {f.name: f for f in objects.FAMILIES + fixtures.FAMILIES}
