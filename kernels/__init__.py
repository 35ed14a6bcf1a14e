"""Warp kernels of flexwarp (imported as ``flexwarp.kernels``)."""
