"""The attack registry: name -> (function, declared parameters, doc).

An attack is a plain function ``f(mesh, rng, **params) -> Mesh``. ``rng`` is a NumPy Generator
(every random attack draws only from it, so an attack is a pure function of mesh, seed and
parameters). Adding an attack means writing one function and decorating it with
``@attack(name, params=(Param(...), ...), doc=...)``; ``apply_attack`` validates the parameters
against the declaration, seeds the generator and checks the result.

What the attacker knows (``knows``, issue 25). An ordinary attack (``knows="nothing"``) is blind to
the watermark. An attack declared ``knows="method"`` is the adversary who knows the published
method: it is called ``f(mesh, rng, attacker, **params)``, ``attacker`` an :class:`AttackerView`
holding the method object, its resolved (calibrated) parameters, keys of the attacker's own (none
of them the owner's) and, to simulate colluding buyers, the owner's embedding of the original for
another buyer's key. Never the owner's key, payload or record: the sweep runner builds the view
(``bench.sweep.runner``) and passes exactly that.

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

from watermark.base import Method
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
    knows: str = "nothing"  # "nothing" (blind to the watermark) or "method" (receives an AttackerView)


#: What an attack may know: ``nothing`` (the classic attacks) or ``method`` (module docstring).
KNOWS = ("nothing", "method")


@dataclass(frozen=True)
class AttackerView:
    """What a ``knows="method"`` attack receives: the published method, never the owner's secrets.

    method: the watermarking method object (its code is public).
    params: the method's parameters as the owner embedded with them, the calibrated strength put
      in (the attacker is assumed to know the published setting and to be able to measure the
      strength; these are not secret in the Kerckhoffs sense, only the key is).
    keys: the attacker's own keys, drawn from the attack seed, none equal to the owner's;
      ``key`` is the first.
    strength_param: the name of the strength parameter (the one the sweep calibrated; ``alpha``
      when the setting was not calibrated).
    buyer_copy: ``buyer_copy(key) -> Mesh``, the copy the owner sells to another buyer, i.e. the
      original embedded by ``method`` with ``params`` and that buyer's key (and the payload derived
      from it); what colluding buyers hold beside the tested copy. None when the runner cannot
      make one (then a collusion attack refuses).
    original_vertices: the vertex count of the original (what a collusion attack checks the
      copies against), 0 when unknown.
    """

    method: Method
    params: dict
    keys: tuple[int, ...]
    strength_param: str = "alpha"
    buyer_copy: Callable[[int], Mesh] | None = None
    original_vertices: int = 0

    @property
    def key(self) -> int:
        return self.keys[0]


ATTACKS: dict[str, Attack] = {}


def attack(
    name: str,
    params: tuple[Param, ...] = (),
    family: str | None = None,
    random: bool = False,
    check: Callable[[dict, str], dict] | None = None,
    knows: str = "nothing",
):
    """Decorator registering ``func`` as attack ``name`` (``family`` groups the plots).

    ``random`` marks an attack that may draw from its generator; ``check`` is the optional
    cross-parameter check described in the module docstring; ``knows`` what the attacker knows
    (:data:`KNOWS`; ``"method"``: ``func`` takes an :class:`AttackerView` after ``rng``).
    """
    if knows not in KNOWS:
        raise ValueError(f"attack {name}: knows={knows!r}, expected one of {', '.join(KNOWS)}")

    def deco(func):
        origin = current_origin(func.__module__)
        old = ATTACKS.get(name)
        if check_unique("attack", name, func, origin, old.func if old else None, old.origin if old else None):
            doc = (func.__doc__ or "").strip()
            ATTACKS[name] = Attack(name, func, tuple(params), doc, family or name, random, check, origin, knows)
        return func

    return deco


def load_attacks() -> None:
    """Import every attack module of the ``meshmark.attacks`` entry points (built-ins and plugins)."""
    load_group(ATTACK_GROUP)


def get_attack(name: str) -> Attack:
    if not isinstance(name, str):
        raise ParameterError(f"an attack is named by a string, got {type(name).__name__}")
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


def apply_attack(name: str, mesh: Mesh, seed: int = 0, attacker: AttackerView | None = None, **params) -> Mesh:
    """Validate ``params``, run attack ``name`` with ``np.random.default_rng(seed)``, check the result.

    A ``knows="method"`` attack needs ``attacker`` (what the sweep runner builds); an ordinary
    attack never receives it. The arguments swapped (``apply_attack(mesh, "noise_gaussian")``)
    are a ``ParameterError`` saying so."""
    if isinstance(name, Mesh) and isinstance(mesh, str):
        raise ParameterError(f"apply_attack: arguments swapped: the attack name comes first, then the mesh: "
                             f"apply_attack({mesh!r}, mesh, ...)")
    if not isinstance(mesh, Mesh):
        raise ParameterError(f"apply_attack({name!r}, ...): the mesh must be a watermark.mesh.Mesh, "
                             f"got {type(mesh).__name__}")
    a = get_attack(name)
    full = validate_attack_params(name, params)
    rng = np.random.default_rng(seed)
    if a.knows == "method":
        if not isinstance(attacker, AttackerView):
            raise ParameterError(f"attack {name} knows the watermarking method: it runs inside a sweep "
                                 f"(meshmark run), which gives it the method; not on a mesh alone")
        out = a.func(mesh, rng, attacker, **full)
    else:
        out = a.func(mesh, rng, **full)
    if not isinstance(out, Mesh):
        raise TypeError(f"attack {name} returned {type(out).__name__}, not Mesh")
    if not np.isfinite(out.vertices).all():
        raise MeshmarkError(f"attack {name} produced non-finite coordinates")
    return out
