"""flexwarp: batched flexible-manipulator simulation on Warp."""
