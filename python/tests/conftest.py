"""Shared fixtures: the repository's scenes and the command-line binary the
Python results are compared with."""

import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
SCENES = REPO / "scenes"


def _binary() -> pathlib.Path:
    # The binary `cargo build` made: TIDEMARK_BIN, else the target directory
    # cargo uses (CARGO_TARGET_DIR or the repository's target/).
    given = os.environ.get("TIDEMARK_BIN")
    if given:
        return pathlib.Path(given)
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    return target / "debug" / "tidemark"


@pytest.fixture(scope="session")
def cli():
    """Runs `tidemark ARGS…`; returns the completed process."""
    binary = _binary()
    if not binary.exists():
        pytest.fail(
            f"no tidemark binary at {binary}: run `cargo build` first, or point "
            "TIDEMARK_BIN at one"
        )

    def run(*args, check=True):
        done = subprocess.run(
            [str(binary), *map(str, args)], capture_output=True, text=True, cwd=REPO
        )
        if check and done.returncode != 0:
            raise AssertionError(
                f"tidemark {' '.join(map(str, args))} exited {done.returncode}: {done.stderr}"
            )
        return done

    return run


@pytest.fixture(scope="session")
def scenes():
    return SCENES
