"""Motion file formats: AMASS ``.npz``, BVH, ASCII FBX 6.x and DeepMimic JSON, to and from ``Motion``.

Every loader raises ``MotionFormatError`` (naming the file and the problem) for bad input.
"""

from .amass import load_amass, save_amass
from .bvh import load_bvh, save_bvh
from .deepmimic import load_deepmimic
from .errors import MotionFormatError
from .fbx import load_fbx

__all__ = ["MotionFormatError", "load_amass", "save_amass", "load_bvh", "save_bvh", "load_deepmimic", "load_fbx"]
