"""Where the bundled MJCF files are, and the names every arm must carry."""

from __future__ import annotations

from pathlib import Path

FINGER_SITE = "finger"
TARGET_BODY = "target"


def assets_dir() -> Path:
    """The folder holding the bundled MJCF models.

    Installed from a wheel they sit inside the package (arm_mj/assets); in a
    source checkout or an editable install they sit at the repository's top
    level (assets/).
    """
    package = Path(__file__).resolve().parent.parent  # arm_mj/
    for candidate in (package / "assets", package.parent / "assets"):
        if (candidate / "two_link.xml").is_file():
            return candidate
    raise FileNotFoundError(
        f"arm_mj's bundled models are missing: looked in {package / 'assets'} and "
        f"{package.parent / 'assets'}. Reinstall arm_mj (pip install .)."
    )
