"""Deterministic evaluation on a grid of door widths × initial yaws, batched in one program."""
from __future__ import annotations

from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from envs import warp_reads
from mjxdoor import paper_results, program_cache
from mjxdoor.onboard import layout

PAPER_WIDTHS = paper_results.WIDTHS  # the paper's grid, defined once (mjxdoor/paper_results.py)
PAPER_YAWS = paper_results.YAWS


def make_grid_evaluator(env, act: Callable, widths: Sequence[float] = PAPER_WIDTHS,
                        yaws: Sequence[float] = PAPER_YAWS, episodes: int = 2, psi=None,
                        per_episode: bool = False, psis=None, start_postures: bool = False,
                        initial_angle: float = 0.0, doors=None):
  """Returns jitted ``evaluate(params, key) -> dict`` of per-cell arrays (len(widths)·len(yaws)).

  ``act(params, obs) -> action`` is the deterministic policy; every cell runs ``episodes``
  episodes (they differ by the LiDAR noise) to the step limit, each world frozen once done.
  Cells are ordered width-major: cell = i_width·len(yaws) + i_yaw. With ``per_episode``
  the result also holds (cells, episodes) arrays ``episode_*``: success, time to open,
  collision, and, as ``mjxdoor.sim.run_policy`` measures them on the robot, the mean |joint
  effort| and mean |joint acceleration| (all joints and joint 7) over the steps taken; for a
  ``DoorEnv``, also the peak grasp force and wrist torque (over every physics substep, where
  the robot's sensor is read once a period).

  The door's opening type is ``psi`` = (ψx, ψy) (default: the environment's first). With
  ``psis``, a list of such pairs, the grid is repeated for each type in the same program
  (cells ordered type-major, then width, then yaw) and the result holds ``psi_x``/``psi_y``
  per cell too; ``split_by_opening`` cuts it back into one grid per type. An environment
  that draws its handle type (``handle="any"``) runs episode ``e`` of every cell with handle
  ``e mod (number of types)``: with as many episodes as types, every cell meets each once;
  ``handle_success_rate`` (cells, types) is then each type's success. ``start_postures``
  (an environment built with ``doors.start_postures``): world ``i`` starts in that file's posture
  ``i`` of its opening and handle type (cycling), as an RL ST4 takes over from APF's ST3;
  otherwise every world starts in the grasp posture (the paper's start). ``initial_angle``
  (rad, a ``DoorEnv`` only): every door starts that far open, the hand on the handle of the
  turned leaf, as ST3 hands it over on the robot; 0: closed (the paper's start). ``doors``
  (a ``DoorEnv`` only): each episode's door dynamics, (cells·episodes, ``door_model.FIELDS``)
  in the order cell-major, episode-minor (``sim2sim`` gives MJX the C robot's doors); None:
  each reset draws its own.
  """
  if psis is None:
    if psi is None:
      first = env.config.openings[0]
      psi = (first.psi_x, first.psi_y)
    psis = [psi]
  grid_w, grid_y = np.meshgrid(np.asarray(widths, np.float32), np.asarray(yaws, np.float32),
                               indexing="ij")
  psis = np.asarray(psis, np.float32).reshape(-1, 2)
  cell_w = np.tile(grid_w.reshape(-1), len(psis))
  cell_y = np.tile(grid_y.reshape(-1), len(psis))
  cell_psi = np.repeat(psis, grid_w.size, axis=0)
  n_cells = cell_w.size
  w = jnp.repeat(jnp.asarray(cell_w), episodes)
  y = jnp.repeat(jnp.asarray(cell_y), episodes)
  psi_all = jnp.repeat(jnp.asarray(cell_psi), episodes, axis=0)
  n_handles = len(getattr(env.config, "handles", ())) or 1
  handle = jnp.asarray(episode_handles(n_cells, episodes, n_handles))
  if start_postures and not getattr(getattr(env.config, "doors", None), "start_postures", ""):
    raise ValueError("start_postures: the environment has no doors.start_postures file")
  posture = jnp.arange(w.shape[0]) if start_postures else jnp.full(w.shape[0], -1)
  if doors is not None:
    doors = jnp.asarray(doors, jnp.float32)
    if doors.ndim != 2 or doors.shape[0] != w.shape[0]:
      raise ValueError(f"doors: need one row per episode ({w.shape[0]} = cells × episodes), "
                       f"got shape {tuple(doors.shape)}")
  steps = env.config.episode.steps
  open_angle = env.config.episode.open_angle
  if initial_angle and not 0.0 < initial_angle < open_angle:
    raise ValueError(f"initial_angle {initial_angle} rad must lie in [0, the environment's "
                     f"episode.open_angle {open_angle})")

  qd_sl, eff_sl = layout.OBS_SLICES["joint_vel"], layout.OBS_SLICES["joint_effort"]
  dt = env.config.control_dt

  def evaluate(params, key):
    keys = jax.random.split(key, w.shape[0])
    if doors is not None:
      state = jax.vmap(lambda k, w_, y_, p, h, q, dr: env.reset_to(
          k, w_, y_, p, angle=initial_angle, handle=h, posture=q, door=dr))(
              keys, w, y, psi_all, handle, posture, doors)
    elif n_handles > 1 or start_postures or initial_angle:
      state = jax.vmap(lambda k, w_, y_, p, h, q: env.reset_to(
          k, w_, y_, p, angle=initial_angle, handle=h, posture=q))(
              keys, w, y, psi_all, handle, posture)
    else:  # environments without handle types (probes, wrappers) keep the plain signature
      state = jax.vmap(env.reset_to)(keys, w, y, psi_all)
    sums = jnp.zeros((w.shape[0], 4))  # steps, Σ mean|effort|, Σ mean|acc|, Σ |acc joint 7|
    # Known while tracing: a DoorEnv's metrics carry the wrist's load, a probe's need not.
    has_wrench = {"grasp_force", "wrist_torque"} <= set(state.metrics)
    peaks = jnp.zeros((w.shape[0], 2))  # grasp force (N), wrist torque (N·m)

    def body(carry, _):
      s, acc, peak = carry
      nxt = jax.vmap(env.step)(s, act(params, s.obs))
      done = s.done > 0
      qdd = jnp.abs(nxt.obs[:, qd_sl] - s.obs[:, qd_sl]) / dt
      step = jnp.stack([jnp.ones_like(nxt.reward), jnp.abs(nxt.obs[:, eff_sl]).mean(1),
                        qdd.mean(1), qdd[:, 6]], 1)
      if has_wrench:
        wrench = jnp.stack([nxt.metrics["grasp_force"], nxt.metrics["wrist_torque"]], 1)
        peak = jnp.where(done[:, None], peak, jnp.maximum(peak, wrench))
      return (warp_reads.merge_states(done, s, nxt, batched=True),
              acc + jnp.where(done[:, None], 0.0, step), peak), None

    (final, sums, peaks), _ = jax.lax.scan(body, (state, sums, peaks), None, length=steps)
    success = final.info["success"].astype(jnp.float32).reshape(n_cells, episodes)
    time = final.info["time_to_open"].reshape(n_cells, episodes)
    collided = final.metrics["collision"].reshape(n_cells, episodes)
    mean_time = jnp.sum(time * success, 1) / jnp.maximum(jnp.sum(success, 1), 1.0)
    out = {"width": jnp.asarray(cell_w), "yaw": jnp.asarray(cell_y),
           "success_rate": success.mean(1), "mean_time_s": jnp.where(success.sum(1) > 0,
                                                                      mean_time, jnp.nan),
           "collision_rate": collided.mean(1)}
    if len(psis) > 1:
      out |= {"psi_x": jnp.asarray(cell_psi[:, 0]), "psi_y": jnp.asarray(cell_psi[:, 1])}
    if n_handles > 1:
      # (cells, handle types): each type's share of a cell's episodes that opened the door.
      of_type = np.arange(episodes)[:, None] % n_handles == np.arange(n_handles)[None]
      out["handle_success_rate"] = (success @ jnp.asarray(of_type, jnp.float32)
                                    / jnp.asarray(np.maximum(of_type.sum(0), 1), jnp.float32))
    if per_episode:
      per_step = (sums[:, 1:] / jnp.maximum(sums[:, :1], 1.0)).reshape(n_cells, episodes, 3)
      out |= {"episode_success": success, "episode_time_s": time,
              "episode_collision": collided, "episode_steps": sums[:, 0].reshape(n_cells, episodes),
              "episode_door_angle": final.metrics["door_angle"].reshape(n_cells, episodes),
              "episode_joint_effort": per_step[..., 0], "episode_joint_acc": per_step[..., 1],
              "episode_joint7_acc": per_step[..., 2]}
      if has_wrench:  # the peak over every physics substep of the episode (DoorEnv's metrics)
        out |= {"episode_peak_force": peaks[:, 0].reshape(n_cells, episodes),
                "episode_peak_torque": peaks[:, 1].reshape(n_cells, episodes)}
    return out

  return program_cache.jit(evaluate)


