"""srvo: monocular visual odometry on super-resolved, denoised low-cost camera frames.

The package is layered (see ``ARCHITECTURE.md`` in the team's shared notes): ``srvo.data`` reads,
renders and degrades sequences, ``srvo.eval`` scores trajectories and images, and the compiled
engine lives in ``srvo._srvo``. Importing :mod:`srvo` itself is cheap: submodules load on demand.
"""

from __future__ import annotations

from typing import Any

__all__ = ["Odometry", "__version__"]

__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    # `srvo.Odometry` without importing the compiled module on `import srvo`.
    if name == "Odometry":
        from srvo._srvo import Odometry

        return Odometry
    raise AttributeError(f"module 'srvo' has no attribute {name!r}")
