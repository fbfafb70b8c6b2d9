"""Paths into the `envpool-assets-mujoco-large` wheel (LEAP hands, MyoDM/GRAB motions, object meshes).

We depend on the wheel and read its files in place; none of them is copied into this repository.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path


class MissingAssetsError(RuntimeError):
    pass


@cache
def wheel_root() -> Path:
    try:
        import envpool_assets_mujoco_large
    except ImportError as error:  # pragma: no cover - the wheel is a hard dependency
        raise MissingAssetsError(
            "the PyPI wheel 'envpool-assets-mujoco-large' is not installed; run ./setup.sh "
            "or `pip install envpool-assets-mujoco-large`"
        ) from error
    return Path(envpool_assets_mujoco_large.__file__).parent


def myosuite_root() -> Path:
    return wheel_root() / "mujoco" / "myosuite" / "assets" / "myosuite"


def myodm_clip_dir() -> Path:
    return myosuite_root() / "envs" / "myo" / "myodm" / "data"


def myohand_object_model(object_name: str) -> Path:
    return myosuite_root() / "envs" / "myo" / "assets" / "hand" / f"myohand_object_{object_name}.xml"


def object_sim_dir(object_name: str) -> Path:
    return myosuite_root() / "simhive" / "object_sim" / object_name


def leap_hand_dir() -> Path:
    return wheel_root() / "mujoco" / "playground" / "assets" / "mujoco_menagerie" / "leap_hand"
