"""``torch.utils.data.Dataset`` over sequence folders, the scenarios' renderings (:class:`ScenarioScenes`)
and a ``LightningDataModule`` of the learned heads' training frames.

Train/test split: the built-in scenarios are rendered twice, with ``train_seed`` (textures,
noise, vibration, dropouts differ) for training and ``test_seed`` for evaluation, so no test frame
(nor a near-duplicate neighbour of one) is ever trained on.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import lightning as L
import torch
from torch.utils.data import DataLoader, Dataset

from fusionnet.data.frame import Frame
from fusionnet.data.sequence import Sequence
from fusionnet.data.sim.scenarios import SCENARIOS
from fusionnet.data.sim.simulate import SCENE_VERSION, simulate_sequence
from fusionnet.data.sim.simulator import Rig
from fusionnet.data.sweeps import render_history, sequence_sweeps
from fusionnet.geometry.extrinsics import PAPER_RIG
from fusionnet.geometry.lidar import LidarModel
from fusionnet.progress import track

RIG_KEYS = ("h_c", "h_l", "dx", "dy")


class SequenceDataset(Dataset):
    """Frames of one or more sequences as tensors.

    Each item is a dict: ``grey`` (1, H, W), ``sparse`` (1, H, W) LiDAR depth in the camera (0 =
    none), ``gt_range`` (1, H, W) and ``gt_free`` (1, H, W) float when the sequence has ground
    truth, plus ``sequence`` (name) and ``index``.

    Args:
        roots: sequence folders.
        transform: optional ``dict -> dict`` applied to each item (e.g. densification).
    """

    def __init__(self, roots: list[str | Path], transform=None):
        self.sequences = [Sequence(r) for r in roots]
        self.index = [(s, i) for s, seq in enumerate(self.sequences) for i in range(len(seq))]
        self.transform = transform

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, k: int) -> dict:
        s, i = self.index[k]
        seq = self.sequences[s]
        f = seq.load(i)
        item = {"grey": f.grey[None], "sparse": f.sparse[None].float(), "sequence": seq.name, "index": i}
        if f.gt_range is not None:
            item["gt_range"] = f.gt_range[None]
        if f.gt_free is not None:
            item["gt_free"] = f.gt_free[None].float()
        return self.transform(item) if self.transform else item


class DensifiedFrames(Dataset):
    """Frames as dicts of (1, H, W) tensors ``grey, depth, var, gt_free``, densified once and kept in
    memory (the learned head's training and validation sets).

    Args:
        frames: frames with ground truth.
        densifier: module ``forward(grey, sparse) -> (depth, variance | None)`` (variance None -> 1).
        crop: if set, each access returns a random ``crop`` x ``crop`` window (training
            augmentation; the head is fully convolutional, so it runs on full frames afterwards).
        seed: crop sampling seed.
    """

    def __init__(self, frames: list[Frame], densifier, crop: int | None = None, seed: int = 0):
        self.crop, self.seed = crop, int(seed)
        self.gen = torch.Generator().manual_seed(self.seed)
        self.items = []
        # a bar on a terminal (quiet otherwise): the heads' 168 frames take about a minute uncached
        for f in track(frames, "densify head inputs"):
            if not f.has_ground_truth:
                raise ValueError(f"{f.name}: no ground truth to train on")
            with torch.inference_mode():
                d, v = densifier(f.grey[None, None], f.sparse[None, None])
            depth = d[0, 0]
            var = torch.ones_like(depth) if v is None else v[0, 0]
            self.items.append(
                {
                    "grey": f.grey[None].float(),
                    "depth": depth[None].float().clone(),
                    "var": var[None].float().clone(),
                    "gt_free": f.gt_free[None].float(),
                }
            )

    def restart(self) -> None:
        """Start the crops' stream again from the seed (each fit draws the same crops, whatever was
        trained before on this dataset)."""
        self.gen.manual_seed(self.seed)

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        it = self.items[i]
        if not self.crop:
            return it
        H, W = it["grey"].shape[-2:]
        c = min(self.crop, H, W)
        r0 = int(torch.randint(0, H - c + 1, (1,), generator=self.gen))
        c0 = int(torch.randint(0, W - c + 1, (1,), generator=self.gen))
        return {k: v[..., r0 : r0 + c, c0 : c0 + c] for k, v in it.items()}


class ScenarioScenes:
    """The six built-in scenarios' renderings, simulated on first use into ``cache_dir``: what the
    evaluation, the fusion fit and the detectors' training frames read.

    Args:
        scenarios: scenario ids scored (the test rendering).
        train_scenarios: scenario ids whose training renderings train the detectors and the fusion
            (default: all six, so that every evaluation, whichever scenarios it scores, shares one
            set of trained detectors).
        cache_dir: where sequences are written (``<cache>/seed<k>/scenario<i>``).
        frames: sweeps per scenario (None: all).
        width, height: camera size.
        train_seed, test_seed: renderings used for training and for the scores.
        rig: ``{"h_c", "h_l", "dx", "dy"}`` of the simulated platform (``configs/sensor/``).
    """

    def __init__(
        self,
        scenarios=(1, 2, 3, 4, 5, 6),
        cache_dir: str = "outputs/sequences",
        frames: int | None = 12,
        width: int = 256,
        height: int = 128,
        train_seed: int = 1,
        test_seed: int = 0,
        rig: dict | None = None,
        train_scenarios=None,
    ):
        self.scenarios = list(scenarios)
        self.train_scenarios = sorted(SCENARIOS) if train_scenarios is None else list(train_scenarios)
        for sid in (*self.scenarios, *self.train_scenarios):
            if sid not in SCENARIOS:
                raise ValueError(f"unknown scenario {sid!r}: the built-in ones are {sorted(SCENARIOS)}")
        self.cache_dir = Path(cache_dir)
        self.frames, self.width, self.height = frames, width, height
        self.train_seed, self.test_seed = train_seed, test_seed
        if test_seed == train_seed:
            raise ValueError(f"the test rendering (seed {test_seed}) must not be trained on")
        self.rig = {k: float(v) for k, v in (rig or {}).items() if k in RIG_KEYS}

    @property
    def lidar(self) -> LidarModel:
        """The simulated LiDAR (the renderer's, at the rig's height): what the scenario task splits
        frames into blind spot and LiDAR band by."""
        return replace(Rig.lidar, mount_height=self.rig.get("h_l", PAPER_RIG["h_l"]))

    def sequence_dir(self, scenario: int, seed: int) -> Path:
        tag = f"{self.width}x{self.height}_f{self.frames}_v{SCENE_VERSION}"
        if self.rig and self.rig != PAPER_RIG:
            tag += "_rig" + "_".join(f"{self.rig.get(k, PAPER_RIG[k]):g}" for k in RIG_KEYS)
        return self.cache_dir / tag / f"seed{seed}" / f"scenario{scenario}"

    def scenarios_of(self, seed: int) -> list[int]:
        """The scenarios rendered with ``seed``: the scored ones for the test rendering, the training
        ones for every other."""
        return self.scenarios if seed == self.test_seed else self.train_scenarios

    def frames_of(self, seed: int) -> list[Frame]:
        """Every frame (with ground truth) of the rendering ``seed``, scenario by scenario."""
        return [f for s in self.scenarios_of(seed) for f in self.scenario_frames(s, seed)]

    def scenario_frames(self, scenario: int, seed: int) -> list[Frame]:
        """A scenario rendering's frames with ground truth (rendered first if not on disk)."""
        return Sequence(self.rendered(scenario, seed)).frames(require_ground_truth=True)

    def rendered(self, scenario: int, seed: int) -> Path:
        """The folder of a scenario rendering, rendered now if it is not complete on disk (a folder
        without a manifest is incomplete: it is replaced)."""
        d = self.sequence_dir(scenario, seed)
        if not (d / "manifest.json").is_file():
            simulate_sequence(
                scenario, d, self.frames, seed, self.width, self.height, 0.0, rig=self.rig or None, overwrite=True
            )
        return d

    def sweeps(self, scenario: int, seed: int) -> list:
        """Every sweep of a scenario rendering in time order (the frames' and the LiDAR-only ones
        between them, rendered on first use: :func:`fusionnet.data.sweeps.render_history`)."""
        d = self.rendered(scenario, seed)
        render_history(d, dropout=0.0)  # the frames are rendered without dropout (prepare_data)
        return sequence_sweeps(Sequence(d))

    def prepare_data(self, seeds: tuple[int, ...] = ()) -> None:
        """Render the training and the test renderings (and those of ``seeds``) not yet on disk."""
        for seed in (self.train_seed, self.test_seed, *seeds):
            for sid in self.scenarios_of(seed):
                self.rendered(sid, seed)


