"""Grasps that hold in the physics: a search over the placed human grasp, scored by replaying stage 1.

The reference (`reference_hands.py`) places the human's palm pose relative to the object on the simulated
object and plays the human's fingers. Replayed physically, that grasp lifts its object in only 6–11 % of the
task sides: on the 1.25× larger LEAP hand the fingers close beside the object, often one finger alone touches it
(BENCHMARKS.md). Squeezing harder does not help, because the fault is where the hand is, not how hard it closes.

So candidate grasps are sampled around the human's: a rigid palm offset (in the palm's frame, applied to the
grasp, the carry and the tracked segment alike, so the hand keeps its new hold on the object all the way) and an
extra closure of the flexion joints. Each candidate's whole episode is replayed in the true physics with the env's
stage machine and index rule (zero residual: stage 1's rows by episode step, the switch once both objects stay
within ε_succ of x̂_0 for u steps, then the tracked rows by steps since the switch), all candidates side by side.
Its cost per side is the mean distance of that side's object from where the episode wants it (its start pose, the
carry's path, then the demonstration at the tracking clock), plus ε_succ for every step that stage 1 overruns its
reference by more than `hold_steps`. Candidate 0 is the starting grasp (the human's, or its turn clear of the
table: `ReferenceConfig.clear_table`), so the chosen grasp is never worse than it by this cost. Later rounds sample
around the best. The two sides are scored on their own objects and chosen independently (the shared stage clock
couples them only through the switch).

Evaluation resets every object up to `EnvConfig.object_noise` (1 cm) off its start, and a grasp that holds from the
exact start may miss from there. With `starts` > 1 every candidate is also replayed from `starts` − 1 perturbed
starts, drawn as the env draws its reset noise and shared by all candidates (common random numbers, so they compare
on the same starts), and its cost is the mean over all its starts.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.physics import BatchedPhysics
from bidexhd.sim.scene import Scene
from bidexhd.utils.config_checks import check_count, check_number


@dataclass(kw_only=True)
class GraspSearchConfig:
    enabled: bool = False
    """Search each side's grasp physically before the reference is used (off: the placed human grasp)."""
    candidates: int = 32
    """Grasps replayed per round (candidate 0 is the round's starting grasp)."""
    rounds: int = 2
    """Rounds; each after the first samples around the best grasp so far with `shrink` × the spread."""
    shrink: float = 0.5
    translation: float = 0.015
    """m: σ of the palm offset along each palm axis."""
    rotation: float = 0.15
    """rad: σ of the palm offset's rotation vector components."""
    closure: float = 0.15
    """rad: σ of the extra flexion-joint closure (added to `ReferenceConfig.grip_squeeze`)."""
    reach: float = 0.0
    """m: first-round candidates also move the palm toward the object's centre by a uniform draw in [0, reach]
    (the retargeting keeps the larger LEAP palm out of the object, so the placed palm often stands centimetres off
    it and only fingertips touch); 0: off."""
    hold_steps: int = 20
    """Control steps stage 1 may overrun its reference before every further step without the switch costs ε_succ."""
    eps_succ: float = 0.1
    """m: the stage switch's ε; the env sets it to its EnvConfig.reward.eps_succ."""
    u: int = 10
    """Steps both objects must stay within ε_succ for the switch; the env sets it to its EnvConfig.u."""
    starts: int = 1
    """Replays per candidate: the exact start, then `starts` − 1 with each object's x and y moved by a uniform draw in
    ±`start_noise` (module doc); the cost is their mean. 1: the exact start only."""
    start_noise: float = 0.01
    """m: the perturbed starts' bound; the env sets it to its EnvConfig.object_noise."""
    seed: int = 0

    def __post_init__(self) -> None:
        check_count(self, "starts")
        check_number(self, "start_noise", minimum=0)

    def keyed(self) -> dict:
        """The fields that change a search's result (its cache key): `start_noise` only with perturbed starts, and
        `starts` only when above 1, so references searched before they existed keep their keys."""
        fields = asdict(self)
        if self.starts == 1:
            del fields["starts"], fields["start_noise"]
        return fields


