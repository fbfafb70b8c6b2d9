"""The CPU backend's post-physics work of one control step in one compiled loop (numba).

`BimanualEnv` on the CPU backend spends, besides the physics, a few hundred eager torch operations per control
step on the state read, the two-stage reward, the stage machine, r1/r2 and the observations: ~0.7 ms whatever the
batch size, against ~2.6 ms of physics for 16 worlds (BENCHMARKS.md). This module does the same work in one
numba-compiled pass over the envs, writing into numpy arrays that torch views without copying.

Not repeated here, but compiled from the torch path's own functions (`_scalar_version`: the same code, the
primitives of sim/elementwise.py rebound to scalar ones):
- the reward terms and their weights (`reward.TERMS`, looped over by index; their parameters `reward.kernel_params`,
  generated from RewardConfig's fields), their inputs measured from the state read (`reward.row_inputs`) and the
  gates and masks they are paid under (`reward.reward_inputs`);
- the stage machine and its clocks (`stages.stage_transition`, `raw_tracking_index`, `tracking_index`,
  `reference_frame`);
- the metrics' per-threshold clocks (`metrics.threshold_clock`, `commit_index`);
- the early terminations (sim/terminations.py);
- the vector maths of the state read and of every distance and angle (sim/vector_math.py);
- the observation rows (`observations.write_observation`).
What is left here is the loop over the envs, where each row's inputs sit in the physics' arrays, and the sums and
gathers torch writes as one call. The torch path
(`BimanualEnv._read`, `reward.row_reward`, `BimanualEnv._observations`) runs on the Warp backend and with
`EnvConfig.fused_cpu_step=False`; tests/test_fused_step.py steps both side by side on real tasks and every ablation
switch, and tests/test_elementwise.py compares each shared function, torch batch against compiled row.

Rows follow the env's stacking: row i is env i's left hand, row N + i its right hand.
"""

from __future__ import annotations

import hashlib
import math
import types
from pathlib import Path
from typing import NamedTuple

import numba
import numpy as np

from bidexhd.sim import (
    elementwise,
    leap_constants,
    metrics,
    observation_layout,
    observations,
    reward,
    stages,
    terminations,
    vector_math,
)
from bidexhd.sim.observation_layout import (
    JOINTS,
    QUANTITY_OFFSETS,
    REFERENCE_SIZE,
    SENSOR_BLOCKS,
)
from bidexhd.sim.reward import TERM_KEYS, TERMS, KernelParams

# Every offset below comes from observation_layout and every reward term from reward.TERMS. numba compiles them in
# as constants and its cache keys on this file only: `_drop_stale_cache` (end of the file) empties it when one of
# those modules changes.
SENSORS = observation_layout.size(SENSOR_BLOCKS)
WRIST_DOF = leap_constants.WRIST_DOF
# columns of a state-read row (observation_layout.QUANTITY_BLOCKS); the sensors follow each other, as read
SENSOR_START, CENTRE = QUANTITY_OFFSETS["palm_pos"], QUANTITY_OFFSETS["centre"]
OBJ_POS, OBJ_QUAT = QUANTITY_OFFSETS["obj_pos"], QUANTITY_OFFSETS["obj_quat"]
# the output rows of the reward: every term of reward.TERMS, then r_align and r_total
NUM_TERMS = len(TERMS)
ALIGN_ROW, TOTAL_ROW = TERM_KEYS.index("r_align"), TERM_KEYS.index("r_total")
IN_ALIGN = tuple(t.group == "align" for t in TERMS)


class StepParams(NamedTuple):
    """Scalars of the reward, stage machine and termination (`params_from_config` builds them)."""

    reward: KernelParams  # RewardConfig's fields, generated (reward.kernel_params)
    u: int
    free_steps: int  # -1: stage 1 ends on the ε_succ hold, not after a fixed number of steps
    velocity_scale: float
    table_height: float
    fall_depth: float
    max_object_distance: float
    workspace_x: float
    workspace_y: float
    include_targets: bool
    track_termination: float  # 0: stage 2 never ends off the track
    feedforward: bool  # track_feedforward: write the wrist displacement of the next control step
    residual: bool  # residual action mode: observe the reference joints and write the next targets' reference


