"""Attack library: seeded, documented mesh attacks in one registry (see ``attacks.registry``)."""
import watermark  # noqa: F401 (first: numpy imported with its AVX-512 loops off, watermark.portable_floats)

from .registry import ATTACKS, Attack, AttackerView, apply_attack, attack, get_attack, list_attacks, load_attacks, validate_attack_params

__all__ = ["ATTACKS", "Attack", "AttackerView", "apply_attack", "attack", "get_attack", "list_attacks", "load_attacks", "validate_attack_params"]
