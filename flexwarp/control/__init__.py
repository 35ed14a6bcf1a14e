"""Control with the simulator in the loop (issue 15)."""