class Layout(NamedTuple):
    """Where each row's inputs are: columns of the physics state and sensors, joint ranges (both sides' 44)."""

    qpos_cols: np.ndarray  # (44,) int64, left hand's 22 then the right's
    qvel_cols: np.ndarray  # (44,) int64
    sensor_cols: np.ndarray  # (64,) int64, left's 32 then the right's
    low: np.ndarray  # (44,) float32
    span: np.ndarray  # (44,) float32


class TaskArrays(NamedTuple):
    centre_local: np.ndarray  # (2N, 3) float32 grasp or geometric centre in the object frame
    reference_pos: np.ndarray  # (2N, 3)
    reference_quat: np.ndarray  # (2N, 4)
    track_pos: np.ndarray  # (2N, L, 3)
    track_quat: np.ndarray  # (2N, L, 4)
    track_length: np.ndarray  # (N,) int64
    frequency: np.ndarray  # (N,) int64
    onehot: np.ndarray  # (2N, max_objects) float32: the one-hot object identifiers
    initial_pos: np.ndarray  # (2N, 3) the object's position at reset


class ReferenceArrays(NamedTuple):
    """Residual mode's reference joints (reference_tensors.ReferenceTensors as numpy views) and the output row of
    the next control step's reference targets; 1-row placeholders in the other modes."""

    stage1: np.ndarray  # (2N, L1, 22) float32
    stage1_length: np.ndarray  # (N,) int64
    track: np.ndarray  # (2N, L2, 22) float32
    track_length: np.ndarray  # (N,) int64
    next: np.ndarray  # (N, 44) float32, written: the reference the next control step's residual is added to, or
    # the feedforward displacement
    origin: np.ndarray  # (N,) int64: the tracked row the feedforward displacement is measured from


class StageArrays(NamedTuple):
    """Views of StageTracker's tensors."""

    consecutive: np.ndarray
    step: np.ndarray
    reach_step: np.ndarray
    stage2: np.ndarray


class MetricArrays(NamedTuple):
    """Views of EpisodeMetrics' tensors."""

    eps: np.ndarray  # (K,) float32
    run: np.ndarray  # (K, N) int64
    r1: np.ndarray  # (K, N) bool: also threshold k's stage 2
    elapsed: np.ndarray  # (K, N) int64: steps since threshold k's hold was met, -1 before
    hits: np.ndarray  # (K, N) int64
    pending: np.ndarray  # (K, N) bool
    index: np.ndarray  # (K, N) int64
    length: np.ndarray  # (N,) int64


class Outputs(NamedTuple):
    """One slot of the kernel's outputs (fused_post_step: two slots, written in turn, so that the previous
    step's tensors stay valid while skrl's memory and the train loop still read them)."""

    quantities: np.ndarray  # (2N, QUANTITY_SIZE) float32
    observations: np.ndarray  # (2N, observation size) float32
    terms: np.ndarray  # (2, len(TERM_KEYS), N) float32: side, term, env
    terminated: np.ndarray  # (N, 1) bool: the tracked segment is finished, an object is lost (or off the track) or the
    # physics blew up
    truncated: np.ndarray  # (N, 1) bool: the episode ran out of time


ABSOLUTE, DELTA, RESIDUAL = 0, 1, 2
ACTION_MODES = {"absolute": ABSOLUTE, "delta": DELTA, "residual": RESIDUAL}


@numba.njit(cache=True, inline="always")
def _maximum(x, y):
    return max(x, y)


@numba.njit(cache=True, inline="always")
def _minimum(x, y):
    return min(x, y)


@numba.njit(cache=True, inline="always")
def _exp(x):
    return math.exp(x)


@numba.njit(cache=True, inline="always")
def _where(condition, x, y):
    return x if condition else y


@numba.njit(cache=True, inline="always")
def _cos(x):
    return math.cos(x)


