"""``fusionnet-project``: project real LiDAR sweeps into their camera images (SPEC §2).

For each frame it prints the number of returns, how many land in the image, and the path of
an overlay PNG (returns drawn on the image, coloured by camera depth, near = blue, far = red).
"""

from __future__ import annotations

import time
from pathlib import Path

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from fusionnet.cli.hydra_command import hydra_command
from fusionnet.config import CONFIG_DIR
from fusionnet.geometry import project_to_depth_map
from fusionnet.viz.images import overlay_depth, save_rgb


def project_frames(cfg: DictConfig, out_dir: str | Path) -> list[dict]:
    """Load each configured frame, project it, write ``<name>_overlay.png``; return a summary row each."""
    out_dir = Path(out_dir)
    rows = []
    for name in cfg.frames:
        data_cfg = OmegaConf.load(CONFIG_DIR / "data" / f"{name}.yaml")
        node = OmegaConf.merge({"paths": cfg.paths}, {"data": data_cfg})
        t0 = time.perf_counter()
        frame = instantiate(node.data.reader)
        depth = project_to_depth_map(frame.points, frame.camera, frame.extrinsics)
        ms = (time.perf_counter() - t0) * 1e3
        png = save_rgb(out_dir / f"{name}_overlay.png", overlay_depth(frame.image, depth, cfg.max_depth, cfg.radius))
        row = {
            "frame": name,
            "points": int(frame.points.shape[0]),
            "pixels_with_depth": int((depth > 0).sum()),
            "image": f"{frame.camera.width}x{frame.camera.height}",
            "ms": round(ms, 1),
            "overlay": str(png),
        }
        print(
            f"{name:14s} {row['points']:7d} returns -> {row['pixels_with_depth']:6d} pixels with depth "
            f"in {row['image']} ({ms:.0f} ms incl. reading) -> {png}"
        )
        rows.append(row)
    return rows


main = hydra_command("fusionnet-project", "project", project_frames, torch_threads=False)

if __name__ == "__main__":
    main()
