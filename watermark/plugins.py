"""The one loader of methods and attacks: the built-ins and every plugin go through it.

Two entry-point groups (``docs/plugins.md``):

- ``meshmark.methods``: value ``module:Class``, a :class:`watermark.base.Method` subclass,
  registered under its ``name`` (the entry point's name should be the same);
- ``meshmark.attacks``: value ``module``, whose import registers its ``@attack`` functions.

meshmark declares its own methods and attack families in its ``pyproject.toml`` the same way, so a
plugin is never a second-class citizen: ``get_method``, ``get_attack``, ``meshmark methods`` and
``meshmark attacks`` all read the registries this module fills. Built-ins load first, then the
other distributions by name, so the order (and any clash) does not depend on the installation.

A plugin that fails to import is one warning line naming it and its error; the rest still load.
Two registrations of one name by different objects are an error naming both origins
(:class:`DuplicateNameError`), raised however they came (entry point, config ``plugins:``, a
notebook's decorator).

``plugins:`` in a sweep config names modules or ``.py`` files; :func:`plugin_sources` resolves
them once in the parent into :class:`PluginSource` values (a file's source text travels with it),
and :func:`ensure_plugins` imports them in any process, idempotently: the parent before the config
is validated, and every local or Dask worker before it runs a task.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib
import re
import sys
import types
import warnings
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Callable, Iterator

from .errors import MeshmarkError

METHOD_GROUP = "meshmark.methods"
ATTACK_GROUP = "meshmark.attacks"
BUILTIN_DISTRIBUTION = "meshmark"


class PluginError(MeshmarkError):
    """A plugin named by a config could not be imported."""


class DuplicateNameError(MeshmarkError):
    """Two different objects were registered under one method or attack name."""


@dataclass(frozen=True)
class Origin:
    """Where a registered method or attack comes from.

    ``source``: ``built-in``, a distribution's name and version, ``plugin FILE`` or ``module NAME``
    (a config's ``plugins:``), or ``module NAME`` for a registration made outside any loader (a
    script or notebook importing its own module). ``entry``: the entry point's value or the module.
    """

    source: str
    entry: str = ""

    def __str__(self) -> str:
        return self.source

    def describe(self) -> str:
        return f"{self.source} ({self.entry})" if self.entry and self.entry not in self.source else self.source


_LOADING: list[Origin] = []  # the origin of the import under way (innermost last)


def current_origin(module: str) -> Origin:
    """The origin to record for an object of ``module`` registered now. A module that meshmark's
    own entry points name is built-in whoever imports it first: a plugin file that imports
    ``watermark.cho2007`` to subclass it must not make Cho 2007 a method of that plugin."""
    if module in _builtin_modules():
        return Origin("built-in", module)
    return _LOADING[-1] if _LOADING else Origin(f"module {module}", module)


@functools.cache
def _builtin_modules() -> frozenset[str]:
    """The modules that meshmark's own entry points (both groups) name."""
    return frozenset(ep.value.split(":")[0].strip() for group in (METHOD_GROUP, ATTACK_GROUP)
                     for ep in _entry_points(group) if _dist_name(ep) == BUILTIN_DISTRIBUTION)


@contextlib.contextmanager
def loading(origin: Origin) -> Iterator[None]:
    _LOADING.append(origin)
    try:
        yield
    finally:
        _LOADING.pop()


def check_unique(kind: str, name: str, new: object, new_origin: Origin, old: object | None,
                 old_origin: Origin | None) -> bool:
    """True when ``name`` is free; False when ``new`` is the object already registered; raise
    :class:`DuplicateNameError` when another object holds the name."""
    if old is None:
        return True
    if old is new or _same_definition(old, new):
        return False
    raise DuplicateNameError(
        f"{kind} {name!r} is registered twice: by {old_origin.describe() if old_origin else '?'} "
        f"and by {new_origin.describe()}; uninstall or rename one of them")


def _same_definition(a: object, b: object) -> bool:
    """The same class or function imported twice (a module reloaded under the same name)."""
    return (getattr(a, "__module__", None) is not None and getattr(a, "__module__", None) == getattr(b, "__module__", None)
            and getattr(a, "__qualname__", None) == getattr(b, "__qualname__", None)
            and _source_id(a) == _source_id(b))


def _source_id(obj: object) -> str | None:
    mod = sys.modules.get(getattr(obj, "__module__", ""), None)
    return getattr(mod, "__meshmark_sha256__", None) or getattr(mod, "__file__", None)


# -- entry points ----------------------------------------------------------------------------------
_LOADED_GROUPS: set[str] = set()


def _entry_points(group: str) -> list[metadata.EntryPoint]:
    eps = list(metadata.entry_points(group=group))
    seen, unique = set(), []
    for ep in eps:  # a distribution found twice on sys.path (an editable install and a build dir)
        ident = (ep.name, ep.value, _dist_name(ep))
        if ident not in seen:
            seen.add(ident)
            unique.append(ep)

    def order(ep):
        dist = _dist_name(ep)
        return (dist != BUILTIN_DISTRIBUTION, dist, ep.name)

    return sorted(unique, key=order)