@numba.njit(cache=True, inline="always")
def _sqrt(x):
    return math.sqrt(x)


@numba.njit(cache=True, inline="always")
def _mean_square(x):
    total = 0.0
    for value in x:
        total += value * value
    return total / x.shape[0]


@numba.njit(cache=True, inline="always")
def _atan2(y, x):
    return math.atan2(y, x)


@numba.njit(cache=True, inline="always")
def _absolute(x):
    return abs(x)


SCALAR_PRIMITIVES = {"maximum": _maximum, "minimum": _minimum, "exp": _exp, "cos": _cos, "sqrt": _sqrt,
                     "atan2": _atan2, "absolute": _absolute, "mean_square": _mean_square, "where": _where}
"""The scalar bindings of sim/elementwise.py's primitives (its torch ones work on batches)."""
assert set(SCALAR_PRIMITIVES) == {name for name in dir(elementwise) if not name.startswith("_")} - {
    "annotations", "torch"}, "every primitive of sim/elementwise.py needs a scalar binding here"


def _scalar_version(function, **calls):
    """A torch-path function compiled for one row: the same code, the elementwise primitives bound to scalar ones
    and the functions it calls (`calls`: name -> their scalar version) to those."""
    namespace = {**function.__globals__, **SCALAR_PRIMITIVES, **calls}
    return numba.njit(inline="always")(types.FunctionType(function.__code__, namespace, function.__name__))


_stage_transition = _scalar_version(stages.stage_transition)
_raw_tracking_index = _scalar_version(stages.raw_tracking_index)
_tracking_index = _scalar_version(stages.tracking_index, raw_tracking_index=_raw_tracking_index)
_reference_frame = _scalar_version(stages.reference_frame)
_threshold_clock = _scalar_version(metrics.threshold_clock)
_commit_index = _scalar_version(metrics.commit_index)
_reward_inputs = _scalar_version(reward.reward_inputs)
_object_lost = _scalar_version(terminations.object_lost)
_terminations_off_track = _scalar_version(terminations.off_track)
_distance = _scalar_version(vector_math.distance)
_rotation_angle = _scalar_version(vector_math.rotation_angle)
_posed_point = _scalar_version(vector_math.posed_point)
_scaled_joint = _scalar_version(vector_math.scaled_joint)
_write_observation = _scalar_version(observations.write_observation)
_row_inputs = _scalar_version(reward.row_inputs, distance=_distance, rotation_angle=_rotation_angle,
                              reward_inputs=_reward_inputs)


def _compile_term_values():
    """(RewardInputs, KernelParams) -> every term's paid value in TERMS order, one compiled function. Generated:
    numba loops over a tuple of values by index, not over a tuple of functions."""
    namespace = {f"value{k}": _scalar_version(term.value) for k, term in enumerate(TERMS)}
    values = ", ".join(f"value{k}(f, c) if f.{term.paid} else 0.0" for k, term in enumerate(TERMS))
    exec(f"def term_values(f, c):\n    return ({values},)\n", namespace)
    return numba.njit(inline="always")(namespace["term_values"])


_term_values = _compile_term_values()


