"""BiDexHD per-side reward of the two-stage teacher task (paper §4.3: appro, lift, bonus, align, track, total).

One call of `side_reward` scores one side: the left hand against the target object or the right hand
against the tool. Every input is a batched tensor (N, ...) on one device; nothing loops over envs.

Definitions (g = grasp centre, x/q = object position/quaternion, x̂_0/q̂_0 = reference pose,
x_0 = the object's initial position in the simulator, x̂_i = current tracking target):

- r_appro = −‖x_w − g‖ − w_r Σ_tips ‖x_ft − g‖
- r_lift  = (r_pos + w_q r_quat) · 1(‖x_w − g‖ ≤ λ_w ∧ Σ‖x_ft − g‖ ≤ λ_ft)      (∨ with gate="or")
  r_pos   = max(1 − ‖x − x̂_0‖ / ‖x_0 − x̂_0‖, 0),  r_quat = −D_quat(q, q̂_0)
- r_bonus = 1 / (1 + ‖x − x̂_0‖) if ‖x − x̂_0‖ ≤ ε_succ else 0
- r_track = exp(−w_t ‖x − x̂_i‖) in stage 2, else 0
- r_contact = 1(‖x_w − g‖ ≤ contact_distance), paid like r_align: the palm is at the grasp centre (ours, not in
  the paper; weight 0 by default)
- r_action = −mean_j a_j², every step, added to r_total: the side's clipped action. In residual mode a = 0 is the
  replay, so this prices every departure from the reference (exploration noise included) and keeps a residual
  teacher near the replay unless leaving it pays (ours, not in the paper; weight 0 by default)
- r_object_speed = −‖v‖ in stage 1 only, in r_align: the object's linear speed, which prices knocking it about on
  the approach (ours, not in the paper; weight 0 by default)

Stage 2 keeps r_align: the paper writes r_total = r_align + w_4 r_track for both stages, so after the
switch r_lift and r_bonus still pull the object towards the *first* reference pose x̂_0 while r_track
pulls it along the trajectory. That is the default; `align_in_stage2=False` pays r_align in stage 1
only (closer to the public code, where the tracking term replaces the lift term).

r_align = Σ scale · r over the stage-1 terms, r_total = r_align + Σ scale · r over the tracking terms; the scales
are `RewardConfig.scales` (paper: w_1 appro, w_2 lift, w_3 bonus, w_4 track).

The terms are defined once, in `TERMS` below: a name, a value function of the `RewardInputs` (distances and
masks) and the config, the mask that pays it and its group; `row_inputs` measures the inputs from a row of the
state read. `row_reward` evaluates them on torch tensors (the Warp backend and `fused_cpu_step=False`;
`side_reward` is its face for named tensors); the fused CPU kernel (`fused_step`) compiles the *same functions*
with numba, the primitives of sim/elementwise.py rebound to scalar ones, and loops over the terms by index, its
parameters generated from RewardConfig's fields (`kernel_params`). Adding a term: a value function, its `TERMS`
entry and its `RewardScales` field (any parameter it needs is a RewardConfig field), all in this file; a new input
is a `RewardInputs` field measured in `row_inputs`, also in this file, as long as it comes from the state read,
the task's targets or the action. The env's `info["reward_terms"]` and the training log take the names from
`TERM_KEYS`.

The r_* entries of the result are the terms as paid after ablations (a switched-off term is zero);
the d_* entries and the boolean masks are diagnostics computed regardless.
"""

from __future__ import annotations

import collections
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Literal, NamedTuple, get_args, get_type_hints

import torch
from torch import Tensor

# the value functions use only these primitives, which fused_step rebinds to scalar ones (sim/elementwise.py)
from bidexhd.sim.elementwise import cos, exp, maximum, mean_square, where
from bidexhd.sim.observation_layout import NUM_TIPS, QUANTITY_OFFSETS, QUANTITY_SIZE
from bidexhd.sim.vector_math import distance, rotation_angle

CENTRE, PALM, TIPS = QUANTITY_OFFSETS["centre"], QUANTITY_OFFSETS["palm_pos"], QUANTITY_OFFSETS["tip0_pos"]
OBJ_POS, OBJ_QUAT, OBJ_LINVEL = (QUANTITY_OFFSETS[name] for name in ("obj_pos", "obj_quat", "obj_linvel"))


