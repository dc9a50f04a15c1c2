"""Progress off and on a terminal (`museum_mj.lab.progress`).

Off a terminal (a pipe, `nohup`, `ray job logs`: here a StringIO) each update is one plain
line with done/total, the rate and the time left, in episodes; on a terminal it is tqdm's bar,
in episodes too (not tqdm's default "it", nor "step").
"""

from __future__ import annotations

import io
import re

from museum_mj.lab.progress import ProgressLines, progress_bar


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_each_batch_is_one_line_in_episodes():
    out = io.StringIO()
    with progress_bar(10, "sweep demo episodes", file=out, every_s=0) as bar:
        assert isinstance(bar, ProgressLines)
        for batch in (4, 4, 2):
            bar.update(batch)
    text = out.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert [line.split(": ")[1].split(" ")[0] for line in lines] == ["4/10", "8/10", "10/10"]
    assert all(" episodes/s" in line and "step" not in line for line in lines), lines
    assert re.search(r"ETA \d+ s$", lines[0]), lines[0]
    assert "done in" in lines[-1]


def test_off_a_terminal_lines_are_rate_limited_and_short_runs_stay_quiet():
    out = io.StringIO()
    with progress_bar(1000, "run", unit="step", file=out, every_s=3600) as bar:
        for _ in range(1000):
            bar.update(1)
    assert out.getvalue() == ""


def test_on_a_terminal_the_bar_counts_episodes():
    term = Terminal()
    with progress_bar(3, "sweep demo", file=term) as bar:
        assert not isinstance(bar, ProgressLines)
        bar.update(3)
    text = term.getvalue()
    assert "0/3" in text and "?episode/s" in text, text  # tqdm's first draw, before a rate
    assert "step" not in text and "it/s" not in text, text
