"""What the door environment reads from MJX's data, under either backend (``physics.impl``).

MJX-JAX and MJX-Warp lay out the same physics differently:

* contacts: JAX gives every world a fixed slot per contact its pairs could make, each with its
  distance whether touching or not (``_impl.contact.dist``). Warp keeps ONE pool for all the
  worlds of a batch (``_impl.contact__dist``, ``contact__worldid``, valid below ``nacon``) and
  writes a contact only where a pair comes within its margin + gap. Under ``jax.vmap`` every
  world sees the whole pool, so ``contact_depth`` reduces it per world in a batching rule;
* constraint rows: JAX lays out rows for every equality, active or not, at fixed addresses.
  Warp compacts each world's active rows (``efc__type``, ``efc__id``, below ``nefc``), so the
  grasp weld's rows are found by type and id (``weld_rows``);
* merging worlds: Warp's pool is not per world, so a state is chosen per world with
  ``Data.where`` (``keep_where``, ``where_worlds``), never ``jnp.where`` over every leaf.

Warp preallocates the pool and the rows; ``budgets`` is the one place that sizes them.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import math as mjx_math


def budgets(ncon: int, nefc: int, worlds: int) -> tuple[int, int]:
  """Warp's ``naconmax`` (contacts, all worlds together) and ``njmax`` (constraint rows, per
  world) for a batch of ``worlds``, from MJX-JAX's layout of the same model: ``ncon``
  contact slots and ``nefc`` rows per world (``mjx.make_data(put_model(m))``). JAX's slots
  are every pair at its collision function's most contacts and its rows every equality,
  friction, limit and contact row at once, so a world never needs more, and the pool holds
  every world at that at once: overflow needs more contacts than MJX-JAX could represent."""
  return worlds * ncon, nefc


def jax_layout(mx: mjx.Model) -> tuple[int, int]:
  """MJX-JAX's contact slots and constraint rows per world of ``mx`` (a JAX model)."""
  d = mjx.make_data(mx)
  return int(d._impl.contact.dist.shape[0]), int(d._impl.efc_force.shape[0])  # pylint: disable=protected-access


def is_warp(d: mjx.Data) -> bool:
  return d.impl == mjx.Impl.WARP


# ------------------------------------------------------------------------ world geoms
def static_geoms(mj_model: mujoco.MjModel) -> np.ndarray:
  """The geoms fixed to the world (walls, floor): MuJoCo Warp places these once, in
  ``make_data``, and its kinematics never moves them again."""
  body = mj_model.geom_bodyid
  fixed = ((mj_model.body_weldid[body] == 0)
           & (mj_model.body_mocapid[mj_model.body_rootid[body]] == -1))
  return np.nonzero(fixed)[0]


def place_static_geoms(m: mjx.Model, d: mjx.Data, geoms: np.ndarray) -> mjx.Data:
  """``d`` with the world-fixed ``geoms`` where this world's model ``m`` puts them: Warp
  keeps them where ``make_data`` found them (the default door's walls), and the door's
  redraw moves the walls. Their pose is their model frame (the world body's is the
  identity); MJX-JAX's kinematics computes it every step, so JAX's data is left as is."""
  if not is_warp(d) or not len(geoms):
    return d
  xmat = jax.vmap(mjx_math.quat_to_mat)(m.geom_quat[geoms])
  return d.replace(geom_xpos=d.geom_xpos.at[geoms].set(m.geom_pos[geoms]),
                   geom_xmat=d.geom_xmat.at[geoms].set(xmat))


# ------------------------------------------------------------------------ contacts
def contact_depth(d: mjx.Data, worlds: int) -> jax.Array:
  """The deepest penetration (m) of any contact of this world of ``d``; negative when none
  touches (JAX: minus the nearest pair's distance; Warp: −inf, as it keeps no distances of
  pairs apart). ``worlds``: the batch Warp's pool was sized for (``budgets``)."""
  impl = d._impl  # pylint: disable=protected-access
  if not is_warp(d):
    dist = impl.contact.dist
    return -jnp.min(dist) if dist.size else jnp.full((), -jnp.inf)
  return -_pool_min(worlds)(impl.contact__dist, impl.contact__worldid, impl.nacon, d.time)


