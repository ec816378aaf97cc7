"""The interface every watermarking method implements, the record contract, and the method registry.

A method embeds with ``embed(mesh, key, payload=None, **params) -> (watermarked, record)`` and
extracts with ``extract(tested, record, original=None) -> ExtractionResult``. A blind method
ignores ``original``.

The record contract
-------------------
The record is the one thing the harness keeps between embedding and extraction, and a method is
a black box to the harness apart from it. It is a JSON-serialisable dict (``check_record``):

- ``method`` (str, required): the method's registered name; ``meshmark extract`` dispatches on it.
- ``key`` (int, required): the stego-key of the embedding. The harness *replaces* it with a wrong
  key for the ``h0_wrong_key`` null runs (``bench.sweep.runner``), so extraction must derive everything
  keyed from ``record["key"]`` and nothing from a copy elsewhere in the record.
- ``payload`` (list of 0/1, or None for a zero-bit watermark; required): the embedded bits;
  extraction compares with it (it stays the true payload in wrong-key runs).
- ``params`` (dict, required): the validated parameters the embedding used.
- anything else the method needs (a non-blind method: e.g. the original's SHA-256 to refuse a
  wrong original). The harness never reads these keys.

The harness writes the record as JSON (owner-only: it holds the key) with ``meshmark embed`` and
``save_meshes``, and reads nothing else from it. Together with the original mesh (for a non-blind
method) it is all that extraction needs.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar, Sequence

import numpy as np

from .errors import MeshmarkError, ParameterError
from .mesh import Mesh
from .params import Param, closest_name, validate_params
from .plugins import METHOD_GROUP, Origin, check_unique, current_origin, load_group


@dataclass
class ExtractionResult:
    """What an extraction found.

    rho: normalised correlation between the embedded and the detected ±1 sequences (Eq. 9).
    ber: bit error rate of the multi-bit payload (None for a zero-bit watermark).
    detected: rho above the method's threshold.
    n_watermarked: number of watermarked symbols (vertices or bins) the statistics run over.
    p_value: one-sided p-value of rho under the null hypothesis "no watermark / wrong key".
    """

    rho: float
    ber: float | None
    detected: bool
    n_watermarked: int
    p_value: float | None = None
    bits: list[int] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("bits")
        extra = d.pop("extra")
        d.update(extra)
        return d


class Method:
    """Base class of a watermarking method. Subclasses set ``name``, ``params``, ``blind``.

    Declared properties (recorded per setting in a run's ``manifest.json``, so that the report and
    the leaderboard never import the method to rank it; ``bench.sweep.declared``):

    - ``blind``: extraction needs no original (:meth:`is_blind` for a setting);
    - ``capacity_unit``: what ``ExtractionResult.n_watermarked`` counts ("vertices", "bins", "bits",
      "spectral modes", ...);
    - ``selfcheck``: the read-back criterion of the embedding's self-check (``watermark.selfcheck``):
      ``"exact"`` (rho = 1 and BER 0: the built-ins, whose detectors read their own mark exactly),
      ``"detect"`` (detected at the method's own threshold with a p-value below ``selfcheck_p_max``:
      a detector that aligns, resamples or estimates never reads exactly 1) or ``"off"``.
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    blind: ClassVar[bool] = False
    params: ClassVar[tuple[Param, ...]] = ()
    capacity_unit: ClassVar[str] = "vertices"
    selfcheck: ClassVar[str] = "exact"
    #: the ``detect`` criterion's bound on the read-back's p-value: 1e-3 is the false-positive rate
    #: of the field's stricter operating point (TPR at 0.1 % FPR); a mark read from its own
    #: unattacked mesh should clear it by orders of magnitude
    selfcheck_p_max: ClassVar[float] = 1e-3

    def validate(self, given: dict) -> dict:
        return validate_params(self.params, given, where=f"method {self.name}")

    def is_blind(self, params: dict) -> bool:
        """Whether the setting ``params`` (validated) extracts without the original; ``blind`` by default."""
        return bool(self.blind)

    def payload_bits(self, params: dict) -> int:
        """The payload bits the setting ``params`` (validated) carries; 0 for a zero-bit watermark.
        By default the ``n_bits`` parameter (0 when the method has none)."""
        return int(params.get("n_bits") or 0)

    def embed(self, mesh: Mesh, key: int, payload: Sequence[int] | None = None, **params):
        raise NotImplementedError

    def extract(self, tested: Mesh, record: dict, original: Mesh | None = None) -> ExtractionResult:
        raise NotImplementedError

    def new_record(self, params: dict, key: int, bits, version: int | None = None, **fields) -> dict:
        """The record contract's keys (``RECORD_KEYS``; ``version`` after ``method`` when given),
        then the method's own ``fields`` in the order given."""
        record = {"method": self.name}
        if version is not None:
            record["version"] = version
        record.update(params=params, key=int(key), payload=[int(b) for b in bits], **fields)
        return record