class ScenarioDataModule(L.LightningDataModule):
    """The learned heads' training data: frames of the ``scenes`` (:class:`ScenarioScenes`) served
    by Lightning's loaders.

    Args:
        scenes: the renderings.
        batch_size, num_workers: loader settings.
        transform: per-item transform of the plain :class:`SequenceDataset` items.
        densifier: if given, the loaders serve :class:`DensifiedFrames` (grey, depth, var, gt_free)
            for training the learned head: training frames (``train_seed`` and ``extra_train_seeds``
            renderings) with random ``crop`` windows (seeded by ``seed``), validation frames every
            ``val_stride``-th frame of the ``val_seed`` rendering (default: the test rendering), full size.
    """

    def __init__(
        self,
        scenes: ScenarioScenes,
        batch_size: int = 4,
        num_workers: int = 0,
        transform=None,
        densifier=None,
        crop: int | None = None,
        val_stride: int = 1,
        seed: int = 0,
        extra_train_seeds=(),
        val_seed: int | None = None,
    ):
        super().__init__()
        if not isinstance(scenes, ScenarioScenes):
            raise TypeError(f"scenes must be a ScenarioScenes, got {type(scenes).__name__}")
        self.scenes = scenes
        self.batch_size, self.num_workers = batch_size, num_workers
        self.transform = transform
        self.densifier, self.crop, self.val_stride, self.seed = densifier, crop, max(1, int(val_stride)), seed
        self.extra_train_seeds, self.val_seed = [int(s) for s in extra_train_seeds], val_seed
        test_seed, train_seed = scenes.test_seed, scenes.train_seed
        if val_seed is not None and val_seed in (test_seed, train_seed, *self.extra_train_seeds):
            raise ValueError(f"val_seed {val_seed} must be a rendering of its own (not train or test)")
        if test_seed in self.extra_train_seeds:
            raise ValueError(f"the test rendering (seed {test_seed}) must not be trained on")
        self.train_set: Dataset | None = None
        self.test_set: Dataset | None = None

    def prepare_data(self) -> None:
        self.scenes.prepare_data((*self.extra_train_seeds, *([] if self.val_seed is None else [self.val_seed])))

    def setup(self, stage: str | None = None) -> None:
        """Build the datasets once (Lightning calls this on every ``fit``; the crops' generator and
        the densified tensors are kept across fits)."""
        if self.train_set is not None:
            return
        sc = self.scenes
        if self.densifier is not None:
            train = [f for s in (sc.train_seed, *self.extra_train_seeds) for f in sc.frames_of(s)]
            val = sc.frames_of(sc.test_seed) if self.val_seed is None else sc.frames_of(self.val_seed)
            self.train_set = DensifiedFrames(train, self.densifier, self.crop, self.seed)
            self.test_set = DensifiedFrames(val[:: self.val_stride], self.densifier)
            return
        self.train_set = SequenceDataset(
            [sc.sequence_dir(s, sc.train_seed) for s in sc.train_scenarios], self.transform
        )
        self.test_set = SequenceDataset([sc.sequence_dir(s, sc.test_seed) for s in sc.scenarios], self.transform)

    def _loader(self, ds, shuffle):
        collate_fn = None if self.densifier is not None else collate
        return DataLoader(
            ds, batch_size=self.batch_size, shuffle=shuffle, num_workers=self.num_workers, collate_fn=collate_fn
        )

    def train_dataloader(self):
        return self._loader(self.train_set, True)

    def val_dataloader(self):
        return self._loader(self.test_set, False)

    def test_dataloader(self):
        return self._loader(self.test_set, False)


def collate(items: list[dict]) -> dict:
    """Stack tensors; keep other values as lists."""
    out = {}
    for k in items[0]:
        v = [it[k] for it in items]
        out[k] = torch.stack(v) if isinstance(v[0], torch.Tensor) else v
    return out
