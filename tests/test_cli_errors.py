"""A user error at the command line is one line on stderr and exit status 2; a traceback only with
HYDRA_FULL_ERROR=1."""

import os
import subprocess
import sys

import pytest

BIN = os.path.dirname(sys.executable)


def _run(*args, env=None):
    return subprocess.run([os.path.join(BIN, args[0]), *args[1:]], capture_output=True, text=True, timeout=120, env=env)


@pytest.mark.parametrize(
    "cmd, needle",
    [
        (("fusionnet-eval", "data=sequence", "data.path=/nonexistent/seq", "hydra.run.dir=/tmp/fn_err"), "manifest"),
        (("fusionnet-simulate", "scenario=1.9", "out=/tmp/fn_err_sim", "hydra.run.dir=/tmp/fn_err"), "scenario"),
        (("fusionnet-eval", "threads=two", "hydra.run.dir=/tmp/fn_err"), "threads must be"),
        (
            (
                "fusionnet-densify",
                "data=sequence",
                "data.path=/nonexistent",
                "out=/tmp/fn_err_d",
                "threads=0",
                "hydra.run.dir=/tmp/fn_err",
            ),
            "threads must be",
        ),  # fmt: skip
    ],
)
def test_user_error_is_one_line(cmd, needle):
    res = _run(*cmd)
    assert res.returncode == 2, res.stderr[-2000:]
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"{cmd[0]}: error:") and needle in lines[0], res.stderr
    full = _run(*cmd, env={**os.environ, "HYDRA_FULL_ERROR": "1"})
    assert full.returncode != 0 and "Traceback" in full.stderr


def test_machine_faults_and_interrupts_are_one_line(capsys):
    import errno

    from fusionnet.cli.errors import run_reporting_user_errors

    def full_disk():
        raise OSError(errno.ENOSPC, "No space left on device", "/data/out/x.npz")

    def interrupted():
        raise KeyboardInterrupt

    for fn, status, line in ((full_disk, 1, "prog: error: /data/out/x.npz: No space left on device"),
                             (interrupted, 130, "prog: interrupted")):  # fmt: skip
        with pytest.raises(SystemExit) as e:
            run_reporting_user_errors("prog", fn)
        assert e.value.code == status
        assert capsys.readouterr().err.strip() == line

    def bug():
        raise OSError(errno.EBADF, "Bad file descriptor")

    with pytest.raises(OSError):  # not a machine fault: a bug keeps its traceback
        run_reporting_user_errors("prog", bug)


@pytest.mark.parametrize(
    "config, overrides, needle",
    [
        ("eval", ["densifer=gp"], "densifer: no such setting (did you mean 'densifier'?)"),
        ("eval", ["method=[lidar,imgae]"], "no option 'imgae'"),
        ("eval", ["eval.figures=maybe"], "eval.figures must be true or false"),
        ("train", ["trainer.max_epochs=abc"], "trainer.max_epochs must be a number"),
        ("densify", ["densifier=gpp", "out=/tmp/x"], "did you mean 'gp'?"),
        # a GP part chosen by its nested group, or one of its settings, after a valid densifier=gp:
        # the message names the part (not the valid densifier=gp before it)
        ("eval", ["densifier=gp", "densifier/likelihood=cauchy"], "densifier/likelihood: no option 'cauchy'; known"),
        ("eval", ["densifier=gp", "densifier/mean=fill"], "(did you mean 'fill_dct'?)"),
        (
            "eval",
            ["densifier=gp", "densifier.likelihod.noise_std=1"],
            "densifier.likelihod: no such setting (did you mean 'likelihood'?)",
        ),
        ("eval", ["densifier=gp", "densifier.mean.prior.s=0"], "densifier.mean.prior: no such setting"),
        (
            "eval",
            ["densifier=gp", "densifier.likelihood.noise_std=abc"],
            "densifier.likelihood.noise_std must be a number (default 0.06)",
        ),
    ],
)
def test_overrides_are_checked_before_any_work(config, overrides, needle):
    from fusionnet.cli.errors import override_error

    assert needle in override_error(config, overrides)
    good = [o for o in overrides if o.startswith("out=") or o == "densifier=gp"]
    assert override_error(config, good) is None


