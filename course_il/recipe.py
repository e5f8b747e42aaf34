"""One recipe: the budget of a behavior-cloning experiment, in one validated place.

Like CleanRL's ``Args``, a :class:`Recipe` is a frozen dataclass whose every
field says what it spends. The notebooks, ``course-il reproduce``, the
integration checks and the tests all read their budget from here::

    from course_il.recipe import profile
    R = profile()            # FAST under COURSE_IL_FAST=1 (CI, nbgrader), FULL otherwise
    R = profile("default")   # or by name: fast, default (make demo), full (the report)
    R.n_demos, R.n_steps, R.hidden

A later head adds its own fields by subclassing, in its own module::

    @dataclass(frozen=True)
    class GMMRecipe(Recipe):
        n_components: int = 5
        \"\"\"mixture components K\"\"\"

    GMM_FULL = GMMRecipe.from_recipe(FULL, n_components=5, n_steps=6000)

Every value is checked when the recipe is made (``__post_init__``): a bad one is
a ``ValueError`` that names the field, the value and what it must be.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, TypeVar

R = TypeVar("R", bound="Recipe")

# integer fields that must be >= 1; a head's subclass may add its own to _POSITIVE_INTS
_POSITIVE_INTS = ("n_demos", "n_steps", "batch_size", "hidden", "n_eval")


@dataclass(frozen=True)
class Recipe:
    """The budget of one behavior-cloning experiment (data, training, evaluation)."""

    name: str = "full"
    """which profile this is ("full", "fast", or a name of your own)"""
    n_demos: int = 100
    """demonstration episodes per dataset"""
    n_steps: int = 3000
    """gradient steps per training run (one minibatch each)"""
    batch_size: int = 256
    """minibatch size B"""
    lr: float = 1e-3
    """Adam learning rate"""
    hidden: int = 64
    """width of the MLP's hidden layers"""
    depth: int = 2
    """number of hidden layers"""
    train_seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """one training run (demonstrations, initialisation, minibatches) per seed"""
    n_eval: int = 100
    """evaluation episodes per trained policy"""

    def __post_init__(self) -> None:
        self._validate()

    # ------------------------------------------------------------------ checks

    def _validate(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            self._bad("name", self.name, "a non-empty string")
        ints = _POSITIVE_INTS + tuple(getattr(type(self), "POSITIVE_INTS", ()))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ints:
                self._int_at_least(f.name, value, 1)
        self._int_at_least("depth", self.depth, 0)
        if isinstance(self.lr, bool) or not isinstance(self.lr, (int, float)) or not math.isfinite(self.lr) or self.lr <= 0:
            self._bad("lr", self.lr, "a finite number > 0 (e.g. 1e-3)")
        seeds = self.train_seeds
        if isinstance(seeds, (str, bytes)) or not isinstance(seeds, (tuple, list)) or not seeds:
            self._bad("train_seeds", seeds, "a non-empty tuple of integers >= 0, e.g. (0, 1, 2, 3, 4)")
        for s in seeds:
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                self._bad("train_seeds", seeds, "a non-empty tuple of integers >= 0, e.g. (0, 1, 2, 3, 4)")
        if len(set(seeds)) != len(seeds):
            self._bad("train_seeds", seeds, "seeds without repeats (a repeated seed trains the same policy twice)")
        if isinstance(seeds, list):
            object.__setattr__(self, "train_seeds", tuple(seeds))

    def _int_at_least(self, field: str, value: Any, low: int) -> None:
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            self._bad(field, value, f"an integer >= {low}")

    def _bad(self, field: str, value: Any, what: str) -> None:
        raise ValueError(f"{type(self).__name__}.{field} must be {what}, got {value!r}")

    # ------------------------------------------------------------------ copies

    def replace(self: R, **changes: Any) -> R:
        """A validated copy with some fields changed: ``FULL.replace(hidden=256)``."""
        known = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"{type(self).__name__} has no field {', '.join(unknown)}; its fields: {', '.join(sorted(known))}")
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_recipe(cls: type[R], base: Recipe, **changes: Any) -> R:
        """This (sub)class's recipe with ``base``'s values, plus ``changes``: a head's recipe from a profile."""
        values = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
        values.update(changes)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"{cls.__name__} has no field {', '.join(unknown)}; its fields: {', '.join(sorted(known))}")
        return cls(**values)

    def with_seeds(self: R, seeds: tuple[int, ...] | list[int] | None) -> R:
        """The same budget on other training seeds (``None`` keeps these)."""
        return self if seeds is None else self.replace(train_seeds=tuple(seeds))

    def describe(self) -> str:
        """One line for reports: ``100 demos, 3000 Adam steps (batch 256, lr 0.001), MLP 2x64, 5 seeds x 100 episodes``."""
        return (f"{self.n_demos} demos, {self.n_steps} Adam steps (batch {self.batch_size}, lr {self.lr:g}), "
                f"MLP {self.depth}x{self.hidden}, {len(self.train_seeds)} seeds x {self.n_eval} episodes")


