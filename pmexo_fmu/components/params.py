"""Every FMU's parameter groups, gathered: each group is declared in its FMU's folder
(``<fmu>/params.py``; the gas and the muscle geometry, which several FMUs share, in
``shared/params.py``), and the loop table and the FMU classes read them here as ``P.<GROUP>``."""

from .gait_assessment.params import ASSESSMENT  # noqa: F401
from .gait_reference.params import REFERENCE, SCHEDULE  # noqa: F401
from .human_torque.params import HUMAN  # noqa: F401
from .knee_load.params import LOAD  # noqa: F401
from .muscle_force.params import FORCE  # noqa: F401
from .sensors.params import SENSORS  # noqa: F401
from .shared.params import GAS, GEOMETRY, Binding, Group, group, require_positive  # noqa: F401
from .sliding_mode_controller.params import CONTROLLER, MODEL, model_params, model_values  # noqa: F401
from .valve_flow.params import VALVE, VALVE_FLOW  # noqa: F401
