"""The benchmark's protocol: sealed seed ranges, the settings of a run, and the rates it reports.

Two seed ranges (and a third, `PRACTICE_SEEDS`, for the robot's practice, which neither split meets): `dev`,
on which settings are chosen (every range the skill's settings were chosen on so far lies in it), and `test`,
for reporting only, each with its own demonstrations (`DEMO_FILES`, made by `benchmark.demos` from disjoint
ranges of unseen human trials). A run takes the first N seeds of its split, and each
seed fixes the table, the object instances and the demonstration drawn, so every policy and hand of a
run meets the same episodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from scipy.stats import binomtest

from taskgrasp_skill.envs.scene import SCENES
from taskgrasp_skill.exceptions import InvalidInputError, check_name
from taskgrasp_skill.hands import ROBOT_HAND_NAMES
from taskgrasp_skill.loop.outcome import rate_interval
from taskgrasp_skill.model_files import DEV_DEMOS, TEST_DEMOS

SPLITS = {"dev": range(1_000, 100_000), "test": range(100_000, 200_000)}
PRACTICE_SEEDS = range(200_000, 300_000)  # the robot's own practice (`taskgrasp practice`): no split's seed
DEMO_FILES = {"dev": DEV_DEMOS, "test": TEST_DEMOS}  # each split's demonstrations file, in the models folder
QUICK_EPISODES = 2  # episodes per hand and policy of a --quick run (a smoke test of the whole pipeline)
LOSS_CAUSES = (  # why an episode failed, the first that applies, in the loop's order
    ("goal", "the task was inferred wrongly"),
    ("object", "the object chosen does not afford the task"),
    ("unreachable", "no reachable, collision-free grasp"),
    ("unavailable", "no grasp simulated on the object held and afforded the task"),
    ("passed_over", "an affording grasp was simulated, another was chosen"),
    ("dropped", "the grasp did not hold on the robot"),
    ("executed_otherwise", "it held, but not as a grasp that affords the task"),
)


@dataclass(frozen=True)
class BenchmarkConfig:
    """What a benchmark run measures.

    Attributes:
        robots: the robot hands.
        policies: the grasp policies, by name (`skill.POLICIES`) or `module:callable`.
        split: "dev" or "test" (SPLITS).
        episodes: episodes per hand and policy: the split's first seeds.
        scene: the robot's table by name (`envs.SCENES`: "staged" or "natural").

    Raises:
        InvalidInputError, UnknownNameError: an unknown hand or split, no policy, a repeated one, or a count
            of episodes the split does not hold.
    """

    robots: tuple[str, ...] = ROBOT_HAND_NAMES
    policies: tuple[str, ...] = ("bn-rehearse",)
    split: str = "test"
    episodes: int = 100
    scene: str = "staged"

    def __post_init__(self) -> None:
        check_name("scene", self.scene, SCENES)
        object.__setattr__(self, "robots", tuple(dict.fromkeys(self.robots)))
        for r in self.robots:
            check_name("robot hand", r, ROBOT_HAND_NAMES)
        if not self.robots:
            raise InvalidInputError("a benchmark needs at least one robot hand")
        if isinstance(self.policies, str) or not self.policies or len(set(self.policies)) != len(self.policies):
            raise InvalidInputError(f"policies must be distinct names, at least one; got {self.policies!r}")
        object.__setattr__(self, "policies", tuple(self.policies))
        check_name("split", self.split, SPLITS)
        n = self.episodes
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= len(SPLITS[self.split]):
            raise InvalidInputError(f"episodes must be a whole number from 1 to {len(SPLITS[self.split])}; got {n!r}")

    @property
    def seeds(self) -> range:
        """The episodes' seeds: the split's first `episodes`."""
        return SPLITS[self.split][: self.episodes]


def wilson(k: int, n: int) -> tuple[float, float]:
    """The 95% Wilson score interval of k successes in n trials ((nan, nan) for n = 0)."""
    return (math.nan, math.nan) if n == 0 else rate_interval(k, n)


def mcnemar_exact(wins: int, losses: int) -> float:
    """McNemar's exact two-sided p of paired outcomes: the discordant pairs as a fair coin's throws."""
    n = wins + losses
    return 1.0 if n == 0 else float(binomtest(min(wins, losses), n, 0.5).pvalue)


def loss_cause(row: dict, affording_classes: dict[str, tuple[str, ...]]) -> str | None:
    """The first cause in LOSS_CAUSES that explains a failed episode's outcome (None: it succeeded)."""
    if row["success"]:
        return None
    if row["inferred_task"] != row["true_task"]:
        return "goal"
    if row["object_class"] not in affording_classes[row["true_task"]]:
        return "object"
    if not row["grasp_feasible"]:
        return "unreachable"
    if row["affording_simulated"] == 0:
        return "unavailable"
    if row["affording_simulated"] > 0 and not row["chosen_affording"]:
        return "passed_over"
    return "executed_otherwise" if row["held"] else "dropped"
