"""Raw physics throughput of the project's door scene under MJX impl="jax" and impl="warp".

Model: built through the project's own code path (envs.door_env.DoorEnv with the default
DoorEnvConfig: scene.load_model, sensors disabled, envelope pair margins set to -clearance as
_envelope_judged_not_felt does). One control step = config.substeps physics steps.
Controls: smooth per-world sinusoids (0.2-1 Hz) of --amp (0.2) x each actuator's ctrlrange
half-width about its centre, applied at every physics substep.
Starts: one world of the env's own reset_to (see --prep) + --noise (1e-3 rad) seeded noise on
the arm joints, the same for both impls. One shared model: no per-world model variation, no
LiDAR, no reward, no drive ramps or door closer: physics only.

Usage, from the repository root (``PYTHONPATH=$PWD``): once, on any machine,
``python experiments/warp_probe.py --prep``; then, on the GPU (warp-lang installed),
``python experiments/warp_probe.py --impl both --worlds 1024,4096,16384 --out x.json``.
Results: docs/BENCHMARKS.md, "MJX's Warp backend: raw physics of the door scene".
It measures physics alone; the environments still run on ``impl="jax"`` (issue 33).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time

T0 = time.time()
RESULTS: dict = {"runs": [], "events": []}
OUT_PATH = None


def log(*a):
  msg = f"[{time.time() - T0:7.1f}s] " + " ".join(str(x) for x in a)
  print(msg, flush=True)
  RESULTS["events"].append(msg)


def dump():
  if OUT_PATH:
    tmp = OUT_PATH + ".tmp"
    with open(tmp, "w") as f:
      json.dump(RESULTS, f, indent=1, default=str)
    os.replace(tmp, OUT_PATH)


def guard(seconds):
  def fire():
    log(f"TIME GUARD {seconds}s hit: writing partial results and exiting")
    RESULTS["time_guard_hit"] = True
    dump()
    os._exit(3)
  t = threading.Timer(seconds, fire)
  t.daemon = True
  t.start()


def main():
  global OUT_PATH
  ap = argparse.ArgumentParser()
  ap.add_argument("--impl", default="both")
  ap.add_argument("--worlds", default="1024,4096,16384")
  ap.add_argument("--steps", type=int, default=20, help="timed control steps per size")
  ap.add_argument("--compare-steps", type=int, default=10)
  ap.add_argument("--compare-worlds", type=int, default=1024)
  ap.add_argument("--guard", type=float, default=540)
  ap.add_argument("--out", default="warp_results.json")
  ap.add_argument("--skip-compare", action="store_true")
  ap.add_argument("--prep", action="store_true",
                  help="write the start (--start) from the env's own reset, on CPU, and stop")
  ap.add_argument("--start", default="runs/warp_door_start.npz",
                  help="the start --prep writes and the runs read")
  ap.add_argument("--jax-worlds", default="", help="jax sizes if not --worlds")
  ap.add_argument("--c-worlds", type=int, default=32, help="worlds checked against MuJoCo C")
  ap.add_argument("--warn-overflow", action="store_true")
  ap.add_argument("--amp", type=float, default=0.2, help="control amplitude / half ctrlrange")
  ap.add_argument("--noise", type=float, default=1e-3, help="arm start noise (rad)")
  ap.add_argument("--time-budget", type=float, default=1e9,
                  help="skip further sizes once this many seconds have passed")
  args = ap.parse_args()
  OUT_PATH = args.out
  guard(args.guard)

  import numpy as np
  import jax
  import jax.numpy as jnp
  import mujoco
  from mujoco import mjx
  log("jax", jax.__version__, "devices", jax.devices(), "mujoco", mujoco.__version__)
  RESULTS["device"] = str(jax.devices()[0])
  try:
    RESULTS["device_kind"] = jax.devices()[0].device_kind
  except Exception:  # pylint: disable=broad-except
    pass

  from envs.config import DoorEnvConfig
  from envs.door_env import DoorEnv
  cfg = DoorEnvConfig()
  env = DoorEnv(cfg)
  S = cfg.substeps
  m = env.mj_model  # sensors disabled as the env does
  # The env's _envelope_judged_not_felt pair margins, written into the MjModel so the warp
  # model (built from an MjModel) gets exactly the same numbers.
  m.pair_margin[:] = np.asarray(env.mjx_model.pair_margin)
  RESULTS["model"] = dict(nq=m.nq, nv=m.nv, nu=m.nu, ngeom=m.ngeom, npair=m.npair,
                          neq=m.neq, nbody=m.nbody, timestep=m.opt.timestep,
                          iterations=m.opt.iterations, ls_iterations=m.opt.ls_iterations,
                          integrator=int(m.opt.integrator), substeps=S,
                          control_dt=cfg.control_dt)
  log("model", RESULTS["model"])

  # A consistent start: one world of the env's own reset_to (mean width, first opening and
  # handle, fixed door dynamics, yaw 0, door closed), made here with --prep (on CPU) and
  # carried as door_start.npz: its qpos and the world model's fields (_world_model: door
  # layout, grasp weld relpose, ...) written into the MjModel, so jax and warp share it.
  start_path = args.start
  if args.prep:
    from mjxdoor import door_model  # pylint: disable=import-outside-toplevel
    width = float(np.mean(cfg.doors.width_range))
    psi = env._psi_table[0]  # pylint: disable=protected-access
    door = jnp.asarray(door_model.FIXED.as_tuple(), jnp.float32)
    st = env.reset_to(jax.random.PRNGKey(0), width, 0.0, psi, angle=0.0, handle=0, door=door)
    mw = env._world_model(jnp.float32(width), psi, st.info["relpose"], 0, door)  # pylint: disable=protected-access
    fields = {}
    for f in ("body_pos", "body_ipos", "body_mass", "body_inertia", "geom_pos", "geom_size",
              "geom_rbound", "geom_aabb", "site_pos", "jnt_axis", "eq_data", "dof_damping",
              "dof_frictionloss", "jnt_stiffness", "jnt_range"):
      a = np.asarray(getattr(mw, f))
      fields[f] = a.reshape(getattr(m, f).shape)
    np.savez(start_path, qpos=np.asarray(st.pipeline_state.qpos), **fields)
    log("wrote", start_path, "qpos", np.round(np.asarray(st.pipeline_state.qpos), 4).tolist())
    return
  start = np.load(start_path)
  changed = []
  for f in start.files:
    if f == "qpos":
      continue
    if not np.allclose(getattr(m, f), start[f]):
      changed.append(f)
    getattr(m, f)[:] = start[f]
  RESULTS["start_fields_changed"] = changed
  key_qpos = np.asarray(start["qpos"], np.float32)
  # The jax model from the same MjModel, with the envelope margins (already in m.pair_margin).
  jax_mx = mjx.put_model(m)
  arm_qpos = np.asarray(env._ids.arm_qpos)  # pylint: disable=protected-access
  lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
  center = jnp.asarray((lo + hi) / 2, jnp.float32)
  amp = jnp.asarray(args.amp * (hi - lo) / 2, jnp.float32)
  dt = float(m.opt.timestep)

  def starts(n, seed=0):
    rng = np.random.default_rng(seed)
    q = np.tile(key_qpos, (n, 1))
    q[:, arm_qpos] += rng.uniform(-args.noise, args.noise, (n, len(arm_qpos))).astype(np.float32)
    ph = rng.uniform(0, 2 * np.pi, (n, m.nu)).astype(np.float32)
    fr = rng.uniform(0.2, 1.0, (n, m.nu)).astype(np.float32)  # Hz
    return jnp.asarray(q), jnp.asarray(ph), jnp.asarray(fr)

  def control_step(mx, d, k, ph, fr):
    def sub(d, i):
      t = (k * S + i) * dt
      ctrl = center + amp * jnp.sin(2 * jnp.pi * fr * t + ph)
      return mjx.step(mx, d.replace(ctrl=ctrl)), None
    d, _ = jax.lax.scan(sub, d, jnp.arange(S))
    return d

  jax_d_probe = mjx.make_data(jax_mx)
  ncon_jax = int(jax_d_probe._impl.contact.dist.shape[0])  # pylint: disable=protected-access
  nefc_jax = int(jax_d_probe._impl.efc_force.shape[0])  # pylint: disable=protected-access
  RESULTS["jax_layout"] = {
      "contact.dist": list(jax_d_probe._impl.contact.dist.shape),  # pylint: disable=protected-access
      "contact.geom": list(jax_d_probe._impl.contact.geom.shape),  # pylint: disable=protected-access
      "efc_force": list(jax_d_probe._impl.efc_force.shape),  # pylint: disable=protected-access
      "grasp_force_rows": np.asarray(env._ids.grasp_force_rows).tolist(),  # pylint: disable=protected-access
  }
  log("jax per-world contacts", ncon_jax, "efc rows", nefc_jax)

  def make_batch(impl, n, seed=0):
    q, ph, fr = starts(n, seed)
    if impl == "jax":
      mx = jax_mx
      d0 = mjx.make_data(mx)
      mk = lambda qi: d0.replace(qpos=qi)
      d = jax.jit(jax.vmap(mk))(q)
    else:
      mx = mjx.put_model(m, impl="warp")
      if not args.warn_overflow:  # kernel printf on every overflowing world and step
        mx = mx.replace(opt=mx.opt.replace(_impl=mx.opt._impl.replace(warn_overflow=0)))  # pylint: disable=protected-access
      naconmax = n * max(ncon_jax, 8)
      njmax = max(nefc_jax, 64)
      RESULTS.setdefault("warp_alloc", {})[str(n)] = dict(naconmax=naconmax, njmax=njmax)
      def mk(qi):
        d0 = mjx.make_data(m, impl="warp", naconmax=naconmax, njmax=njmax)
        return d0.replace(qpos=qi)
      d = jax.vmap(mk)(q)
    return mx, d, ph, fr

  def finite_frac(d):
    ok = jnp.all(jnp.isfinite(d.qpos), axis=-1) & jnp.all(jnp.isfinite(d.qvel), axis=-1)
    return float(jnp.mean(ok))

  def bench(impl, n):
    rec = {"impl": impl, "worlds": n, "substeps": S}
    RESULTS["runs"].append(rec)
    t = time.time()
    mx, d, ph, fr = make_batch(impl, n)
    jax.block_until_ready(d.qpos)
    rec["make_data_s"] = round(time.time() - t, 2)
    log(impl, n, "data made", rec["make_data_s"], "s")
    # AOT: lower+compile once (a plain jit call re-traces and re-compiles on its 2nd call here:
    # the data made by make_data and the data a step returns do not hit the same cache entry).
    t = time.time()
    step = jax.jit(jax.vmap(control_step, in_axes=(None, 0, None, 0, 0))).lower(
        mx, d, 0, ph, fr).compile()
    rec["compile_s"] = round(time.time() - t, 2)
    log(impl, n, "XLA lower+compile", rec["compile_s"], "s")
    dump()
    t = time.time()
    d = step(mx, d, 0, ph, fr)
    jax.block_until_ready(d.qpos)
    rec["first_run_s"] = round(time.time() - t, 2)  # warp: its kernels build/load here
    log(impl, n, "first run", rec["first_run_s"], "s")
    dump()
    t = time.time()
    d = step(mx, d, 1, ph, fr)
    jax.block_until_ready(d.qpos)
    rec["second_run_s"] = round(time.time() - t, 4)
    t = time.time()
    for k in range(2, 2 + args.steps):
      d = step(mx, d, k, ph, fr)
    jax.block_until_ready(d.qpos)
    el = time.time() - t
    rec["timed_steps"] = args.steps
    rec["timed_s"] = round(el, 4)
    rec["control_steps_per_s"] = round(n * args.steps / el, 1)
    rec["physics_steps_per_s"] = round(n * args.steps * S / el, 1)
    rec["finite_frac"] = finite_frac(d)
    if impl == "warp":
      di = d._impl  # pylint: disable=protected-access
      rec["nacon"] = np.asarray(di.nacon).tolist()
      try:
        rec["overflow"] = np.asarray(di.overflow).tolist()
      except Exception as e:  # pylint: disable=broad-except
        rec["overflow"] = repr(e)
      rec["nefc_mean"] = float(jnp.mean(di.nefc))
    else:
      dist = d._impl.contact.dist  # pylint: disable=protected-access
      rec["active_contacts_mean"] = float(jnp.mean(jnp.sum(dist < 0, axis=-1)))
      rec["nefc_rows"] = int(d._impl.efc_force.shape[-1])  # pylint: disable=protected-access
    log(impl, n, "->", rec["control_steps_per_s"], "control steps/s;",
        rec["physics_steps_per_s"], "physics steps/s; finite", rec["finite_frac"])
    dump()
    return mx, step

  def warp_layout(d):
    lay = {}
    di = d._impl  # pylint: disable=protected-access
    for k in sorted(type(di).__dataclass_fields__ if hasattr(type(di), "__dataclass_fields__")
                    else vars(di)):
      v = getattr(di, k, None)
      if k.startswith(("contact__", "efc__", "nacon", "naconmax", "nefc", "njmax", "nworld",
                       "ncollision", "overflow")):
        lay[k] = list(v.shape) if hasattr(v, "shape") else v
    return lay

  impls = ["warp", "jax"] if args.impl == "both" else [args.impl]
  sizes = [int(x) for x in args.worlds.split(",")]
  jax_sizes = [int(x) for x in args.jax_worlds.split(",")] if args.jax_worlds else sizes
  steps_fns = {}
  for impl in impls:
    if impl == "warp":
      import warp as wp  # pylint: disable=import-outside-toplevel
      cache = os.environ.get("WARP_CACHE_PATH")
      if cache:
        wp.config.kernel_cache_dir = cache
      log("warp", wp.__version__, "cache", cache)
      RESULTS["warp_version"] = wp.__version__
    for n in (jax_sizes if impl == "jax" else sizes):
      if time.time() - T0 > args.time_budget and n != args.compare_worlds:
        log("time budget reached, skipping", impl, n)
        RESULTS.setdefault("skipped", []).append(f"{impl}:{n}")
        continue
      try:
        mx, step = bench(impl, n)
        steps_fns[(impl, n)] = (mx, step)
      except Exception as e:  # pylint: disable=broad-except
        import traceback  # pylint: disable=import-outside-toplevel
        log("FAILED", impl, n, repr(e)[:2000])
        RESULTS.setdefault("errors", []).append(
            {"impl": impl, "worlds": n, "error": traceback.format_exc()[-4000:]})
        dump()

  # Layout notes from a small batch (cheap; kernels already compiled).
  if "warp" in impls:
    try:
      _, dw, _, _ = make_batch("warp", 4)
      RESULTS["warp_layout_batch4"] = warp_layout(dw)
      log("warp layout (4 worlds)", RESULTS["warp_layout_batch4"])
    except Exception as e:  # pylint: disable=broad-except
      log("layout failed", repr(e))
    dump()

  if not args.skip_compare and "warp" in impls and "jax" in impls:
    n = args.compare_worlds
    cmp = {"worlds": n, "control_steps": args.compare_steps}
    RESULTS["compare"] = cmp
    try:
      outs = {}
      for impl in ("jax", "warp"):
        mx, step = steps_fns.get((impl, n), (None, None))
        mx2, d, ph, fr = make_batch(impl, n, seed=123)
        if step is None:
          mx = mx2
          step = jax.jit(jax.vmap(control_step, in_axes=(None, 0, None, 0, 0))).lower(
              mx, d, 0, ph, fr).compile()
        traj = []
        for k in range(args.compare_steps):
          d = step(mx, d, k, ph, fr)
          traj.append(np.asarray(d.qpos))
        outs[impl] = np.stack(traj)  # (K, n, nq)
      # MuJoCo C (float64) on the host for the first worlds, same starts and controls.
      nc = min(args.c_worlds, n)
      q0, ph0, fr0 = (np.asarray(x) for x in starts(n, seed=123))
      cen, am = np.asarray(center), np.asarray(amp)
      ref = np.zeros((args.compare_steps, nc, m.nq))
      tc = time.time()
      for w in range(nc):
        dc = mujoco.MjData(m)
        dc.qpos[:] = q0[w]
        for k in range(args.compare_steps):
          for i in range(S):
            t = np.float32((k * S + i) * dt)
            dc.ctrl[:] = cen + am * np.sin(np.float32(2 * np.pi) * fr0[w] * t + ph0[w])
            mujoco.mj_step(m, dc)
          ref[k, w] = dc.qpos
      cmp["c_worlds"] = nc
      cmp["c_time_s"] = round(time.time() - tc, 2)
      for impl in ("jax", "warp"):
        e = np.abs(outs[impl][:, :nc] - ref)
        cmp[f"max_abs_qpos_diff_vs_C_{impl}_per_control_step"] = [float(x) for x in e.max(axis=(1, 2))]
      diff = np.abs(outs["jax"] - outs["warp"])
      diff = np.where(np.isfinite(diff), diff, np.inf)
      cmp["max_abs_qpos_diff_per_control_step"] = [float(x) for x in diff.max(axis=(1, 2))]
      cmp["median_world_max_abs_qpos_diff_per_control_step"] = [
          float(x) for x in np.median(diff.max(axis=2), axis=1)]
      cmp["max_abs_diff_by_qpos_index_final"] = [float(x) for x in diff[-1].max(axis=0)]
      cmp["final_max_abs_qpos_diff"] = float(diff[-1].max())
      cmp["qpos_range_final_jax"] = [float(outs["jax"][-1].min()), float(outs["jax"][-1].max())]
      log("compare", {k: v for k, v in cmp.items() if k != "max_abs_diff_by_qpos_index_final"})
    except Exception as e:  # pylint: disable=broad-except
      import traceback  # pylint: disable=import-outside-toplevel
      log("compare FAILED", repr(e)[:2000])
      cmp["error"] = traceback.format_exc()[-4000:]
  dump()
  log("done")


if __name__ == "__main__":
  main()
