"""The chain attack: several attacks applied in order, each with its own seed."""
from __future__ import annotations

from watermark.errors import ParameterError
from watermark.mesh import Mesh
from watermark.params import Param

from .registry import apply_attack, attack, get_attack, validate_attack_params


def _split_step(step, label: str) -> tuple[str, dict]:
    """(name, params) of one step: {"attack": name, **params} or {"attack": name, "params": {...}}
    ("name" is accepted in place of "attack")."""
    if not isinstance(step, dict):
        raise ParameterError(f"{label}: expected a mapping like {{attack: noise_uniform, amplitude: 0.001}}, "
                             f"got {type(step).__name__} {step!r}")
    keys = [k for k in ("attack", "name") if k in step]
    if len(keys) != 1 or not isinstance(step[keys[0]], str):
        raise ParameterError(f"{label}: name the attack with exactly one 'attack' (or 'name') key, got {step!r}")
    name = step[keys[0]]
    params = {k: v for k, v in step.items() if k != keys[0]}
    if "params" in params and isinstance(params["params"], dict):
        if len(params) > 1:
            raise ParameterError(f"{label}: give the parameters either under 'params' or inline, not both")
        params = dict(params["params"])
    return name, params


def _check_chain(p: dict, where: str) -> dict:
    steps = []
    for i, step in enumerate(p["steps"]):
        label = f"{where}: step {i + 1}"
        name, params = _split_step(step, label)
        try:
            full = validate_attack_params(name, params)
        except ParameterError as exc:
            raise ParameterError(f"{label}: {exc}") from None
        if get_attack(name).knows != "nothing":
            raise ParameterError(f"{label}: attack {name} knows the watermarking method and cannot be a chain "
                                 f"step (a chain passes no method to its steps); give it its own attack entry")
        steps.append({"attack": name, **full})
    return {**p, "steps": steps}


@attack(
    "chain",
    params=(
        Param("steps", "list", [], "attacks applied in order: [{attack: name, param: value, ...}, ...]"),
    ),
    family="chain",
    random=True,
    check=_check_chain,
)
def chain(mesh: Mesh, rng, steps) -> Mesh:
    """Several attacks in order, each step with its own seed drawn from the chain's.

    Applies ``steps`` in order, the output of each the input of the next; an empty list is the
    identity. Each step is {attack: name, <its parameters>} (or {attack: name, params: {...}};
    'name' works for 'attack'), validated when the chain is (nested chains too). Step i runs as
    ``apply_attack(name, mesh, seed=s_i, **params)`` where s = rng.integers(0, 2**63 - 1,
    size=len(steps)) is drawn once from the chain's generator, so the chain is deterministic for
    its seed and each step's randomness is independent of the others.
    """
    seeds = rng.integers(0, 2**63 - 1, size=len(steps))
    for seed, step in zip(seeds, steps):
        params = dict(step)
        name = params.pop("attack")
        mesh = apply_attack(name, mesh, seed=int(seed), **params)
    return mesh
