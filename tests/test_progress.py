"""fusionnet.progress: lines where asked (logs, tests), a bar on a terminal, quiet otherwise."""

import pytest

from fusionnet import progress
from fusionnet.progress import lightning_callbacks, track


def test_lines_mode_prints_the_count_rate_and_time_left(monkeypatch, capsys):
    monkeypatch.setenv("FUSIONNET_PROGRESS", "lines")
    monkeypatch.setattr(progress, "INTERVAL", 0.0)
    assert list(track(range(3), "fit")) == [0, 1, 2]
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3 and err[-1].startswith("fit: 3/3 frames, ") and "s left" in err[0]
    assert list(track(iter("ab"), "import", unit="file")) == ["a", "b"]  # no length: no time left
    assert capsys.readouterr().err.splitlines()[-1].startswith("import: 2 files, ")
    assert len(lightning_callbacks("densify")) == 1


def test_quiet_off_a_terminal_and_when_off(monkeypatch, capsys):
    for m in ("auto", "off"):
        monkeypatch.setenv("FUSIONNET_PROGRESS", m)
        assert list(track(range(2), "x")) == [0, 1] and lightning_callbacks("x") == []
    assert capsys.readouterr().err == ""  # pytest's stderr is no terminal
    monkeypatch.setenv("FUSIONNET_PROGRESS", "loud")
    with pytest.raises(ValueError, match="FUSIONNET_PROGRESS must be one of auto, lines, bar, off"):
        track([], "x")
