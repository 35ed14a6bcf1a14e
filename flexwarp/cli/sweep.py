"""flexwarp sweep: Monte-Carlo design sweep from a TOML config. (Temporary adapter to the legacy parser; replaced by the command's own arguments.)"""
NAME = "sweep"
HELP = "Monte-Carlo design sweep from a TOML config"


PASSTHROUGH = True  # the legacy parser reads the arguments


def add_arguments(p):
    pass


def run(args) -> int:
    from flexwarp.sweep import main

    return main(args.passthrough)
