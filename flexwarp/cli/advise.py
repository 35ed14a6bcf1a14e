"""flexwarp advise: cheapest model that meets a tolerance. (Temporary adapter to the legacy parser; replaced by the command's own arguments.)"""
NAME = "advise"
HELP = "cheapest model that meets a tolerance"


PASSTHROUGH = True  # the legacy parser reads the arguments


def add_arguments(p):
    pass


def run(args) -> int:
    from flexwarp.advise import main

    return main(args.passthrough)
