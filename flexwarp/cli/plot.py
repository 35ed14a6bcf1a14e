"""flexwarp plot: plot a run file. (Temporary adapter to the legacy parser; replaced by the command's own arguments.)"""
NAME = "plot"
HELP = "plot a run file"


PASSTHROUGH = True  # the legacy parser reads the arguments


def add_arguments(p):
    pass


def run(args) -> int:
    from flexwarp.scenefile import main_plot

    return main_plot(args.passthrough)
