"""Attack library: seeded, documented mesh attacks in one registry (see ``attacks.registry``)."""
from .registry import ATTACKS, Attack, AttackerView, apply_attack, attack, get_attack, list_attacks, load_attacks, validate_attack_params

__all__ = ["ATTACKS", "Attack", "AttackerView", "apply_attack", "attack", "get_attack", "list_attacks", "load_attacks", "validate_attack_params"]
