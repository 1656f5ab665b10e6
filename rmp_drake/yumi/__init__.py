"""The ABB YuMi (IRB 14000): its model and scene, its RMP-tree, its baseline controllers."""
