"""What the tests share: data paths, markers, Hypothesis profiles, models fitted once.

Markers (registered in pytest.ini):
- ``needs_data``: needs the real recordings in ``SHARED_DATA_DIR`` (POPPY_COACH_SHARED);
  skipped, saying where they were looked for, when that folder is absent.
- ``slow``: takes seconds (fits on the full data, processes, real-time sessions);
  ``pytest -m "not slow"`` is the quick loop while working.
- ``hardware``: needs the real robot or button; skipped unless POPPY_COACH_HARDWARE=1.

The suite runs in one xdist worker per core (pytest.ini); with ``-s``, whose figures a
worker's output would not show, it runs in this process.

Hypothesis profiles: "ci" (the default: bounded examples, derandomized, so a run on a
fresh machine is reproducible and takes the same time) and "thorough" (many more
examples); choose with HYPOTHESIS_PROFILE=thorough.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from poppy_coach.paths import SHARED_DATA_DIR

TESTS_DIR = Path(__file__).parent
DATA_DIR = TESTS_DIR / "data"  # small copies of real recordings, always there
KERAAL_COPIES = DATA_DIR / "keraal"
KERAAL = SHARED_DATA_DIR / "keraal"
KIMORE = SHARED_DATA_DIR / "kimore"
UIPRMD = SHARED_DATA_DIR / "uiprmd"

settings.register_profile("ci", max_examples=50, deadline=None, derandomize=True,
                          print_blob=True, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", max_examples=1000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.hookimpl(tryfirst=True)  # before xdist's own, which starts the workers
def pytest_cmdline_main(config: pytest.Config) -> None:
    if config.option.capture == "no" and getattr(config.option, "numprocesses", None):
        config.option.numprocesses = 0


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    no_data = pytest.mark.skip(reason=f"the real recordings are not in {SHARED_DATA_DIR} "
                                      f"(set POPPY_COACH_SHARED)")
    no_hardware = pytest.mark.skip(reason="needs the robot or the button (set "
                                          "POPPY_COACH_HARDWARE=1 on the robot)")
    for item in items:
        if "needs_data" in item.keywords and not SHARED_DATA_DIR.is_dir():
            item.add_marker(no_data)
        if "hardware" in item.keywords and os.environ.get("POPPY_COACH_HARDWARE") != "1":
            item.add_marker(no_hardware)


@pytest.fixture
def robot():
    """A dummy robot (pypot's simulator), quick to approach and to sample, closed after."""
    from poppy_coach.robot import open_robot
    r = open_robot("dummy", monitor_period=0.05, approach_speed=200.0, rate=100.0)
    yield r
    r.close()


@pytest.fixture(scope="session")
def small_ctk_fit():
    """The CTK model learned from the copies in tests/data (3 correct, 4 erroneous
    recordings, 4 components), fitted once per session: ((model, fit report), correct,
    errors). Tests must not modify it."""
    from poppy_coach.analysis.model import ExerciseModel
    from poppy_coach.recordings import read_recording

    correct = [read_recording(KERAAL_COPIES / f"G3-CTK-C-{i}.txt.gz") for i in range(3)]
    errors = [(read_recording(KERAAL_COPIES / f"G3-CTK-E1B{b}-{i}.txt.gz"), "E1", part)
              for b, part in ((1, "left_arm"), (2, "right_arm")) for i in (0, 1)]
    return ExerciseModel.fit_report("CTK", correct, errors, n_components=4), correct, errors


@pytest.fixture(scope="session")
def small_ctk_model_file(small_ctk_fit, tmp_path_factory) -> Path:
    """``small_ctk_fit``'s model saved once in a session folder."""
    path = tmp_path_factory.mktemp("models") / "CTK.npz"
    small_ctk_fit[0][0].save(path)
    return path