def _dist_name(ep: metadata.EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    return dist.metadata["Name"] if dist is not None else "?"


def _origin_of(ep: metadata.EntryPoint) -> Origin:
    dist = getattr(ep, "dist", None)
    name = _dist_name(ep)
    if name == BUILTIN_DISTRIBUTION:
        return Origin("built-in", ep.value)
    version = dist.version if dist is not None else "?"
    return Origin(f"{name} {version}", ep.value)


def load_group(group: str, register: Callable[[object, Origin], None] | None = None) -> None:
    """Load every entry point of ``group`` once per process.

    ``register(obj, origin)`` receives what an entry point names (a class, for methods); an
    attack family's entry point names a module, whose import registers its attacks."""
    if group in _LOADED_GROUPS:
        return
    _LOADED_GROUPS.add(group)
    found = False
    for ep in _entry_points(group):
        found = True
        origin = _origin_of(ep)
        try:
            with loading(origin):
                obj = ep.load()
                if register is not None and not isinstance(obj, types.ModuleType):
                    register(obj, origin)
        except DuplicateNameError:
            raise
        except Exception as exc:  # noqa: BLE001 - a broken plugin must not take the built-ins down
            warnings.warn(f"meshmark: plugin {ep.name} = {ep.value!r} ({origin}) failed to load: "
                          f"{type(exc).__name__}: {_first_line(exc)}", PluginWarning, stacklevel=2)
    if not found:
        warnings.warn(f"meshmark: no entry points in group {group!r}: is meshmark installed "
                      f"(pip install -e .)?", PluginWarning, stacklevel=2)


class PluginWarning(UserWarning):
    """A plugin that could not be loaded (the rest of meshmark still works)."""


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else ""


# -- plugins named by a config ----------------------------------------------------------------------
@dataclass(frozen=True)
class PluginSource:
    """One entry of a config's ``plugins:``: an importable module (``kind='module'``) or a Python
    file (``kind='file'``, its text carried along so that a worker on another machine runs the same
    code). ``sha256`` identifies a file's content (and enters the cell keys)."""

    kind: str  # "module" | "file"
    name: str  # module name, or the file's resolved path
    text: str = ""
    sha256: str = ""

    @property
    def module_name(self) -> str:
        if self.kind == "module":
            return self.name
        stem = re.sub(r"\W", "_", Path(self.name).stem) or "plugin"
        return f"meshmark_plugin_{stem}_{self.sha256[:12]}"

    def fingerprint(self) -> dict:
        return {"kind": self.kind, "name": self.name if self.kind == "module" else Path(self.name).name,
                "sha256": self.sha256}


def plugin_sources(specs: list[str], base_dir: str | Path, where: str = "plugins") -> tuple[PluginSource, ...]:
    """Resolve a config's ``plugins:`` list (module names, or ``.py`` paths relative to ``base_dir``)."""
    out = []
    for i, spec in enumerate(specs):
        label = f"{where}.{i}"
        if not isinstance(spec, str) or not spec.strip():
            raise PluginError(f"{label}: expected a module name or a .py path, got {spec!r}")
        spec = spec.strip()
        if spec.endswith(".py") or "/" in spec or "\\" in spec:
            path = (Path(base_dir) / Path(spec).expanduser()).resolve()
            try:
                text = path.read_text()
            except OSError as exc:
                raise PluginError(f"{label}: cannot read plugin file {path}: {exc.strerror}") from None
            out.append(PluginSource("file", str(path), text, hashlib.sha256(text.encode()).hexdigest()))
        elif re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", spec):
            out.append(PluginSource("module", spec))
        else:
            raise PluginError(f"{label}: {spec!r} is neither a module name nor a .py path")
    return tuple(out)


_IMPORTED: dict[str, PluginSource] = {}  # module name -> the source it was imported from


def ensure_plugins(sources: tuple[PluginSource, ...] | list[PluginSource], where: str = "plugins") -> None:
    """Import every plugin of ``sources`` in this process (once each): registers its methods and
    attacks. A module that cannot be imported here is a :class:`PluginError` saying so."""
    for i, src in enumerate(sources):
        name = src.module_name
        if name in _IMPORTED:
            continue
        origin = Origin(f"plugin {src.name}" if src.kind == "file" else f"module {src.name}", name)
        try:
            with loading(origin):
                if src.kind == "module":
                    importlib.import_module(src.name)
                else:
                    _exec_file_module(src, name)
        except DuplicateNameError:
            raise
        except Exception as exc:  # noqa: BLE001
            hint = (" (a module named by 'plugins:' must be importable on every worker: install it there, "
                    "or name its .py file instead)" if src.kind == "module" else "")
            raise PluginError(f"{where}.{i}: cannot import plugin {src.name!r}: {type(exc).__name__}: "
                              f"{_first_line(exc)}{hint}") from None
        _IMPORTED[name] = src


def _exec_file_module(src: PluginSource, name: str) -> None:
    """Run a plugin file's text as module ``name`` (in ``sys.modules``, so that pickling by
    reference finds its classes and functions)."""
    module = types.ModuleType(name)
    module.__file__ = src.name
    module.__meshmark_sha256__ = src.sha256
    sys.modules[name] = module
    try:
        exec(compile(src.text, src.name, "exec"), module.__dict__)  # noqa: S102 - a plugin the config names
    except BaseException:
        sys.modules.pop(name, None)
        raise
