"""RCM controllers behind one interface (`ArmController`): ``paper`` and ``closed_loop`` (default)."""

from roboscope_gym.rcm.controllers.base import ArmController, controller_names, make_controller
from roboscope_gym.rcm.controllers.closed_loop import ClosedLoopController
from roboscope_gym.rcm.controllers.paper import PaperController

DEFAULT_CONTROLLER = ClosedLoopController.name

__all__ = ["DEFAULT_CONTROLLER", "ArmController", "ClosedLoopController", "PaperController", "controller_names",
           "make_controller"]