FULL = Recipe()
"""The full profile: the report's five seeds (``course-il reproduce --full``), and a notebook run by default."""

DEFAULT = FULL.replace(name="default", train_seeds=(0, 1, 2), n_eval=60)
"""The default profile of ``course-il reproduce`` (``make demo``): the full budget per run, on three seeds and
fewer evaluation episodes, so the whole lecture fits in one sitting."""

FAST = Recipe(name="fast", n_demos=40, n_steps=1500, train_seeds=(0, 1, 2), n_eval=40)
"""The fast profile (COURSE_IL_FAST=1): CI, nbgrader's execution, a quick look."""

PROFILES = ("fast", "default", "full")
"""The profiles every head defines, smallest first."""


def profile_name(kind: bool | str | None = None) -> str:
    """The profile a caller asked for, as one of :data:`PROFILES`.

    ``None`` reads the environment: ``COURSE_IL_PROFILE`` (fast, default or full) if set, else "fast" under
    :func:`course_il.fast_mode` (``COURSE_IL_FAST``, nbgrader) and "full" otherwise (a notebook's own run).
    ``True`` / ``False`` are the older ``fast`` flag: "fast" / "full".
    """
    if kind is None:
        import os

        from course_il import fast_mode

        named = os.environ.get("COURSE_IL_PROFILE", "").strip().lower()
        if named and named not in PROFILES:
            raise ValueError(f"COURSE_IL_PROFILE={named!r} is not a profile: use one of {', '.join(PROFILES)}")
        kind = named or ("fast" if fast_mode() else "full")
    if isinstance(kind, bool):
        return "fast" if kind else "full"
    if kind not in PROFILES:
        raise ValueError(f"unknown profile {kind!r}: use one of {', '.join(PROFILES)}")
    return kind


HEADS = {
    "bc": ("course_il.recipe", ""),
    "gmm": ("course_il.policies.gmm", "GMM_"),
    "binned": ("course_il.policies.autoregressive", "BINNED_"),
    "diffusion": ("course_il.policies.diffusion", "DIFFUSION_"),
    "pusht": ("course_il.policies.chunked", "PUSHT_"),
    "dagger": ("course_il.interactive", "DAGGER_"),
}
"""Every head's recipes: the module that defines them and their prefix (``GMM_FAST``, ``GMM_DEFAULT``,
``GMM_FULL``); "bc" is this module's ``FAST``, ``DEFAULT``, ``FULL``."""


def profile(kind: bool | str | None = None, head: str = "bc") -> Recipe:
    """The recipe of ``head`` (one of :data:`HEADS`: bc, gmm, binned, diffusion, pusht, dagger) in the profile
    ``kind`` (fast, default or full; see :func:`profile_name` for what ``None`` reads)::

        R = profile()                      # behavior cloning, the profile the environment asks for
        G = profile("default", "gmm")      # the mixture head's budget in make demo's profile
    """
    import importlib

    if head not in HEADS:
        raise ValueError(f"unknown head {head!r}: use one of {', '.join(HEADS)}")
    module, prefix = HEADS[head]
    recipes = importlib.import_module(module)
    return getattr(recipes, prefix + profile_name(kind).upper())


__all__ = ["DEFAULT", "FAST", "FULL", "HEADS", "PROFILES", "Recipe", "profile", "profile_name"]
