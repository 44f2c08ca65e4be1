"""Copy the Meta-World package into `.whl/mwslim/metaworld/` for the GPU machine: its code, and the scene files the
MJX tasks load.

The device machine has no metaworld and reaches no registry; `benchmarks/device_setup.sh` copies `.whl/mwslim/metaworld`
into its site folder, where `scene.scene_path` finds the scenes and native Meta-World (`envs/metaworld/host.py`)
imports (its own needs, gymnasium and scipy, are there). The whole assets folder (39 MB) and the wheels (33 MB)
would exceed a run's 64 MiB carry, so this copies the package's Python files (under 1 MB) and only what the
scenes of ML1 Pick-Place and ML10's fifteen classes read: every MJCF under `sawyer_xyz/`, `objects/` and `scene/` (the
includes), and each mesh and texture file those scenes name. Each copied scene is then loaded from the copy.

    make metaworld && .venv/bin/python benchmarks/metaworld_assets.py      # after ../shared/device/wheels.sh
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

import mujoco


def scene_names() -> list[str]:
    from hyperjax_envs.metaworld.families import FAMILIES
    from hyperjax_envs.metaworld.scene import SCENE

    return sorted({SCENE.split("/", 1)[1], *(f.scene for f in FAMILIES.values())})


def needed_files(assets: Path, scenes: list[str]) -> set[Path]:
    """Relative paths under `assets` of the include MJCFs and of every mesh / texture file the scenes name."""
    files = {p.relative_to(assets) for sub in ("sawyer_xyz", "objects", "scene") for p in (assets / sub).rglob("*.xml")}
    for name in scenes:
        xml = assets / "sawyer_xyz" / name
        spec = mujoco.MjSpec.from_file(str(xml))
        for items, folder in ((spec.meshes, spec.meshdir), (spec.textures, spec.texturedir),
                              (spec.hfields, spec.meshdir), (spec.skins, spec.meshdir)):
            for item in items:
                if not getattr(item, "file", ""):
                    continue
                path = (xml.parent / folder / item.file).resolve()
                files.add(path.relative_to(assets.resolve()))
    return files


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=".whl/mwslim", help="folder that receives metaworld/...")
    args = p.parse_args(argv)
    from hyperjax_envs.metaworld.scene import scene_path

    try:
        assets = Path(scene_path(""))
    except ImportError as e:
        print(e, file=sys.stderr)
        return 2
    scenes = scene_names()
    files = needed_files(assets, scenes)
    package, root = assets.parent, Path(args.out) / "metaworld"
    code = sorted(p.relative_to(package) for p in package.rglob("*") if p.suffix == ".py" or p.name == "py.typed")
    for rel in code:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(package / rel, root / rel)
    dest = root / "assets"
    for rel in sorted(files):
        (dest / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(assets / rel, dest / rel)
    for name in scenes:  # every scene must load from the copy alone
        mujoco.MjModel.from_xml_path(str(dest / "sawyer_xyz" / name))
    size = sum(os.path.getsize(dest / rel) for rel in files)
    print(f"{len(code)} code files and {len(files)} scene files ({size / 2**20:.1f} MiB) for {len(scenes)} scenes "
          f"-> {root}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
