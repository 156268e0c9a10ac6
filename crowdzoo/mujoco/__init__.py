"""crowdzoo's MuJoCo backend: a differential-drive robot on wheel servos among kinematic pedestrians.

- `MujocoWorld` (`crowdzoo.mujoco.world`): the batched crowd world with MuJoCo robot physics and contact
  collisions; what ``crowdzoo.parallel_env(backend="mujoco")`` and ``crowdzoo.vector_env(..., backend="mujoco")``
  run on.
- `MujocoCrowdSim`, `StepResult` (`crowdzoo.mujoco.sim`): one robot's physics for one env.
- `build_scene`, `import_mujoco` (`crowdzoo.mujoco.scene`): the MJCF scene of an episode.
- `MujocoCrowdSim.render`: offscreen frames (``crowdzoo eval --backend mujoco --video``, through
  `crowdzoo.eval.recorders.MujocoFrames`).
- `crowdzoo.mujoco.constants`: MJCF names and the robot's physical parameters.

Importing this package does not import mujoco; the names above load on first use, and using them without the
extra raises ImportError with ``pip install "crowdzoo[mujoco]"``.
"""

from __future__ import annotations

import importlib

__all__ = ["MujocoWorld", "MujocoCrowdSim", "StepResult", "build_scene", "import_mujoco"]

_WHERE = {
    "MujocoWorld": "crowdzoo.mujoco.world",
    "MujocoCrowdSim": "crowdzoo.mujoco.sim",
    "StepResult": "crowdzoo.mujoco.sim",
    "build_scene": "crowdzoo.mujoco.scene",
    "import_mujoco": "crowdzoo.mujoco.scene",
}


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'crowdzoo.mujoco' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
