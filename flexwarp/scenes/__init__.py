"""Built-in scenes. The seed paper's two-link manipulator (formulation Sec. 7) lives in `two_link_arm` (not
`two_link`: that name is the builder function this package exports)."""
from flexwarp.scenes.two_link_arm import (
    TWO_LINK_MODELS,
    TwoLinkHandles,
    TwoLinkSpec,
    rigid_tube_link,
    tip_positions,
    two_link,
)

__all__ = ["TWO_LINK_MODELS", "TwoLinkHandles", "TwoLinkSpec", "rigid_tube_link", "tip_positions", "two_link"]

# issue 13: the soft arm (PyElastica RL case 1 data; tendons or rest curvature). Its builder function stays in
# flexwarp.scenes.soft_arm (exporting it here would hide that module behind the function of the same name).
from flexwarp.scenes.soft_arm import SoftArmHandles, SoftArmSpec  # noqa: E402

__all__ += ["SoftArmHandles", "SoftArmSpec"]
