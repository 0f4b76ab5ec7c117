"""Where the project's shipped files live (models, motions) and where the test data is."""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
PROJECT_DIR = PACKAGE_DIR.parent
DATA_DIR = PACKAGE_DIR / "data"
MODELS_DIR = PROJECT_DIR / "models"
MOTIONS_DIR = PROJECT_DIR / "motions"
# The real recordings (KERAAL, KIMORE) beside the repository; POPPY_COACH_SHARED overrides.
SHARED_DATA_DIR = Path(os.environ.get("POPPY_COACH_SHARED", PROJECT_DIR.parent / "shared" / "data"))
