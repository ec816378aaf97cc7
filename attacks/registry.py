"""The attack registry: name -> (function, declared parameters, doc).

An attack is a plain function ``f(mesh, rng, **params) -> Mesh``. ``rng`` is a NumPy Generator
(every random attack draws only from it, so an attack is a pure function of mesh, seed and
parameters). Adding an attack means writing one function and decorating it with
``@attack(name, params=(Param(...), ...), doc=...)``; ``apply_attack`` validates the parameters
against the declaration, seeds the generator and checks the result.

The registry is filled by the one loader of ``watermark.plugins``: every module of the
``meshmark.attacks`` entry-point group (the built-in families, declared in meshmark's
``pyproject.toml``, and any plugin's) is imported once, and its ``@attack`` declarations register
with their origin (``meshmark attacks`` prints it).

A declaration checks one parameter at a time. An attack whose parameters constrain each other
(give at most one of two, a nested list of attack steps) also passes ``check``: a function
``check(params, where) -> params`` run after the per-parameter checks, both by
``validate_attack_params`` and by ``apply_attack``. It raises ``ParameterError`` and may return the
parameters normalised; it must be idempotent (checking its own output returns it unchanged).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from watermark.errors import MeshmarkError, ParameterError
from watermark.mesh import Mesh
from watermark.params import Param, closest_name, validate_params
from watermark.plugins import ATTACK_GROUP, Origin, check_unique, current_origin, load_group


@dataclass(frozen=True)
class Attack:
    name: str
    func: Callable
    params: tuple[Param, ...]
    doc: str
    family: str
    random: bool
    check: Callable[[dict, str], dict] | None = None
    origin: Origin | None = None


ATTACKS: dict[str, Attack] = {}


def attack(
    name: str,
    params: tuple[Param, ...] = (),
    family: str | None = None,
    random: bool = False,
    check: Callable[[dict, str], dict] | None = None,
):
    """Decorator registering ``func`` as attack ``name`` (``family`` groups the plots).

    ``random`` marks an attack that may draw from its generator; ``check`` is the optional
    cross-parameter check described in the module docstring.
    """

    def deco(func):
        origin = current_origin(func.__module__)
        old = ATTACKS.get(name)
        if check_unique("attack", name, func, origin, old.func if old else None, old.origin if old else None):
            doc = (func.__doc__ or "").strip()
            ATTACKS[name] = Attack(name, func, tuple(params), doc, family or name, random, check, origin)
        return func

    return deco


def load_attacks() -> None:
    """Import every attack module of the ``meshmark.attacks`` entry points (built-ins and plugins)."""
    load_group(ATTACK_GROUP)


def get_attack(name: str) -> Attack:
    load_attacks()
    if name not in ATTACKS:
        raise ParameterError(
            f"unknown attack {name!r}{closest_name(name, list(ATTACKS))}; known: {', '.join(sorted(ATTACKS))}"
        )
    return ATTACKS[name]


def list_attacks() -> list[Attack]:
    load_attacks()
    return [ATTACKS[k] for k in sorted(ATTACKS)]


def validate_attack_params(name: str, params: dict) -> dict:
    """Every declared parameter of attack ``name``, checked, with defaults filled in."""
    a = get_attack(name)
    where = f"attack {name}"
    full = validate_params(a.params, params, where=where)
    return a.check(full, where) if a.check is not None else full


def apply_attack(name: str, mesh: Mesh, seed: int = 0, **params) -> Mesh:
    """Validate ``params``, run attack ``name`` with ``np.random.default_rng(seed)``, check the result."""
    a = get_attack(name)
    full = validate_attack_params(name, params)
    rng = np.random.default_rng(seed)
    out = a.func(mesh, rng, **full)
    if not isinstance(out, Mesh):
        raise TypeError(f"attack {name} returned {type(out).__name__}, not Mesh")
    if not np.isfinite(out.vertices).all():
        raise MeshmarkError(f"attack {name} produced non-finite coordinates")
    return out
