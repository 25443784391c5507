#!/usr/bin/env python3
"""Run the vcan-marked tests inside User-Mode Linux, on a real kernel SocketCAN vcan0.

    .venv/bin/python tools/uml_vcan.py [pytest args]     (default: -m vcan tests)

This host's kernel (and CI's) has no SocketCAN. UML has: the guest boots this machine's own
file system (hostfs), so the project and its .venv run inside unchanged. The guest's init
loads can, can-raw, can-dev and vcan, brings vcan0 up, runs pytest with ``MCSERVER_VCAN=1``
(which makes a missing vcan0 a failure instead of a skip), writes the exit code and output to
a file on the host, and powers off. This script returns pytest's exit code, and fails when the
guest did not run the tests at all.

Needs the Debian packages ``user-mode-linux`` and ``kmod`` and a C compiler (for the small
ptrace shim in tools/uml/noxstate.c; see there why). Syscalls are slow inside (~120 µs per CAN
frame round trip): the tests check function, not timing.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHIM_SRC = ROOT / "tools" / "uml" / "noxstate.c"
MODULES = (
    "net/can/can.ko",
    "net/can/can-raw.ko",
    "drivers/net/can/dev/can-dev.ko",
    "drivers/net/can/vcan.ko",
)
# Only x87/SSE state survives a trap inside this UML (see noxstate.c): keep the guest off AVX.
GUEST_ENV = {
    "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX,-AVX2,-AVX512F,-AVX512VL,-AVX512BW,-AVX512DQ,"
    "-AVX512CD,-AVX_Fast_Unaligned_Load,-FMA,-F16C",
    "NPY_ENABLE_CPU_FEATURES": "X86_V2",
    "OPENBLAS_CORETYPE": "Nehalem",
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MCSERVER_VCAN": "1",
    "PYTHONDONTWRITEBYTECODE": "1",
    "HOME": "/root",
    "PATH": "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin",
}


def _fail(msg: str) -> int:
    print(f"uml_vcan: {msg}", file=sys.stderr)
    return 2


def build_shim(workdir: Path) -> Path:
    """Compile the ptrace shim into ``workdir``."""
    out = workdir / "noxstate.so"
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("no C compiler (cc/gcc) to build tools/uml/noxstate.c")
    subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(out), str(SHIM_SRC), "-ldl"], check=True)
    return out


def init_script(workdir: Path, pytest_args: list[str]) -> str:
    """The guest's init: modules, vcan0, pytest, result files, power off."""
    env = " ".join(f"{k}={shlex.quote(v)}" for k, v in GUEST_ENV.items())
    mods = " ".join(MODULES)
    py = shlex.quote(str(ROOT / ".venv" / "bin" / "python"))
    args = " ".join(shlex.quote(a) for a in pytest_args)
    w = shlex.quote(str(workdir))
    return f"""#!/bin/sh
if [ -z "$UML_REEXEC" ]; then
  export UML_REEXEC=1 {env}
  exec /bin/sh "$0"
fi
exec > {w}/guest.log 2>&1
mount -t proc proc /proc
mount -t sysfs sys /sys
mkdir -p {w}/tmp && mount -t tmpfs tmpfs {w}/tmp && export TMPDIR={w}/tmp
M=/usr/lib/uml/modules/$(uname -r)/kernel
for m in {mods}; do insmod "$M/$m" || echo "uml_vcan: insmod $m failed"; done
ip link set lo up
ip link add dev vcan0 type vcan && ip link set up vcan0 && echo "uml_vcan: vcan0 up"
cd {shlex.quote(str(ROOT))}
{py} -m pytest -p no:cacheprovider {args}
echo $? > {w}/rc
echo o > /proc/sysrq-trigger
sleep 10
"""


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv) or ["-m", "vcan", "tests"]
    uml = shutil.which("linux.uml") or shutil.which("linux")
    if uml is None:
        return _fail("linux.uml not found: install the Debian packages user-mode-linux and kmod")
    if not (ROOT / ".venv" / "bin" / "python").exists():
        return _fail("no .venv: run tools/bootstrap.sh first")
    with tempfile.TemporaryDirectory(prefix="uml-vcan-", dir="/var/tmp") as tmp:
        work = Path(tmp)
        os.chmod(work, 0o755)
        shim = build_shim(work)
        init = work / "init.sh"
        init.write_text(init_script(work, args))
        init.chmod(0o755)
        cmd = [
            uml, "mem=1024M", "root=/dev/root", "rootfstype=hostfs", "rootflags=/", "rw",
            f"init={init}", "con=null", "con0=fd:0,fd:1",
        ]  # fmt: skip
        env = dict(os.environ, LD_PRELOAD=str(shim), TMPDIR="/dev/shm")
        try:
            boot = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, env=env, timeout=1800)
        except subprocess.TimeoutExpired:
            return _fail("the UML guest did not finish within 30 minutes")
        log = (work / "guest.log").read_text(errors="replace") if (work / "guest.log").exists() else ""
        print(log, end="")
        rc_file = work / "rc"
        if not rc_file.exists():
            tail = boot.stdout.decode(errors="replace")[-3000:]
            return _fail(f"the guest did not run the tests (no exit code); console tail:\n{tail}")
        if "uml_vcan: vcan0 up" not in log:
            return _fail("vcan0 did not come up in the guest")
        return int(rc_file.read_text().strip() or 2)


if __name__ == "__main__":
    sys.exit(main())