METHODS: dict[str, Method] = {}
ORIGINS: dict[str, Origin] = {}  # method name -> where it was registered from (watermark.plugins)
RECORD_KEYS = ("method", "key", "payload", "params")


def register_method(cls: type[Method], origin: Origin | None = None) -> type[Method]:
    """Instantiate and register a method under ``cls.name`` (a class decorator, and what the
    entry-point loader calls). Registering the same class again is a no-op; another class under
    a taken name is a :class:`~watermark.plugins.DuplicateNameError` naming both origins."""
    if not isinstance(cls, type) or not issubclass(cls, Method):
        raise TypeError(f"{cls!r} is not a watermark.base.Method subclass")
    if not cls.name:
        raise ValueError(f"method class {cls.__qualname__} has an empty name")
    origin = origin or current_origin(cls.__module__)
    old = METHODS.get(cls.name)
    if check_unique("method", cls.name, cls, origin, type(old) if old is not None else None, ORIGINS.get(cls.name)):
        METHODS[cls.name] = cls()
        ORIGINS[cls.name] = origin
    return cls


def _register_entry(obj, origin: Origin) -> None:
    if not (isinstance(obj, type) and issubclass(obj, Method)):
        raise TypeError(f"{origin.entry} is not a watermark.base.Method subclass")
    register_method(obj, origin)


def load_methods() -> dict[str, Method]:
    """Every method: the built-ins and the plugins of the ``meshmark.methods`` entry points."""
    load_group(METHOD_GROUP, _register_entry)
    return METHODS


def get_method(name: str) -> Method:
    load_methods()
    if name not in METHODS:
        raise ParameterError(
            f"unknown method {name!r}{closest_name(name, list(METHODS))}; known: {', '.join(sorted(METHODS))}"
        )
    return METHODS[name]


def list_methods() -> list[tuple[Method, Origin]]:
    """(method, origin) for every registered method, by name."""
    load_methods()
    return [(METHODS[k], ORIGINS[k]) for k in sorted(METHODS)]


def check_record(record, method_name: str) -> dict:
    """The record contract (module docstring): a JSON-serialisable dict with the required keys."""
    import json

    where = f"method {method_name}: its record"
    if not isinstance(record, dict):
        raise MeshmarkError(f"{where} is a {type(record).__name__}, not a dict")
    missing = [k for k in RECORD_KEYS if k not in record]
    if missing:
        raise MeshmarkError(f"{where} lacks {', '.join(map(repr, missing))} (see watermark.base: the record contract)")
    if record["method"] != method_name:
        raise MeshmarkError(f"{where} names method {record['method']!r}")
    if isinstance(record["key"], bool) or not isinstance(record["key"], (int, np.integer)):
        raise MeshmarkError(f"{where}: 'key' must be an integer, got {record['key']!r}")
    try:
        json.dumps(record, default=json_default)
    except (TypeError, ValueError) as exc:
        raise MeshmarkError(f"{where} is not JSON-serialisable: {exc}") from None
    return record