@dataclass(kw_only=True)
class RewardScales:
    """The weight of each named term in r_total, one field per `TERMS` entry, in its order."""

    appro: float = 0.5
    """r_appro in r_align: w_1 (paper Table 3)."""
    lift: float = 1.0
    """r_lift in r_align: w_2 (paper Table 3)."""
    bonus: float = 1.0
    """r_bonus in r_align: w_3 (paper Table 3)."""
    contact: float = 0.0
    """r_contact in r_align (ours, not in the paper): off by default."""
    track: float = 1.0
    """r_track in r_total: w_4 (paper Table 3)."""
    action: float = 0.0
    """r_action in r_total (ours, not in the paper): off by default; e.g. 0.5 anchors a residual teacher at the
    replay."""
    object_speed: float = 0.0
    """r_object_speed in r_align, stage 1 only (ours, not in the paper): off by default; prices knocking the object
    about on the approach."""


@dataclass(kw_only=True)
class RewardConfig:
    scales: RewardScales = field(default_factory=RewardScales)
    """Weight of each named term (`--env reward.scales.lift=2`)."""
    w_r: float = 2.0
    """Weight of the fingertip distance sum in r_appro (paper Table 3)."""
    w_t: float = 15.0
    """Sharpness of the tracking exponential, per metre (paper Table 3)."""
    w_q: float = 0.1
    """Weight of r_quat (per radian) in r_lift. Not given in the paper. The public code adds 0.2·cos(Δθ),
    whose mean slope over [0, π] is 0.4/π ≈ 0.13 per rad; 0.1 keeps that strength and bounds the worst
    case at −0.31, so that satisfying the grasp gate with the object still far from its reference
    orientation (r_pos ≈ 0 at the start of a lift) costs little and grasping is not discouraged."""
    lambda_w: float = 0.12
    """Gate: largest wrist–grasp-centre distance (m) at which r_lift is paid (paper Table 3)."""
    lambda_ft: float = 0.48
    """Gate: largest sum of the fingertip–grasp-centre distances (m) at which r_lift is paid (paper Table 3)."""
    eps_succ: float = 0.1
    """r_bonus is paid within this distance (m) of the reference position; the same test drives the stage
    switch (paper: ε_succ = 0.1 for evaluation; the public code trains with 0.05)."""
    gate: Literal["and", "or"] = "and"
    """How the two gate conditions combine: "and" (paper) or "or" (public code)."""
    quat_distance: Literal["angle", "cosine"] = "angle"
    """D_quat: "angle" = geodesic rotation angle in rad, in [0, π]; "cosine" = 1 − cos(angle), in [0, 2],
    the shape of the public code's cos(Δθ) term."""
    min_lift_distance: float = 0.01
    """Lower bound (m) on ‖x_0 − x̂_0‖ in r_pos: avoids 0/0 when the object starts at its reference and
    keeps r_pos a ramp (1 at the reference, 0 one bound away) instead of a step there."""
    use_stage1: bool = True
    """False = the "w/o stage-1" ablation: no r_align at all, only the tracking terms; the stage machine then
    switches to stage 2 after `free_steps` steps (pass it to StageTracker)."""
    free_steps: int = 100
    """Free-exploration steps before tracking starts in the w/o stage-1 ablation (not given in the paper;
    2 s at 50 Hz)."""
    use_grasp_centre: bool = True
    """False = the "w/o gc" ablation: the object's geometric centre replaces the functional grasp centre in
    r_appro and in the gate (side_reward then needs `geometric_centre`)."""
    use_bonus: bool = True
    """False = the "w/o bonus" ablation: r_bonus is zero (the stage switch still uses the ε_succ test)."""
    align_in_stage2: bool = True
    """Keep paying r_align in stage 2 (paper). False pays it only before the switch."""
    align_to_track: bool = False
    """Stage 2: r_lift and r_bonus measure the object against its current tracking target x̂_i (position and
    orientation) instead of x̂_0, so the alignment terms follow the path rather than pull the object back to where
    it started (ours, not in the paper: False, the default, is the paper's reward). The stage switch and r1 still
    test x̂_0."""
    contact_distance: float = 0.05
    """r_contact is paid while the palm (wrist site) is within this distance (m) of the grasp centre."""


