"""Progress of long commands: a bar redrawn on a terminal, a log line every so often else."""

import io
import logging

from poppy_coach.cli.progress import Progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_on_a_terminal_the_bar_is_redrawn_in_place_and_removed(caplog):
    screen, clock = Terminal(), Clock()
    with caplog.at_level(logging.INFO), Progress("learn", 4, stream=screen,
                                                  clock=clock) as progress:
        for n in range(4):
            clock.now = 3.0 * n
            progress.step(f"reading file {n}")
    text = screen.getvalue()
    draws = text.split("\r")
    assert "[" + "." * 24 + "] learn: 1/4 reading file 0 (0 s)" in draws
    assert any(d.startswith("[" + "#" * 18 + "......] learn: 4/4 reading file 3 (9 s)")
               for d in draws)
    assert "\n" not in text and text.endswith("\r") and draws[-2].strip() == ""
    assert not caplog.records  # the bar, not the log


def test_elsewhere_progress_is_logged_at_most_every_so_often(caplog):
    pipe, clock = io.StringIO(), Clock()
    progress = Progress("evaluate", 30, stream=pipe, every=10.0, clock=clock)
    with caplog.at_level(logging.INFO, logger="poppy_coach.progress"):
        for n in range(30):
            clock.now = 1.5 * n
            progress.step(f"reading {n}")
    assert pipe.getvalue() == ""
    lines = [r.getMessage() for r in caplog.records]
    assert lines == ["evaluate: 8/30 reading 7 (10 s so far)",
                     "evaluate: 15/30 reading 14 (21 s so far)",
                     "evaluate: 22/30 reading 21 (32 s so far)",
                     "evaluate: 29/30 reading 28 (42 s so far)"]


def test_a_total_set_late_counts_and_more_steps_raise_it():
    screen = Terminal()
    progress = Progress("learn", stream=screen, clock=Clock())
    progress.total = 2
    for name in "abc":
        progress.step(name)
    assert "learn: 2/2 b" in screen.getvalue() and "learn: 3/3 c" in screen.getvalue()


def test_a_log_line_during_the_bar_starts_on_a_clean_line():
    screen = Terminal()
    handler = logging.StreamHandler(screen)
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        with Progress("learn", 2, stream=screen, clock=Clock()) as progress:
            progress.step("reading a")
            logging.getLogger("poppy_coach.test").warning("a warning")
            progress.step("reading b")
        logging.getLogger("poppy_coach.test").warning("after")
    finally:
        root.removeHandler(handler)
    text = screen.getvalue()
    # the bar is wiped (spaces, then a carriage return) before the warning is written
    bar = "[........................] learn: 1/2 reading a (0 s)"
    assert "reading a (0 s)\r" + " " * len(bar) + "\ra warning\n" in text
    assert text.endswith("after\n") and "learn: 2/2 reading b" in text
    assert handler.filters == []
