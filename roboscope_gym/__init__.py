"""roboscope-gym: the RoboScope trainer's digital twin, RCM control, safety and environments.

Importing the package registers the Gymnasium environments (``RoboScope/<Task>-v<N>``, every task
folder's spec: `roboscope_gym.tasks`), as gym-aloha does, so ``import roboscope_gym;
gym.make("RoboScope/PegTransfer-v1")`` works, and so does
``gym.make("roboscope_gym:RoboScope/PegTransfer-v1")`` with no import at all. Registration is
cheap: the environments, MuJoCo and the compiled kernels load on the first `gym.make`.
"""

import os as _os

from roboscope_gym.display import display_available

__version__ = "0.1.0"


# MuJoCo picks its OpenGL platform when it is first imported: on Linux with no display, offscreen
# rendering needs EGL (Mesa runs it on the CPU). A MUJOCO_GL the user set wins.
if "MUJOCO_GL" not in _os.environ and not display_available():
    _os.environ["MUJOCO_GL"] = "egl"

# Mesa's CPU rasterizer (llvmpipe) starts worker threads with its first context, and threads do not
# survive fork(): a process forked after its parent rendered (Gymnasium's AsyncVectorEnv and SB3's
# SubprocVecEnv fork by default on Linux) then hangs in its first render. With LP_NUM_THREADS=0
# llvmpipe rasterizes in the calling thread, which is fork-safe; on a 2-core machine it gave the
# same frame rate (the other core runs the simulation or a second worker). Ignored by GPU drivers.
# Set it yourself to let llvmpipe use more threads (then vector envs must use context="spawn").
_os.environ.setdefault("LP_NUM_THREADS", "0")


# registration last: the settings above must be in place before anything imports MuJoCo
from roboscope_gym.tasks import ENV_IDS  # noqa: E402

__all__ = ["ENV_IDS", "__version__", "display_available"]


def __getattr__(name):  # lazy: the environments load on first use, not on `import roboscope_gym`
    if name == "envs":
        import importlib

        return importlib.import_module("roboscope_gym.envs")
    raise AttributeError(f"module 'roboscope_gym' has no attribute {name!r}")
