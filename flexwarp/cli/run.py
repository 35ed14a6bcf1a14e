"""flexwarp run: run a TOML scene file. (Temporary adapter to the legacy parser; replaced by the command's own arguments.)"""
NAME = "run"
HELP = "run a TOML scene file"


PASSTHROUGH = True  # the legacy parser reads the arguments


def add_arguments(p):
    pass


def run(args) -> int:
    from flexwarp.scenefile import main_run

    return main_run(args.passthrough)
