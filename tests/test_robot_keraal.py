"""Import of the KERAAL robot's demonstrations, and the motions shipped from it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from poppy_coach.paths import MOTIONS_DIR, SHARED_DATA_DIR
from poppy_coach.phrases import PhraseBook
from poppy_coach.robot import ExercisePlayer, MotionError, load_exercise, load_move
from poppy_coach.robot.connection import motor_limits, torso_config
from poppy_coach.robot.keraal_import import (DROPPED_IDS, MOTOR_NAMES, STEP, TORSO_SHIFT,
                                             import_keraal, read_keraal_move, torso_limits)
from poppy_coach.robot.motions_list import list_motions

KERAAL_POPPY = SHARED_DATA_DIR / "keraal" / "poppy"
needs_data = pytest.mark.skipif(not KERAAL_POPPY.exists(),
                                reason=f"KERAAL robot data absent ({KERAAL_POPPY})")


@needs_data
def test_moves_hold_each_motors_last_keyframe():
    raw = json.loads((KERAAL_POPPY / "mov" / "etirementLatGTRev.json").read_text())
    unlimited = {m: (-np.inf, np.inf) for m in MOTOR_NAMES.values()}
    move = read_keraal_move(KERAAL_POPPY / "mov" / "etirementLatGTRev.json", unlimited)
    keys = sorted(int(k) for k in raw if k.isdigit())
    np.testing.assert_allclose(move.times, (np.array(keys) - keys[0]) * STEP)
    for motor_id, name in MOTOR_NAMES.items():
        if name not in move.motors:
            assert all(str(motor_id) not in raw[str(k)] for k in keys)
            continue
        column = move.positions[:, move.motors.index(name)]
        last = None
        for i, k in enumerate(keys):
            value = raw[str(k)].get(str(motor_id))
            if value is not None:
                last = value
            if last is not None:
                assert column[i] == pytest.approx(last + TORSO_SHIFT.get(name, 0.0))
    assert not set(DROPPED_IDS.values()) & set(move.motors)


def test_elbows_take_poppy_torsos_zero_and_angles_its_limits(tmp_path, caplog):
    """KERAAL's elbows read 0 straight, -90 forearm forward (a Poppy Humanoid's zero); a
    Torso reads 90 and 0. Past a limit, a sample is clamped, said once at import."""
    (tmp_path / "m.json").write_text(json.dumps({
        "1": {"44": -90.0, "54": -92.6, "43": 95.0}, "2": {"44": 0.8}, "3": {"44": 1.2}}))
    with caplog.at_level("INFO", logger="poppy_coach.robot.keraal_import"):
        move = read_keraal_move(tmp_path / "m.json")
    column = {m: move.positions[:, move.motors.index(m)] for m in move.motors}
    np.testing.assert_allclose(column["l_elbow_y"], [0.0, 90.0, 90.0])
    np.testing.assert_allclose(column["r_elbow_y"], [-2.6] * 3)
    np.testing.assert_allclose(column["l_arm_z"], [90.0] * 3)
    (record,) = caplog.records
    assert record.getMessage() == ("m.json: clamped to poppy-torso's motor limits: l_arm_z "
                                   "3 samples by up to 5.0 deg, l_elbow_y 2 samples by up to "
                                   "1.2 deg")


def test_the_import_limits_are_the_dummy_robots(robot):
    assert motor_limits(torso_config()) == robot.limits
    assert set(torso_limits()) == set(MOTOR_NAMES.values())


@needs_data
def test_import_round_trip(tmp_path):
    written = import_keraal(KERAAL_POPPY, tmp_path)
    assert len(written) == len(list((KERAAL_POPPY / "mov").glob("*.json"))) + 3
    for path in (KERAAL_POPPY / "mov").glob("*.json"):
        direct = read_keraal_move(path)
        saved = load_move(path.stem, tmp_path)
        assert saved.motors == direct.motors
        np.testing.assert_allclose(saved.positions, direct.positions, atol=1e-4)
        np.testing.assert_allclose(saved.times, direct.times, atol=1e-4)
    # the exercise's timeline: moves' nb_temps plus pause steps give the file's nb_temps
    for stem, name in (("cacheTeteKine", "CTK"), ("etirementLaterauxKine", "ELK"),
                       ("rotationTroncKine", "RTK")):
        raw = json.loads((KERAAL_POPPY / "exo" / f"{stem}.json").read_text())
        ex = load_exercise(name, tmp_path)
        moves = [s.move for s in ex.steps if s.move]
        assert moves == [raw[f"fichier{i}"]["namefile"] for i in range(1, raw["nb_fichiers"] + 1)]
        steps = sum(json.loads((KERAAL_POPPY / "mov" / f"{m}.json").read_text())["nb_temps"]
                    for m in moves) + sum(s.pause for s in ex.steps if not s.move)
        assert steps == raw["nb_temps"]
        assert sum(len(s.cues) for s in ex.steps) == len(raw["description"])
    # ELK: "raise your left arm" at step 78 is the start of the third move (36+5+36+1 steps)
    elk = load_exercise("ELK", tmp_path)
    third = [s for s in elk.steps if s.move][2]
    assert third.cues[0].phrase == "raise_left_arm_straight" and third.cues[0].at == 0.0


@needs_data
def test_shipped_motions_are_the_import_of_the_keraal_data(tmp_path):
    import_keraal(KERAAL_POPPY, tmp_path)
    for path in sorted(tmp_path.glob("*.json")):
        shipped = MOTIONS_DIR / path.name
        assert shipped.exists(), f"{path.name} not shipped in motions/"
        assert json.loads(shipped.read_text()) == json.loads(path.read_text())


def test_shipped_exercises_speak_only_known_phrases():
    books = [PhraseBook.load(lang) for lang in ("en", "fr")]
    for name in ("CTK", "ELK", "RTK"):
        ex = load_exercise(name)
        assert ex.steps and ex.instructions
        for phrase in ex.phrases():  # mirrored names included
            for book in books:
                assert phrase in book, f"{name}: phrase {phrase!r} missing"
        assert ex.duration() > 20


def test_listing(tmp_path):
    rows = {(kind, name): (d, detail) for kind, name, d, detail in list_motions(MOTIONS_DIR)}
    assert {("exercise", "CTK"), ("exercise", "ELK"), ("exercise", "RTK")} <= set(rows)
    assert rows[("move", "cacheTeteBras")][0] == pytest.approx(3.6)
    (tmp_path / "broken.json").write_text("{")
    (bad,) = list_motions(tmp_path)
    assert bad[1] == "broken" and "invalid JSON" in bad[3]


def test_bad_keraal_files_name_the_fault(tmp_path):
    (tmp_path / "mov").mkdir()
    (tmp_path / "mov" / "m.json").write_text(json.dumps({"1": {"99": 3.0}}))
    with pytest.raises(MotionError, match=r"m.json: keyframe 1: unknown motor id '99'"):
        import_keraal(tmp_path, tmp_path / "out")
    (tmp_path / "mov" / "m.json").write_text(json.dumps({"1": {"41": 3.0}, "nb_temps": 1}))
    (tmp_path / "exo").mkdir()
    (tmp_path / "exo" / "xKine.json").write_text(json.dumps({
        "nb_fichiers": 1, "fichier1": {"namefile": "m", "pause": 0, "vitesse": 5},
        "description": {"0": "chante.mp3"}}))
    with pytest.raises(MotionError, match=r"xKine.json: description\['0'\]: unknown cue"):
        import_keraal(tmp_path, tmp_path / "out")
    (tmp_path / "exo" / "xKine.json").write_text(json.dumps({
        "nb_fichiers": 1, "fichier1": {"namefile": "m", "pause": 0, "vitesse": 5},
        "description": {"start": "inspire.mp3"}}))
    with pytest.raises(MotionError, match=r"xKine.json: description\['start'\]: a cue's key"):
        import_keraal(tmp_path, tmp_path / "out")


def test_shipped_moves_lie_within_the_torsos_limits(robot):
    """Every sample of every shipped move, and of its mirror (the left and right elbows'
    limits differ), is a goal the robot takes as it is."""
    moves = [row[1] for row in list_motions(MOTIONS_DIR) if row[0] == "move"]
    assert len(moves) == 15
    for name in moves:
        for move in (load_move(name), load_move(name).mirrored()):
            motors = [m for m in move.motors if m in robot.limits]
            for row in move.only(motors).positions:
                goals = dict(zip(motors, row))
                assert robot.clip(goals) == goals, name


@pytest.mark.slow
def test_every_shipped_exercise_replays_on_the_dummy_without_a_warning(robot, caplog):
    """As the coach plays them (and mirrored), 50 times faster: no clipping, no warning."""
    for name in ("CTK", "ELK", "RTK"):
        for mirror in (False, True):
            with caplog.at_level("WARNING"):
                # Fast approaches too (to the same postures): 6 s in all, not 16.
                handle = ExercisePlayer(robot, approach_speed=2000.0).play(name, 50,
                                                                           mirror=mirror)
                assert handle.wait(30) and handle.error is None
            assert not caplog.records, (name, mirror, caplog.text)
