"""Temporary: analysis/features.py imports ``quaternion`` from here; it now lives in
``poppy_coach.skeleton.quaternion``. features.py is being rewritten on another branch; when
it merges, its import moves there and this module goes. Nothing else may import it."""

from poppy_coach.skeleton.quaternion import make_sign_continuous

__all__ = ["make_sign_continuous"]
