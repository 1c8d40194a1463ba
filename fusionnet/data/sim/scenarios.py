"""The six built-in scenarios of the paper (SPEC §5) as seeded procedural scenes.

Each is a straight drive along +x at 1.4 m/s that stops 1.3 m before the obstacle blocking the
way at ``x = 16 m`` (10.5 s of driving). Scene layouts are fixed; ``seed`` varies textures,
noise and vibration phases, and places the hazards (:mod:`fusionnet.data.sim.hazards`): in every
scenario two low obstacles on the path that end up inside the LiDAR blind spot and one dark box
whose LiDAR returns mostly drop out.

Hazards per scenario (kinds and counts fixed; positions, sizes and times from the seed):

1. a low box (0.10-0.30 m) and a cable strip (0.03-0.05 m); plus the window glare on the floor;
2. a toy (0.06-0.15 m) and a kerb strip (0.08-0.15 m); artificial grass;
3. a cable strip and a low box; hard low-angle shadows;
4. a low box and a toy; a plain floor;
5. a kerb strip and a toy; the paving-to-grass change and the airborne hand (LiDAR only);
6. a toy and a cable strip, and a ball rolling slowly across the path (in view for 3-5 s), crossing
   it inside the blind spot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from fusionnet.data.sim.hazards import add_hazards
from fusionnet.data.sim.scene import Box, Cylinder, Glare, Light, Material, Scene, Sphere

SPEED = 1.4
END_X = 16.0
STOP_GAP = 1.3


@dataclass
class Scenario:
    """A preset: its scene plus motion and sensor-noise settings."""

    id: int
    name: str
    description: str
    scene: Scene
    speed: float = SPEED
    stop_x: float = END_X - STOP_GAP
    vibration_deg: float = 0.2
    vibration_z: float = 0.003
    extra: dict = field(default_factory=dict)
    hazards: list = field(default_factory=list)
    """:class:`fusionnet.data.sim.hazards.Hazard` list (empty for the seed-free base scene)."""

    @property
    def drive_time(self) -> float:
        return self.stop_x / self.speed

    @property
    def duration(self) -> float:
        """Seconds simulated: the drive plus 0.6 s standing still in front of the obstacle."""
        return self.drive_time + 0.6


def _room(length=(-3.0, 18.0), half_width=2.6, height=2.6, wall: Material | None = None) -> list[Box]:
    wall = wall or Material(0.7, "plain")
    x0, x1 = length
    return [
        Box((x0, half_width, 0.0), (x1, half_width + 0.2, height), "wall", wall),
        Box((x0, -half_width - 0.2, 0.0), (x1, -half_width, height), "wall", wall),
        Box((x1, -half_width, 0.0), (x1 + 0.2, half_width, height), "wall", wall),
        Box((x0 - 0.2, -half_width, 0.0), (x0, half_width, height), "wall", wall),
        Box((x0, -half_width, height), (x1, half_width, height + 0.2), "wall", Material(0.8, "plain")),
    ]


def _end_obstacle(kind="cabinet") -> Box:
    if kind == "cabinet":
        return Box((END_X, -1.4, 0.0), (END_X + 0.5, 1.4, 1.2), "obstacle", Material(0.35, "plain", (0.8, 0.6, 0.4)))
    return Box((END_X, -3.0, 0.0), (END_X + 0.3, 3.0, 1.0), "obstacle", Material(0.3, "plain", (0.5, 0.6, 0.4)))


def _clutter(light: float = 0.4) -> list:
    m = Material(light, "plain", (0.7, 0.7, 0.9))
    return [
        Box((3.0, 1.3, 0.0), (3.6, 2.2, 0.75), "obstacle", m),
        Box((7.0, -2.3, 0.0), (7.8, -1.5, 0.45), "obstacle", Material(0.25, "plain", (0.9, 0.5, 0.5))),
        Box((11.0, 1.5, 0.0), (11.5, 2.4, 1.0), "obstacle", m),
        Cylinder((5.0, -1.6), 0.25, (0.0, 0.9), "obstacle", Material(0.3, "plain", (0.5, 0.8, 0.5))),
        Cylinder((9.5, 1.7), 0.2, (0.0, 0.6), "obstacle", Material(0.6, "plain", (0.9, 0.9, 0.6))),
        Box((13.0, -2.4, 0.0), (13.6, -1.7, 0.8), "obstacle", Material(0.5, "plain", (0.6, 0.6, 0.6))),
    ]


def scenario_1() -> Scenario:
    walls = _room()
    window = Box((6.0, 2.55, 0.8), (9.0, 2.62, 2.2), "window", Material(1.0, "window", emission=1.0))
    scene = Scene(
        floor=Material(0.45, "tiles"),
        boxes=[*walls, window, *[b for b in _clutter() if isinstance(b, Box)], _end_obstacle()],
        cylinders=[c for c in _clutter() if isinstance(c, Cylinder)],
        light=Light((0.2, -0.6, -1.0), 0.6, 0.45),
        glare=[Glare((7.5, 1.6), 0.7, 2.5)],
    )
    return Scenario(
        1, "indoor_tiled_window", "indoors, tiled floor, cluttered; window glare saturates the floor", scene
    )


def scenario_2() -> Scenario:
    trees = [
        Cylinder((x, y), 0.3, (0.0, 3.0), "obstacle", Material(0.25, "plain", (0.6, 0.45, 0.3)))
        for x, y in ((4.0, 4.5), (9.0, -5.0), (13.0, 5.5), (6.5, -3.8))
    ]
    bench = Box((8.0, 2.2, 0.0), (9.5, 2.7, 0.45), "obstacle", Material(0.4, "plain", (0.7, 0.55, 0.4)))
    scene = Scene(
        floor=Material(0.45, "grass", (0.55, 0.9, 0.45)),
        boxes=[bench, _end_obstacle("hedge")],
        cylinders=trees,
        light=Light((0.4, 0.3, -1.0), 0.7, 0.45),
        outdoor=True,
    )
    return Scenario(2, "outdoor_grass", "outdoors on artificial grass", scene, vibration_deg=0.8, vibration_z=0.01)


def scenario_3() -> Scenario:
    # tall posts on the left: the low sun-like light throws their hard shadows across the path
    posts = [Cylinder((x, 2.1), 0.12, (0.0, 1.6), "obstacle", Material(0.3, "plain")) for x in (4.5, 8.5, 12.5)]
    scene = Scene(
        floor=Material(0.6, "carpet", (0.8, 0.75, 0.7)),
        boxes=[*_room(), *[b for b in _clutter(0.5) if isinstance(b, Box)], _end_obstacle()],
        cylinders=[c for c in _clutter() if isinstance(c, Cylinder)] + posts,
        light=Light((0.15, -0.9, -0.35), 1.7, 0.08),
    )
    return Scenario(3, "indoor_carpet_shadows", "indoors on carpet with extreme (low-angle, hard) shadows", scene)


def scenario_4() -> Scenario:
    boxes = [
        *_room(),
        Box((6.0, 1.6, 0.0), (6.8, 2.4, 0.7), "obstacle", Material(0.4, "plain", (0.6, 0.6, 0.8))),
        _end_obstacle(),
    ]
    scene = Scene(floor=Material(0.6, "plain", (0.85, 0.85, 0.8)), boxes=boxes, light=Light((0.1, 0.2, -1.0), 0.5, 0.5))
    return Scenario(4, "indoor_little_clutter", "indoors, little clutter", scene)


def scenario_5() -> Scenario:
    hand = Box((9.0, -0.1, 0.76), (9.18, 0.1, 0.84), "hand", Material(0.65, "plain", (1.0, 0.8, 0.7)))
    arm = Box((9.18, -0.05, 0.77), (9.9, 0.05, 0.83), "hand", Material(0.6, "plain", (1.0, 0.8, 0.7)))
    scene = Scene(
        floor=Material(0.5, "paving", (0.85, 0.8, 0.75)),
        floor_zones=[(8.0, Material(0.45, "grass", (0.55, 0.9, 0.45)))],
        boxes=[hand, arm, _end_obstacle("hedge"), Box((4.0, 2.5, 0.0), (5.0, 3.0, 0.5), "obstacle", Material(0.4))],
        light=Light((0.3, -0.2, -1.0), 0.7, 0.45),
        outdoor=True,
    )
    return Scenario(
        5,
        "outdoor_paving_grass_hand",
        "outdoors, paving to grass at x = 8 m; a hand 0.8 m up ahead that only the LiDAR sees",
        scene,
        vibration_deg=0.8,
        vibration_z=0.01,
    )


def scenario_6() -> Scenario:
    # a ball thrown from left to right across the path inside the LiDAR blind spot: it passes
    # y = 0 at t = 5 s, 0.95 m ahead of the LiDAR, at 5.5 m/s, radius 7 cm, in flight for 0.4 s
    # (|y| <= 1.1 m, always nearer than the lowest beams reach at its height)
    t_cross = 5.0
    x_ball = SPEED * t_cross + 0.95
    ball = Sphere(
        (x_ball, 0.0, 0.07),
        0.07,
        "ball",
        Material(0.9, "plain", (1.0, 0.4, 0.2)),
        velocity=(0.0, -5.5, 0.0),
        t0=t_cross,
        active=(t_cross - 0.2, t_cross + 0.2),
    )
    boxes = [*_room(), Box((6.0, 1.6, 0.0), (6.8, 2.4, 0.7), "obstacle", Material(0.4)), _end_obstacle()]
    scene = Scene(
        floor=Material(0.6, "plain", (0.85, 0.85, 0.8)),
        boxes=boxes,
        spheres=[ball],
        light=Light((0.1, 0.2, -1.0), 0.5, 0.5),
    )
    return Scenario(
        6,
        "indoor_ball",
        "indoors, a thrown ball crossing the LiDAR blind spot",
        scene,
        extra={"ball_cross_time": t_cross},
    )


SCENARIOS = {i: f for i, f in enumerate((scenario_1, scenario_2, scenario_3, scenario_4, scenario_5, scenario_6), 1)}


def get_scenario(scenario: int | str, seed: int | None = None, h_l: float = 0.61) -> Scenario:
    """Scenario by number 1-6 (or its name); with ``seed``, its hazards placed by that seed
    (:mod:`fusionnet.data.sim.hazards`; ``h_l``: LiDAR height, for the blind-spot times)."""
    if isinstance(scenario, bool) or isinstance(scenario, float):
        raise ValueError(f"scenario must be an integer 1-6 or a name, got {scenario!r}")
    for i, f in SCENARIOS.items():
        sc = f()
        if scenario in (i, str(i), sc.name):
            sc.scene.validate()
            return sc if seed is None else add_hazards(sc, seed, h_l)
    raise ValueError(f"unknown scenario {scenario!r}; use 1-6 or one of {[f().name for f in SCENARIOS.values()]}")
