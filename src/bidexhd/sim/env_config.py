"""Typed configuration of `BimanualEnv` (paper appendix B.4 and Table 3)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal, get_args, get_origin, get_type_hints

from bidexhd.errors import ArgumentError
from bidexhd.sim.metrics import DEFAULT_THRESHOLDS
from bidexhd.sim.object_feedback import ObjectFeedbackConfig
from bidexhd.sim.physics_assist import AssistConfig
from bidexhd.sim.reference_config import ReferenceConfig
from bidexhd.sim.reward import RewardConfig
from bidexhd.sim.scene import SceneConfig
from bidexhd.sim.stages import DEFAULT_U, tracking_frequency
from bidexhd.sim.warp_config import WarpConfig
from bidexhd.utils.config_checks import check_count, check_counts, check_number


@dataclass(kw_only=True)
class EnvConfig:
    scene: SceneConfig = field(default_factory=SceneConfig)
    """Scene: embodiment, colliders, timestep and substeps (control rate)."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """The two-stage reward's weights, gates and ablation switches."""
    action_mode: Literal["absolute", "delta", "residual"] = "absolute"
    """absolute: actions in [-1, 1] map to joint targets over each joint's range (paper); delta: they move
    the previous target by `delta_scale` × range per step; residual: joint target = the task's reference hand
    trajectory at the next step (sim/reference_hands.py) + `residual_scale` × action, so zero actions replay
    the retargeted human motion physically. Stage 1 plays approach, grasp and carry, then holds the last carry
    frame until the stage switch; stage 2 follows the tracking clock. The observation gains the current and
    next reference joints."""
    residual_scale: tuple[float, float, float] = (0.04, 0.3, 0.3)
    """Residual mode: joint offset at action ±1 for a wrist slide (m), a wrist hinge or arm joint (rad) and a
    finger joint (rad); the peers use 3–10 cm, 0.03–1 rad and 0.15–0.33 rad (notes/demo-guided-control.md).
    The offset is smoothed like absolute targets (`hand_smoothing`, `wrist_smoothing`); the reference is not."""
    track_feedforward: bool = False
    """Absolute and delta modes (ours, not in the paper): in stage 2 the wrist (or arm) targets are the policy's
    smoothed targets plus the reference's wrist displacement since tracking began, so a constant action carries
    the grasped objects along the human's motion and the policy corrects around it (DexTrack's cumulative
    residual). Without it the moving average makes a wrist target lag a moving path by (1 − s) / s steps
    (`wrist_smoothing` s = 0.1: 9 steps, ~15 cm on the fast GRAB paths). Stage 1 is unchanged; the reference is
    built for it (a task without one gets no displacement)."""
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    """Residual mode: how the reference hand trajectories are built (cached by task content)."""
    object_feedback: ObjectFeedbackConfig = field(default_factory=ObjectFeedbackConfig)
    """Residual mode, floating wrists (ours): a PI correction of the wrist slides along each object's position
    error to its reference (sim/object_feedback.py); part of the controller, so evaluation runs it too. Off by
    default."""
    reference_start_share: float = 0.0
    """Training only, any action mode: the share of resets that start at a random frame of the reference's
    approach or grasp segment (hands posed from the reference, objects at their start pose, the stage-1 clock at
    that frame). Evaluation always starts from the task's true initial state (`without_training_aids` sets this to
    0), and the training log's r1/r2 count only episodes that did too."""
    track_start_share: float = 0.0
    """Training only, any action mode: the share of resets that start inside stage 2, at a random frame of the
    tracked segment: hands posed from the reference's tracked rows, both objects at the demonstration's pose of
    that frame, the tracking clock at that frame (ManipTrans starts every training episode so). The teacher then
    practises the whole path, not only its first frames. Tasks without a reference never start so. The two shares
    are fractions of all resets and add up to at most 1; evaluation never starts so."""
    switch_start_share: float = 0.0
    """Training only, any action mode: the share of resets that restart from a state in which a training env of the
    same task switched to stage 2 itself (sim/switch_starts.py): the physics state, joint targets and last actions
    of that moment, the tracking clock at 0. Until a task has such a state its resets start as usual. The three
    shares add up to at most 1; evaluation never starts so, and the training log leaves those episodes out."""
    switch_start_capacity: int = 16
    """States kept per task for `switch_start_share` (the most recent ones)."""
    track_termination: float = 0.0
    """Training only: in stage 2 an episode ends (terminated) once either object is farther than this (m) from its
    tracking target, so the batch spends no steps on a lost path (the peers' early termination); 0 disables it.
    Evaluation never terminates so (`without_training_aids`)."""
    assist: AssistConfig = field(default_factory=AssistConfig)
    """Training only: weaker gravity and more friction at first, going linearly to the true physics
    (sim/physics_assist.py; e.g. --env assist.gravity=0 --env assist.friction=3 --env assist.steps=15000). Off by
    default; evaluation, baselines and students drop it (`without_training_aids`)."""
    delta_scale: float = 0.05
    """Largest target change per control step in delta mode, as a fraction of the joint range."""
    hand_smoothing: float = 0.1
    """Absolute mode: each step the 16 finger targets move this fraction of the way from the previous target
    to the commanded one (public code's `actionsMovingAverage` 0.1); 1 disables smoothing."""
    wrist_smoothing: float = 0.1
    """The same moving average for the 6 wrist (or arm) targets. The public code does not smooth its arm, whose
    inertia filters the targets; our floating wrist follows a target within ~0.1 s, so unsmoothed exploration
    noise shakes the hand and flings the objects (BENCHMARKS.md: Train r1 0 vs 0.045 after ~57 k env steps)."""
    episode_length: int = 300
    """Control steps per episode (6 s at 50 Hz): time to grasp and lift plus the ~2 s GRAB segments. An env's limit
    is raised where its task needs more, so that no tracked segment is cut by the time-out (the paper's 1000 steps
    for TACO): stage 1 (`approach_steps`, or in residual mode the whole stage-1 reference), the u-step hold and the
    tracked segment at the tracking clock, plus `episode_margin`."""
    approach_steps: int | None = 150
    """Absolute and delta modes: control steps allowed for stage 1 when a task's episode is sized (see
    episode_length); None: every episode ends at episode_length (short smoke runs)."""
    episode_margin: int = 20
    """Control steps of slack on top of what a task needs (see episode_length)."""
    u: int = DEFAULT_U
    """Consecutive control steps both objects must stay within ε_succ of their reference to end stage 1."""
    f: int | None = None
    """Control steps per demonstration step in stage 2; None: the smallest integer that plays the data at least
    `tracking_slowdown` times slower than real time (at 1.5: 2 for 50 fps GRAB data at 50 Hz control, 3 for 30 fps
    TACO). The residual reference's tracked rows play at the same f (`tracking_frequency`)."""
    tracking_slowdown: float = 1.5
    """How much slower than the human the tracked segment plays where `f` is None. The paper: "assuming that human
    hands are more flexible than robotic hands, we introduce a constant tracking frequency f"; its public code's
    f = 3 at 60 Hz for 30 fps data is 1.5, which rounds up to f = 2 on GRAB at 50 Hz (1: real time, f = 1, the
    default before session 24; BENCHMARKS.md, "A slower tracking clock"). r2 counts the demonstration's l steps
    whatever the clock."""
    thresholds: tuple[float, ...] = DEFAULT_THRESHOLDS
    """ε values at which r1 and r2 are measured."""
    object_noise: float = 0.01
    """Uniform noise (m) on the objects' initial x and y at reset (as in the public code)."""
    velocity_scale: float = 0.1
    """Joint velocities are multiplied by this in observations."""
    include_targets: bool = True
    """Add the grasp-centre offsets (the public code's `relps`), the current reference − object offset and a
    stage flag to the observation. The last two are ours: neither the paper nor its public code has them.
    False gives the paper's o_t exactly (`reproduce --config paper` sets it)."""
    max_objects: int = 64
    """Size of the one-hot object identifier."""
    fall_depth: float = 0.05
    """An object this far below the table top has fallen: the episode ends."""
    max_object_distance: float = 0.85
    """An object farther than this (m) from the workspace centre (horizontally) or above the table is out
    of reach: the episode ends (the public code's 0.85 m rule)."""
    seed: int = 0
    """Seed of the reset noise."""
    backend: Literal["cpu", "warp"] = "cpu"
    """Physics: "cpu" (mujoco.rollout threads, one model per task) or "warp" (MuJoCo Warp on the env's torch
    device, all tasks in one batched model; `pip install -e .[warp]`)."""
    fused_cpu_step: bool = True
    """CPU backend: read the state, score the reward, advance stages and metrics and build the observations in
    one numba-compiled pass (sim/fused_step.py) instead of ~300 eager torch operations; same results (tested).
    False runs the torch code, which the Warp backend always uses."""
    warp: WarpConfig = field(default_factory=WarpConfig)
    """Contact and constraint buffer sizes and CUDA-graph use of the "warp" backend."""

    def __post_init__(self) -> None:
        self.assist.__post_init__()
        for name in ("reference_start_share", "track_start_share", "switch_start_share"):
            check_number(self, name, minimum=0, maximum=1)
        check_number(self, "track_termination", minimum=0)
        if self.track_feedforward and self.action_mode == "residual":
            raise ArgumentError("EnvConfig", "track_feedforward", "residual mode follows the reference already; "
                                "track_feedforward is for the absolute and delta modes")
        shares = (self.reference_start_share, self.track_start_share, self.switch_start_share)
        if sum(shares) > 1:
            raise ArgumentError("EnvConfig", "switch_start_share", "reference_start_share + track_start_share + "
                                f"switch_start_share must be at most 1, got {' + '.join(map(str, shares))}")
        check_counts(self, ("episode_length", "u", "max_objects", "switch_start_capacity"))
        check_count(self, "f", optional=True)
        check_number(self, "tracking_slowdown", above=0)
        check_counts(self, ("episode_margin", "seed"), minimum=0)
        check_count(self, "approach_steps", minimum=0, optional=True)
        for name in ("hand_smoothing", "wrist_smoothing"):
            check_number(self, name, above=0, maximum=1)
        for name in ("delta_scale", "velocity_scale", "fall_depth", "max_object_distance"):
            check_number(self, name, above=0)
        check_number(self, "object_noise", minimum=0)
        if not self.thresholds or any(isinstance(t, bool) or not isinstance(t, int | float) or not t > 0
                                      for t in self.thresholds):
            raise ArgumentError("EnvConfig", "thresholds", f"must be positive distances, got {self.thresholds!r}")

    def tracking_frequency(self, data_fps: float) -> int:
        """f for a task recorded at `data_fps`: `f` if set, else the data played `tracking_slowdown` times slower."""
        return self.f or tracking_frequency(1.0 / self.scene.control_dt, data_fps, self.tracking_slowdown)


