"""The protocol fingerprint of a run: what must agree for two runs' numbers to be compared.

``protocol(config, models, packages)`` collects, from a run's config (as ``manifest.json`` holds
it), its models (content hashes) and the package versions:

- ``attacks``: every attack level with its parameters resolved (defaults filled in by the attack
  registry) and the number of trials it runs (``trials`` for a random attack, else 1);
- ``keys``: the keys, and ``key_derivation``: how keys and attack seeds follow from ``seed``
  (``bench.sweep.config.derive_keys`` and ``derive_seed``);
- ``models``: the SHA-256 of every model's content (not its path);
- ``metrics``: the embedding and attack metrics and the settings their values depend on
  (Metro's samples per face, MSDM2's scales and neighbourhood);
- ``versions``: meshmark and the libraries an attack or a metric calls, whose version can change
  a number.

``fingerprint`` is 16 hex digits of the SHA-256 of its canonical JSON; ``differences`` names what
two protocols do not share. Methods are not part of it: they are what a leaderboard compares.
"""
from __future__ import annotations

import hashlib
import json
from types import SimpleNamespace

from .config import derive_keys, expand_grid, stable_json

#: libraries whose version can change a number of a run: meshmark itself, the attacks' libraries
#: (pymeshlab: smoothing, subdivision, simplification; fast-simplification; trimesh; DracoPy;
#: libigl) and numpy / scipy (noise draws, linear algebra)
VERSION_PACKAGES = ("meshmark", "numpy", "scipy", "pymeshlab", "fast-simplification", "trimesh", "DracoPy", "libigl")
KEY_DERIVATION = ("keys: the config's list, or numpy SeedSequence([seed, 0x6B6579]).generate_state(keys); attack "
                  "seed: first 4 bytes of SHA-256(stable JSON of [seed, model, attack, level, trial]), little-endian")


def _metric_settings() -> dict:
    from bench.metrics import distance, msdm2

    return {"metro_samples_per_face": distance.METRO_SAMPLES_PER_FACE, "msdm2_scales": msdm2._NB_LEVELS,
            "msdm2_neighbourhood_factor": msdm2._NEIGH_FACTOR}


def _attack_levels(attacks: list, trials: int) -> list[dict]:
    from attacks import get_attack, validate_attack_params
    from watermark.errors import MeshmarkError

    out = []
    for spec in attacks:
        name, levels = spec.get("name"), spec.get("levels") or {}
        try:
            atk = get_attack(name)
            points = [validate_attack_params(name, p) for p in expand_grid(levels, atk.params)]
            n = trials if atk.random else 1
        except MeshmarkError:  # an attack of a plugin not installed here: its levels as written
            points, n = [levels], trials
        out += [{"attack": name, "level": json.loads(stable_json(p)), "trials": n} for p in points]
    return out


def protocol(config: dict, models: dict, packages: dict) -> dict:
    """The comparable part of a run (module docstring), as a JSON-able dict."""
    config = config or {}
    trials = int(config.get("trials", 1))
    keys = derive_keys(SimpleNamespace(keys=config.get("keys", 1), seed=int(config.get("seed", 0))))
    return {
        "attacks": _attack_levels(config.get("attacks") or [{"name": "none"}], trials),
        "trials": trials,
        "seed": int(config.get("seed", 0)),
        "keys": keys,
        "key_derivation": KEY_DERIVATION,
        "models": sorted(str((m or {}).get("sha256")) for m in (models or {}).values()),
        "metrics": {"embedding": list(config.get("metrics", [])), "attack": list(config.get("attack_metrics", [])),
                    "settings": _metric_settings()},
        "versions": {p: (packages or {}).get(p) for p in VERSION_PACKAGES},
    }


def fingerprint(proto: dict) -> str:
    return hashlib.sha256(stable_json(proto).encode()).hexdigest()[:16]


def from_manifest(manifest: dict | None) -> dict | None:
    """The manifest's ``protocol``, or one rebuilt from its config, models and packages (a manifest
    written before fingerprints); None without a manifest."""
    if not manifest:
        return None
    if isinstance(manifest.get("protocol"), dict):
        return manifest["protocol"]
    return protocol(manifest.get("config") or {}, manifest.get("models") or {}, manifest.get("packages") or {})


def _short(v, limit: int = 120) -> str:
    text = v if isinstance(v, str) else json.dumps(v, sort_keys=True)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def differences(a: dict, b: dict) -> list[str]:
    """What protocol ``b`` does not share with ``a``, one phrase per item (``a`` named first)."""
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if va == vb:
            continue
        if k == "attacks":
            la = {stable_json(x) for x in va or []}
            lb = {stable_json(x) for x in vb or []}
            only_a = [json.loads(x) for x in sorted(la - lb)]
            only_b = [json.loads(x) for x in sorted(lb - la)]
            fmt = lambda xs: "; ".join(f"{x['attack']} {_short(x['level'], 80)} x{x['trials']}" for x in xs) or "none"
            out.append(f"attack levels only in the first: {fmt(only_a)}; only in the second: {fmt(only_b)}")
        elif isinstance(va, dict) and isinstance(vb, dict):
            for sk in sorted(set(va) | set(vb)):
                if va.get(sk) != vb.get(sk):
                    out.append(f"{k}.{sk}: {_short(va.get(sk))} vs {_short(vb.get(sk))}")
        else:
            out.append(f"{k}: {_short(va)} vs {_short(vb)}")
    return out
