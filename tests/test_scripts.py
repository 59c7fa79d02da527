"""The shell scripts behind `make install` and CI."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted([*ROOT.glob("scripts/*.sh"), ROOT / ".ci" / "run"])
# `cmd | grep -q pat` under `set -o pipefail`: grep exits at the first match, cmd dies of SIGPIPE, the pipeline fails
EARLY_EXIT_PIPE = re.compile(r"\|\s*grep\s+(-[A-Za-z]*q|--quiet)")


def test_no_early_exit_grep_in_pipefail_scripts():
    assert SCRIPTS, "no scripts found"
    bad = []
    for path in SCRIPTS:
        text = path.read_text()
        if "pipefail" not in text:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if not line.lstrip().startswith("#") and EARLY_EXIT_PIPE.search(line):
                bad.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not bad, "pipes into grep -q under pipefail fail at random:\n" + "\n".join(bad)


def test_install_library_check_sees_a_library_listed_first_in_a_long_list(tmp_path):
    """install.sh's libusb check with a fake `ldconfig` whose list is long and names the library first: the check
    must find it every time (piped into `grep -q`, it failed about 1 run in 7)."""
    src = (ROOT / "scripts" / "install.sh").read_text()
    start = src.index("ldcache=$(ldconfig")
    end = src.index("then", start) + len("then")
    fake = tmp_path / "ldconfig"
    fake.write_text("#!/bin/sh\necho '\tlibusb-1.0.so.0 (libc6,x86-64) => /lib/libusb-1.0.so.0'\nseq 200000\n")
    fake.chmod(0o755)
    snippet = f"set -euo pipefail\n{src[start:end]} echo missing; else echo found; fi\n"
    for _ in range(20):
        out = subprocess.run(["bash", "-c", snippet], capture_output=True, text=True, check=True,
                             env={"PATH": f"{tmp_path}:/usr/bin:/bin"})  # fmt: skip
        assert out.stdout.strip() == "found"
