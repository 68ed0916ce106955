"""Opening recordings in the Rerun viewer (bound to 127.0.0.1), ``flightsmc view DIR``, and
screenshots of what the viewer shows, taken headless under Xvfb with a software Vulkan driver.

The native viewer starts a gRPC server that listens on every interface unless told otherwise:
every viewer started here gets ``--bind 127.0.0.1``.
"""

from __future__ import annotations

import glob
import os
import select
import shutil
import socket
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from .errors import FlightSmcError

__all__ = ["spawn_viewer", "display_available", "viewer_command", "view_recordings", "read_layout",
           "layout_blueprint_file", "without_blueprint", "screenshot", "screenshot_prerequisites", "ViewerError"]

#: Address the viewer's server listens on.
BIND = "127.0.0.1"


class ViewerError(FlightSmcError):
    """The viewer could not be started or did not produce what was asked."""


def display_available() -> bool:
    """Whether a graphical display is reachable (X11 or Wayland)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def viewer_command(paths: Sequence[str | Path], *, blueprint: str | Path | None = None,
                   exe: str = "rerun", port: int | None = None) -> list[str]:
    """The ``rerun`` command line that opens a ``.rbl`` blueprint and ``paths`` bound to 127.0.0.1, on ``port``
    when given (Rerun's own default, 9876, hands the files to whatever already listens there).

    The blueprint comes first: measured with rerun 0.41, a ``.rbl`` given after the recordings is not applied.
    """
    return [exe, "--bind", BIND, *(["--port", str(port)] if port is not None else []),
            *([str(blueprint)] if blueprint else []), *map(str, paths)]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now, for a viewer of its own."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((BIND, 0))
        return int(s.getsockname()[1])


#: Runs the viewer command (argv[2:]) and removes the folder argv[1] when the viewer exits.
_RUN_THEN_REMOVE = "import shutil, subprocess, sys; subprocess.call(sys.argv[2:]); shutil.rmtree(sys.argv[1], True)"


def _start(cmd: list[str], *, remove_after: Path | None = None) -> None:
    """Start the viewer ``cmd`` in a session of its own; ``remove_after`` (a temporary folder it reads) is removed
    when the viewer exits."""
    if remove_after is None:
        subprocess.Popen(cmd, start_new_session=True)
    else:
        subprocess.Popen([sys.executable, "-c", _RUN_THEN_REMOVE, str(remove_after), *cmd], start_new_session=True)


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
    port = free_port()
    _start(viewer_command([path], exe=exe, port=port))
    print(f"--spawn: opened {path} in a Rerun viewer of its own (server on {BIND}:{port})")
    return True


def read_layout(path: str | Path):
    """The :class:`~flightsmc.record.Layout` a recording carries (its ``layout`` property), or None
    for a recording written before layouts were recorded."""
    from rerun.chunk import RrdReader

    from .record import Layout

    try:
        for chunk in RrdReader(str(path)).stream():
            if chunk.entity_path == "/__properties/layout":
                column = chunk.to_record_batch().column("json").to_pylist()
                if column and column[0]:
                    return Layout.from_json(column[0][0])
    except (OSError, ValueError, RuntimeError) as exc:
        raise ViewerError(f"{path}: not a readable Rerun recording ({type(exc).__name__}: "
                          f"{str(exc).splitlines()[0] if str(exc) else 'no detail'}); write it again, or remove it "
                          "from the folder") from None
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


def without_blueprint(path: str | Path, out: str | Path) -> Path:
    """Copy the recording ``path`` to ``out`` without the default blueprint it embeds (same recording id, name,
    properties and data).

    Measured with rerun 0.41: a default blueprint embedded in any of several recordings opened together
    displaces the blueprint of the folder (the last-loaded file's wins), so ``flightsmc view`` opens copies.
    """
    import rerun as rr
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    entries = reader.recordings()
    if not entries:
        raise ViewerError(f"{path}: holds no recording; write it again, or remove it from the folder")
    entry = entries[0]
    rec = rr.RecordingStream(entry.application_id, recording_id=entry.recording_id, send_properties=False)
    try:
        rec.save(str(out))
        rec.send_chunks(reader.stream(store=entry))
    finally:
        rec.disconnect()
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

    The viewer gets the blueprint first and then copies of the recordings without their own default
    blueprints (:func:`without_blueprint`), which would displace it; other files of the folder (the
    scenario's JSON) are not given to it.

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
              f"{pattern}`, or write them into one with `flightsmc compare {directory}`")
        return False
    exe = shutil.which("rerun")
    if exe is None:
        print(f"flightsmc view: the `rerun` viewer is not on PATH; install rerun-sdk, then run "
              f"`rerun --bind {BIND} {pattern}`")
        return False
    for path in paths:  # a corrupt file is one line, before anything is started
        read_layout(path)
    folder = Path(tempfile.mkdtemp(prefix="flightsmc-view-"))
    try:
        blueprint = layout_blueprint_file(paths, folder / "layout.rbl")
        copies = folder / "recordings"
        copies.mkdir()
        opened = [without_blueprint(p, copies / p.name) for p in paths] if blueprint is not None else paths
        port = free_port()
        _start(viewer_command(opened, blueprint=blueprint, exe=exe, port=port), remove_after=folder)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    print(f"flightsmc view: opened {len(paths)} recording(s) of {directory} in a Rerun viewer of its own (server on "
          f"{BIND}:{port}), one layout for all; switch runs in the left panel (its toggle is top right), each run's "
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