@functools.cache
def _pool_min(worlds: int):
  """The smallest distance in Warp's contact pool among this world's contacts (+inf: none),
  as a function of (pool distances, their worlds, the pool's count, any per-world array).

  The per-world array carries the batch: unbatched, the data is one world (world 0);
  under ``vmap`` the rule reduces the pool once per world (a segment minimum over
  ``contact__worldid``, the world's index in the batch as Warp numbers them), so the cost
  is the pool's size, not the pool's size per world."""

  def valid(dist, nacon):
    return jnp.arange(dist.shape[0]) < jnp.minimum(nacon.reshape(-1)[0], dist.shape[0])

  @jax.custom_batching.custom_vmap
  def pool_min(dist, worldid, nacon, per_world):
    del per_world
    return jnp.min(jnp.where(valid(dist, nacon) & (worldid == 0), dist, jnp.inf))

  @pool_min.def_vmap
  def pool_min_vmap(axis_size, in_batched, dist, worldid, nacon, per_world):
    del per_world
    if any(in_batched[:3]):
      raise ValueError("Warp's contact pool is batched per world: states were merged with "
                       "jnp.where over every leaf; use Data.where (envs.warp_reads.keep_where)")
    if axis_size > worlds:
      raise ValueError(f"a batch of {axis_size} worlds, but physics.worlds={worlds} sized "
                       "Warp's contact pool: raise physics.worlds")
    ok = valid(dist, nacon)
    seg = jnp.where(ok, worldid, axis_size)  # invalid entries to a dropped segment
    mins = jax.ops.segment_min(jnp.where(ok, dist, jnp.inf), seg, num_segments=axis_size + 1)
    return mins[:axis_size], True

  return pool_min


# ------------------------------------------------------------------------ constraint rows
def weld_rows(d: mjx.Data, eq: int, jax_rows: np.ndarray) -> jax.Array:
  """The six constraint forces (3 of force, 3 of torque, MuJoCo's order) of weld ``eq`` in
  this world of ``d``; zeros while the weld is inactive. ``jax_rows``: its six rows in
  MJX-JAX's fixed layout (``door_env.grasp_force_rows`` and the three after)."""
  impl = d._impl  # pylint: disable=protected-access
  if not is_warp(d):
    return impl.efc_force[jax_rows]
  rows = jnp.arange(impl.efc__type.shape[-1])
  mine = ((rows < impl.nefc) & (impl.efc__type == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY))
          & (impl.efc__id == eq))
  # Warp writes a weld's six rows together (one atomic block), so the first is enough.
  first = jnp.argmax(mine)
  return jnp.where(mine.any(), impl.efc__force[first + jnp.arange(6)], 0.0)


# ------------------------------------------------------------------------ merging states
def keep_where(keep_old: jax.Array, new: mjx.Data, old: mjx.Data) -> mjx.Data:
  """Inside ``vmap``: ``old`` where ``keep_old``, else ``new``. Warp's contact pool (all
  worlds at once) is ``new``'s: merged per leaf it would become one copy per world."""
  return new.where(keep_old, old)


def where_worlds(done: jax.Array, fresh: mjx.Data, old: mjx.Data) -> mjx.Data:
  """Outside ``vmap``, on a batch: ``fresh`` in the worlds that are ``done`` (B,), ``old``
  elsewhere (an auto-reset's merge). Warp's pool keeps ``old``'s, stale for the fresh
  worlds until their next ``mjx.step`` rebuilds it; ``reset`` already read their contacts."""
  def pick(new, prev):
    mask = done.reshape(done.shape + (1,) * (new.ndim - 1))
    return jnp.where(mask, new, prev)
  if not (isinstance(old, mjx.Data) and is_warp(old)):  # MJX-JAX, or another env's state
    return jax.tree.map(pick, fresh, old)
  return jax.vmap(lambda dn, f, o: o.where(dn, f))(done, fresh, old)


def merge_states(take_old: jax.Array, old, new, batched: bool):
  """A brax ``State``: ``old`` where ``take_old``, else ``new`` (an episode frozen once done,
  a world kept). ``batched``: on a batch outside ``vmap`` (``take_old`` of shape (B,)), else
  one world inside it. The physics state goes through ``where_worlds``/``keep_where`` (Warp's
  pool is one for all worlds); everything else leaf by leaf."""
  def pick(o, n):
    return jnp.where(take_old.reshape(take_old.shape + (1,) * (n.ndim - take_old.ndim)), o, n)
  rest = jax.tree.map(pick, old.replace(pipeline_state=None), new.replace(pipeline_state=None))
  o, n = old.pipeline_state, new.pipeline_state
  if not (isinstance(o, mjx.Data) and is_warp(o)):
    physics = jax.tree.map(pick, o, n)
  elif batched:
    physics = where_worlds(take_old, o, n)
  else:
    physics = keep_where(take_old, n, o)
  return rest.replace(pipeline_state=physics)
