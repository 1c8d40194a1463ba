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
    assert [type(c).__name__ for c in lightning_callbacks("densify")] == ["Stop", "Lines"]


def test_quiet_off_a_terminal_and_when_off(monkeypatch, capsys):
    for m in ("auto", "off"):
        monkeypatch.setenv("FUSIONNET_PROGRESS", m)
        assert list(track(range(2), "x")) == [0, 1] and [type(c).__name__ for c in lightning_callbacks("x")] == ["Stop"]
    assert capsys.readouterr().err == ""  # pytest's stderr is no terminal
    monkeypatch.setenv("FUSIONNET_PROGRESS", "loud")
    with pytest.raises(ValueError, match="FUSIONNET_PROGRESS must be one of auto, lines, bar, off"):
        track([], "x")


def test_lightning_lines_count_epochs(monkeypatch, capsys):
    import lightning as L
    import torch

    monkeypatch.setenv("FUSIONNET_PROGRESS", "lines")
    monkeypatch.setattr(progress, "INTERVAL", 0.0)

    class Tiny(L.LightningModule):
        def __init__(self):
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1))

        def training_step(self, batch, i):
            return (self.w - batch[0]).pow(2).mean()

        def configure_optimizers(self):
            return torch.optim.SGD(self.parameters(), lr=0.1)

    data = torch.utils.data.DataLoader(torch.utils.data.TensorDataset(torch.ones(4, 1)), batch_size=2)
    trainer = L.Trainer(max_epochs=2, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, callbacks=lightning_callbacks("train head"))  # fmt: skip
    trainer.fit(Tiny(), data)
    err = capsys.readouterr().err
    assert "train head: 1/2 epochs, " in err and "train head: 2/2 epochs, " in err
