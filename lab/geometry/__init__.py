"""Geometry: rotation representations and the SMPL skeleton's forward kinematics (the bottom layer but
``lab.utils``)."""
