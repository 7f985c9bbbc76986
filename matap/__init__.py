"""matap: the Multi-Agent Task Assignment Problem of automated data centers.

The public API (README, "From Python"): :func:`load` an instance or build one with
:class:`InstanceBuilder`, :func:`solve` it with any registered or plug-in method
(:mod:`matap.methods`), :func:`evaluate` a plan (the single judge; :meth:`Schedule.to_frame`
gives a pandas table), :func:`gantt` draws plans as a matplotlib Figure.

The core objects: :class:`Instance` (read-only arrays), :class:`Plan`, :class:`Schedule`, the MDP
:class:`State`, :class:`Result` (what every method returns), the words :class:`Objective` and
:class:`Status`. Heavy dependencies (OR-Tools, PuLP, torch, matplotlib) load only when used.
"""

from . import _startup  # noqa: F401  first: Ctrl-C while the command starts (issue 14)
from .api import evaluate, gantt, load, solve
from .builder import InstanceBuilder
from .enums import Objective, Status
from .errors import FormatError, MatapInputError, OptionError
from .instance import Instance
from .mdp import DeadEnd, InfeasibleInstance, State
from .plan import Plan, Schedule
from .result import Result

__version__ = "0.1.0"

__all__ = [
    "DeadEnd",
    "FormatError",
    "InfeasibleInstance",
    "Instance",
    "InstanceBuilder",
    "MatapInputError",
    "Objective",
    "OptionError",
    "Plan",
    "Result",
    "Schedule",
    "State",
    "Status",
    "__version__",
    "evaluate",
    "gantt",
    "load",
    "solve",
]