ENV_DEFAULTS = 2
"""The generation of EnvConfig's defaults, bumped whenever one changes. Run configs (TeacherConfig, BCConfig) store
only their overrides, so each records the generation it was made under and an older run is rebuilt with the
defaults it ran under (`former_defaults`): its checkpoint evaluates in the env it was trained in."""

_RESTORED = {2: {"tracking_slowdown": 1.0}}
"""Generation → the overrides that restore the defaults before it (2, session 24: the 1.5× slower tracking clock)."""


def former_defaults(generation: int) -> dict[str, Any]:
    """The EnvConfig overrides that give a run made under defaults `generation` the defaults it ran under."""
    restore: dict[str, Any] = {}
    for changed in sorted(_RESTORED, reverse=True):  # the older generation's value wins
        if generation < changed:
            restore.update(_RESTORED[changed])
    return restore


def without_training_aids(config: EnvConfig, **changes: Any) -> EnvConfig:
    """A copy that starts every episode from the task's true initial state in the true physics and runs it to the
    end: no reference-state or switch-state starts, no early termination off the track, no physics assist.
    Evaluation, the baselines and the students run this."""
    return replace(config, reference_start_share=0.0, track_start_share=0.0, switch_start_share=0.0,
                   track_termination=0.0, assist=AssistConfig(), **changes)


