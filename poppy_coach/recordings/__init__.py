"""Readers and writers of skeleton recordings; every format gives one ``Recording``."""

from poppy_coach.recordings.detect import read_recording

__all__ = ["read_recording"]
