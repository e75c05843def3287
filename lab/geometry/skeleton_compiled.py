"""Forward kinematics from 6D rotations, with its gradient, compiled with numba: training's fast
joint term (``lab.losses.joint_losses(..., compiled=True)``).

In torch, ``forward_kinematics(skeleton, rot6d_to_matrix(r6), trans)`` is ~20 elementwise ops
over the whole batch for Gram-Schmidt, then 2 x 21 batched 3 x 3 products one joint after
another (each a small-matrix kernel call), and autograd records and
reverses every one. Here one machine-code loop over frames and joints does the same
arithmetic,

    R_j = [b1 b2 b3] from r6_j (Gram-Schmidt, ``lab.geometry.rotations.rot6d_to_matrix``);
    G_0 = R_0, p_0 = t;   G_j = G_parent R_j,   p_j = p_parent + G_parent o_j,

and the backward pass is written out by hand: reverse mode through the same recursion,
children before their parents,

    gG = 0, gp_j = dL/dp_j;   for j = J-1 .. 1 with parent p:
        gR_j  = G_p^T gG_j,   gG_p += gG_j R_j^T + gp_j o_j^T,   gp_p += gp_j;
    gR_0 = gG_0,  dL/dt = gp_0,

then through Gram-Schmidt for each joint (``skeleton_compiled_kernel.backward``). The numbers
are float32 like torch's, summed in another order: they agree with the torch version to float32
rounding, not bit for bit (``tests/test_skeleton_motion.py`` checks values and gradients). numba is
imported on first use (it is a large import). The kernels are cached in ``lab/__pycache__``
(numba's ``cache=True``): the first run on a machine compiles them.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from .rotations import ROT6D_EPS
from .skeleton import Skeleton

__all__ = ["forward_kinematics_6d"]


_KERNELS = None


def _kernels():
    global _KERNELS
    if _KERNELS is None:
        from .skeleton_compiled_kernel import backward, forward

        _KERNELS = forward, backward
    return _KERNELS


class _CompiledFK(torch.autograd.Function):
    @staticmethod
    def forward(ctx, r6: Tensor, trans: Tensor, parents: np.ndarray, offsets: np.ndarray) -> Tensor:
        forward, _ = _kernels()
        x = r6.detach().contiguous().numpy()
        N, J = x.shape[:2]
        rot, glob = np.empty((N, J, 3, 3), np.float32), np.empty((N, J, 3, 3), np.float32)
        pos = np.empty((N, J, 3), np.float32)
        forward(x, trans.detach().contiguous().numpy(), parents, offsets, np.float32(ROT6D_EPS), rot, glob, pos)
        ctx.saved = x, rot, glob, parents, offsets
        return torch.from_numpy(pos)

    @staticmethod
    def backward(ctx, g_pos: Tensor):
        _, backward = _kernels()
        x, rot, glob, parents, offsets = ctx.saved
        g_r6, g_trans = np.empty_like(x), np.empty((x.shape[0], 3), np.float32)
        g = g_pos.detach().contiguous().numpy()
        backward(x, rot, glob, parents, offsets, np.float32(ROT6D_EPS), g, g_r6, g_trans)
        return torch.from_numpy(g_r6), torch.from_numpy(g_trans), None, None


def forward_kinematics_6d(skeleton: Skeleton, r6: Tensor, trans: Tensor) -> Tensor:
    """``lab.geometry.skeleton.forward_kinematics(skeleton, rot6d_to_matrix(r6), trans)`` compiled, with its
    hand-written gradient: r6 (..., J, 6) local rotations in 6D, trans (..., 3) the root's
    position in metres -> (..., J, 3) joint positions in metres. float32 on the CPU only."""
    if r6.dtype != torch.float32 or r6.device.type != "cpu" or trans.dtype != torch.float32:
        raise ValueError(f"forward_kinematics_6d: float32 on the CPU only, got {r6.dtype}/{trans.dtype} on {r6.device}")
    if r6.shape[-2:] != (skeleton.num_joints, 6) or trans.shape[-1] != 3 or trans.shape[:-1] != r6.shape[:-2]:
        raise ValueError(f"forward_kinematics_6d: expected r6 (..., {skeleton.num_joints}, 6) and trans (..., 3) with "
                         f"the same leading shape, got {tuple(r6.shape)} and {tuple(trans.shape)}")
    lead = r6.shape[:-2]
    # a Skeleton's parents precede their children (Skeleton checks it): one pass each way
    parents = np.array([0, *skeleton.parents[1:]], np.int64)
    offsets = np.ascontiguousarray(skeleton.offsets.detach().to(torch.float32).numpy())
    pos = _CompiledFK.apply(r6.reshape(-1, *r6.shape[-2:]), trans.reshape(-1, 3), parents, offsets)
    return pos.reshape(*lead, skeleton.num_joints, 3)
