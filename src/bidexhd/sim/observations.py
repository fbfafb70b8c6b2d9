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
"""

from __future__ import annotations

import torch
from torch import Tensor

from bidexhd.sim.observation_layout import NUM_TIPS


def side_observation(q: dict[str, Tensor], obj_id_onehot: Tensor, prev_action: Tensor,
                     grasp_centre: Tensor | None = None, reference: Tensor | None = None,
                     stage2: Tensor | None = None, reference_joints: Tensor | None = None) -> Tensor:
    """Concatenate blocks into (rows, size) for any stack of rows; targets are added when `grasp_centre` is given,
    the residual mode's scaled (current, next) reference joints (rows, 44) when `reference_joints` is.

    `q` holds joint_pos_scaled, joint_vel, the sensor blocks and `fingertips` (rows, 4, 3).
    """
    n = q["palm_pos"].shape[0]
    blocks = [q["joint_pos_scaled"], q["joint_vel"], q["palm_pos"], q["palm_quat"], q["fingertips"].reshape(n, -1),
              q["obj_pos"], q["obj_quat"], q["obj_linvel"], q["obj_angvel"], obj_id_onehot, prev_action]
    if grasp_centre is not None:
        blocks += [grasp_centre - q["palm_pos"], (grasp_centre[:, None] - q["fingertips"]).reshape(n, 3 * NUM_TIPS),
                   reference - q["obj_pos"], stage2.to(q["palm_pos"].dtype)[:, None]]
    if reference_joints is not None:
        blocks.append(reference_joints)
    return torch.cat(blocks, dim=1)