def test_a_setting_a_constructor_refuses_is_named_by_its_config_key():
    res = _run("fusionnet-eval", "densifier=gp", "densifier.variance_factors.scale=-1", "data.scenarios=[4]",
               "hydra.run.dir=/tmp/fn_err_cal")  # fmt: skip
    assert res.returncode == 2, res.stderr[-2000:]
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert lines == [
        "fusionnet-eval: error: densifier.variance_factors: scale must be a number > 0 and <= 1e+06, got -1"
    ]


def test_a_bad_override_is_one_line_and_no_run_folder(tmp_path):
    res = _run("fusionnet-eval", "densifer=gp", f"hydra.run.dir={tmp_path / 'h'}")
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2 and len(lines) == 1 and "did you mean 'densifier'?" in lines[0], res.stderr
    assert not (tmp_path / "h").exists()  # nothing started, no output folder


def test_a_run_that_fails_before_any_result_leaves_no_folder(tmp_path):
    run_dir = tmp_path / "run"
    res = _run("fusionnet-eval", "data=sequence", "data.path=/nonexistent/seq", f"hydra.run.dir={run_dir}")
    assert res.returncode == 2 and "manifest" in res.stderr
    assert not run_dir.exists()


@pytest.mark.slow
@pytest.mark.parametrize(
    "cmd, after",
    [
        (("fusionnet-eval", "experiment=quick"), 1.0),
        (("fusionnet-train",), 1.0),
        (("fusionnet-simulate", "scenario=1", "out={tmp}/sim"), 1.0),
        (("fusionnet-eval", "experiment=quick"), 20.0),
    ],
)
def test_ctrl_c_at_any_moment_is_one_line_and_exit_130(tmp_path, cmd, after):
    """Also while torch and Hydra are still being imported (fusionnet.cli.entry)."""
    import signal
    import time

    args = [a.format(tmp=tmp_path) for a in cmd] + [f"hydra.run.dir={tmp_path}/run"]

    def default_sigint():  # a shell's background job inherits SIGINT ignored; a terminal's does not
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    def cpu_seconds(pid: int) -> float:
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    p = subprocess.Popen([os.path.join(BIN, args[0]), *args[1:]], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, preexec_fn=default_sigint)  # fmt: skip
    start = time.time()
    # at `after` s, and past the interpreter's own start (0.3 s of its CPU): before Python has set its
    # handler no program can catch SIGINT, and on a loaded machine that start can take over a second
    while time.time() - start < after or (p.poll() is None and cpu_seconds(p.pid) < 0.3):
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    tail = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("INFO:")]
    assert p.returncode == 130 and tail == [f"{cmd[0]}: interrupted"], err[-2000:]


def test_a_missing_sample_from_an_installed_package_says_what_to_set(monkeypatch, tmp_path):
    from fusionnet import config
    from fusionnet.cli.errors import user_message

    monkeypatch.delenv("FUSIONNET_DATA", raising=False)
    monkeypatch.setattr(config, "SOURCE_TREE", False)
    monkeypatch.chdir(tmp_path)  # a wheel looks for ./data
    e = FileNotFoundError(f"not found: {tmp_path / 'data' / 'kitti_object_3frames'}")
    assert user_message(e).endswith("set FUSIONNET_DATA to the data/ folder of a fusionnet checkout)")
    monkeypatch.setenv("FUSIONNET_DATA", str(tmp_path / "elsewhere"))
    assert "FUSIONNET_DATA" not in user_message(FileNotFoundError("not found: /x/kitti"))


def test_ctrl_c_inside_lightning_stays_a_keyboard_interrupt():
    """Lightning turns Ctrl-C in fit / predict into sys.exit(1); the commands turn it back (exit 130)."""
    import signal

    import lightning as L
    import torch

    from fusionnet.cli.quiet import interruptible

    class Stop(L.LightningModule):
        def __init__(self):
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1))

        def training_step(self, batch, i):
            raise KeyboardInterrupt  # what Ctrl-C raises mid-epoch

        def configure_optimizers(self):
            return torch.optim.SGD(self.parameters(), lr=0.1)

    data = torch.utils.data.DataLoader(torch.utils.data.TensorDataset(torch.zeros(4, 1)), batch_size=2)
    trainer = L.Trainer(max_epochs=1, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False)  # fmt: skip

    def commands_handler(signum, frame):  # the handler the command had (fusionnet.cli.entry's)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, commands_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            interruptible(trainer, trainer.fit, Stop(), data)
        assert signal.getsignal(signal.SIGINT) is commands_handler  # Ctrl-C works again, as before
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    with pytest.raises(SystemExit):
        interruptible(L.Trainer(logger=False), lambda: (_ for _ in ()).throw(SystemExit(3)))