def episode_handles(n_cells: int, episodes: int, n_handles: int) -> np.ndarray:
  """The handle type (an index) of every evaluation world, cell-major: episode ``e`` of each
  cell meets type ``e mod n_handles``."""
  return np.tile(np.arange(episodes, dtype=np.int32) % n_handles, n_cells)


def split_by_opening(result: dict, n_openings: int) -> list[dict]:
  """The per-type grids of a ``psis`` evaluation (cells type-major), in the order given."""
  return [{k: np.asarray(v).reshape(n_openings, -1, *np.shape(v)[1:])[i] for k, v in result.items()}
          for i in range(n_openings)]


def format_grid(result: dict, widths=PAPER_WIDTHS, yaws=PAPER_YAWS) -> str:
  """The paper's table layout: rows = yaw, columns = width, cells 'SRate / T'."""
  sr = np.asarray(result["success_rate"]).reshape(len(widths), len(yaws))
  t = np.asarray(result["mean_time_s"]).reshape(len(widths), len(yaws))
  lines = ["| yaw \\ width | " + " | ".join(f"{x:g} m" for x in widths) + " |",
           "|---" * (len(widths) + 1) + "|"]
  for j, yaw in enumerate(yaws):
    cells = [f"{sr[i, j]:.2f} / {t[i, j]:.2f}" if np.isfinite(t[i, j]) else f"{sr[i, j]:.2f} / –"
             for i in range(len(widths))]
    lines.append(f"| {yaw:+.2f} | " + " | ".join(cells) + " |")
  avg = [f"{sr[i].mean():.2f}" for i in range(len(widths))]
  lines.append("| average SRate | " + " | ".join(avg) + " |")
  return "\n".join(lines)
