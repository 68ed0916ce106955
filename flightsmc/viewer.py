"""Opening recordings in the Rerun viewer (bound to 127.0.0.1), ``flightsmc view DIR``, and
screenshots of what the viewer shows, taken headless under Xvfb with a software Vulkan driver.

The native viewer starts a gRPC server that listens on every interface unless told otherwise:
every viewer started here gets ``--bind 127.0.0.1``.
"""

from __future__ import annotations

import argparse
import glob
import os
import select
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

from .errors import FlightSmcError

__all__ = ["spawn_viewer", "display_available", "viewer_command", "view_recordings", "read_layout",
           "layout_blueprint_file", "screenshot", "screenshot_prerequisites", "ViewerError", "register"]

#: Address the viewer's server listens on.
BIND = "127.0.0.1"


class ViewerError(FlightSmcError):
    """The viewer could not be started or did not produce what was asked."""


def display_available() -> bool:
    """Whether a graphical display is reachable (X11 or Wayland)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def viewer_command(paths: Sequence[str | Path], *, blueprint: str | Path | None = None,
                   exe: str = "rerun") -> list[str]:
    """The ``rerun`` command line that opens ``paths`` (and a ``.rbl`` blueprint) bound to 127.0.0.1."""
    return [exe, "--bind", BIND, *map(str, paths), *([str(blueprint)] if blueprint else [])]


def spawn_viewer(path: str | Path) -> bool:
    """Open ``path`` in the Rerun viewer if a display exists; say so clearly when none does.

    Returns
    -------
    bool
        True when a viewer process was started.
    """
    path = Path(path)
    if not display_available():
        print(f"--spawn: no display here (DISPLAY and WAYLAND_DISPLAY are unset); the recording is saved: open it "
              f"elsewhere with `rerun --bind {BIND} {path}` or `rerun --web-viewer --bind {BIND} {path}`")
        return False
    exe = shutil.which("rerun")
    if exe is None:
        print(f"--spawn: the `rerun` viewer is not on PATH; install rerun-sdk, then run `rerun --bind {BIND} {path}`")
        return False
    subprocess.Popen(viewer_command([path], exe=exe), start_new_session=True)
    print(f"--spawn: opened {path} in the Rerun viewer (server bound to {BIND})")
    return True


def read_layout(path: str | Path):
    """The :class:`~flightsmc.record.Layout` a recording carries (its ``layout`` property), or None
    for a recording written before layouts were recorded."""
    from rerun.chunk import RrdReader

    from .record import Layout

    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path == "/__properties/layout":
            column = chunk.to_record_batch().column("json").to_pylist()
            if column and column[0]:
                return Layout.from_json(column[0][0])
    return None


def layout_blueprint_file(paths: Sequence[str | Path], out: str | Path) -> Path | None:
    """Save one blueprint for all of ``paths`` (their layouts merged, so the same panels line up and
    the y ranges hold every run) as ``out`` (``.rbl``); None when no recording carries a layout."""
    from .record import APPLICATION_ID, layout_blueprint, merge_layouts

    layouts = [lay for lay in map(read_layout, paths) if lay is not None]
    if not layouts:
        return None
    layout_blueprint(merge_layouts(layouts)).save(APPLICATION_ID, str(out))
    return Path(out)


def _recordings(directory: str | Path) -> list[Path]:
    directory = Path(directory)
    if not directory.is_dir():
        raise ViewerError(f"{directory}: not a directory; give the folder a scenario or `flightsmc fly` wrote "
                          "(e.g. out/f16_longitudinal)")
    paths = sorted(directory.glob("*.rrd"))
    if not paths:
        raise ViewerError(f"{directory}: no .rrd recordings in this folder; run a scenario with --out {directory} "
                          "first, or give the folder that holds the recordings")
    return paths


def view_recordings(directory: str | Path) -> bool:
    """Open every ``.rrd`` of ``directory`` in one viewer with one blueprint (the recordings' layouts
    merged); print one line on how to open them when there is no display.

    Returns
    -------
    bool
        True when a viewer process was started.

    Raises
    ------
    ViewerError
        If ``directory`` is not a folder or holds no recording.
    """
    paths = _recordings(directory)
    pattern = str(Path(directory) / "*.rrd")
    if not display_available():
        print(f"flightsmc view: no display here (DISPLAY and WAYLAND_DISPLAY are unset); open the {len(paths)} "
              f"recording(s) elsewhere with `rerun --bind {BIND} {pattern}` or `rerun --web-viewer --bind {BIND} "
              f"{pattern}`")
        return False
    exe = shutil.which("rerun")
    if exe is None:
        print(f"flightsmc view: the `rerun` viewer is not on PATH; install rerun-sdk, then run "
              f"`rerun --bind {BIND} {pattern}`")
        return False
    blueprint = layout_blueprint_file(paths, Path(tempfile.mkdtemp(prefix="flightsmc-view-")) / "layout.rbl")
    subprocess.Popen(viewer_command(paths, blueprint=blueprint, exe=exe), start_new_session=True)
    print(f"flightsmc view: opened {len(paths)} recording(s) of {directory} in the Rerun viewer (server bound to "
          f"{BIND}), one layout for all; switch runs in the left panel (its toggle is top right), each run's "
          "name is in its `run` view")
    return True


def screenshot_prerequisites() -> str | None:
    """Why a headless screenshot cannot be taken here, or None when it can (``Xvfb``, a software Vulkan
    driver: Mesa's lavapipe, and the ``rerun`` viewer on PATH)."""
    if shutil.which("Xvfb") is None:
        return "Xvfb is not installed (apt-get install -y xvfb)"
    if not glob.glob("/usr/share/vulkan/icd.d/lvp_icd*.json"):
        return "no software Vulkan driver (apt-get install -y mesa-vulkan-drivers: lavapipe)"
    if shutil.which("rerun") is None:
        return "the `rerun` viewer is not on PATH (install rerun-sdk)"
    return None


def screenshot(paths: Sequence[str | Path], png: str | Path, *, blueprint: str | Path | None = None,
               size: tuple[int, int] = (1920, 1080), timeout_s: float = 180.0) -> Path:
    """Render what the native viewer shows of ``paths`` into ``png`` (twice ``size`` in pixels), under
    a private Xvfb server with the software Vulkan renderer.

    Raises
    ------
    ViewerError
        When a prerequisite is missing, the viewer fails or does not finish within ``timeout_s``.
    """
    missing = screenshot_prerequisites()
    if missing:
        raise ViewerError(f"cannot take a screenshot: {missing}")
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    png.unlink(missing_ok=True)
    w, h = size
    read_fd, write_fd = os.pipe()
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", str(write_fd), "-screen", "0", f"{w}x{h}x24", "-nolisten", "tcp"],
                            pass_fds=(write_fd,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write_fd)
    try:
        with os.fdopen(read_fd) as pipe:
            ready, _, _ = select.select([pipe], [], [], 30.0)
            display = pipe.readline().strip() if ready else ""
        if not display:
            raise ViewerError("Xvfb did not start (no display number)")
        with tempfile.TemporaryDirectory(prefix="flightsmc-xdg-") as runtime:
            env = dict(os.environ, DISPLAY=f":{display}", XDG_RUNTIME_DIR=runtime)
            env.pop("WAYLAND_DISPLAY", None)
            cmd = viewer_command(paths, blueprint=blueprint, exe=shutil.which("rerun") or "rerun")
            cmd[1:1] = ["--new", "--renderer", "vulkan", "--window-size", f"{w}x{h}", "--screenshot-to", str(png)]
            try:
                done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout_s)
            except subprocess.TimeoutExpired:
                raise ViewerError(f"the viewer did not finish the screenshot within {timeout_s:g} s") from None
        if done.returncode != 0 or not png.is_file():
            tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
            raise ViewerError(f"the viewer exited {done.returncode} without writing {png}: {' | '.join(tail)}")
    finally:
        xvfb.terminate()
        try:
            xvfb.wait(timeout=10)
        except subprocess.TimeoutExpired:
            xvfb.kill()
    return png


def _cmd_view(args: argparse.Namespace) -> int:
    view_recordings(args.directory)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``view`` to the ``flightsmc`` parser."""
    p = sub.add_parser("view", help="open every .rrd of a folder in the Rerun viewer with one blueprint",
                       description="Open every .rrd recording of DIRECTORY in one Rerun viewer (bound to 127.0.0.1) "
                                   "with one blueprint, so the runs' panels line up; the recordings are told apart "
                                   "by name. Without a display, prints how to open them elsewhere and exits 0.")
    p.add_argument("directory", type=Path, help="folder of .rrd files (e.g. out/f16_longitudinal)")
    p.set_defaults(func=_cmd_view)
