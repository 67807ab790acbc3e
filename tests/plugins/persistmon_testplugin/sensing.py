"""A sensing model outside persistmon: the thesis' linear detection over a shorter reach.

``p(D) = max(0, 1 - D / (f r))`` with ``f = 0.7``: an agent detects nothing beyond 70% of its
sensing radius ``r``. The kernels are compiled for the built-in formulas only, so the model
reuses the linear one (``kind``, ``formula``) with constants and a support of its own.
"""

from __future__ import annotations

from typing import ClassVar

from persistmon.sensing import Linear


class ShortLinear(Linear):
    """``p(D) = max(0, 1 - D / (0.7 r))``."""

    name: ClassVar[str] = "short-linear"  # the agent's `sensing_model`, the entry point's name
    REACH: ClassVar[float] = 0.7

    def support(self, radius):
        return radius * self.REACH

    def constants(self, radius):
        reach = radius * self.REACH
        return (reach, 1.0 / reach)
