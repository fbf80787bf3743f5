import os
import pathlib

import matplotlib
import pytest

matplotlib.use("Agg")

ROOT = pathlib.Path(__file__).resolve().parents[3]
DATASETS = ROOT / "datasets"


@pytest.fixture
def datasets() -> pathlib.Path:
    return DATASETS


@pytest.fixture
def small_isam_text() -> str:
    # a square with a loop closure and one landmark, iSAM text format
    return "\n".join(
        [
            "ODOMETRY 0 1 1 0 1.5707963 10 0 0 10 0 20",
            "LANDMARK 1 0 1 1 10 0 10",
            "ODOMETRY 1 2 1 0 1.5707963 10 0 0 10 0 20",
            "ODOMETRY 2 3 1 0 1.5707963 10 0 0 10 0 20",
            "LANDMARK 3 0 1 -1 10 0 10",
            "EDGE2 3 0 1 0 1.5707963 10 0 0 10 0 20",
        ]
    ) + "\n"