def test_an_error_after_ctrl_c_is_reported_as_the_interrupt(monkeypatch, capsys):
    """Ctrl-C inside an import can leave a module half set up and surface as another error
    (seen: a RecursionError in numpy's ``__getattr__``); before Ctrl-C the error is the program's."""
    from fusionnet.cli import entry
    from fusionnet.cli.errors import run_reporting_user_errors

    def broken():
        raise RecursionError("maximum recursion depth exceeded")

    monkeypatch.setattr(entry._Launched, "interrupted", False)
    with pytest.raises(RecursionError):
        run_reporting_user_errors("fusionnet-eval", broken)
    monkeypatch.setattr(entry._Launched, "interrupted", True)
    with pytest.raises(SystemExit) as stop:
        run_reporting_user_errors("fusionnet-eval", broken)
    assert stop.value.code == 130 and capsys.readouterr().err == "fusionnet-eval: interrupted\n"


@pytest.mark.parametrize(
    "args, message",
    [
        (["name=a", "out=/tmp/x.yaml"], "give exactly one of name=<config name> or out=<yaml path>"),
        (["name=a b"], "name must be letters, digits, _ or -, got 'a b'"),
        (["out=/tmp/x.yaml", "objective=ml3"], "objective must be one of ml2, holdout"),
        (["out=/tmp/x.yaml", "+grid.nonsense=[1,2]"], "grid.nonsense is not a setting of densifier=gp_robust"),
        (["out=/tmp/x.yaml", "--grid"], None),
        (["out=/tmp/x.yaml", "data=all"], "data=all has no hold-out to fit on"),
        (["out=/tmp/x.yaml", "data=vlp16_sample", "data.loo_rings=[1,x]"], "data.loo_rings must be a list"),
    ],
)
def test_fit_settings_are_refused_in_one_line_before_any_frame_is_read(tmp_path, args, message):
    res = _run("fusionnet-fit", *args, f"hydra.run.dir={tmp_path}/run")
    assert res.returncode == 2, res.stderr[-2000:]
    if message is not None:
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"fusionnet-fit: error: {message}"), res.stderr[-2000:]


def test_a_swallowed_ctrl_c_stops_the_next_step():
    """A ``KeyboardInterrupt`` that a library catches (inside an import, say) used to let the
    command run to its end (a training past the test's 120 s): the handler's request stops the
    next step of ``track`` and the next batch of a Lightning loop, which never starts."""
    import signal

    import lightning as L
    import torch

    from fusionnet import interrupt
    from fusionnet.cli import entry
    from fusionnet.cli.quiet import interruptible
    from fusionnet.progress import lightning_callbacks, track

    steps = []

    class Count(L.LightningModule):
        def __init__(self):
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1))

        def training_step(self, batch, i):
            steps.append(i)
            return (self.w * batch[0]).sum()

        def configure_optimizers(self):
            return torch.optim.SGD(self.parameters(), lr=0.1)

    interrupt.clear()
    it = track(range(5), "frames")
    assert next(it) == 0
    try:
        try:
            entry._raise_interrupt(signal.SIGINT, None)
        except KeyboardInterrupt:
            pass  # swallowed by a library
        with pytest.raises(KeyboardInterrupt):
            next(it)
        data = torch.utils.data.DataLoader(torch.utils.data.TensorDataset(torch.zeros(4, 1)), batch_size=2)
        trainer = L.Trainer(max_epochs=1, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                            enable_model_summary=False, callbacks=lightning_callbacks("train"))  # fmt: skip
        with pytest.raises(KeyboardInterrupt):
            interruptible(trainer, trainer.fit, Count(), data)
        assert steps == []
    finally:
        interrupt.clear()
        entry._Launched.interrupted = False
        signal.signal(signal.SIGINT, signal.default_int_handler)
    assert list(track(range(3), "frames")) == [0, 1, 2]  # cleared: steps run again
