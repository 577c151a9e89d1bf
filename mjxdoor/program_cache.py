"""Traced programs kept on disk, so that a second run skips Python's tracing as well as XLA's
compile.

JAX's persistent compilation cache (``mjxdoor.compile_cache``) is keyed on the lowered
program, so every run still traces its functions first: about 8 s per MJX environment program
on a 2-core CPU, more for a training chunk. ``jit(fn)`` stores the traced program itself
(``jax.export``'s serialised StableHLO) under a key of everything that decides it:

- the source of this project's packages (``mjxdoor``, ``envs``, ``agents``) and the versions of
  the libraries that trace (jax, jaxlib, mujoco, mujoco-mjx, flax, optax, brax);
- the backend, its devices and the XLA flags;
- what ``fn`` closes over: its code, and every value reachable from its closure, bound
  ``self`` and defaults (configs field by field, arrays by their bytes, objects by their
  attributes or, where they define it, their ``__program_key__()``, ``mujoco.MjModel`` by its
  contents), and, for code outside those packages (a test, a script), the module-level names
  it reads;
- the arguments' tree structure, shapes, dtypes and shardings.

A second run loads the program (milliseconds) and compiles it through the compilation cache
(a hit). A closure holding something that cannot be named by value (an open file, a lock, an
object with no attributes) is not cached: ``jit`` then behaves as ``jax.jit``. The cache is on
wherever the compilation cache is (its ``programs/`` folder); ``MJXDOOR_PROGRAM_CACHE`` names
another folder, or ``off`` turns it off alone. A process that patches the project's code at run time (a test's
``monkeypatch`` of a traced function) must turn it off: the key reads the files on disk.
"""
from __future__ import annotations

import dataclasses
import enum
import functools
import hashlib
import importlib.metadata
import os
import pathlib
import pickle
import sysconfig
import tempfile
import types
import warnings
from typing import Callable, Sequence

import jax
import numpy as np

PACKAGES = ("mjxdoor", "envs", "agents")
"""The project's code: a change to any of its files is a new key for every program."""
LIBRARIES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "flax", "optax", "brax")
FOLDER = "programs"
SUFFIX = ".jaxprogram"
OFF = ("off", "0", "false", "no")
MAX_BYTES = 4 << 30
"""The folder's bound: past it, the programs least recently used go first."""
_FORMAT = 1  # bump when the file layout below changes


class Unnameable(Exception):
  """A closure holds a value with no stable description: its program is not cached."""


# ------------------------------------------------------------------------------- the key
@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
  """The project's source files and the tracing libraries' versions, hashed."""
  h = hashlib.sha256(f"format {_FORMAT}".encode())
  root = pathlib.Path(__file__).resolve().parents[1]
  for package in PACKAGES:
    for path in sorted((root / package).rglob("*.py")):
      h.update(str(path.relative_to(root)).encode())
      h.update(path.read_bytes())
  for lib in LIBRARIES:
    try:
      h.update(f"{lib} {importlib.metadata.version(lib)}".encode())
    except importlib.metadata.PackageNotFoundError:
      h.update(f"{lib} absent".encode())
  return h.hexdigest()


def _platform() -> str:
  devices = jax.devices()
  flags = os.environ.get("XLA_FLAGS", "")
  x64 = jax.config.jax_enable_x64
  return f"{jax.default_backend()} {[d.device_kind for d in devices]} {flags} x64={x64}"


def _code(code: types.CodeType, h) -> None:
  h.update(code.co_code)
  h.update(repr((code.co_names, code.co_varnames, code.co_freevars)).encode())
  for const in code.co_consts:
    if isinstance(const, types.CodeType):
      _code(const, h)
    else:
      h.update(repr(const).encode())


def _array(x, h) -> None:
  a = np.asarray(x)
  h.update(f"array {a.dtype} {a.shape}".encode())
  h.update(np.ascontiguousarray(a).tobytes())


