"""Error types shared by the whole harness.

Every error a *user* can cause (a broken mesh file, a wrong parameter, a bad config) is a
:class:`MeshmarkError`; the CLI turns it into one line on stderr and exit status 2.
"""


class MeshmarkError(Exception):
    """Base class of every user-facing error (CLI exit status 2, no traceback)."""


class MeshError(MeshmarkError):
    """A mesh that cannot be read or is not a valid triangle mesh."""


class ParameterError(MeshmarkError):
    """An unknown, missing or out-of-range parameter of a method, an attack or a metric."""


class ConfigError(MeshmarkError):
    """A sweep configuration that does not validate."""


class EmbeddingError(MeshmarkError):
    """An embedding that would not read back: refused by the method (an ill-conditioned frame,
    amplitudes below the storage precision, a planar or too small mesh) or by the self-check
    (``watermark.selfcheck.check_embedding``: extraction from the mesh as stored is not rho = 1)."""


class ConformanceError(MeshmarkError):
    """A plugin method that fails a conformance check (``bench.conformance``) before a sweep ranks it."""
