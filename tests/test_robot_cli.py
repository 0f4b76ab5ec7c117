"""The robot commands, run in-process with --simulator dummy."""

from __future__ import annotations

import numpy as np
import pytest

from poppy_coach.cli import main
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.robot import Move, load_move, save_move

KERAAL_POPPY = SHARED_DATA_DIR / "keraal" / "poppy"


@pytest.fixture
def motions(tmp_path):
    times = np.linspace(0, 1, 26)
    save_move(Move(times, ("r_shoulder_y",), -30 * times[:, None]), "lift", tmp_path)
    return tmp_path


def test_motions_lists_durations(motions, capsys):
    assert main(["motions", "--motions-dir", str(motions)]) == 0
    out = capsys.readouterr().out
    assert "lift" in out and "1.00 s" in out


def test_play_a_move_on_the_dummy(motions, capsys):
    args = ["play", "lift", "--simulator", "dummy", "--motions-dir", str(motions)]
    assert main(args + ["--speed", "4", "--mirror", "--reverse", "--parts", "left_arm"]) == 0
    assert "played lift" in capsys.readouterr().out


def test_play_refuses_bad_input(motions, capsys):
    args = ["--simulator", "dummy", "--motions-dir", str(motions)]
    assert main(["play", "nothing"] + args) == 2
    assert "no such move" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["play", "lift", "--speed", "0"] + args)


@pytest.mark.skipif(not KERAAL_POPPY.exists(), reason=f"KERAAL robot data absent ({KERAAL_POPPY})")
@pytest.mark.slow
def test_import_keraal_then_play_an_exercise(tmp_path, capsys, monkeypatch):
    import poppy_coach.robot as robot_api
    real_open = robot_api.open_robot
    # The dummy reaches each move's first posture at once: the approaches at the robot's
    # safe 30 degrees/s took 8 of the test's 10 s and are tested in test_robot_player.
    monkeypatch.setattr(robot_api, "open_robot",
                        lambda *a, **k: real_open(*a, **{**k, "approach_speed": 2000.0}))
    assert main(["import-keraal", str(KERAAL_POPPY), "--motions-dir", str(tmp_path)]) == 0
    assert (tmp_path / "ELK.exercise.json").exists()
    capsys.readouterr()
    assert main(["play", "ELK", "--simulator", "dummy", "--speed", "20", "--lang", "fr",
                 "--motions-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Levez le bras droit bien tendu." in out and "played ELK" in out


def test_teach_on_a_still_dummy_says_nothing_moved(tmp_path, capsys):
    code = main(["teach", "still", "--simulator", "dummy", "--parts", "right_arm",
                 "--max-duration", "0.3", "--motions-dir", str(tmp_path)])
    assert code == 2
    assert "no motion recorded" in capsys.readouterr().err
    assert not (tmp_path / "still.json").exists()


def test_teach_records_what_the_hands_do(tmp_path, capsys, monkeypatch):
    import poppy_coach.robot as robot_api
    from robot_helpers import Hands, smooth_step
    opened = []
    real_open = robot_api.open_robot

    def open_and_move(*args, **kwargs):  # the therapist takes the dummy's right arm
        r = real_open(*args, **kwargs)
        hands = Hands(r, lambda t: {"r_shoulder_y": -50 * smooth_step(t, 0.5, 0.8)}, 4.0)
        hands.start()
        opened.append(hands)
        return r

    monkeypatch.setattr(robot_api, "open_robot", open_and_move)
    save_move(Move(np.arange(3) / 10, ("head_z",), np.zeros((3, 1))), "arm", tmp_path)
    code = main(["teach", "arm", "--simulator", "dummy", "--parts", "right_arm",
                 "--idle-stop", "0.5", "--motions-dir", str(tmp_path)])
    for hands in opened:
        hands.stop()
    assert code == 0 and "saved" in capsys.readouterr().out
    move = load_move("arm", tmp_path)
    assert move.positions[:, move.motors.index("r_shoulder_y")].min() < -49
    assert load_move(tmp_path / "previous" / "arm.json").motors == ("head_z",)


def test_robot_benchmark_prints_figures(motions, capsys):
    assert main(["robot-benchmark", "lift", "--simulator", "dummy", "--speed", "2",
                 "--motions-dir", str(motions)]) == 0
    out = capsys.readouterr().out
    assert "lag_ms" in out and "aligned_error_p99_deg" in out


def test_no_robot_found_says_to_add_the_simulator(monkeypatch, capsys):
    import poppy_coach.robot as robot_api
    from poppy_coach.robot import RobotError

    def no_bus(simulator, **options):
        raise RobotError("could not open the robot on port auto")
    monkeypatch.setattr(robot_api, "open_robot", no_bus)
    assert main(["play", "CTK"]) == 1
    err = capsys.readouterr().err
    assert "could not open the robot" in err and "--simulator dummy" in err
    assert main(["play", "CTK", "--simulator", "dummy"]) == 1
    assert "--simulator dummy" not in capsys.readouterr().err  # already on the simulator


def test_body_part_choices_are_read_only_when_needed():
    """--parts lists the robot's own parts (robot.parts.PARTS), yet building the parser does
    not import the robot package: every command would pay for it."""
    import subprocess
    import sys

    code = ("import sys; from poppy_coach.cli import build_parser; p = build_parser(); "
            "assert 'poppy_coach.robot' not in sys.modules, 'imported'; "
            "a = p.parse_args(['play', 'CTK', '--parts', 'left_arm', 'head']); "
            "from poppy_coach.robot.parts import PARTS; "
            "assert a.parts == ['left_arm', 'head'] and set(a.parts) <= set(PARTS)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