def json_default(o):
    """``json.dumps(default=...)`` for numpy scalars and arrays (records, CSV parameters)."""
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON-serialisable")


def key_rng(key: int, *purpose: int) -> np.random.Generator:
    """A NumPy Generator seeded by the stego-key and a purpose tag (independent streams)."""
    if isinstance(key, bool) or not isinstance(key, (int, np.integer)) or key < 0:
        raise ParameterError(f"key must be a non-negative integer, got {key!r}")
    return np.random.default_rng(np.random.SeedSequence([int(key), *purpose]))


def payload_from_key(key: int, n_bits: int) -> np.ndarray:
    """Default payload: ``n_bits`` bits drawn from the key (purpose tag 7)."""
    return key_rng(key, 7).integers(0, 2, size=n_bits).astype(np.int8)


def check_payload(payload, n_bits: int) -> np.ndarray:
    bits = np.asarray(payload, dtype=np.int64).ravel()
    if len(bits) != n_bits or not np.isin(bits, (0, 1)).all():
        raise ParameterError(f"payload must be {n_bits} bits of 0/1, got {len(bits)} values")
    return bits.astype(np.int8)


def correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Normalised correlation of Eq. 9, sum(a b) / sqrt(sum a^2 sum b^2); 0 when either is all 0."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    den = math.sqrt(float(a @ a) * float(b @ b))
    return float(a @ b) / den if den > 0 else 0.0


def correlation_p_value(rho: float, m: int) -> float:
    """One-sided p-value of ``rho`` for m independent ±1 symbols under the null: P(R >= rho).

    Under H0 (no watermark or a wrong key) sum(a b) is a sum of m independent ±1 terms, so
    rho ~ N(0, 1/m) for large m; we use the normal tail, erfc(rho sqrt(m/2)) / 2.
    """
    if m <= 0:
        return 1.0
    return 0.5 * math.erfc(rho * math.sqrt(m / 2.0))


def bits_p_value(matches: int, n_bits: int) -> float:
    """P(X >= matches), X ~ Binomial(n_bits, 1/2): the chance of as many matching bits unmarked."""
    from scipy.stats import binom  # imported on first use: scipy.stats costs 0.5 s to import

    return float(binom.sf(matches - 1, n_bits, 0.5))


def score_bits(embedded, detected_bits, threshold: float, **extra) -> ExtractionResult:
    """The result of a multi-bit detection: BER against the embedded payload, rho the correlation
    of the two as ±1 sequences (= 1 - 2 BER), the binomial p-value of the matches, ``detected`` when
    rho > threshold. How the harness scores bits from any source (Cho 2007, a command-line tool,
    the offline protocol)."""
    embedded = np.asarray(embedded, dtype=np.int8)
    bits = np.asarray(detected_bits, dtype=np.int8)
    matches = int((bits == embedded).sum())
    rho = correlation(2.0 * embedded - 1, 2.0 * bits - 1)
    n = len(embedded)
    return ExtractionResult(rho=rho, ber=1.0 - matches / n, detected=bool(rho > threshold), n_watermarked=n,
                            p_value=bits_p_value(matches, n), bits=[int(b) for b in bits], extra=dict(extra))


def score_rho(rho: float, threshold: float, n_watermarked: int | None = None, **extra) -> ExtractionResult:
    """The result of a zero-bit detection reported as a correlation: the p-value of
    :func:`correlation_p_value` when the number of symbols is known, else None."""
    m = int(n_watermarked) if n_watermarked else 0
    return ExtractionResult(rho=float(rho), ber=None, detected=bool(rho > threshold), n_watermarked=m,
                            p_value=correlation_p_value(rho, m) if m else None, extra=dict(extra))
