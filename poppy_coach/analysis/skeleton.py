"""Temporary: the names analysis/features.py and analysis/model.py import from here, which
now live in ``poppy_coach.skeleton``. Those two files are being rewritten on another branch;
when it merges, their imports move to ``poppy_coach.skeleton`` and this module goes. Nothing
else may import it."""

from poppy_coach.skeleton.joints import BODY_PARTS, N_JOINTS, UPPER_BODY, Joint
from poppy_coach.skeleton.recording import Recording

__all__ = ["BODY_PARTS", "N_JOINTS", "UPPER_BODY", "Joint", "Recording"]
