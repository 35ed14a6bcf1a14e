"""Arc-length continuation (formulation Sec. 11.5-11.6): placeholder filled below."""
def solve_arc_length(*a, **k):
    raise NotImplementedError
