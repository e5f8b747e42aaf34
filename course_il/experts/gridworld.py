"""The exact GridWorld expert: shortest paths by BFS, ties broken by style.

From every cell the expert knows its exact number of steps to the goal
(breadth-first search backwards from the goal over the env's deterministic
``transitions``; entering lava is never allowed). The *optimal actions* of a
cell are those whose move lowers that distance by one. Where several are
optimal, the demonstrator's style decides:

* ``"left"``: the optimal move whose cell lies furthest left of the straight
  line start -> goal (``env.lateral`` smallest), so it passes every pillar on
  the left;
* ``"right"``: furthest right, so it passes on the right;
* ``"random"``: a fair coin among the optimal moves at every step, from the
  expert's own generator (seeded by ``reset(seed)``).

Remaining ties (equal lateral offsets) go to the lowest action index. The
expert is not slip-aware: with slip it still plays a shortest path from
wherever the slip put it.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from course_il.envs.gridworld import LAVA, PILLAR, WALL, GridWorldEnv


class GridWorldExpert:
    """Shortest-path demonstrator and oracle for ``GridWorldEnv``.

    ``act(obs)`` plays its style in its own rollouts; ``label(obs)`` is the
    stateless oracle for any state: obs (O,) -> int, obs (B, O) -> int64 (B,).
    At the goal every action counts as optimal (the episode is over), so the
    style's tie-break answers; in a lava cell (never observed in a rollout, but
    a probe may ask) the label is the shortest way out towards the goal.
    """

    STYLES = ("left", "right", "random")
    MIXES = {"one": {"left": 1.0}, "many": {"left": 0.5, "right": 0.5}}

    def __init__(self, env: GridWorldEnv, style: str, seed: int | None = None) -> None:
        env = getattr(env, "unwrapped", env)
        if not isinstance(env, GridWorldEnv):
            raise TypeError(f"GridWorldExpert needs a GridWorldEnv (or a wrapper of one), got {type(env).__name__}")
        if style not in self.STYLES:
            raise ValueError(f"GridWorldExpert has no style {style!r}; styles: {', '.join(self.STYLES)}")
        self.env = env
        self.style = style
        self._layout: tuple[str, ...] | None = None
        self._ensure_tables()
        self.reset(seed)

    # ------------------------------------------------------------ precomputation
    def _ensure_tables(self) -> None:
        """(Re)compute distances and labels when the env's map is not the one they were made for."""
        if self._layout is self.env.layout:
            return
        env = self.env
        n = env.n_cells
        kinds = env.cell_types.reshape(-1)
        nxt = env.transitions  # (n, 4)

        # BFS from the goal over reversed moves; a move into lava is no edge
        preds: list[list[int]] = [[] for _ in range(n)]
        for i in range(n):
            if kinds[i] in (WALL, PILLAR):
                continue
            for j in nxt[i]:
                if j != i and kinds[j] != LAVA:
                    preds[j].append(i)
        dist = np.full(n, np.inf)
        goal = env.cell_index(env.goal_cell)
        dist[goal] = 0.0
        queue = deque([goal])
        while queue:
            j = queue.popleft()
            for i in preds[j]:
                if dist[i] == np.inf:
                    dist[i] = dist[j] + 1.0
                    queue.append(i)

        # optimal[i, a]: action a from cell i lowers the distance by one
        optimal = (dist[nxt] == dist[:, None] - 1.0) & np.isfinite(dist)[:, None] & (kinds[nxt] != LAVA)
        optimal[goal] = True
        # deterministic tie-breaks: sort optimal actions by lateral offset of the
        # cell they lead to, then by action index (the 1e-6 term)
        table = {}
        for style, sign in (("left", 1.0), ("right", -1.0)):
            k = np.where(optimal, sign * env.lateral[nxt] + 1e-6 * np.arange(4)[None, :], np.inf)
            table[style] = np.where(optimal.any(axis=1), np.argmin(k, axis=1), -1).astype(np.int64)

        self.dist = dist  # (n_cells,) steps to the goal, inf for walls / cut-off cells
        self.optimal = optimal  # (n_cells, 4) bool
        self._table = table
        self._table_l = {s: t.tolist() for s, t in table.items()}
        self._opt_lists = [np.flatnonzero(row).tolist() for row in optimal]
        self._goal = goal
        self._layout = env.layout

    @property
    def distance_map(self) -> np.ndarray:
        """(H, W) float: shortest number of steps to the goal from each cell (inf for walls)."""
        self._ensure_tables()
        return self.dist.reshape(self.env.shape).copy()

    # ---------------------------------------------------------------- helpers
    def _one_cell(self, obs: np.ndarray) -> int | None:
        """Fast path for one real observation (its one-hot and coordinates agree): the flat cell, else None."""
        env = self.env
        if self._layout is not env.layout or not isinstance(obs, np.ndarray) or obs.shape != (env.obs_dim,):
            return None
        i = int(obs[2:].argmax())
        row = env._obs_table[i]
        if obs[2 + i] == 1.0 and obs[0] == row[0] and obs[1] == row[1] and self.dist[i] != np.inf:
            return i
        return None

    def _cells(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        """obs (O,) or (B, O) -> flat cell indices (B,) and whether obs was a single state."""
        self._ensure_tables()
        rows, cols = self.env.obs_to_cell(obs)
        idx = np.atleast_1d(np.asarray(rows) * self.env.shape[1] + np.asarray(cols)).astype(np.int64)
        unreachable = ~np.isfinite(self.dist[idx])
        if unreachable.any():
            bad = [divmod(int(i), self.env.shape[1]) for i in idx[unreachable][:3]]
            raise ValueError(f"no shortest path to the goal from cell(s) {bad} of map {self.env.map_name!r} (walls?)")
        return idx, np.ndim(rows) == 0

    def optimal_actions(self, obs: np.ndarray) -> np.ndarray:
        """Which actions lie on a shortest path: obs (O,) -> bool (4,), (B, O) -> bool (B, 4)."""
        idx, single = self._cells(obs)
        mask = self.optimal[idx]
        return mask[0] if single else mask

    def distance(self, obs: np.ndarray) -> float | np.ndarray:
        """Shortest number of steps to the goal: obs (O,) -> float, (B, O) -> float64 (B,)."""
        idx, single = self._cells(obs)
        return float(self.dist[idx[0]]) if single else self.dist[idx]

    # -------------------------------------------------------------- Expert API
    def reset(self, seed: int | None = None) -> None:
        """Start an episode; seeds the coins of the "random" style (act and label each their own)."""
        ss = np.random.SeedSequence(seed)
        act_seq, label_seq = ss.spawn(2)
        self._act_rng = np.random.default_rng(act_seq)
        self._label_rng = np.random.default_rng(label_seq)

    def act(self, obs: np.ndarray) -> int:
        """This demonstrator's action at obs (O,) in its own rollout."""
        i = self._one_cell(obs)
        if i is None:
            idx, single = self._cells(obs)
            if not single:
                raise ValueError(f"act() takes one observation of shape ({self.env.obs_dim},); use label() for a batch")
            i = int(idx[0])
        if self.style == "random":
            options = self._opt_lists[i]
            return options[0] if len(options) == 1 else options[int(self._act_rng.integers(len(options)))]
        return self._table_l[self.style][i]

    def label(self, obs: np.ndarray) -> int | np.ndarray:
        """Oracle action for any state: obs (O,) -> int, obs (B, O) -> int64 (B,).

        For "left"/"right" this is exactly ``act``; for "random" each label is a
        fresh coin among the optimal actions (from a generator separate from
        ``act``'s, so labelling does not change the expert's own rollouts).
        """
        if self.style != "random":
            i = self._one_cell(obs)
            if i is not None:
                return self._table_l[self.style][i]
        idx, single = self._cells(obs)
        if self.style == "random":
            keys = self._label_rng.random((idx.size, 4))
            acts = np.argmax(np.where(self.optimal[idx], keys, -1.0), axis=1).astype(np.int64)
        else:
            acts = self._table[self.style][idx]
        return int(acts[0]) if single else acts


__all__ = ["GridWorldExpert"]
