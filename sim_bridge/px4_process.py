"""A real PX4 SITL process for one vehicle instance, started from a PX4 build folder with dotpaint's ROMFS overlay.

The build folder (:func:`dotpaint.px4.find_px4_dir`) holds ``bin/px4`` and ``etc/`` as
``make px4_sitl_default`` leaves them under ``build/px4_sitl_default`` (or as ``../shared/px4-sitl`` ships
them).  It is only read: PX4 runs in a working folder of its own (``rootfs/``, its parameters, dataman and
``.ulg`` logs) beside a copy of ``etc/`` with ``sim_bridge/px4_romfs`` laid over it (the airframe
``22050_dotpaint_quad`` and the link start-up with this instance's ports) and a ``bin/`` of the ``px4-*``
module links PX4's shell calls (a copied build may have lost them as symbolic links).
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
from pathlib import Path

from dotpaint.lifecycle import die_with_parent
from dotpaint.px4 import LinkPorts

AIRFRAME_MODEL = "dotpaint_quad"  # sim_bridge/px4_romfs/init.d-posix/airframes/22050_dotpaint_quad
OVERLAY_DIR = Path(__file__).with_name("px4_romfs")
STOP_GRACE_S = 5.0
_ALIAS = re.compile(r"^alias ([a-z0-9_]+)=", re.MULTILINE)


SIH_MODEL = "sihsim_quadx"  # PX4's own physics (no world): for testing clients against PX4 alone


def px4_environment(ports: LinkPorts, speed_factor: float, model: str = AIRFRAME_MODEL) -> dict[str, str]:
    """What the overlay's start-up scripts read: the airframe, every port, the speed (PX4 scales its link-loss
    timeouts by it, rcS)."""
    return {
        "PX4_SIM_MODEL": model,
        **({"PX4_SIMULATOR": "sihsim"} if model == SIH_MODEL else {}),
        "PX4_SIM_SPEED_FACTOR": f"{speed_factor:g}",
        "DOTPAINT_PX4_SIM_PORT": str(ports.px4_simulator),
        "DOTPAINT_GCS_LOCAL": str(ports.gcs_local), "DOTPAINT_GCS_REMOTE": str(ports.gcs_remote),
        "DOTPAINT_API_LOCAL": str(ports.api_local), "DOTPAINT_API_REMOTE": str(ports.api_remote),
        "DOTPAINT_PERIPHERAL_LOCAL": str(ports.peripheral_local),
        "DOTPAINT_PERIPHERAL_REMOTE": str(ports.peripheral_remote),
    }


class Px4Process:
    """``px4 -i N`` in ``work_dir``; :meth:`stop` ends it (SIGTERM, then SIGKILL)."""

    def __init__(self, px4_dir: Path, work_dir: Path, instance: int, ports: LinkPorts, speed_factor: float,
                 params: dict[str, float], model: str = AIRFRAME_MODEL):
        """``params``: set after the airframe's defaults (PX4's PX4_PARAM_<name> environment, rcS); ``model``:
        the airframe (:data:`SIH_MODEL`: PX4's own physics, no simulator connection)."""
        work_dir = work_dir.resolve()  # PX4 changes into rootfs/ before it reads etc/
        romfs, bin_dir, rootfs = work_dir / "etc", work_dir / "bin", work_dir / "rootfs"
        if romfs.exists():
            shutil.rmtree(romfs)  # the overlay is rebuilt at every start: the build may have changed
        shutil.copytree(px4_dir / "etc", romfs)
        shutil.copytree(OVERLAY_DIR, romfs, dirs_exist_ok=True)
        _module_links(px4_dir / "bin", bin_dir)
        rootfs.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, **px4_environment(ports, speed_factor, model),
               **{f"PX4_PARAM_{name}": f"{value:g}" for name, value in params.items()},
               "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}"}
        self.log_path = work_dir / "px4.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen([str(bin_dir / "px4"), "-d", str(romfs), "-w", str(rootfs), "-i", str(instance)],
                                     stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT, env=env,
                                     start_new_session=True, preexec_fn=die_with_parent)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)  # its shell and module clients too
            try:
                self.proc.wait(STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._log.close()


def _module_links(build_bin: Path, bin_dir: Path) -> None:
    """``bin_dir/px4`` -> the build's binary, and ``px4-<module>`` -> ``px4`` for every alias PX4's shell uses."""
    bin_dir.mkdir(parents=True, exist_ok=True)
    target = bin_dir / "px4"
    target.unlink(missing_ok=True)
    target.symlink_to(build_bin / "px4")
    alias_file = build_bin / "px4-alias.sh"
    shutil.copyfile(alias_file, bin_dir / "px4-alias.sh")
    for module in _ALIAS.findall(alias_file.read_text()):
        link = bin_dir / f"px4-{module}"
        link.unlink(missing_ok=True)
        link.symlink_to("px4")