@numba.njit(cache=True)
def joint_controls(left, right, previous, low, span, smoothing, mode, delta_scale, residual_scale, reference, residual,
                   actuators, action, targets, ctrl, stacked):
    """Both hands' actions (N, 22) each → clipped actions and joint targets (N, 44), MuJoCo ctrl (N, nu) and the
    actions stacked by side (2N, 22). Absolute: the target moves `smoothing` of the way from `previous` to the
    commanded joint value; delta: it moves by action × delta_scale × range, inside the range; residual: the offset
    `residual` (N, 44, updated in place) moves `smoothing` of the way to action × residual_scale and the target is
    reference + offset, inside the range. In the absolute and delta modes a nonzero `reference` (the feedforward
    displacement, EnvConfig.track_feedforward) is added to the control, inside the range, while `targets` keep the
    smoothed policy targets. Float32 arithmetic throughout, whichever backend steps the physics next."""
    n, one, half = left.shape[0], np.float32(1.0), np.float32(0.5)
    for i in range(n):
        for c in range(2 * JOINTS):
            side, j = c // JOINTS, c % JOINTS
            a = min(max(left[i, j] if side == 0 else right[i, j], -one), one)
            if mode == ABSOLUTE:
                target = previous[i, c] + smoothing[c] * (low[c] + half * (a + one) * span[c] - previous[i, c])
            elif mode == DELTA:
                target = min(max(previous[i, c] + a * (delta_scale * span[c]), low[c]), low[c] + span[c])
            else:
                offset = residual[i, c] + smoothing[c] * (a * residual_scale[c] - residual[i, c])
                residual[i, c] = offset
                target = min(max(reference[i, c] + offset, low[c]), low[c] + span[c])
            action[i, c], targets[i, c], stacked[side * n + i, j] = a, target, a
            if mode != RESIDUAL and reference[i, c] != 0:
                target = min(max(target + reference[i, c], low[c]), low[c] + span[c])
            ctrl[i, actuators[c]] = target


@numba.njit(cache=True)
def _read_row(state, sensors, env, side, lay, task, row, out_q, scale):
    """Scaled joints, velocities, sensors and the posed centre of one row into out_q[row]."""
    for j in range(JOINTS):
        c = side * JOINTS + j
        out_q[row, j] = _scaled_joint(state[env, lay.qpos_cols[c]], lay.low[c], lay.span[c])
        out_q[row, JOINTS + j] = state[env, lay.qvel_cols[c]] * scale
    for k in range(SENSORS):
        out_q[row, SENSOR_START + k] = sensors[env, lay.sensor_cols[side * SENSORS + k]]
    v = task.centre_local[row]
    out_q[row, CENTRE], out_q[row, CENTRE + 1], out_q[row, CENTRE + 2] = _posed_point(
        out_q[row, OBJ_POS], out_q[row, OBJ_POS + 1], out_q[row, OBJ_POS + 2], out_q[row, OBJ_QUAT],
        out_q[row, OBJ_QUAT + 1], out_q[row, OBJ_QUAT + 2], out_q[row, OBJ_QUAT + 3], v[0], v[1], v[2])


@numba.njit(cache=True)
def _reward_row(p, q, row, task, targets, aims, stage2_rows, action, terms):
    """The reward terms of one row (reward.row_reward): its inputs from `reward.row_inputs`, the terms and their
    weights from reward.TERMS."""
    r = p.reward
    inputs = _row_inputs(r, q, row, task.reference_pos, task.initial_pos, targets, aims, stage2_rows, action)
    values = _term_values(inputs, r)
    side, env = divmod(row, terms.shape[2])
    align, track = 0.0, 0.0
    for k in range(NUM_TERMS):
        terms[side, k, env] = values[k]
        if r.scales[k] == 0.0:
            continue
        if IN_ALIGN[k]:
            align += r.scales[k] * values[k]
        else:
            track += r.scales[k] * values[k]
    terms[side, ALIGN_ROW, env] = align
    terms[side, TOTAL_ROW, env] = align + track


@numba.njit(cache=True)
def _lost(p, q, row) -> bool:
    """The object fell below the table or left the reach of the hands (BimanualEnv._fell)."""
    x, y, z = q[row, OBJ_POS], q[row, OBJ_POS + 1], q[row, OBJ_POS + 2]
    return _object_lost(x, y, z, p.table_height, p.fall_depth, p.max_object_distance, p.workspace_x, p.workspace_y)


@numba.njit(cache=True)
def _off_track(p, q, row, task, index, stage2) -> bool:
    """The object is farther than `track_termination` from its tracking target (BimanualEnv._off_track)."""
    if p.track_termination <= 0.0:
        return False
    o, target = OBJ_POS, task.track_pos[row, index]
    distance = _distance(q[row, o], q[row, o + 1], q[row, o + 2], target[0], target[1], target[2])
    return _terminations_off_track(distance, p.track_termination, stage2)