def _value(obj, h, seen: set, path: str = "fn") -> None:
  """Feed ``obj``'s description by value into ``h``; raise ``Unnameable`` (naming where, as
  ``path``) for a value that has none."""
  if obj is None or isinstance(obj, (bool, int, float, complex, str, bytes, enum.Enum,
                                     type(Ellipsis), slice, range)):
    h.update(f"{type(obj).__name__}:{obj!r}".encode())
    return
  if isinstance(obj, (np.ndarray, np.generic, jax.Array)):
    if isinstance(obj, jax.core.Tracer):
      raise Unnameable(f"{path} is a traced value")
    _array(obj, h)
    return
  if type(obj) is object:  # a library's sentinel (vmap's "no axis"): it means itself
    h.update(b"<sentinel>")
    return
  if id(obj) in seen:
    h.update(b"<seen>")
    return
  seen.add(id(obj))
  kind = type(obj)
  h.update(f"{kind.__module__}.{kind.__qualname__}".encode())
  parts: dict = {}  # named parts to describe in turn
  if callable(getattr(type(obj), "__program_key__", None)):
    # The object names what its programs depend on (a trainer: not its run's schedule).
    parts = {".__program_key__()": obj.__program_key__()}
  elif isinstance(obj, (list, tuple)):
    parts = {f"[{i}]": item for i, item in enumerate(obj)}
  elif isinstance(obj, (set, frozenset)):
    h.update(repr(sorted(repr(i) for i in obj)).encode())
  elif isinstance(obj, dict):
    parts = {f"[{key!r}]": obj[key] for key in sorted(obj, key=repr)}
  elif isinstance(obj, (type, types.ModuleType)):
    h.update(f"{getattr(obj, '__module__', '')}.{obj.__qualname__ if isinstance(obj, type) else obj.__name__}".encode())
  elif isinstance(obj, functools.partial):
    parts = {".func": obj.func, ".args": obj.args, ".keywords": obj.keywords}
  elif isinstance(obj, types.MethodType):
    parts = {".__func__": obj.__func__, ".__self__": obj.__self__}
  elif isinstance(obj, types.FunctionType):
    _code(obj.__code__, h)
    parts = {f".<{name}>": cell.cell_contents
             for name, cell in zip(obj.__code__.co_freevars, obj.__closure__ or ())
             if _filled(cell)}
    parts |= {".__defaults__": obj.__defaults__, ".__kwdefaults__": obj.__kwdefaults__,
              ".__wrapped__": getattr(obj, "__wrapped__", None)}
    if not _fingerprinted(obj.__code__.co_filename):
      # The caller's own code (a test, a script): the files' fingerprint does not cover it,
      # so the module-level names it reads (helpers, constants) are described by value.
      parts |= {f".<global {name}>": obj.__globals__[name]
                for name in sorted(_global_names(obj.__code__)) if name in obj.__globals__}
  elif isinstance(obj, (types.BuiltinFunctionType, types.BuiltinMethodType)):
    h.update(f"{getattr(obj, '__module__', '')}.{obj.__qualname__}".encode())
    if not isinstance(getattr(obj, "__self__", None), (types.ModuleType, type(None))):
      parts = {".__self__": obj.__self__}
  elif isinstance(obj, Program):
    parts = {"._fn": obj._fn, "._donate": obj._donate}  # pylint: disable=protected-access
  elif _is_mj_model(obj):
    for name in sorted(dir(obj)):
      field = getattr(obj, name, None) if not name.startswith("_") else None
      if isinstance(field, np.ndarray):
        h.update(name.encode())
        _array(field, h)
  elif (_is_flax_module(obj) or isinstance(obj, (jax.sharding.Mesh, jax.sharding.Sharding,
                                                 jax.sharding.PartitionSpec, jax.Device))):
    h.update(repr(obj).encode())  # their fields, by value
  elif dataclasses.is_dataclass(obj):
    parts = {f".{f.name}": getattr(obj, f.name) for f in dataclasses.fields(obj)}
  elif hasattr(obj, "__wrapped__"):  # jax.jit, jax.vmap and other wrappers
    parts = {".__wrapped__": obj.__wrapped__}
  elif hasattr(obj, "__dict__") and vars(obj):
    parts = {f".{k}": v for k, v in vars(obj).items()}
  elif getattr(obj, "__slots__", None):
    parts = {f".{name}": getattr(obj, name, None) for name in obj.__slots__
             if name not in ("__weakref__", "__dict__")}
  else:
    raise Unnameable(f"{path} (a {kind.__qualname__}) has no description by value")
  for name, part in parts.items():
    h.update(name.encode())
    _value(part, h, seen, path + name)


@functools.lru_cache(maxsize=None)
def _fingerprinted(filename: str) -> bool:
  """Whether ``filename`` is covered by ``code_fingerprint`` or an installed library's
  version: this project's packages, site-packages, the standard library."""
  path = os.path.realpath(filename)
  root = pathlib.Path(__file__).resolve().parents[1]
  if any(path.startswith(str(root / package) + os.sep) for package in PACKAGES):
    return True
  libraries = {sysconfig.get_paths()[k] for k in ("stdlib", "platstdlib", "purelib", "platlib")}
  return any(path.startswith(os.path.realpath(p) + os.sep) for p in libraries)


def _global_names(code: types.CodeType) -> set[str]:
  names = set(code.co_names)
  for const in code.co_consts:
    if isinstance(const, types.CodeType):
      names |= _global_names(const)
  return names


def _filled(cell) -> bool:
  try:
    cell.cell_contents  # pylint: disable=pointless-statement
  except ValueError:  # a cell not yet assigned (a closure over a later definition)
    return False
  return True


