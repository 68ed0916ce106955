"""Opening recordings in the Rerun viewer, with a clear word when no display exists."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

__all__ = ["spawn_viewer", "display_available"]


def display_available() -> bool:
    """Whether a graphical display is reachable (X11 or Wayland)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def spawn_viewer(path: str | Path) -> bool:
    """Open ``path`` in the Rerun viewer if a display exists; say so clearly when none does.

    Returns
    -------
    bool
        True when a viewer process was started.
    """
    path = Path(path)
    if not display_available():
        print(f"--spawn: no display here (DISPLAY and WAYLAND_DISPLAY are unset); the recording is "
              f"saved: open it elsewhere with `rerun {path}` or `rerun --web-viewer {path}`")
        return False
    exe = shutil.which("rerun")
    if exe is None:
        print(f"--spawn: the `rerun` viewer is not on PATH; install rerun-sdk, then run `rerun {path}`")
        return False
    subprocess.Popen([exe, str(path)], start_new_session=True)
    print(f"--spawn: opened {path} in the Rerun viewer")
    return True
