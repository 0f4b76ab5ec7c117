"""The advice dictionary: one patient-friendly sentence per exercise, error and body part.

Kept in ``poppy_coach/data/advice.toml`` as tables ``[EXERCISE.ERROR.body_part]`` with an
``en`` and an ``fr`` sentence each; checked when loaded (an entry missing a language is an
error naming the file and key).
"""

from __future__ import annotations

import tomllib
from functools import lru_cache
from pathlib import Path

from poppy_coach.errors import InputError
from poppy_coach.paths import DATA_DIR

ADVICE_FILE = DATA_DIR / "advice.toml"
LANGUAGES = ("en", "fr")


class AdviceBook:
    """Sentences keyed by (exercise, error, body_part, language)."""

    def __init__(self, entries: dict[tuple[str, str, str], dict[str, str]]):
        self._entries = entries

    @classmethod
    def load(cls, path: str | Path = ADVICE_FILE) -> "AdviceBook":
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise InputError(path, "no such file") from None
        except tomllib.TOMLDecodeError as e:
            raise InputError(path, f"invalid TOML: {e}") from None
        entries = {}
        for exercise, errors in data.items():
            for error, parts in (errors.items() if isinstance(errors, dict) else []):
                for part, entry in (parts.items() if isinstance(parts, dict) else []):
                    key = f"{exercise}.{error}.{part}"
                    if not isinstance(entry, dict) or any(
                            not isinstance(entry.get(lang), str) or not entry[lang].strip()
                            for lang in LANGUAGES):
                        raise InputError(path, f"needs a sentence for each of "
                                               f"{', '.join(LANGUAGES)}", where=f"key {key!r}")
                    entries[(exercise, error, part)] = {lang: entry[lang] for lang in LANGUAGES}
        return cls(entries)

    def keys(self) -> list[tuple[str, str, str]]:
        return sorted(self._entries)

    def sentence(self, exercise: str, error: str, body_part: str,
                 language: str = "en") -> str | None:
        """The advice, or None when the dictionary has none for this case."""
        if language not in LANGUAGES:
            raise InputError(None, f"language {language!r} not supported "
                                   f"(choose one of {', '.join(LANGUAGES)})")
        entry = self._entries.get((exercise, error, body_part))
        return None if entry is None else entry[language]


@lru_cache(maxsize=1)
def default_advice() -> AdviceBook:
    """The package's advice dictionary, loaded once."""
    return AdviceBook.load()