def _is_mj_model(obj) -> bool:
  return type(obj).__name__ == "MjModel" and type(obj).__module__.startswith("mujoco")


def _is_flax_module(obj) -> bool:
  try:
    import flax.linen as nn  # pylint: disable=import-outside-toplevel
  except ImportError:
    return False
  return isinstance(obj, nn.Module)


def closure_digest(fn: Callable) -> str:
  """The description by value of ``fn`` and all it closes over (``Unnameable`` if none)."""
  h = hashlib.sha256()
  _value(fn, h, set())
  return h.hexdigest()


def _spec(x):
  """An argument's shape, dtype and (over a mesh) sharding: what its program depends on."""
  sharding = getattr(x, "sharding", None)
  if not isinstance(sharding, jax.sharding.NamedSharding) or len(sharding.device_set) == 1:
    sharding = None  # one device: the default layout, whatever the spec says
  if isinstance(x, jax.ShapeDtypeStruct):
    return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding)
  return jax.ShapeDtypeStruct(np.shape(x), jax.numpy.result_type(x), sharding=sharding)


def _signature(tree, specs) -> tuple:
  """The arguments' structure and shapes: a key within this process."""
  return tree, tuple((s.shape, str(s.dtype), s.sharding) for s in specs)


def _stable(signature: tuple) -> bytes:
  """``signature`` as bytes that mean the same in every process (a tree's ``str`` may name
  addresses; its pickle holds its static fields by value)."""
  tree, specs = signature
  return pickle.dumps(tree) + repr([(shape, dtype, repr(sharding))
                                    for shape, dtype, sharding in specs]).encode()


# ------------------------------------------------------------------------------- storage
def directory() -> pathlib.Path | None:
  """Where programs are kept: ``$MJXDOOR_PROGRAM_CACHE`` if it names a folder, else
  ``programs/`` beside the compiled ones (None, off, when there are none)."""
  setting = os.environ.get("MJXDOOR_PROGRAM_CACHE", "").strip()
  if setting.lower() in OFF:
    return None
  if setting:
    return pathlib.Path(setting)
  compiled = jax.config.jax_compilation_cache_dir
  return pathlib.Path(compiled) / FOLDER if compiled else None


def _load(path: pathlib.Path):
  """``(exported, out_tree)`` from ``path``; None (and the file removed) if it is unreadable."""
  try:
    with open(path, "rb") as f:
      header = pickle.load(f)
      body = f.read()
    if header.get("format") != _FORMAT:
      raise ValueError(f"format {header.get('format')}, expected {_FORMAT}")
    found = jax.export.deserialize(bytearray(body)), header["out_tree"]
    os.utime(path)  # recently used: the last to be pruned
    return found
  except FileNotFoundError:
    return None
  except Exception as err:  # pylint: disable=broad-except  (a torn or foreign file)
    warnings.warn(f"program cache: {path} is unreadable ({err}); tracing afresh")
    path.unlink(missing_ok=True)
    return None


def _save(path: pathlib.Path, exported, out_tree) -> None:
  """Write atomically: a reader sees the whole file or none."""
  path.parent.mkdir(parents=True, exist_ok=True)
  fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
  try:
    with os.fdopen(fd, "wb") as f:
      pickle.dump({"format": _FORMAT, "out_tree": out_tree}, f)
      f.write(exported.serialize())
    os.replace(tmp, path)
  except BaseException:
    pathlib.Path(tmp).unlink(missing_ok=True)
    raise
  _prune(path.parent)


def _prune(folder: pathlib.Path, limit: int = MAX_BYTES) -> None:
  """Remove the least recently used programs (by modification time: a load touches its
  file) until the folder holds at most ``limit`` bytes."""
  files = []
  for path in folder.glob(f"*{SUFFIX}"):
    try:
      stat = path.stat()
    except FileNotFoundError:  # another process pruned it
      continue
    files.append((stat.st_mtime, stat.st_size, path))
  total = sum(size for _, size, _ in files)
  for _, size, path in sorted(files):
    if total <= limit:
      break
    path.unlink(missing_ok=True)
    total -= size


