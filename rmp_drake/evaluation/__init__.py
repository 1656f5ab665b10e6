"""Checks of a run and of a tree, independent of the controller: exact clearance of the link
collision geometry (``clearance``) and RMPflow as rigid-body dynamics (``dynamics``).
"""