def perturbed_starts(scene: Scene, config: GraspSearchConfig) -> np.ndarray:
    """(starts, nq): the scene's exact start, then `starts` − 1 with every object's x, y moved as the env's reset
    noise moves them (uniform in ±start_noise), from their own generator so the candidates' draws stay as they were."""
    rng = np.random.default_rng([config.seed, 1])
    starts = np.repeat(scene.initial_qpos[None], config.starts, 0)
    for side in leap.SIDES:
        adr = scene.sides[side].object_qpos_adr
        starts[1:, adr : adr + 2] += rng.uniform(-config.start_noise, config.start_noise, (len(starts) - 1, 2))
    return starts


@dataclass(frozen=True)
class GraspAdjust:
    """One side's change to the placed human grasp."""

    offset: np.ndarray = field(default_factory=lambda: np.eye(4))
    """4×4 palm-frame transform: the palm pose becomes pose @ offset."""
    closure: float = 0.0
    """rad added to every flexion joint's squeeze."""

    def describe(self) -> dict[str, float]:
        rotvec = Rotation.from_matrix(self.offset[:3, :3]).as_rotvec()
        return {"offset_m": float(np.linalg.norm(self.offset[:3, 3])), "turn_rad": float(np.linalg.norm(rotvec)),
                "closure_rad": self.closure}


Builder = Callable[[dict[str, GraspAdjust]], tuple[np.ndarray, np.ndarray]]
"""Per-side adjusts → the (stage-1 rows (L1, 2, 22), tracked rows (L2, 2, 22)) of the reference built with them."""
CarryPath = Callable[[int], np.ndarray]
"""Stage-1 length L1 → (L1, 2, 3): where each side's object should be at each stage-1 row."""


@dataclass(frozen=True)
class EpisodePaths:
    """What a replay is scored against: the tracked demonstration and its clock."""

    carry: CarryPath
    track: np.ndarray
    """(l, 2, 3): the tracked segment's object positions, per side."""
    reference: np.ndarray
    """(2, 3): x̂_0 per side."""
    f: int
    """Control steps per tracked frame."""


def _sample(rng: np.random.Generator, around: GraspAdjust, config: GraspSearchConfig, scale: float,
            towards: np.ndarray | None = None) -> GraspAdjust:
    delta = np.eye(4)
    delta[:3, :3] = Rotation.from_rotvec(rng.normal(0.0, config.rotation * scale, 3)).as_matrix()
    delta[:3, 3] = rng.normal(0.0, config.translation * scale, 3)
    if towards is not None:
        delta[:3, 3] += towards * rng.uniform(0.0, config.reach)
    return GraspAdjust(around.offset @ delta, around.closure + float(rng.normal(0.0, config.closure * scale)))


