"""File-format adapters around the core: meshes, camera files, missions.

Other conventions (file frames, axes, units) exist only inside these readers and writers.
"""
