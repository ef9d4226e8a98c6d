"""roboscope-gym: the RoboScope trainer's digital twin, RCM control, safety and environments.

Importing the package registers the Gymnasium environments (``RoboScope/<Task>-v0``).
"""

__version__ = "0.1.0"


def __getattr__(name):  # lazy: `import roboscope_gym.config` stays light
    if name == "envs":
        import importlib

        return importlib.import_module("roboscope_gym.envs")
    raise AttributeError(name)