@numba.njit(cache=True)
def _reference_row(ref, st, env, ahead):
    """Row index into stage1 (stage 1) or track (stage 2) of env `env`, `ahead` steps on (reference_tensors)."""
    return _reference_frame(st.step[env], st.reach_step[env], st.stage2[env], ahead, ref.stage1_length[env],
                            ref.track_length[env])


@numba.njit(cache=True)
def _write_reference(ref, st, env, n, lay, obs):
    """Residual mode: the next step's reference targets of env `env`, and both rows' scaled current and next
    reference joints at the end of their observations."""
    now, ahead = _reference_row(ref, st, env, 0), _reference_row(ref, st, env, 1)
    source = ref.track if st.stage2[env] else ref.stage1
    start = obs.shape[1] - REFERENCE_SIZE
    for side in range(2):
        row = side * n + env
        for j in range(JOINTS):
            c = side * JOINTS + j
            ref.next[env, c] = source[row, ahead, j]
            obs[row, start + j] = _scaled_joint(source[row, now, j], lay.low[c], lay.span[c])
            obs[row, start + JOINTS + j] = _scaled_joint(source[row, ahead, j], lay.low[c], lay.span[c])


@numba.njit(cache=True)
def _write_feedforward(ref, st, env, n):
    """track_feedforward: env `env`'s wrist displacement from its origin row to the next control step's tracked row
    (reference_tensors.feedforward_displacement)."""
    ahead = _reference_row(ref, st, env, 1)
    origin = min(ref.origin[env], ref.track_length[env] - 1)
    for side in range(2):
        row = side * n + env
        for j in range(JOINTS):
            moved = st.stage2[env] and j < WRIST_DOF
            ref.next[env, side * JOINTS + j] = ref.track[row, ahead, j] - ref.track[row, origin, j] if moved else 0.0


@numba.njit(cache=True)
def post_step(advance, state, sensors, p, lay, task, st, me, prev_action, out, blown, episode_step, episode_length,
              reference):
    """After the physics: read every row, and with `advance` move the stage machine, the metrics and the episode
    clock one step, score the reward and decide terminations; then write the observations. Without `advance`
    (after resets) only the read and the observations happen, from the current stage state. Returns the number
    of envs whose episode ends now."""
    n, done = task.track_length.shape[0], 0
    d_ref = np.empty(2)
    # per row, the targets the shared row functions read (reward.row_inputs, observations.write_observation)
    stage2_rows, track_targets = np.empty(2 * n, np.bool_), np.empty((2 * n, 3), np.float32)
    aims, quat_aims = np.empty((2 * n, 3), np.float32), np.empty((2 * n, 4), np.float32)
    for env in range(n):
        for side in range(2):
            row = side * n + env
            _read_row(state, sensors, env, side, lay, task, row, out.quantities, p.velocity_scale)
            ref = task.reference_pos[row]
            o = OBJ_POS
            d_ref[side] = _distance(out.quantities[row, o], out.quantities[row, o + 1], out.quantities[row, o + 2],
                                    ref[0], ref[1], ref[2])
        if advance:  # StageTracker.update
            both = d_ref[0] <= p.reward.eps_succ and d_ref[1] <= p.reward.eps_succ
            st.consecutive[env], st.step[env], st.reach_step[env], st.stage2[env] = _stage_transition(
                st.consecutive[env], st.step[env], st.reach_step[env], st.stage2[env], both, p.u, p.free_steps)
        stage2 = st.stage2[env]
        raw = _raw_tracking_index(st.step[env], st.reach_step[env], task.frequency[env], 0)
        last = task.track_length[env] - 1
        index = _tracking_index(st.step[env], st.reach_step[env], stage2, task.frequency[env], task.track_length[env],
                                0)
        lost = False
        for side in range(2):
            row = side * n + env
            stage2_rows[row], track_targets[row] = stage2, task.track_pos[row, index]
            aims[row] = task.track_pos[row, index] if stage2 else task.reference_pos[row]
            quat_aims[row] = task.track_quat[row, index] if p.reward.align_to_track and stage2 else \
                task.reference_quat[row]
            if advance:
                _reward_row(p, out.quantities, row, task, track_targets, quat_aims, stage2_rows, prev_action,
                            out.terms)
                lost = lost or _lost(p, out.quantities, row) or _off_track(p, out.quantities, row, task, index,
                                                                           stage2)
            _write_observation(out.observations, row, out.quantities, task.onehot, prev_action, aims, stage2_rows,
                               p.include_targets)
        if p.residual:
            _write_reference(reference, st, env, n, lay, out.observations)
        elif p.feedforward:
            _write_feedforward(reference, st, env, n)
        if advance:
            episode_step[env] += 1
            out.terminated[env, 0] = (stage2 and raw >= last) or lost or blown[env]
            out.truncated[env, 0] = episode_step[env] >= episode_length[env] and not out.terminated[env, 0]
            if out.terminated[env, 0] or out.truncated[env, 0]:
                done += 1
            _advance_metrics(me, env, n, d_ref, out.quantities, task, p.u)
    return done


