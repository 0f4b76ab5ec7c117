"""Every phrase file loads, every entry has both languages with the same format fields."""

import string
import tomllib

import pytest

from poppy_coach.phrases import LANGUAGES, PHRASES_DIR, PhraseBook, load_entries

FILES = sorted(PHRASES_DIR.glob("*.toml"))


def fields(template):
    return {name for _, name, _, _ in string.Formatter().parse(template) if name}


def test_there_are_phrase_files():
    assert any(p.name == "session.toml" for p in FILES)


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_file_entries_have_every_language_and_the_same_fields(path):
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    assert data
    for name, entry in data.items():
        assert set(entry) == set(LANGUAGES), f"{path.name}: {name}"
        assert len({frozenset(fields(entry[lang])) for lang in LANGUAGES}) == 1, \
            f"{path.name}: {name} uses different fields per language"


def test_all_files_merge_and_every_phrase_formats():
    entries = load_entries()
    for language in LANGUAGES:
        book = PhraseBook.load(language)
        for name in book.names():
            text = book.text(name, **{f: 7 for f in fields(entries[name][language])})
            assert text.strip() and "{" not in text


SESSION_NEEDS = ["welcome", "exercise_intro", "your_turn", "praise_1", "praise_2",
                 "encouragement_1", "patient_left", "patient_back", "sensor_lost",
                 "session_end", "session_summary", "teach_started", "teach_stopped",
                 "mute_notice", "watch_again"]


def test_session_phrases_present():
    book = PhraseBook.load("en")
    assert [n for n in SESSION_NEEDS if n not in book] == []
