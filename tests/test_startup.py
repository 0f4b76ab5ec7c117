"""Start-up budget: what assessing and the service's start-up import, checked on
``sys.modules`` in a fresh interpreter (never by timing). matplotlib is the report's,
scikit-learn and scipy.optimize are learning's; scipy.signal, scipy.spatial and scipy.stats
serve offline analyses, and scoring needs no scipy at all (analysis.logdomain, gmm's
triangular inverse); poppy_torso (with ikpy and sympy) is not needed to drive the robot.
``poppy-coach assess`` imports neither the link nor the robot, nor the other commands."""

import argparse
import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from poppy_coach.cli import AREA_OF
from poppy_coach.paths import MODELS_DIR

KERAAL_COPY = Path(__file__).parent / "data" / "keraal" / "G3-CTK-C-0.txt.gz"
NOT_IN_THE_SERVICE = ("matplotlib", "sklearn", "scipy", "poppy_torso", "ikpy", "sympy")
OTHER_COMMANDS = tuple(f"poppy_coach.cli.{area}" for area in set(AREA_OF.values())
                       if area != "analysis")
NOT_ON_THE_ASSESS_PATH = NOT_IN_THE_SERVICE + ("zenoh", "pypot", "poppy_coach.link",
                                               "poppy_coach.robot") + OTHER_COMMANDS


def modules_after(code: str) -> set[str]:
    """The top-level and scipy modules loaded once ``code`` ran in a new interpreter."""
    done = subprocess.run(
        [sys.executable, "-c", code + "\nimport json, sys\n"
         "print(json.dumps(sorted(m for m in sys.modules)))"],
        capture_output=True, text=True, timeout=120, check=True)
    return set(json.loads(done.stdout.splitlines()[-1]))


def loaded(modules: set[str], names: tuple[str, ...]) -> list[str]:
    return [n for n in names if n in modules]


@pytest.mark.skipif(not (MODELS_DIR / "CTK.npz").is_file(), reason="no shipped CTK model")
def test_assessing_a_recording_imports_only_what_it_needs():
    modules = modules_after(
        "from poppy_coach.cli import main\n"
        f"assert main(['assess', {str(MODELS_DIR / 'CTK.npz')!r}, {str(KERAAL_COPY)!r},"
        " '--json']) == 0")
    assert "poppy_coach.analysis.assessment" in modules  # it did assess
    assert loaded(modules, NOT_ON_THE_ASSESS_PATH) == []


@pytest.mark.skipif(not (MODELS_DIR / "CTK.npz").is_file(), reason="no shipped CTK model")
def test_the_service_start_up_imports_no_learning_report_or_torso_creature():
    # What CoachService.start imports, the robot's configuration, and a live assessor on a
    # loaded model (session.models), without opening a robot or a zenoh session.
    modules = modules_after(
        "import poppy_coach.session.service, poppy_coach.session.robot_adapter\n"
        "import poppy_coach.records, poppy_coach.voice, poppy_coach.button\n"
        "import poppy_coach.link.receiver, poppy_coach.results_publisher\n"
        "from poppy_coach.robot.connection import torso_config\n"
        "assert torso_config()['motors']\n"
        "from poppy_coach.session.models import assessor_factory\n"
        "assert assessor_factory(['CTK'], 'en')('CTK') is not None")
    assert "poppy_coach.analysis.live" in modules
    assert loaded(modules, NOT_IN_THE_SERVICE) == []


def test_learning_does_import_scikit_learn():
    """The check above can fail: the same probe sees scikit-learn once a fit needs it."""
    modules = modules_after("from poppy_coach.analysis.classifier import _fit_svm\n"
                            "import numpy as np\n"
                            "_fit_svm(np.eye(4), np.array([0, 0, 1, 1]), 2)")
    assert "sklearn" in modules


def test_each_command_is_registered_by_the_area_that_the_cli_imports_for_it():
    registered = {}
    for area in dict.fromkeys(AREA_OF.values()):
        commands = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(f"poppy_coach.cli.{area}").register(commands)
        registered.update(dict.fromkeys(commands.choices, area))
    assert registered == AREA_OF
