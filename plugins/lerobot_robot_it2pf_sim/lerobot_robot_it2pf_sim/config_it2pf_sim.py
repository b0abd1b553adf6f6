"""Config of the ``it2pf_sim`` robot (``--robot.type=it2pf_sim``)."""

from dataclasses import dataclass, field

from lerobot.robots.config import RobotConfig

__all__ = ["It2pfSimConfig"]


@RobotConfig.register_subclass("it2pf_sim")
@dataclass
class It2pfSimConfig(RobotConfig):
    """A torch-it2pf MuJoCo teleoperation scene as a joint-commanded bimanual robot.

    Attributes:
        task: scene, one of ``torch_it2pf.sim.TASKS`` (ball, block, conveyor, peg_transfer).
        seed: seed of the object placement (each episode's reset draws the next one).
        camera_names: scene cameras rendered offscreen into the observation (e.g. overview).
        camera_width, camera_height: image size (pixels).
        shadows: render shadows and multisampling as the scene asks (a software OpenGL renders
            such a frame in about 150 ms; without, in about 5 ms, fast enough for 100 fps).
    """

    task: str = "ball"
    seed: int = 0
    camera_names: list[str] = field(default_factory=list)
    camera_width: int = 160
    camera_height: int = 120
    shadows: bool = False