class RewardInputs(NamedTuple):
    """What the terms are computed from, per row: (N,) tensors in `side_reward`, scalars in the fused kernel."""

    d_wrist: Tensor
    """‖x_w − g‖: wrist (palm site) to the grasp centre."""
    d_tips: Tensor
    """Σ_tips ‖x_ft − g‖."""
    d_ref: Tensor
    """‖x − x̂_0‖: object to its first reference position (‖x − x̂_i‖ in stage 2 with `align_to_track`)."""
    d_init: Tensor
    """‖x_0 − x̂_0‖: the object's initial position to its first reference position."""
    d_quat: Tensor
    """D_quat(q, q̂_0) (D_quat(q, q̂_i) in stage 2 with `align_to_track`)."""
    d_track: Tensor
    """‖x − x̂_i‖: object to its current tracking target."""
    action_sq: Tensor
    """mean_j a_j²: the side's clipped action of this step, squared and averaged over its joints."""
    object_speed: Tensor
    """‖v‖: the object's linear speed (m/s)."""
    stage1: Tensor
    """Mask: r_align is paid (stage 1, or stage 2 with align_in_stage2; never in the w/o stage-1 ablation)."""
    lift: Tensor
    """Mask: stage1 and the grasp gate holds."""
    bonus: Tensor
    """Mask: stage1, within ε_succ of x̂_0 and the bonus not ablated."""
    stage2: Tensor
    """Mask: the env is tracking."""
    before_switch: Tensor
    """Mask: stage 1 (never in the w/o stage-1 ablation), whatever `align_in_stage2` says."""
    always: Tensor
    """Mask: every step (the regularising terms)."""
    gate: Tensor
    """Mask: the grasp gate holds, whether or not r_lift is paid (a diagnostic)."""
    within_succ: Tensor
    """Mask: the object is within ε_succ of x̂_0 (of x̂_i with `align_to_track` in stage 2), paid or not."""


def reward_inputs(c, d_wrist, d_tips, d_ref, d_init, angle, d_track, stage2, action_sq, object_speed) -> RewardInputs:
    """A side's RewardInputs from its distances: (N,) tensors in `row_reward`, one row's numbers in the fused
    kernel, which compiles this same code (sim/elementwise.py); `c` is `kernel_params(config)`. `d_ref` and `angle`
    are the object's distance from x̂_0 and rotation (rad) from q̂_0, or in stage 2 with `align_to_track` its rotation
    from q̂_i (the caller measures the one that applies; the distance is switched here)."""
    if c.align_to_track:
        d_ref = where(stage2, d_track, d_ref)
    near_wrist, near_tips = d_wrist <= c.lambda_w, d_tips <= c.lambda_ft
    gate = where(near_wrist, near_tips, False) if c.gate == GATE_AND else where(near_wrist, True, near_tips)
    d_quat = 1 - cos(angle) if c.quat_distance == QUAT_COSINE else angle
    paid = where(stage2, c.align_in_stage2 and c.use_stage1, c.use_stage1)
    within_succ = d_ref <= c.eps_succ
    bonus = where(within_succ, paid, False) if c.use_bonus else where(within_succ, False, False)
    return RewardInputs(d_wrist, d_tips, d_ref, d_init, d_quat, d_track, action_sq, object_speed, paid,
                        where(gate, paid, False), bonus, stage2, where(stage2, False, c.use_stage1),
                        where(stage2, True, True), gate, within_succ)


def row_inputs(c, q, row, reference_pos, initial_pos, track_target, aim_quat, stage2, action) -> RewardInputs:
    """RewardInputs of the rows `row` of a state read `q` (rows, QUANTITY_SIZE: its palm, tips, object pose and
    grasp centre), against x̂_0 (`reference_pos`), x_0 (`initial_pos`), x̂_i (`track_target`), all (rows, 3), the
    rotation the object is measured against (`aim_quat`, (rows, 4): q̂_0, or q̂_i in stage 2 with
    `align_to_track`), the stage-2 flags (rows,) and the clipped actions (rows, joints).

    `row` is one index in the fused kernel, which compiles this code, and `slice(None)` in torch.
    """
    cx, cy, cz = q[row, CENTRE], q[row, CENTRE + 1], q[row, CENTRE + 2]
    d_wrist = distance(q[row, PALM], q[row, PALM + 1], q[row, PALM + 2], cx, cy, cz)
    d_tips = 0.0
    for t in range(NUM_TIPS):
        tip = TIPS + 3 * t
        d_tips += distance(q[row, tip], q[row, tip + 1], q[row, tip + 2], cx, cy, cz)
    ox, oy, oz = q[row, OBJ_POS], q[row, OBJ_POS + 1], q[row, OBJ_POS + 2]
    rx, ry, rz = reference_pos[row, 0], reference_pos[row, 1], reference_pos[row, 2]
    d_init = distance(initial_pos[row, 0], initial_pos[row, 1], initial_pos[row, 2], rx, ry, rz)
    d_track = distance(ox, oy, oz, track_target[row, 0], track_target[row, 1], track_target[row, 2])
    angle = rotation_angle(q[row, OBJ_QUAT], q[row, OBJ_QUAT + 1], q[row, OBJ_QUAT + 2], q[row, OBJ_QUAT + 3],
                           aim_quat[row, 0], aim_quat[row, 1], aim_quat[row, 2], aim_quat[row, 3])
    speed = distance(q[row, OBJ_LINVEL], q[row, OBJ_LINVEL + 1], q[row, OBJ_LINVEL + 2], 0.0, 0.0, 0.0)
    return reward_inputs(c, d_wrist, d_tips, distance(ox, oy, oz, rx, ry, rz), d_init, angle, d_track, stage2[row],
                         mean_square(action[row]), speed)


