"""A built wheel, installed into a fresh venv outside the repository, plays with its own data."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_a_wheel_installed_outside_the_repository_plays_and_evaluates(tmp_path):
    # Built from a copy: setuptools writes build/ and duel.egg-info beside the sources it builds, where the
    # suite's other processes (cwd=ROOT) would read a half-written egg-info's entry points.
    source = tmp_path / "source"
    for name in ("duel", "agents", "opponents"):
        shutil.copytree(ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, source / name)
    wheels = tmp_path / "wheels"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(wheels),
            str(source),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = wheels.glob("duel-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    site = next((venv / "lib").glob("python3*/site-packages"))
    # The dependencies come from this suite's environment (a path, not a site dir: its editable duel stays off);
    # the wheel itself is installed in the fresh venv, ahead of them on sys.path.
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run(
        [str(venv / "bin" / "pip"), "install", "--quiet", "--no-deps", "--no-index", str(wheel)],
        check=True,
        capture_output=True,
    )
    away = tmp_path / "elsewhere"
    away.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    duel = str(venv / "bin" / "duel")
    where = subprocess.run(
        [
            str(venv / "bin" / "python"),
            "-c",
            "import duel, duel_agents, duel_opponents; print(duel.__file__, duel_agents.__file__, duel_opponents.__file__)",
        ],
        cwd=away,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert str(ROOT) not in where and str(venv) in where
    run = subprocess.run(
        [duel, "run", "--red", "option-QP", "--blue", "scripted", "--json"],
        cwd=away,
        env=env,
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["outcome"]
    evaluated = subprocess.run(
        [
            duel,
            "eval",
            "--red",
            "pg_option",
            "--blue",
            "scripted",
            "--scenario",
            "pursued",
            "--episodes",
            "2",
            "--json",
        ],
        cwd=away,
        env=env,
        capture_output=True,
        text=True,
    )
    assert evaluated.returncode == 0, evaluated.stderr
    assert json.loads(evaluated.stdout)["episodes"] == 2
