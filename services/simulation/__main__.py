"""``python -m services.simulation --robot nao|jaco2``: run one simulation instance (simulation-<robot>)."""

import os

# MuJoCo picks its OpenGL backend when first imported; the render request needs a headless one.
os.environ.setdefault("MUJOCO_GL", "osmesa")

from services.simulation.service import Settings, main  # noqa: E402

if __name__ == "__main__":
    main(Settings.from_cli())
