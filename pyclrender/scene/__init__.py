"""Scenes: meshes, materials, emitters and camera as flat numpy arrays; file loaders."""
