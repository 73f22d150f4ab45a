"""vs-formation-env: virtual-structure formation control of unicycle robots among obstacles.

The controller of Chen et al., "A Novel Virtual-Structure Formation Control
Design for Mobile Robots with Obstacle Avoidance", Appl. Sci. 2020, 10(17),
5807, as a batched simulator, PettingZoo/Gymnasium environments and a scripted
baseline policy.
"""

from .config import Obstacle, Scenario
from .controllers import C1Gains, C1Policy, C2Gains, C2Policy
from .env import FormationParallelEnv, env, parallel_env, raw_env
from .metrics import METRIC_NAMES, EpisodeMetrics
from .policies import scripted_policy
from .record import StepRecord
from .rollout import rollout
from .scenarios import SCENARIOS, get_scenario, random_field, random_field_sampler
from .sim import FormationSim
from .task import EnvOptions, FormationCore

__version__ = "0.1.0"


def _register() -> None:
    import gymnasium
    import pettingzoo

    if "vs_formation_env/Formation-v0" not in gymnasium.registry:
        gymnasium.register(
            id="vs_formation_env/Formation-v0",
            entry_point="vs_formation_env.gym_env:FormationGymEnv",
            vector_entry_point="vs_formation_env.gym_vector_env:FormationVectorEnv",
        )
    if "vs_formation_env/Formation-v0" not in pettingzoo.parallel_registry:
        pettingzoo.register("parallel", "vs_formation_env/Formation-v0", "vs_formation_env.env:parallel_env")
        pettingzoo.register("aec", "vs_formation_env/Formation-v0", "vs_formation_env.env:env")


_register()

__all__ = [
    "EnvOptions",
    "FormationParallelEnv",
    "env",
    "parallel_env",
    "raw_env",
    "scripted_policy",
    "C1Gains",
    "C1Policy",
    "C2Gains",
    "C2Policy",
    "EpisodeMetrics",
    "FormationCore",
    "FormationSim",
    "METRIC_NAMES",
    "Obstacle",
    "SCENARIOS",
    "Scenario",
    "StepRecord",
    "get_scenario",
    "random_field",
    "random_field_sampler",
    "rollout",
    "__version__",
]
