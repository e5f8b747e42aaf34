"""GridWorld: a tabular world with walls, lava and optional slip.

The stage for discrete imitation learning: its dynamics are exposed
(``transitions``, ``cell_types``), so the scripted expert can compute exact
shortest paths from any cell, and its maps have equally short ways round a
pillar, so demonstrations of different people can be multimodal.

World units (used by ``info["agent_pos"]``, ``draw(ax)`` and every plot): the
cell in row ``r`` and column ``c`` is the unit square ``[c, c+1] x [r, r+1]``,
its centre is ``(x, y) = (c + 0.5, r + 0.5)``, and ``y`` grows *downwards*, as
the rows of the ASCII maps do (``draw`` inverts the y axis to match).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from course_il.envs import ResetNeeded, check_max_steps, check_reset_options, warn_no_render_mode

UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3
ACTION_NAMES = ("up", "right", "down", "left")
# (d_row, d_col) of each action
ACTION_DELTAS = ((-1, 0), (0, 1), (1, 0), (0, -1))
# the two perpendicular moves a slip can turn an action into
_PERPENDICULAR = ((LEFT, RIGHT), (UP, DOWN), (RIGHT, LEFT), (DOWN, UP))

# cell types (values of ``GridWorldEnv.cell_types``)
FLOOR, WALL, LAVA, GOAL, START, PILLAR = 0, 1, 2, 3, 4, 5
_CHAR_TYPES = {".": FLOOR, "#": WALL, "L": LAVA, "G": GOAL, "S": START, "O": PILLAR}

STEP_REWARD = -0.01
GOAL_REWARD = 1.0
LAVA_REWARD = -1.0

# '#' wall, 'O' the designated pillar (a wall that also defines the modes),
# 'S' start, 'G' goal, 'L' lava, '.' floor.
MAPS: dict[str, tuple[str, ...]] = {
    # An open room; the 3x3 pillar stands on the straight line S -> G, so there
    # are exactly two equally short ways (12 steps): left of it or right of it.
    "pillar": (
        "###########",
        "#....G....#",
        "#.........#",
        "#.........#",
        "#...OOO...#",
        "#...OOO...#",
        "#...OOO...#",
        "#.........#",
        "#.........#",
        "#....S....#",
        "###########",
    ),
    # Sutton & Barto's cliff walk: the shortest path (11 steps) runs along the
    # lava; one step down is fatal. Every style takes the same path here.
    "cliff": (
        "############",
        "#..........#",
        "#..........#",
        "#..........#",
        "#SLLLLLLLLG#",
        "############",
    ),
    # The stage of covariate shift (notebook 05): a 70-cell corridor along a wall,
    # a shoulder row below it and a lava row below that. The left-style expert
    # walks the corridor (69 steps); one step down puts a learner on the shoulder,
    # where the expert's label is "up" (back to the corridor) and the lava is one
    # more wrong step away. The shoulder ends under the goal, against the wall.
    "lava_corridor": (
        "#" * 72,
        "#S" + "." * 68 + "G#",
        "#" + "." * 70 + "#",
        "#" + "L" * 70 + "#",
        "#" * 72,
    ),
    # Four rooms, symmetric about the diagonal S -> G: via the top-right room
    # ("left" of the travel direction) or the bottom-left room ("right"), both
    # 16 steps. 'O' marks the centre of the wall cross.
    "four_rooms": (
        "#############",
        "#.....#.....#",
        "#.S...#.....#",
        "#...........#",
        "#.....#.....#",
        "#.....#.....#",
        "###.##O##.###",
        "#.....#.....#",
        "#.....#.....#",
        "#...........#",
        "#.....#...G.#",
        "#.....#.....#",
        "#############",
    ),
}


def _parse_map(name: str, rows: Sequence[str]) -> np.ndarray:
    """ASCII rows -> (H, W) int8 array of cell types, with the map checked."""
    if not rows or any(len(r) != len(rows[0]) for r in rows):
        raise ValueError(f"GridWorld map {name!r} must be a non-empty list of equally long rows")
    bad = sorted({ch for r in rows for ch in r} - set(_CHAR_TYPES))
    if bad:
        raise ValueError(f"GridWorld map {name!r} has unknown characters {bad}; use one of {''.join(_CHAR_TYPES)!r}")
    grid = np.array([[_CHAR_TYPES[ch] for ch in r] for r in rows], dtype=np.int8)
    for kind, ch in ((START, "S"), (GOAL, "G")):
        if int((grid == kind).sum()) != 1:
            raise ValueError(f"GridWorld map {name!r} needs exactly one {ch!r} cell")
    return grid


class GridWorldEnv(gym.Env):
    """Reach the goal of a grid map; walls block, lava kills, moves may slip.

    ## Description

    An agent walks on a grid map from the start ``S`` to the goal ``G``. Walls
    (``#`` and the pillar ``O``) block, lava (``L``) ends the episode. Maps
    (``MAPS``): ``"pillar"`` (an open room with a pillar between start and goal:
    two equally short ways round), ``"cliff"`` (the shortest path runs along a
    lava row: one wrong step is fatal), ``"lava_corridor"`` (a long corridor with
    a shoulder row and lava below it: the stage of covariate shift and DAgger)
    and ``"four_rooms"`` (two equally short ways through different rooms). The dynamics are exposed (``transitions``,
    ``cell_types``) so that an expert can compute exact shortest paths.

    ## Action Space

    ``Discrete(4)``: ``0`` up, ``1`` right, ``2`` down, ``3`` left (constants
    ``UP, RIGHT, DOWN, LEFT``). A Python ``int``, a NumPy integer scalar or a
    0-d integer array is accepted; anything else (floats, NaN, bools, shaped
    arrays, values outside 0..3) raises ``ValueError``. With probability
    ``slip`` the move goes instead to one of the two perpendicular directions
    (each with probability ``slip / 2``). A move into a wall leaves the agent
    where it is.

    ## Observation Space

    ``Box(-1, 1, (2 + H * W,), float32)`` for a map of ``H`` rows and ``W``
    columns:

    | index | entry |
    |---|---|
    | 0 | row, normalised: ``2 * (row + 0.5) / H - 1`` |
    | 1 | column, normalised: ``2 * (col + 0.5) / W - 1`` |
    | 2 + row * W + col | one-hot of the agent's cell (1 there, 0 elsewhere) |

    The coordinates let a network generalise between neighbouring cells, the
    one-hot lets it represent a table. ``obs_to_cell(obs)`` and
    ``cell_to_obs(cell)`` convert in both directions, also batched.

    ## Rewards

    ``-0.01`` for every step, ``+1`` instead on the step that enters the goal,
    ``-1`` instead on the step that enters lava.

    ## Starting State

    The ``S`` cell. ``reset(options={"start_cell": (row, col)})`` starts from
    another floor cell instead (e.g. to probe a policy from chosen states);
    ``RESET_OPTIONS = ("start_cell",)`` lists the accepted keys, and
    ``start_cell=None`` means ``S``.

    ## Episode End

    * Termination: the agent enters the goal (``info["success"] = True``,
      ``end_reason = "goal"``) or lava (``end_reason = "lava"``).
    * Truncation: after ``max_steps`` steps (``end_reason = "time_limit"``);
      the registered ``max_episode_steps`` is the same horizon (200), so to
      lengthen an episode made with ``gym.make`` pass both
      ``max_steps=N, max_episode_steps=N``.

    ``END_REASONS = ("goal", "lava", "time_limit")``.

    ``info`` on every reset/step: ``success`` (bool), ``end_reason`` (None while
    running), ``mode`` (see below), ``agent_pos`` (float64 (2,), ``(col + 0.5,
    row + 0.5)`` in world units, the frame of ``draw(ax)``), ``cell`` (``(row,
    col)``) and ``slipped`` (whether this step's move slipped).

    **Modes** (``MODES = ("none", "left", "right")``): on maps with a pillar
    ``O`` (``"pillar"``, ``"four_rooms"``), the side of the pillar the agent
    passed, relative to the direction of travel along the straight line from
    ``S`` to ``G``. A cell is *beside the pillar* when its projection on that
    line falls within the pillar's projection; its side is the sign of its
    offset from the line (left of the travel direction or right of it). ``mode``
    is ``"none"`` until the agent first stands beside the pillar, then the side
    where it last stood beside the pillar (so a trajectory that tries left,
    comes back and goes round the right has mode ``"right"``). On
    ``"pillar"``, S is below G: "left" is the west side of the pillar. Maps
    without a pillar (``"cliff"``) always report ``"none"``.

    ## Arguments

    * ``map_name``: a key of ``MAPS`` (default ``"pillar"``).
    * ``slip``: probability in ``[0, 1)`` that a move slips sideways (default 0).
    * ``render_mode``: ``None`` or ``"rgb_array"``; without one, ``render()``
      warns once and returns None (Gymnasium's convention).
    * ``max_steps``: the horizon (default 200, the registered ``max_episode_steps``).

    ## Version History

    * v0: initial version; the ``"lava_corridor"`` map added.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 8}
    MODES = ("none", "left", "right")
    END_REASONS = ("goal", "lava", "time_limit")
    RESET_OPTIONS: tuple[str, ...] = ("start_cell",)
    CELL_PX = 24  # pixels per cell in render()

    def __init__(
        self,
        map_name: str = "pillar",
        slip: float = 0.0,
        render_mode: str | None = None,
        max_steps: int = 200,
    ) -> None:
        if not isinstance(map_name, str) or map_name not in MAPS:
            raise ValueError(f"unknown GridWorld map {map_name!r}; choose one of: {', '.join(MAPS)}")
        if not isinstance(slip, (int, float, np.floating)) or isinstance(slip, bool) or not 0.0 <= float(slip) < 1.0:
            raise ValueError(f"slip must be a probability in [0, 1), e.g. 0.0 or 0.1; got {slip!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        max_steps = check_max_steps("GridWorldEnv", max_steps)

        self.map_name = map_name
        self.layout: tuple[str, ...] = MAPS[map_name]
        self.slip = float(slip)
        self.render_mode = render_mode
        self.max_steps = int(max_steps)

        grid = _parse_map(map_name, self.layout)
        self.cell_types = grid  # (H, W) int8, values FLOOR/WALL/LAVA/GOAL/START/PILLAR
        self.cell_types.flags.writeable = False
        self.shape: tuple[int, int] = (int(grid.shape[0]), int(grid.shape[1]))
        H, W = self.shape
        self.n_cells = H * W
        self.start_cell: tuple[int, int] = tuple(int(v) for v in np.argwhere(grid == START)[0])  # type: ignore[assignment]
        self.goal_cell: tuple[int, int] = tuple(int(v) for v in np.argwhere(grid == GOAL)[0])  # type: ignore[assignment]

        self.action_space = spaces.Discrete(4)
        self.obs_dim = 2 + self.n_cells
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(self.obs_dim,), dtype=np.float32)

        self._build_tables()
        self._cell = -1  # flat index of the agent's cell; -1 before reset
        self._t = 0
        self._mode = 0
        self._ended = False
        self._background: np.ndarray | None = None

    # ------------------------------------------------------------ precomputation
    def _build_tables(self) -> None:
        H, W = self.shape
        kinds = self.cell_types.reshape(-1)
        blocked = (kinds == WALL) | (kinds == PILLAR)
        rows, cols = np.divmod(np.arange(self.n_cells), W)

        # transitions[i, a]: the cell an un-slipped move a leads to from cell i
        nxt = np.empty((self.n_cells, 4), dtype=np.int64)
        for a, (dr, dc) in enumerate(ACTION_DELTAS):
            r2, c2 = rows + dr, cols + dc
            inside = (r2 >= 0) & (r2 < H) & (c2 >= 0) & (c2 < W)
            target = np.where(inside, r2 * W + c2, 0)
            ok = inside & ~blocked[target]
            nxt[:, a] = np.where(ok, target, np.arange(self.n_cells))
        self.transitions = nxt
        self.transitions.flags.writeable = False

        # one observation row per cell: step() only copies a row
        obs = np.zeros((self.n_cells, self.obs_dim), dtype=np.float32)
        obs[:, 0] = 2.0 * (rows + 0.5) / H - 1.0
        obs[:, 1] = 2.0 * (cols + 0.5) / W - 1.0
        obs[np.arange(self.n_cells), 2 + np.arange(self.n_cells)] = 1.0
        self._obs_table = obs
        self._pos_table = np.stack([cols + 0.5, rows + 0.5], axis=1).astype(np.float64)

        # signed offset of each cell centre from the line S -> G (world units,
        # y down): negative = left of the travel direction, positive = right
        sx, sy = self.start_cell[1] + 0.5, self.start_cell[0] + 0.5
        gx, gy = self.goal_cell[1] + 0.5, self.goal_cell[0] + 0.5
        d = np.array([gx - sx, gy - sy]) / np.hypot(gx - sx, gy - sy)
        px, py = self._pos_table[:, 0] - sx, self._pos_table[:, 1] - sy
        self.lateral = d[0] * py - d[1] * px  # (n_cells,) cross product d x (p - s)
        self.lateral.flags.writeable = False
        along = d[0] * px + d[1] * py

        # side[i]: index into MODES of a cell beside the pillar, 0 elsewhere
        side = np.zeros(self.n_cells, dtype=np.int64)
        pillar = kinds == PILLAR
        if pillar.any():
            lo, hi = along[pillar].min() - 1e-9, along[pillar].max() + 1e-9
            beside = (along >= lo) & (along <= hi) & ~blocked
            side[beside & (self.lateral < -1e-9)] = 1
            side[beside & (self.lateral > 1e-9)] = 2
        self.pillar_side = side

        # python lists: indexing them in step() is several times faster than numpy
        self._next_l = nxt.tolist()
        self._kind_l = kinds.tolist()
        self._side_l = side.tolist()

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode at ``S``; returns ``(obs (2 + H * W,) float32, info)``.

        ``seed`` reseeds ``self.np_random`` (the only source of randomness: the
        slips). ``options``: None or a dict with the key ``"start_cell"``, a
        ``(row, col)`` floor cell to start from instead of ``S`` (None: ``S``).
        An unknown key, a non-dict or a start cell that is a wall, lava, the goal
        or outside the map raises ValueError.
        """
        super().reset(seed=seed)
        options = check_reset_options(self, options)
        cell = self.start_cell
        if options.get("start_cell") is not None:
            cell = self._check_start(options["start_cell"])
        self._cell = cell[0] * self.shape[1] + cell[1]
        self._t = 0
        self._mode = self._side_l[self._cell]
        self._ended = False
        return self._obs_table[self._cell].copy(), self._info(False, None, False)

    def step(self, action: int | np.integer | np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Move one cell; returns ``(obs (O,) float32, reward, terminated, truncated, info)``.

        ``action``: 0 up, 1 right, 2 down, 3 left, as a Python int, a NumPy
        integer or a 0-d integer array; anything else (floats, NaN, bools, shaped
        arrays, values outside 0..3) raises ValueError, nothing is clipped. With
        probability ``slip`` the move turns perpendicular; a move into a wall
        stays put. Terminated on entering the goal or lava, truncated after
        ``max_steps`` steps. A step before ``reset`` or after the episode ended
        raises RuntimeError.
        """
        if type(action) is not int or not 0 <= action < 4:
            action = self._check_action(action)
        if self._cell < 0:
            raise RuntimeError("GridWorldEnv.step() called before reset(): call env.reset(seed=...) first")
        if self._ended:
            raise RuntimeError("GridWorldEnv.step() called after the episode ended: call env.reset() to start a new one")
        slipped = False
        if self.slip > 0.0:
            # one uniform draw decides both whether it slips and to which side
            u = self.np_random.random()
            if u < self.slip:
                action = _PERPENDICULAR[action][u < 0.5 * self.slip]
                slipped = True
        cell = self._next_l[self._cell][action]
        self._cell = cell
        self._t += 1
        side = self._side_l[cell]
        if side:
            self._mode = side
        kind = self._kind_l[cell]
        if kind == GOAL:
            reward, terminated, end_reason = GOAL_REWARD, True, "goal"
        elif kind == LAVA:
            reward, terminated, end_reason = LAVA_REWARD, True, "lava"
        else:
            reward, terminated, end_reason = STEP_REWARD, False, None
        truncated = not terminated and self._t >= self.max_steps
        if truncated:
            end_reason = "time_limit"
        self._ended = terminated or truncated
        return self._obs_table[cell].copy(), reward, terminated, truncated, self._info(kind == GOAL, end_reason, slipped)

    def _info(self, success: bool, end_reason: str | None, slipped: bool) -> dict:
        W = self.shape[1]
        return {
            "success": success,
            "end_reason": end_reason,
            "mode": self.MODES[self._mode],
            "agent_pos": self._pos_table[self._cell].copy(),
            "cell": (self._cell // W, self._cell % W),
            "slipped": slipped,
        }

    def _check_action(self, action: Any) -> int:
        """Validate a non-``int`` action (or an int out of range) and return it as an int."""
        valid = "an integer in 0..3 (0 up, 1 right, 2 down, 3 left) as a Python int, a NumPy integer or a 0-d integer array"
        if isinstance(action, np.ndarray):
            if action.shape != () or action.dtype.kind not in "iu":
                raise ValueError(
                    f"GridWorld action must be {valid}; got an array of shape {action.shape} and dtype {action.dtype}"
                    " (for a batch of one, pass action[0] or int(action.item()))"
                )
            action = action.item()
        elif isinstance(action, np.integer):
            action = int(action)
        if type(action) is not int:
            raise ValueError(f"GridWorld action must be {valid}; got {action!r} of type {type(action).__name__}")
        if not 0 <= action < 4:
            raise ValueError(f"GridWorld action must be {valid}; got {action}, which is out of range")
        return action

    def _check_start(self, cell: Any) -> tuple[int, int]:
        try:
            r, c = (int(v) for v in cell)
        except (TypeError, ValueError):
            raise ValueError(f"options['start_cell'] must be a (row, col) pair of integers, got {cell!r}") from None
        H, W = self.shape
        if not (0 <= r < H and 0 <= c < W) or self.cell_types[r, c] not in (FLOOR, START):
            raise ValueError(
                f"options['start_cell']={cell!r} is not a floor cell of map {self.map_name!r} "
                f"(rows 0..{H - 1}, cols 0..{W - 1}; walls, lava and the goal are not allowed)"
            )
        return r, c

    # ------------------------------------------------------- obs <-> cell helpers
    def obs_to_cell(self, obs: np.ndarray) -> tuple[int, int] | tuple[np.ndarray, np.ndarray]:
        """The agent's cell in an observation.

        obs (O,) -> ``(row, col)`` as ints; obs (B, O) -> ``(rows, cols)``, two
        int64 arrays (B,) (ready for fancy indexing, e.g. ``np.add.at(counts,
        env.obs_to_cell(obs), 1)`` on an array of shape ``env.shape``).
        Decoded from the two coordinate entries.
        """
        obs = np.asarray(obs)
        if obs.ndim not in (1, 2) or obs.shape[-1] != self.obs_dim:
            raise ValueError(
                f"obs must have shape ({self.obs_dim},) or (B, {self.obs_dim}) for map {self.map_name!r}, got {obs.shape}"
            )
        H, W = self.shape
        rf = (obs[..., 0].astype(np.float64) + 1.0) * (0.5 * H) - 0.5
        cf = (obs[..., 1].astype(np.float64) + 1.0) * (0.5 * W) - 0.5
        rows, cols = np.rint(rf), np.rint(cf)
        # a real observation decodes to within float32 rounding of a cell centre
        bad = ~(np.isfinite(rf) & np.isfinite(cf)) | (np.abs(rf - rows) > 1e-3) | (np.abs(cf - cols) > 1e-3)
        bad |= (rows < 0) | (rows >= H) | (cols < 0) | (cols >= W)
        if np.any(bad):
            raise ValueError(
                f"obs does not encode a cell of map {self.map_name!r}: entries 0 and 1 must be the normalised "
                f"row and column of a cell centre (see GridWorldEnv docs); got {obs[..., :2][bad][:3].tolist()}"
            )
        rows, cols = rows.astype(np.int64), cols.astype(np.int64)
        if obs.ndim == 1:
            return int(rows), int(cols)
        return rows, cols

    def cell_to_obs(self, cell: tuple[int, int] | np.ndarray) -> np.ndarray:
        """The observation of standing in ``cell``: (row, col) -> (O,); (B, 2) -> (B, O) float32."""
        cell = np.asarray(cell)
        if cell.shape[-1:] != (2,) or cell.ndim not in (1, 2) or cell.dtype.kind not in "iu":
            raise ValueError(f"cell must be an integer (row, col) pair or an (B, 2) integer array, got {cell!r}")
        H, W = self.shape
        r, c = cell[..., 0], cell[..., 1]
        if np.any((r < 0) | (r >= H) | (c < 0) | (c >= W)):
            raise ValueError(f"cell {cell.tolist()} is outside map {self.map_name!r} (rows 0..{H - 1}, cols 0..{W - 1})")
        return self._obs_table[r * W + c].copy()

    def cell_index(self, cell: tuple[int, int]) -> int:
        """Flat index ``row * W + col`` of a cell (the row of ``transitions``)."""
        return int(cell[0]) * self.shape[1] + int(cell[1])

    # ---------------------------------------------------------------- drawing
    _COLOURS = {
        FLOOR: (255, 255, 255),
        WALL: (70, 70, 80),
        PILLAR: (45, 45, 55),
        LAVA: (235, 100, 40),
        GOAL: (90, 190, 100),
        START: (150, 190, 240),
    }
    _AGENT_COLOUR = (200, 30, 160)

    def _cell_rgb(self) -> np.ndarray:
        """(H, W, 3) uint8 colour of each cell."""
        lut = np.zeros((max(self._COLOURS) + 1, 3), dtype=np.uint8)
        for kind, rgb in self._COLOURS.items():
            lut[kind] = rgb
        return lut[self.cell_types]

    def draw(self, ax: Any) -> Any:
        """Draw walls, pillar, lava, start and goal on a matplotlib axis in world units.

        Cell (row, col) covers ``[col, col+1] x [row, row+1]``; the y axis is
        inverted so the map looks like its ASCII art. Overlay trajectories with
        ``ax.plot(agent_pos[:, 0], agent_pos[:, 1])``. Returns ``ax``.
        """
        H, W = self.shape
        ax.imshow(self._cell_rgb(), extent=(0, W, H, 0), interpolation="nearest", zorder=0)
        for (r, c), text in ((self.start_cell, "S"), (self.goal_cell, "G")):
            ax.text(c + 0.5, r + 0.5, text, ha="center", va="center", fontsize=9, weight="bold", zorder=1)
        ax.set_xlim(0, W)
        ax.set_ylim(H, 0)
        ax.set_aspect("equal")
        return ax

    def render(self) -> np.ndarray | None:
        """An (H * CELL_PX, W * CELL_PX, 3) uint8 image of the map with the agent as a disk.

        Without a render mode: warns once and returns None (Gymnasium's
        convention). Before the first ``reset``: raises ``ResetNeeded``.
        """
        if self.render_mode is None:
            warn_no_render_mode(self)
            return None
        if self._cell < 0:
            raise ResetNeeded("GridWorldEnv.render() called before reset(): call env.reset(seed=...) first")
        px = self.CELL_PX
        if self._background is None:
            img = np.repeat(np.repeat(self._cell_rgb(), px, axis=0), px, axis=1)
            img[::px, :] = np.minimum(img[::px, :], 210)  # faint grid lines
            img[:, ::px] = np.minimum(img[:, ::px], 210)
            self._background = img
            yy, xx = np.mgrid[0:px, 0:px] + 0.5
            self._disk = (yy - px / 2) ** 2 + (xx - px / 2) ** 2 <= (0.35 * px) ** 2
        img = self._background.copy()
        if self._cell >= 0:
            r, c = divmod(self._cell, self.shape[1])
            img[r * px : (r + 1) * px, c * px : (c + 1) * px][self._disk] = self._AGENT_COLOUR
        return img