def _appro(f: RewardInputs, c: KernelParams):
    return -f.d_wrist - c.w_r * f.d_tips


def _lift(f: RewardInputs, c: KernelParams):
    r_pos = maximum(1 - f.d_ref / maximum(f.d_init, c.min_lift_distance), 0.0)
    return r_pos - c.w_q * f.d_quat


def _bonus(f: RewardInputs, c: KernelParams):
    return 1 / (1 + f.d_ref)


def _contact(f: RewardInputs, c: KernelParams):
    return where(f.d_wrist <= c.contact_distance, 1.0, 0.0)


def _track(f: RewardInputs, c: KernelParams):
    return exp(-c.w_t * f.d_track)


def _action(f: RewardInputs, c: KernelParams):
    return -f.action_sq


def _object_speed(f: RewardInputs, c: KernelParams):
    return -f.object_speed


class Term(NamedTuple):
    name: str
    """r_<name> in the results and in info["reward_terms"]; its weight is RewardScales.<name>."""
    value: Callable
    """(RewardInputs, kernel_params(config)) -> the term's value before its mask."""
    paid: str
    """The RewardInputs mask under which it is paid (zero elsewhere)."""
    group: Literal["align", "total"]
    """Summed into r_align (stage-1 alignment), or added to r_align in r_total (tracking and regularising)."""


TERMS = (
    Term("appro", _appro, "stage1", "align"),
    Term("lift", _lift, "lift", "align"),
    Term("bonus", _bonus, "bonus", "align"),
    Term("contact", _contact, "stage1", "align"),
    Term("track", _track, "stage2", "total"),
    Term("action", _action, "always", "total"),
    Term("object_speed", _object_speed, "before_switch", "align"),
)
"""Every reward term, in the order the scales, the results and the fused kernel's output rows follow."""
TERM_KEYS = (*(f"r_{t.name}" for t in TERMS), "r_align", "r_total")
"""The keys of side_reward's terms, of the env's info["reward_terms"] and of the training log."""
assert tuple(f.name for f in fields(RewardScales)) == tuple(t.name for t in TERMS), "RewardScales must follow TERMS"
assert all(t.paid in RewardInputs._fields for t in TERMS)


def scale_values(config: RewardConfig) -> tuple[float, ...]:
    """The terms' weights in TERMS order."""
    return tuple(float(getattr(config.scales, t.name)) for t in TERMS)


def row_reward(config: RewardConfig, q: Tensor, *, reference_pos: Tensor, initial_pos: Tensor, track_target: Tensor,
               aim_quat: Tensor, stage2: Tensor, action: Tensor) -> dict[str, Tensor]:
    """Reward terms of every row of a state read `q` (rows, QUANTITY_SIZE), as (rows,) tensors: each term as paid
    after ablations, r_align, r_total and the diagnostics (`row_inputs` says what the other arguments hold)."""
    params = kernel_params(config)
    f = row_inputs(params, q, slice(None), reference_pos, initial_pos, track_target, aim_quat, stage2.to(torch.bool),
                   action)
    out, align, track = {}, torch.zeros_like(f.d_ref), torch.zeros_like(f.d_ref)
    for term, scale in zip(TERMS, params.scales, strict=True):
        value = term.value(f, params) * getattr(f, term.paid)
        out[f"r_{term.name}"] = value
        if scale == 0:
            continue
        if term.group == "align":
            align = align + scale * value
        else:
            track = track + scale * value
    diagnostics = ("d_wrist", "d_tips", "d_ref", "d_init", "d_quat", "d_track", "gate", "within_succ")
    return {**out, "r_align": align, "r_total": align + track, **{name: getattr(f, name) for name in diagnostics}}


