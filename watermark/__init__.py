"""Watermarking methods behind one interface (see ``watermark.base``) and the Mesh value."""
from .portable_floats import disable_avx512_loops

disable_avx512_loops()  # first, before numpy is imported: the same floats with and without AVX-512

from .base import METHODS, ExtractionResult, Method, get_method, register_method  # noqa: E402
from .errors import ConfigError, MeshError, MeshmarkError, ParameterError  # noqa: E402
from .mesh import Mesh, load_mesh, save_mesh  # noqa: E402

__all__ = [
    "METHODS", "ExtractionResult", "Method", "get_method", "register_method",
    "ConfigError", "MeshError", "MeshmarkError", "ParameterError",
    "Mesh", "load_mesh", "save_mesh",
]
