#!/usr/bin/env python3
"""Set-up and everyday commands, needing only python3 (3.11).

    python3 dev.py demo   # fly the paper's head-on encounter (Fig. 3), write out/head-on/
    python3 dev.py test   # run the whole test suite (and ruff)

Both create or reuse ``.venv`` beside this file and install the pinned
dependencies (``requirements.lock``) and the package itself into it first.
Anything after the command is passed on (``python3 dev.py demo --json``).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
STAMP = VENV / ".evade-installed"


def _fingerprint() -> str:
    digest = hashlib.sha1()
    for name in ("pyproject.toml", "requirements.lock"):
        digest.update((ROOT / name).read_bytes())
    return digest.hexdigest()


def ensure_environment() -> None:
    """Create ``.venv`` and install the pinned dependencies unless already done."""
    if sys.version_info[:2] != (3, 11):
        sys.exit(f"error: evade needs Python 3.11, this is {sys.version.split()[0]}")
    if not (BIN / "python").exists():
        print("creating .venv ...", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    if STAMP.exists() and STAMP.read_text() == _fingerprint():
        return
    print("installing pinned dependencies into .venv ...", flush=True)
    pip = [str(BIN / "python"), "-m", "pip", "install", "--disable-pip-version-check", "-q"]
    subprocess.run(pip + ["-c", str(ROOT / "requirements.lock"), "-e", f"{ROOT}[dev]"],
                   check=True)
    STAMP.write_text(_fingerprint())


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in ("demo", "test"):
        print(__doc__)
        return 2
    ensure_environment()
    command, rest = argv[0], argv[1:]
    if command == "demo":
        return subprocess.call([str(BIN / "evade"), "run", "head-on", *rest], cwd=ROOT)
    lint = subprocess.call([str(BIN / "ruff"), "check", "src", "tests", "dev.py"], cwd=ROOT)
    tests = subprocess.call([str(BIN / "python"), "-m", "pytest", *rest], cwd=ROOT)
    return tests or lint


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
