"""The phrase dictionary: every sentence the robot speaks, in French and English.

Sentences live in TOML data files under ``poppy_coach/data/phrases/`` (one file per area:
exercise cues, session talk), each entry a table with one string per language:

    [raise_right_arm_straight]
    en = "Raise your right arm, straight."
    fr = "Levez le bras droit, tendu."

Strings may hold ``{fields}`` filled in by ``text(name, **fields)``, and a word that agrees
with a number as ``{field:singular/plural}`` ("{count} {count:repetition/repetitions}"):
one is singular in English, zero and one in French. All files are merged; a name defined
twice, or an entry missing a language, is an error naming the file and key.
"""

from __future__ import annotations

import string
import tomllib
from pathlib import Path

from poppy_coach.errors import InputError
from poppy_coach.paths import DATA_DIR

LANGUAGES = ("en", "fr")
PHRASES_DIR = DATA_DIR / "phrases"
_SINGULAR = {"en": lambda n: abs(n) == 1, "fr": lambda n: abs(n) < 2}


class _AgreeingFormatter(string.Formatter):
    """str.format, plus ``{n:singular/plural}`` choosing the word that agrees with n."""

    def __init__(self, language: str):
        self._singular = _SINGULAR[language]

    def format_field(self, value: object, format_spec: str) -> str:
        if "/" in format_spec and isinstance(value, (int, float)):
            singular, plural = format_spec.split("/", 1)
            return singular if self._singular(value) else plural
        return super().format_field(value, format_spec)


class PhraseBook:
    """Sentences by name for one language."""

    def __init__(self, entries: dict[str, dict[str, str]], language: str):
        if language not in LANGUAGES:
            raise InputError(None, f"language {language!r} not supported "
                                   f"(choose one of {', '.join(LANGUAGES)})")
        self.language = language
        self._entries = entries
        self._formatter = _AgreeingFormatter(language)

    @classmethod
    def load(cls, language: str = "en", directory: Path = PHRASES_DIR) -> "PhraseBook":
        return cls(load_entries(directory), language)

    def __contains__(self, name: str) -> bool:
        return name in self._entries

    def names(self) -> list[str]:
        """Every phrase name, sorted."""
        return sorted(self._entries)

    def text(self, name: str, /, **fields: object) -> str:
        """The sentence ``name`` with its ``{fields}`` filled in."""
        try:
            template = self._entries[name][self.language]
        except KeyError:
            raise InputError(None, f"no phrase named {name!r}") from None
        try:
            return self._formatter.format(template, **fields)
        except KeyError as e:
            raise InputError(None, f"needs the field {e.args[0]!r} (given: "
                                   f"{', '.join(fields) or 'none'})",
                             where=f"phrase {name!r} ({self.language})") from None


def load_entries(directory: Path = PHRASES_DIR) -> dict[str, dict[str, str]]:
    """All phrase entries of the TOML files in ``directory``, checked."""
    entries: dict[str, dict[str, str]] = {}
    origin: dict[str, Path] = {}
    for path in sorted(Path(directory).glob("*.toml")):
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as e:
            raise InputError(path, f"invalid TOML: {e}") from None
        for name, entry in data.items():
            if name in entries:
                raise InputError(path, f"phrase defined twice (also in {origin[name]})",
                                 where=f"key {name!r}")
            if not isinstance(entry, dict) or any(
                    not isinstance(entry.get(lang), str) or not entry[lang].strip()
                    for lang in LANGUAGES):
                raise InputError(path, f"needs a sentence for each of {', '.join(LANGUAGES)}",
                                 where=f"key {name!r}")
            entries[name] = {lang: entry[lang] for lang in LANGUAGES}
            origin[name] = path
    return entries
