"""Runs a tools/ script inside its own virtual environment with pinned packages.

Each reference script calls `reexec_in_venv(__file__, ".venv-NAME", PINS)` first: outside the
venv it creates it when missing (pip from PyPI), re-runs the script with the venv's Python and
exits with its code; inside it returns and the script goes on.
"""
import os
import subprocess
import sys

FLAG = "MADRC_IN_VENV"


def reexec_in_venv(script, venv_name, pins):
    if os.environ.get(FLAG) == "1":
        return
    venv = os.path.join(os.path.dirname(os.path.abspath(__file__)), venv_name)
    py = os.path.join(venv, "bin", "python")
    if not os.path.exists(py):
        subprocess.check_call([sys.executable, "-m", "venv", venv])
        subprocess.check_call([py, "-m", "pip", "install", "--quiet", *pins])
    env = dict(os.environ, **{FLAG: "1"})
    sys.exit(subprocess.call([py, os.path.abspath(script)], env=env))
