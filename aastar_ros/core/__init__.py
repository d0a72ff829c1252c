"""Planning core of aastar_ros: Adaptive Advanced A* over expansion matrices.

Pure numpy/scipy: imports neither ROS nor the robot layer. The search sees the world only through the
state- and motion-validity callables it is given.
"""

from .errors import (AAStarError, BudgetExceededError, InvalidGoalError, InvalidInputError,
                     InvalidStartError, MatrixError, MatrixFileError, SearchExhaustedError)
from .learning import LearnedMatrix, LearningRule, contributions, plan_with_fallback
from .matrix import AdaptiveMatrix
from .persistence import load_matrix, save_matrix
from .search import CONNECT, PlanResult, SearchOptions, breadth_first_search, plan
from .shortcut import path_length, shortcut

__all__ = [
    "AAStarError", "AdaptiveMatrix", "BudgetExceededError", "CONNECT", "InvalidGoalError",
    "InvalidInputError", "InvalidStartError", "LearnedMatrix", "LearningRule", "MatrixError",
    "MatrixFileError", "PlanResult", "SearchExhaustedError", "SearchOptions", "breadth_first_search",
    "contributions", "load_matrix", "path_length", "plan", "plan_with_fallback", "save_matrix", "shortcut",
]
