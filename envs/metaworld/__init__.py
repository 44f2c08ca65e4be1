"""Meta-World tasks: ML1 Pick-Place on MJX (`pick_place`) and native Meta-World as its reference (`native`).

`native` shims the installed `metaworld` package (installed by `make metaworld`, `--no-deps`) for
MuJoCo 4; `scene` builds the MJX scene from that package's assets; `tasks` reproduces ML1's task
variations without importing it.
"""