# ------------------------------------------------------------------------------- programs
class Program:
  """``jax.jit(fn, donate_argnums=...)`` whose traced programs are kept on disk.

  Call it like the jitted function. ``lower(*args).compile()`` gives the compiled program for
  arguments shaped like ``args`` (``agents.background_compile`` uses it). ``traced`` counts
  the signatures this process traced; ``loaded`` those it read from disk.
  """

  def __init__(self, fn: Callable, donate_argnums: int | Sequence[int] = ()):
    self._fn = fn
    self._donate = ((donate_argnums,) if isinstance(donate_argnums, int)
                    else tuple(donate_argnums))
    self._plain = jax.jit(fn, donate_argnums=self._donate)
    self._folder = directory()
    self._closure = None
    if self._folder is not None:
      try:
        self._closure = closure_digest(fn)
      except Unnameable:
        self._folder = None
    self._programs: dict[str, Callable] = {}
    self.traced = 0
    self.loaded = 0

  @property
  def programs(self) -> int:
    """How many programs (argument signatures) this function has compiled in this process."""
    return len(self._programs) if self._folder is not None else self._plain._cache_size()  # pylint: disable=protected-access

  @property
  def cached(self) -> bool:
    """Whether programs of this function are kept on disk."""
    return self._folder is not None

  def key(self, *args, **kwargs) -> str:
    """The file name of the program for these arguments (their shapes, not their values)."""
    leaves, tree = jax.tree.flatten((args, kwargs))
    signature = _stable(_signature(tree, [_spec(x) for x in leaves]))
    return hashlib.sha256(
        f"{code_fingerprint()}|{_platform()}|{self._closure}|{self._donate}|".encode()
        + signature).hexdigest()

  def _exported(self, tree, specs, key: str):
    path = self._folder / f"{key}{SUFFIX}"
    found = _load(path)
    if found is not None:
      self.loaded += 1
      return found
    out_tree = []

    def flat(*leaves):
      args, kwargs = jax.tree.unflatten(tree, leaves)
      out_leaves, structure = jax.tree.flatten(self._fn(*args, **kwargs))
      out_tree.append(structure)
      return out_leaves

    exported = jax.export.export(jax.jit(flat))(*specs)
    self.traced += 1
    _save(path, exported, out_tree[0])
    # The tree as a later run will read it back, so this run's outputs key the same programs.
    return exported, pickle.loads(pickle.dumps(out_tree[0]))

  def _flat_donation(self, args) -> tuple[int, ...]:
    """The flat indices of the donated positional arguments' leaves (they come first)."""
    starts = np.cumsum([0] + [len(jax.tree.leaves(a)) for a in args])
    return tuple(i for a in self._donate for i in range(starts[a], starts[a + 1]))

  def lower(self, *args, **kwargs):
    """The lowered program for arguments shaped like these; ``.compile()`` it."""
    if self._folder is None:
      return self._plain.lower(*args, **kwargs)
    leaves, tree = jax.tree.flatten((args, kwargs))
    specs = [_spec(x) for x in leaves]
    try:
      exported, out_tree = self._exported(tree, specs, self.key(*args, **kwargs))
    except Exception as err:  # pylint: disable=broad-except  (export cannot serialise it)
      # (the first line only: jax.export quotes the whole offending program, and a Warp
      # kernel's custom call alone runs to thousands of characters)
      why = str(err).splitlines()[0] if str(err) else ""
      warnings.warn(f"program cache: {getattr(self._fn, '__name__', self._fn)} cannot be "
                    f"kept ({type(err).__name__}: {why}); compiling it uncached")
      self._folder = None
      return self._plain.lower(*args, **kwargs)
    meshes = [s.sharding.mesh for s in specs if s.sharding is not None]
    # Over a mesh the outputs keep the layout they were traced with (exported.call alone
    # would hand them back replicated).
    out_shardings = list(exported.out_shardings_jax(meshes[0])) if meshes else None
    lowered = jax.jit(exported.call, donate_argnums=self._flat_donation(args),
                      out_shardings=out_shardings).lower(*specs)
    return _Lowered(lowered, tree, out_tree)

  def __call__(self, *args, **kwargs):
    if self._folder is None:
      return self._plain(*args, **kwargs)
    leaves, tree = jax.tree.flatten((args, kwargs))
    signature = _signature(tree, [_spec(x) for x in leaves])
    program = self._programs.get(signature)
    if program is None:
      program = self.lower(*args, **kwargs).compile()
      self._programs[signature] = program
    return program(*args, **kwargs)


class _Lowered:
  """A program lowered from its kept form: ``compile()`` gives a callable on the arguments'
  own structure."""

  def __init__(self, lowered, tree, out_tree):
    self._lowered, self._tree, self._out_tree = lowered, tree, out_tree

  def compile(self) -> Callable:
    compiled, tree, out_tree = self._lowered.compile(), self._tree, self._out_tree

    def call(*args, **kwargs):
      leaves, got = jax.tree.flatten((args, kwargs))
      if got != tree:
        raise TypeError(f"program cache: arguments structured as {got}, compiled for {tree}")
      return jax.tree.unflatten(out_tree, compiled(*leaves))

    return call


def jit(fn: Callable, donate_argnums: int | Sequence[int] = ()) -> Program:
  """``jax.jit(fn)``, its traced programs kept on disk (this module's docstring says how)."""
  return Program(fn, donate_argnums)

