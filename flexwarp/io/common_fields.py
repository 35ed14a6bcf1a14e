"""Fields shared by several inputs (scene files, sweep configs, commands), declared once."""
from flexwarp.io.schema import REQUIRED, Field

T_END = Field("t_end", "float", "s", REQUIRED, low=0.0, low_open=True, high=1e7, doc="simulated time")
BATCH = Field("batch", "int", "-", 1, low=1, high=2**24, doc="instances simulated together")
SEED = Field("seed", "int", "-", 0, low=0, high=2**62, doc="random seed")
