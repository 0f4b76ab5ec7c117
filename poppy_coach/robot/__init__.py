"""The robot's motors through pypot: open, teach, replay, exercises, safety.

Public entry points (see docs/robot.md):

- :func:`open_robot` -> :class:`Robot` (real Poppy Torso or pypot's dummy simulator)
- :class:`Teacher` (kinaesthetic recording) -> :class:`Move`
- :class:`MovePlayer`, :class:`ExercisePlayer` -> :class:`PlayHandle`
- :class:`SafetyMonitor` (started by :func:`open_robot`)

pypot is imported lazily (inside :func:`open_robot`), so that formats and transforms load
without it.
"""

from poppy_coach.robot.exercise import Exercise, ExercisePlayer, load_exercise, save_exercise
from poppy_coach.robot.moves import Move, MotionError, load_move, save_move
from poppy_coach.robot.parts import PARTS, motors_of
from poppy_coach.robot.player import MovePlayer, PlayHandle
from poppy_coach.robot.robot import GoalRefused, Robot, RobotBusy, RobotError
from poppy_coach.robot.connection import open_robot
from poppy_coach.robot.safety import SafetyMonitor
from poppy_coach.robot.teach import Teacher

__all__ = [
    "Exercise", "ExercisePlayer", "Move", "MotionError", "MovePlayer", "PARTS", "PlayHandle",
    "GoalRefused", "Robot", "RobotBusy", "RobotError", "SafetyMonitor", "Teacher", "load_exercise",
    "load_move",
    "motors_of", "open_robot", "save_exercise", "save_move",
]
