"""Input and output at the edge: scene files, URDF, USD, run files, atomic writes, provenance."""
