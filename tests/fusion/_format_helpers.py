"""Helpers shared by the tests of the file formats (nav2 maps, saved maps, recordings)."""

import os
from pathlib import Path

import numpy as np


def only_files(folder: Path) -> list[str]:
    """Names in ``folder``, sorted: what a writer left behind (no temporary files)."""
    return sorted(os.listdir(folder))


def rewrite_npz(path: Path, **changes) -> None:
    """Rewrite the ``.npz`` at ``path`` with arrays replaced or added by ``changes``."""
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays.update(changes)
    with path.open("wb") as fh:
        np.savez(fh, **arrays)