def action_label(config: EnvConfig) -> str:
    """The action mode as evaluation files name it: the mode, with "+feedforward" where `track_feedforward` changes
    what the actions mean (the report then gives it no paper row), "+grasps" where a residual (zero residual:
    the replayed reference) follows searched grasps (`reference.grasp_search`), not the human's, and "+feedback"
    where the object feedback corrects it (`object_feedback`)."""
    residual = config.action_mode == "residual"
    grasps, feedback = residual and config.reference.grasp_search.enabled, residual and config.object_feedback.active
    return (config.action_mode + ("+feedforward" if config.track_feedforward else "") + ("+grasps" if grasps else "")
            + ("+feedback" if feedback else ""))


# The paper's names of the term weights (Table 3), the fields they were before the named terms: run directories
# and commands written with them keep working.
PAPER_WEIGHT_KEYS = {"reward.w_1": "reward.scales.appro", "reward.w_2": "reward.scales.lift",
                     "reward.w_3": "reward.scales.bonus", "reward.w_4": "reward.scales.track"}


def apply_overrides(config: EnvConfig, overrides: Mapping[str, Any]) -> EnvConfig:
    """Set EnvConfig fields in place, dotted for nested ones ({"episode_length": 200, "reward.gate": "or"});
    scalars are coerced to the field's type, an unknown key is an error naming it. The paper's weight names
    (reward.w_1 … w_4) set the named terms' scales."""
    for key, value in overrides.items():
        *parents, name = PAPER_WEIGHT_KEYS.get(key, key).split(".")
        target = config
        for parent in parents:
            target = getattr(target, parent, None)
        if target is None or not hasattr(target, name):
            raise ValueError(f"env override '{key}': EnvConfig has no such field")
        current = getattr(target, name)
        declared = next(f.type for f in fields(target) if f.name == name)
        if (value is None or (isinstance(value, str) and value.lower() == "none")) and "None" in str(declared):
            setattr(target, name, None)
            continue
        if current is None and "int" in str(declared):
            current = 0  # an unset optional count: coerce like an int
        elif current is None and "float" in str(declared):
            current = 0.0  # an unset optional distance: coerce like a float
        scalar = isinstance(current, int | float | str) and not isinstance(current, bool)
        value = type(current)(value) if scalar else value
        choices = _literal_choices(type(target), name)
        if choices and value not in choices:
            raise ValueError(f"env override '{key}': {value!r} is not one of {', '.join(map(repr, choices))}")
        setattr(target, name, value)
    config.__post_init__()
    return config


def _literal_choices(cls: type, name: str) -> tuple:
    """The values a `Literal[...]` field of `cls` allows; () for any other field."""
    hint = get_type_hints(cls)[name]
    return get_args(hint) if get_origin(hint) is Literal else ()
