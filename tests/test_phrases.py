"""Every phrase file loads, every entry has both languages with the same format fields."""

import string
import tomllib

import pytest

from poppy_coach.errors import InputError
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


# The phrases poppy_coach.session.coach asks for (its variants: praise_<n>, encourage_<n>).
SESSION_NEEDS = ["session_start", "intro_ctk", "intro_elk", "intro_rtk", "your_turn",
                 "praise_1", "praise_2", "encourage_1", "encourage_2", "replay_demo",
                 "patient_left", "welcome_back", "host_lost", "exercise_summary",
                 "session_summary", "session_stopped", "session_timeout", "session_safety",
                 "session_error", "session_shutdown", "teach_start", "teach_saved",
                 "mute_notice", "ready"]


def test_session_phrases_present():
    book = PhraseBook.load("en")
    assert [n for n in SESSION_NEEDS if n not in book] == []


@pytest.mark.parametrize("language, count, expected", [
    ("en", 1, "1 repetition"), ("en", 0, "0 repetitions"), ("en", 3, "3 repetitions"),
    ("fr", 1, "1 répétition"), ("fr", 0, "0 répétition"), ("fr", 3, "3 répétitions"),
])
def test_words_agree_with_their_number(language, count, expected):
    book = PhraseBook.load(language)
    text = book.text("exercise_summary", count=count, score=80, best=90)
    assert expected in text


def test_a_missing_field_names_the_phrase_and_the_field():
    with pytest.raises(InputError, match="phrase 'exercise_summary'.*field 'count'"):
        PhraseBook.load("en").text("exercise_summary", score=80, best=90)