def aim_rotation(config: RewardConfig, stage2: Tensor, reference_quat: Tensor, track_quat: Tensor | None) -> Tensor:
    """The rotation D_quat measures the object against, per row: q̂_0, or q̂_i in stage 2 with `align_to_track`."""
    if not config.align_to_track:
        return reference_quat
    if track_quat is None:
        raise ValueError("align_to_track=True needs track_quat")
    return torch.where(stage2.to(torch.bool)[:, None], track_quat, reference_quat)


def side_reward(config: RewardConfig, *, wrist_pos: Tensor, fingertip_pos: Tensor, grasp_centre: Tensor,
                object_pos: Tensor, object_quat: Tensor, reference_pos: Tensor, reference_quat: Tensor,
                initial_pos: Tensor, track_target: Tensor, stage2: Tensor, action: Tensor,
                geometric_centre: Tensor | None = None, track_quat: Tensor | None = None,
                object_linvel: Tensor | None = None) -> dict[str, Tensor]:
    """Reward terms of one side for N envs, from named tensors: `row_reward` of a state read holding them.

    Shapes: wrist_pos, grasp_centre, geometric_centre, object_pos, reference_pos (x̂_0), initial_pos (x_0)
    and track_target (x̂_i) (N, 3); fingertip_pos (N, NUM_TIPS, 3); object_quat, reference_quat and track_quat
    (q̂_i, needed with `align_to_track`) (N, 4) w-x-y-z; stage2 (N,) bool; action (N, joints), the side's clipped
    action; object_linvel (N, 3) (None: at rest). Every returned tensor has shape (N,).
    """
    if config.use_grasp_centre:
        centre = grasp_centre
    elif geometric_centre is None:
        raise ValueError("use_grasp_centre=False needs geometric_centre")
    else:
        centre = geometric_centre
    n = object_pos.shape[0]
    q = torch.zeros(n, QUANTITY_SIZE, dtype=object_pos.dtype, device=object_pos.device)
    q[:, PALM : PALM + 3], q[:, TIPS : TIPS + 3 * NUM_TIPS] = wrist_pos, fingertip_pos.reshape(n, 3 * NUM_TIPS)
    q[:, OBJ_POS : OBJ_POS + 3], q[:, OBJ_QUAT : OBJ_QUAT + 4], q[:, CENTRE : CENTRE + 3] = (object_pos, object_quat,
                                                                                         centre)
    if object_linvel is not None:
        q[:, OBJ_LINVEL : OBJ_LINVEL + 3] = object_linvel
    return row_reward(config, q, reference_pos=reference_pos, initial_pos=initial_pos, track_target=track_target,
                      aim_quat=aim_rotation(config, stage2, reference_quat, track_quat), stage2=stage2,
                      action=action)


CHOICES = {name: get_args(hint) for name, hint in get_type_hints(RewardConfig).items() if get_args(hint)}
"""RewardConfig's Literal fields and their values; the fused kernel sees a choice as its index here."""
GATE_AND, QUAT_COSINE = CHOICES["gate"].index("and"), CHOICES["quat_distance"].index("cosine")
KernelParams = collections.namedtuple("KernelParams", [f.name for f in fields(RewardConfig)], module=__name__)
"""RewardConfig as numba reads it (generated from its fields: a new field reaches the kernel by itself)."""


def kernel_params(config: RewardConfig) -> KernelParams:
    """RewardConfig's values for the fused kernel: numbers as floats, counts as ints, switches as bools, a choice
    as its index in CHOICES, the scales as a tuple in TERMS order."""
    values = {}
    for f in fields(config):
        value = getattr(config, f.name)
        if f.name == "scales":
            values[f.name] = scale_values(config)
        elif f.name in CHOICES:
            if value not in CHOICES[f.name]:
                raise ValueError(f"RewardConfig.{f.name} '{value}' is not one of {', '.join(CHOICES[f.name])}")
            values[f.name] = CHOICES[f.name].index(value)
        elif isinstance(value, bool | int):
            values[f.name] = value
        else:
            values[f.name] = float(value)
    return KernelParams(**values)
