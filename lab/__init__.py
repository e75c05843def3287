"""Perpetual Motion Lab: a small, readable library behind the teaching notebooks.

Implements and explains *Perpetual Motion: Generating Unbounded Human Motion*
(Zhang, Black, Tang, 2020). Submodules are imported on demand, so ``import lab`` is cheap:

- ``lab.rotations``  rotation conversions (axis-angle, quaternion w,x,y,z, matrix, 6D columns)
- ``lab.skeleton``   the SMPL 22-joint tree and forward kinematics
- ``lab.motion``     the ``Motion`` container and the paper's 135-D feature vector
- ``lab.io``         AMASS ``.npz``, BVH and DeepMimic loaders/writers
- ``lab.data``       the shipped real mocap samples and the train/test split
- ``lab.canonical``  the paper's "AMASS coordinate" canonical frame
- ``lab.kl``         KL terms and the Charbonnier penalty
- ``lab.models``     the two-stream VRNN, baselines and the pose prior
"""

__version__ = "0.2.0"