@numba.njit(cache=True)
def _advance_metrics(me, env, n, d_ref, q, task, u):
    """EpisodeMetrics.update for one env and every threshold, each on its own stage clock: the objects'
    positions in q (rows env, n + env) against the track at that threshold's index."""
    length, f, o = task.track_length[env], task.frequency[env], OBJ_POS
    for k in range(me.eps.shape[0]):
        eps = me.eps[k]
        me.run[k, env], me.r1[k, env], me.elapsed[k, env], index = _threshold_clock(
            me.run[k, env], me.r1[k, env], me.elapsed[k, env], d_ref[0] <= eps and d_ref[1] <= eps, u, f, length)
        if not me.r1[k, env]:  # threshold k is still in its stage 1: nothing to commit
            continue
        within = True
        for side in range(2):
            row = side * n + env
            target = task.track_pos[row, index]
            d_track = _distance(q[row, o], q[row, o + 1], q[row, o + 2], target[0], target[1], target[2])
            within = within and d_track <= eps
        me.hits[k, env], me.pending[k, env], me.index[k, env] = _commit_index(
            True, me.pending[k, env], me.index[k, env], me.hits[k, env], index, within)
    me.length[env] = length


def params_from_config(config, table_height: float, workspace_centre: tuple[float, float]) -> StepParams:
    """StepParams of an EnvConfig (its RewardConfig, u, free steps, termination and observation options)."""
    r = config.reward
    return StepParams(
        reward=reward.kernel_params(r), u=int(config.u), free_steps=-1 if r.use_stage1 else int(r.free_steps),
        velocity_scale=float(config.velocity_scale), table_height=float(table_height),
        fall_depth=float(config.fall_depth), max_object_distance=float(config.max_object_distance),
        workspace_x=float(workspace_centre[0]), workspace_y=float(workspace_centre[1]),
        include_targets=bool(config.include_targets), track_termination=float(config.track_termination),
        feedforward=bool(config.track_feedforward), residual=config.action_mode == "residual")


def _drop_stale_cache() -> None:
    """numba keys its cache on this file's time stamp, but the kernels compile in the reward terms and the layout of
    other modules: empty the cache when their sources change (a stamp file beside numba's index)."""
    modules = (reward, observation_layout, observations, vector_math, leap_constants, elementwise, stages, metrics,
               terminations)
    sources = (Path(__file__), *(Path(m.__file__) for m in modules))
    digest = hashlib.sha256(b"".join(path.read_bytes() for path in sources)).hexdigest()
    dispatchers = [v for v in globals().values() if isinstance(v, numba.core.registry.CPUDispatcher)
                   and getattr(v, "_cache", None) is not None and hasattr(v._cache, "_cache_path")]
    if not dispatchers:
        return
    stamp = Path(dispatchers[0]._cache._cache_path) / "fused_step.sources"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return
        for dispatcher in dispatchers:
            dispatcher._cache.flush()
        stamp.write_text(digest)
    except OSError:  # a read-only cache: numba then compiles without it
        pass


_drop_stale_cache()
