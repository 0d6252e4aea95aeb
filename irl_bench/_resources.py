"""Where the data files shipped with the package live.

The environment suites (``envs/``) and the benchmark protocols
(``benchmarks/protocols/``) sit at the top of the repository, as data, and are installed
as the packages ``irl_bench.suites`` and ``irl_bench.protocols`` (see ``pyproject.toml``).
When Python imports ``irl_bench`` straight from a source checkout (the working directory
is the repository and the package was installed without ``-e``), those two packages do
not exist under the checkout's ``irl_bench/``; the files are then read from the checkout's
own folders, which hold the same data.
"""

from __future__ import annotations

from importlib import resources
from importlib.abc import Traversable
from pathlib import Path

#: installed package name -> folder of the repository it is built from
CHECKOUT_FOLDERS = {
    "irl_bench.suites": Path("envs"),
    "irl_bench.protocols": Path("benchmarks") / "protocols",
}


def data_files(package: str) -> Traversable:
    """The folder of a data package, installed or in the source checkout."""
    try:
        return resources.files(package)
    except ModuleNotFoundError:
        folder = Path(__file__).resolve().parent.parent / CHECKOUT_FOLDERS[package]
        if folder.is_dir():
            return folder
        raise
