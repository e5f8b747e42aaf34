"""What every scripted expert offers, and demonstrator mixtures.

An expert plays two roles:

* a **demonstrator** with a style (``act`` during its own rollouts; it may keep
  per-episode state, e.g. the coin it flipped at each fork), and
* an **oracle** (``label``) that returns the action its style takes in *any*
  state, including states no demonstration visited: the label DAgger asks for.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Expert(Protocol):
    """A scripted demonstrator for one environment and one style."""

    style: str

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (draws any per-episode randomness from ``seed``)."""

    def act(self, obs: np.ndarray) -> np.ndarray | int:
        """The action of this demonstrator in its own rollout at ``obs`` (O,)."""

    def label(self, obs: np.ndarray) -> np.ndarray:
        """Oracle labels: obs (O,) -> action, or (B, O) -> (B, D) / (B,) for discrete."""


@dataclass(frozen=True)
class Demonstrators:
    """A mixture of demonstrator styles: each episode draws one style by weight.

    ``Demonstrators({"left": 1.0})`` is "one demonstrator";
    ``Demonstrators({"left": 0.5, "right": 0.5})`` is "many demonstrators".
    """

    weights: dict[str, float]

    def __post_init__(self) -> None:
        if not self.weights:
            raise ValueError("Demonstrators needs at least one style, e.g. {'left': 1.0}")
        for style, w in self.weights.items():
            if not (isinstance(w, (int, float)) and np.isfinite(w) and w >= 0):
                raise ValueError(f"weight of demonstrator style {style!r} must be a finite number >= 0, got {w!r}")
        if sum(self.weights.values()) <= 0:
            raise ValueError(f"demonstrator weights must not all be zero: {self.weights}")

    @property
    def styles(self) -> tuple[str, ...]:
        return tuple(self.weights)

    def probabilities(self) -> np.ndarray:
        w = np.array([self.weights[s] for s in self.styles], dtype=np.float64)
        return w / w.sum()

    def draw(self, rng: np.random.Generator) -> str:
        """One style, drawn with the mixture's weights."""
        return self.styles[int(rng.choice(len(self.styles), p=self.probabilities()))]

    def describe(self) -> str:
        """'left' or 'left:0.5,right:0.5' (the form ``parse`` reads)."""
        if len(self.weights) == 1:
            return self.styles[0]
        p = self.probabilities()
        return ",".join(f"{s}:{pi:.2g}" for s, pi in zip(self.styles, p))

    @classmethod
    def parse(cls, text: str) -> Demonstrators:
        """Read ``"left"``, ``"left,right"`` (equal weights) or ``"left:0.7,right:0.3"``."""
        weights: dict[str, float] = {}
        for part in text.split(","):
            part = part.strip()
            if not part:
                continue
            name, _, w = part.partition(":")
            try:
                weights[name.strip()] = float(w) if w else 1.0
            except ValueError:
                raise ValueError(f"cannot read the weight in {part!r}: write STYLE or STYLE:WEIGHT, e.g. left:0.5") from None
        if not weights:
            raise ValueError(f"no demonstrator styles in {text!r}: write e.g. 'left' or 'left,right'")
        return cls(weights)
