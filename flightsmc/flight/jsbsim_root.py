"""A JSBSim root directory holding a copy of one model that loads extra ``<system>`` files.

JSBSim reads a model's systems from the model's own directory, so flying an exported system
(:mod:`flightsmc.flight.jsbsim_export`) needs a copy of that directory; the installed files are
never edited. :func:`~flightsmc.flight.fdm.new_session` builds such a root when asked for
``systems``, and ``flightsmc export-jsbsim --install-root`` writes one for use outside flightsmc.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping
from pathlib import Path

import jsbsim

from ..errors import AircraftError, OutputError
from ..safe_io import atomic_write, check_output_dir, confined, plain_name, remove_tree

__all__ = ["aircraft_root", "OWN_COPY_MARKER"]

#: The file :func:`aircraft_root` puts in every model folder it writes: only a folder holding it is ever replaced.
OWN_COPY_MARKER = ".flightsmc-model-copy"


def aircraft_root(model: str, systems: Mapping[str, str], dest: str | Path, *,
                  source_root: str | Path | None = None) -> Path:
    """A JSBSim root directory in ``dest`` holding a copy of ``model`` that loads ``systems``.

    The model's directory is copied from ``source_root`` (default: the installed JSBSim's data),
    each system is written to ``aircraft/<model>/Systems/<name>.xml`` and referenced by a
    ``<system file="<name>"/>`` added to the copied aircraft XML; ``engine/`` and ``systems/``
    are copied when ``dest`` has none (never linked: a link would let a later write reach the
    installed package). The installed files are not touched, and nothing outside ``dest`` is
    written or deleted: ``model`` and the system names must be plain names
    (:func:`~flightsmc.safe_io.plain_name`) and every path is checked to resolve inside ``dest``
    (or, for the model read, inside the installed ``aircraft/`` tree). Nothing of anyone else's
    is replaced either: ``dest`` may not be the source root or lie inside it, and an existing
    ``aircraft/<model>`` is replaced only when it holds :data:`OWN_COPY_MARKER` (a copy this
    function wrote).

    Raises
    ------
    AircraftError
        On a ``model`` or system name that is not a plain name, or no such model.
    OutputError
        If ``dest`` cannot be created, is (inside) the source root, already holds an
        ``aircraft/<model>`` that this function did not write, or a path in it leads outside it.

    Returns
    -------
    Path
        The root directory, for ``jsbsim.FGFDMExec(root_dir)``.
    """
    plain_name(model, "JSBSim model", AircraftError)
    for name in systems:
        plain_name(name, "system name", AircraftError)
    src = Path(source_root or jsbsim.get_default_root_dir())
    # The model is read from the installed tree only: a link leading out of it is refused too.
    model_src = confined(src / "aircraft", model, what="JSBSim model", error=AircraftError)
    xml_src = model_src / f"{model}.xml"
    if not xml_src.is_file():
        raise AircraftError(f"no JSBSim model {model!r} in {src / 'aircraft'}")
    text = xml_src.read_text()
    end = text.rfind("</fdm_config>")
    if end < 0:
        raise AircraftError(f"{xml_src}: no </fdm_config> to add the system to")
    if Path(dest).resolve().is_relative_to(src.resolve()):
        raise OutputError(f"JSBSim root {dest}: it is (inside) the JSBSim data the model is copied from ({src}); "
                          "write the root to a folder of its own")
    dest = check_output_dir(dest, "JSBSim root")
    # Everything written or deleted lies inside dest (confined() refuses what resolves outside).
    model_dst = confined(dest, "aircraft", model, what="model copy")
    if model_dst.exists() or model_dst.is_symlink():
        if model_dst.is_symlink() or not (model_dst / OWN_COPY_MARKER).is_file():
            raise OutputError(f"JSBSim root {dest}: {model_dst} exists and was not written by flightsmc (it holds no "
                              f"{OWN_COPY_MARKER}); refusing to replace it: choose another root, or move that folder")
        remove_tree(model_dst, dest, what="the previous model copy")
    shutil.copytree(model_src, model_dst)
    atomic_write(model_dst / OWN_COPY_MARKER, f"written by flightsmc from {model_src}\n", "model copy marker")
    for sub in ("engine", "systems"):
        target = confined(dest, sub)
        if (src / sub).is_dir() and not target.exists() and not target.is_symlink():
            shutil.copytree(src / sub, target)
    (model_dst / "Systems").mkdir(exist_ok=True)
    refs = ""
    for name, xml in systems.items():
        atomic_write(model_dst / "Systems" / f"{name}.xml", xml, "system XML")
        refs += f' <system file="{name}"/>\n'
    atomic_write(model_dst / f"{model}.xml", text[:end] + refs + text[end:], "model XML")
    return dest
