"""Per-side observations: the paper's o_t plus the previous action (and, by default, task targets).

Layout, in order (`observation_layout.policy_layout` defines it; sizes with the LEAP hands):

| block | size | content |
|---|---|---|
| joint_pos | 22 | 6 wrist/arm + 16 hand joint positions, scaled to [-1, 1] by their ranges |
| joint_vel | 22 | joint velocities × `velocity_scale` |
| palm_pos, palm_quat | 3, 4 | palm site pose (world, quaternion w-x-y-z) |
| fingertips | 12 | thumb, index, middle, ring tip positions (world) |
| obj_pos, obj_quat | 3, 4 | own object pose (left: target object, right: tool) |
| obj_linvel, obj_angvel | 3, 3 | own object velocities (world) |
| obj_id | max_objects | one-hot object identifier, stable over the task set |
| prev_action | 22 | previous action in [-1, 1] |
| targets (optional) | 19 | grasp centre − palm (3), − each tip (12); reference − object (3); stage-2 flag (1) |
| reference (residual mode) | 44 | current then next reference joints (`reference_tensors`), scaled like joint_pos |

The paper's teacher sees no target; the public code adds the grasp-centre offsets (its `relps`), and the
reference − object offset and the stage flag are ours (in neither). With `include_targets=False` the observation
is exactly the paper's o_t plus the previous action.

`write_observation` writes the rows, in the torch step and (compiled for one row) in the fused CPU kernel alike;
the residual mode's reference block is the caller's.
"""

from __future__ import annotations

from torch import Tensor

from bidexhd.sim.elementwise import where
from bidexhd.sim.observation_layout import (
    JOINTS,
    NUM_TIPS,
    PROPRIO_BLOCKS,
    QUANTITY_BLOCKS,
    QUANTITY_OFFSETS,
    SENSOR_BLOCKS,
    TARGET_OFFSETS,
    offsets,
    size,
)

FIXED = QUANTITY_OFFSETS["centre"]
"""The state read's columns copied as the observation's fixed blocks (the joints and every sensor block)."""
CENTRE, PALM, TIPS, OBJ_POS = (QUANTITY_OFFSETS[name] for name in ("centre", "palm_pos", "tip0_pos", "obj_pos"))
T_PALM, T_TIPS = TARGET_OFFSETS["centre_minus_palm"], TARGET_OFFSETS["centre_minus_tips"]
T_REFERENCE, T_STAGE2 = TARGET_OFFSETS["reference_minus_object"], TARGET_OFFSETS["stage2"]
PROPRIO = size(PROPRIO_BLOCKS)
assert (QUANTITY_BLOCKS[:4] == PROPRIO_BLOCKS[:4] and offsets(PROPRIO_BLOCKS)["fingertips"] == TIPS
        and QUANTITY_OFFSETS["obj_pos"] == PROPRIO), "the state read no longer starts with the proprioception"


def write_observation(obs, row, q, onehot, prev_action, aim, stage2, include_targets):
    """Write observation rows `obs[row]` (without the residual mode's reference block) from the state read `q`
    (rows, QUANTITY_SIZE), the one-hot object ids, the previous actions (rows, JOINTS), the object's current target
    `aim` (rows, 3: x̂_0 in stage 1, x̂_i in stage 2) and the stage-2 flags (rows,).

    `row` is one row's index in the fused kernel (which compiles this code with numba) and `slice(None)` in torch.
    """
    obs[row, 0:FIXED] = q[row, 0:FIXED]
    start = FIXED
    objects = onehot.shape[1]
    obs[row, start : start + objects] = onehot[row, 0:objects]
    start += objects
    obs[row, start : start + JOINTS] = prev_action[row, 0:JOINTS]
    start += JOINTS
    if not include_targets:
        return
    for k in range(3):  # by component: a slice difference would allocate an array per row in the kernel
        obs[row, start + T_PALM + k] = q[row, CENTRE + k] - q[row, PALM + k]
        for t in range(NUM_TIPS):
            obs[row, start + T_TIPS + 3 * t + k] = q[row, CENTRE + k] - q[row, TIPS + 3 * t + k]
        obs[row, start + T_REFERENCE + k] = aim[row, k] - q[row, OBJ_POS + k]
    obs[row, start + T_STAGE2] = where(stage2[row], 1.0, 0.0)


def quantity_views(q: Tensor) -> dict[str, Tensor]:
    """A state read (rows, QUANTITY_SIZE) as named views, no copies: `joint_pos_scaled`, `joint_vel`, every sensor
    block, `fingertips` (rows, NUM_TIPS, 3), `centre`, `proprio` (the blocks a student also observes) and `matrix`
    (the whole read)."""
    views = {"matrix": q, "joint_pos_scaled": q[:, :JOINTS], "joint_vel": q[:, JOINTS : 2 * JOINTS],
             "proprio": q[:, :PROPRIO], "centre": q[:, CENTRE : CENTRE + 3],
             "fingertips": q[:, TIPS : TIPS + 3 * NUM_TIPS].unflatten(1, (NUM_TIPS, 3))}
    for name, width in SENSOR_BLOCKS:
        views[name] = q[:, QUANTITY_OFFSETS[name] : QUANTITY_OFFSETS[name] + width]
    return views
