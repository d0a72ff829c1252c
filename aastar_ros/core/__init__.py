"""Planning core of aastar_ros: Adaptive Advanced A* over expansion matrices.

Pure numpy/scipy: imports neither ROS nor the robot layer. The search sees the world only through the
state- and motion-validity callables it is given.
"""

from .errors import (AAStarError, BudgetExceededError, InvalidGoalError, InvalidInputError,
                     InvalidStartError, MatrixError, MatrixFileError, PlanCanceledError, SearchExhaustedError)
from .learning import LearnedMatrix, LearningRule, contributions, plan_learned, portfolio_run
from .matrix import AdaptiveMatrix
from .persistence import load_matrix, save_matrix
from .run import PlanRun, Portfolio, plan
from .search import CONNECT, PlanResult, Progress, SearchOptions, breadth_first_search
from .shortcut import path_length, shortcut

__all__ = [
    "AAStarError", "AdaptiveMatrix", "BudgetExceededError", "CONNECT", "InvalidGoalError",
    "InvalidInputError", "InvalidStartError", "LearnedMatrix", "LearningRule", "MatrixError",
    "MatrixFileError", "PlanCanceledError", "PlanResult", "PlanRun", "Portfolio", "Progress",
    "SearchExhaustedError", "SearchOptions", "breadth_first_search", "contributions", "load_matrix",
    "path_length", "plan", "plan_learned", "portfolio_run", "save_matrix", "shortcut",
]