def replay_costs(scene: Scene, references: list[tuple[np.ndarray, np.ndarray]], paths: EpisodePaths,
                 config: GraspSearchConfig, starts: np.ndarray | None = None) -> np.ndarray:
    """(candidates, 2): each side's cost (module doc) of every candidate reference (stage-1 rows (L1, 2, 22),
    tracked rows (L2, 2, 22)), the mean over its replays from `starts` ((S, nq); default: the scene's exact start).
    As in the env, the control of step k is the row its index rule gives at k + 1, and the tracking clock starts at
    the switch."""
    starts = scene.initial_qpos[None] if starts is None else starts
    candidates = len(references)
    references = references * len(starts)  # world s · candidates + c: candidate c from start s
    sides = [scene.sides[s] for s in leap.SIDES]
    actuators = np.concatenate([s.actuator_ids for s in sides])
    low, high = (np.concatenate([s.ctrl_range[:, i] for s in sides]) for i in (0, 1))
    n = len(references)
    # every replay is its own world, so the threads change the wall time only, never a cost
    physics = BatchedPhysics([scene.model] * n, scene.config.substeps, min(n, os.cpu_count() or 1))
    physics.set_state(np.arange(n), np.repeat(starts, candidates, 0))
    carry = [paths.carry(len(stage1)) for stage1, _ in references]
    track_steps = (len(paths.track) - 1) * paths.f + 1
    deadline = np.array([len(stage1) + config.hold_steps for stage1, _ in references])
    steps = int(deadline.max()) + track_steps
    total, ctrl = np.zeros((n, 2)), np.zeros((n, scene.model.nu))
    reach, consecutive, failed = np.full(n, -1), np.zeros(n, np.int64), np.zeros(n, np.bool_)
    counted = np.zeros(n)
    for k in range(steps):
        active = (reach < 0) | (k - reach < track_steps)  # a candidate stops counting once its path is tracked
        target = np.empty((n, 2, 3))
        for c, (stage1, track) in enumerate(references):
            rows, index = (stage1, k + 1) if reach[c] < 0 else (track, k + 1 - reach[c])
            row = rows[min(index, len(rows) - 1)]
            ctrl[c, actuators] = np.clip(np.concatenate([row[0], row[1]]), low, high)
        failed |= physics.step(ctrl)
        objects = np.stack([physics.qpos[:, s.object_qpos_adr : s.object_qpos_adr + 3] for s in sides], axis=1)
        for c in range(n):
            if reach[c] < 0:
                target[c] = carry[c][min(k + 1, len(carry[c]) - 1)]
            else:
                target[c] = paths.track[min(-(-(k + 1 - reach[c]) // paths.f), len(paths.track) - 1)]
        late = (reach < 0) & (k + 1 > deadline)
        total += active[:, None] * (np.linalg.norm(objects - target, axis=2) + late[:, None] * config.eps_succ)
        counted += active
        within = (np.linalg.norm(objects - paths.reference, axis=2) <= config.eps_succ).all(axis=1)
        consecutive = (consecutive + 1) * within
        reach = np.where((reach < 0) & (consecutive >= config.u), k + 1, reach)
    physics.close()
    costs = total / counted[:, None]
    costs[failed] = np.inf
    return costs.reshape(len(starts), candidates, 2).mean(axis=0)


def search_grasps(scene: Scene, build: Builder, paths: EpisodePaths, config: GraspSearchConfig,
                  towards: dict[str, np.ndarray] | None = None,
                  start: dict[str, GraspAdjust] | None = None) -> tuple[dict[str, GraspAdjust], dict]:
    """The best adjust per side and a summary (the starting grasp's cost, "human_cost_m", and the chosen one's, per
    side). `towards`: per side the unit vector, in the human palm's frame, to its object's centre (used with
    `config.reach`). `start`: the grasp the search starts from (default: the placed human grasp itself)."""
    rng = np.random.default_rng(config.seed)
    starts = perturbed_starts(scene, config)
    best = dict(start) if start else {s: GraspAdjust() for s in leap.SIDES}
    best_cost = {s: np.inf for s in leap.SIDES}
    human_cost = {}
    for round_index in range(config.rounds):
        scale = config.shrink ** round_index
        reach = towards if towards is not None and config.reach > 0 and round_index == 0 else {}
        candidates = [dict(best)] + [{s: _sample(rng, best[s], config, scale, reach.get(s)) for s in leap.SIDES}
                                     for _ in range(config.candidates - 1)]
        costs = replay_costs(scene, [build(adjusts) for adjusts in candidates], paths, config, starts)
        for s_index, side in enumerate(leap.SIDES):
            if round_index == 0:
                human_cost[side] = float(costs[0, s_index])
            winner = int(np.argmin(costs[:, s_index]))
            if costs[winner, s_index] < best_cost[side]:
                best[side], best_cost[side] = candidates[winner][side], float(costs[winner, s_index])
    summary = {side: {"human_cost_m": human_cost[side], "cost_m": best_cost[side], **best[side].describe()}
               for side in leap.SIDES}
    return best, summary
