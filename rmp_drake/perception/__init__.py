"""Obstacles seen by depth cameras: the cameras and the ``VoxelMapper`` system that fuses
their images into a voxel map for the collision leaves.
"""
