"""Wang, Lavoue, Denis, Baskurt 2011: blind watermarking by volume moments, ``wang2011_moments``.

Reference: K. Wang, G. Lavoue, F. Denis, A. Baskurt, "Robust and blind mesh watermarking based on
volume moments", Computers & Graphics 35(1):1-19, 2011. Only the abstracts could be read
(``../shared/docs/wang2011-volume-moments.md``); the steps they name are implemented as below, and
every detail they leave open is one of that outline's readings (R1-R7) and a parameter
(``docs/wang2011-method.md``).

1. Moments (R1): m_pqr = integral of x^p y^q z^r over the solid, summed over the signed tetrahedra
   (origin, a, b, c) of the faces in closed form: V = a . (b x c) / 6, the first order V (a + b +
   c) / 4, the second V / 20 (sum_corners p_i p_j + (sum p_i)(sum p_j)) and, along an axis, the
   third V / 20 h_3(a, b, c) (h_3 the complete homogeneous symmetric polynomial of degree 3: the
   integral of a degree-k form over a simplex is vol k! d! / (k + d)! h_k of its corners).
2. Normalisation (R2): translate the centre of mass to the origin, scale by |m_000|^(1/3) (volume
   1), rotate to the eigenvectors of the central second-order moment matrix (descending
   eigenvalues), each axis's sign fixed by the sign of its third-order moment. Face orientation
   does not matter: the moments are taken with the sign that makes the volume positive.
3. Patches (R3): cylindrical coordinates (r, theta, z) about the principal axis (``axis``: the
   major one, of the largest eigenvalue, or the minor one); theta in [-pi, pi) cut into
   ``n_theta`` equal sectors, z into ``n_z`` equal slices over ``z_range`` (``moments``: the centre
   of mass +- ``z_sigmas`` sigma_z of the normalised solid; ``extent``: lowest to highest vertex;
   ``fixed``: +- ``z_half``; beyond it, the end slices); a face belongs to the cell of its
   centroid, a vertex (for the mask) to the cell it lies in.
   Candidate cells hold at least ``min_faces`` faces and, a reading of ours (issue 38), move their
   moment by at least ``min_efficiency`` x the median candidate's per unit of vertex displacement
   (``candidate_cells``); a keyed permutation of the cells orders them and bit j goes to the j-th
   candidate. ``candidates: record`` keeps those n_bits cell ids in the
   record (key-side information, independent of the original mesh: extraction stays blind);
   ``recompute`` re-selects them on the tested mesh by the same rule.
4. Bit insertion (R4): the patch moment M = sum over its faces of the signed tetrahedron volume
   (normalised units, the whole volume is 1). Scalar Costa scheme with step Delta = ``alpha`` (a
   share of the volume) and a key dither d_j uniform in [0, Delta): the lattice of bit b is
   Delta Z + d_j + b Delta / 2, Q_b(M) its nearest point, and the target is
   M + alpha_scs (Q_b(M) - M) (``alpha_scs``, the distortion compensation). Extraction reads
   b = round((M - d_j) / (Delta / 2)) mod 2. ``dither: anchored`` (default; a deviation) adds to
   d_j the original moment mod Delta, kept in the record: every cell then moves a key-drawn share
   of Delta, so the distortion is proportional to ``alpha`` and the sweep's calibration can
   search it (with the key dither alone, ``dither: key``, it jumps by +-30 % as alpha varies).
5. Deformation (R5): every vertex of a cell moves radially (x and y of the canonical frame times
   1 + t w_v, z unchanged), w_v the mask sin(pi f_theta) sin(pi f_z) of its position (f_theta,
   f_z) in its cell (``mask: sine``; ``flat``: w = 1), zero at a border with another cell (the
   open outer half of an end slice of a ``moments`` / ``fixed`` range keeps its z factor 1). The factors t of
   all cells are found together (``solver: newton``): chord Newton on the joint system "chosen
   cell moments = targets", Jacobian by forward differences over the faces each cell moves
   (``_jacobian``), minimum-displacement least squares. ``solver: bisect`` is the outline's
   per-cell bisection, which ignores the coupling of neighbouring cells.
6. Compensation (R6, the "causality problem"): moving cells moves the canonical pose (centre,
   axes), and with it every cell. ``compensation: constrained`` (default) adds the pose to the
   Newton system: every cell that has vertices is an unknown, and volume 1, first-order moments 0,
   off-diagonal second-order moments 0 and the axial third-order moments (whose signs fix the
   axes) are held, and with ``z_range: moments`` the second-order moment along the axis (sigma_z
   sets the slices), so the extractor's normalisation finds the same pose and the same slices. The outline's other
   reading, re-normalise and re-embed, is the outer loop of both modes (``compensation: passes``
   alone): each pass re-analyses the current mesh and re-targets the chosen cells whose moment
   left the SCS zone |M - Q_b(M)| <= (1 - alpha_scs) Delta / 2; it stops when every bit is in its
   zone (``converged`` in the record) or after ``max_passes``.
7. Closed meshes only (R7): embedding refuses a mesh with boundary edges (ParameterError; close it
   first, e.g. with a hole-filling filter). Extraction computes on whatever it is given (an attack
   may open the mesh, e.g. cropping); the result's ``closed`` says whether the tested mesh was.

Deviations and readings (measured in ``docs/wang2011-method.md``): ``assign: soft`` (the default)
shares a face's moment among the 4 cells around its centroid with bilinear weights about the
cell centres, so that a face crossing a border does not carry its whole volume over (the
outline's centroid rule is ``assign: centroid``); the weights are averaged over the centroids of
the face's 4^quadrature sub-triangles (the surface integral of the hat functions, which midpoint
subdivision keeps), and follow the moving vertices during the deformation. The slices' z range
(not published) is a moment of the solid, not the vertex extent, which smoothing and
approximating subdivision pull in (issue 23, measured in the doc); the candidate rule (the outline: a face count) also
leaves out the cells the radial deformation can barely move (``min_efficiency``, issue 38: on the
Horse, Elephant and Armadillo a few such cells took most of the least-squares displacement and the
calibrated Delta collapsed; the outline's "moment far enough from a cell boundary" is left to the
SCS zone). ``rho`` is the normalised correlation of the embedded and extracted
+-1 bits (1 - 2 BER); ``p_value`` its normal tail (``watermark.base.correlation_p_value``).
"""
from __future__ import annotations

import numpy as np

from .base import (ExtractionResult, Method, check_payload, correlation, correlation_p_value, key_rng,
                   payload_from_key, register_method)
from .cylinder_cells import Z_RANGES, Cells, cell_moments, cut_cells
from .errors import MeshError, ParameterError
from .mesh import Mesh
from .params import Param
from .volume_moments import face_terms, triple_product, normalise, third_moments, volume_moments

RECORD_VERSION = 3  # 2: params hold z_range (a version-1 record's slices span the vertex extent);
                    # 3: params hold min_efficiency (an older record's candidates are the face count's)
CELL_TAG = 2011    # key stream of the cell permutation
DITHER_TAG = 2012  # key stream of the SCS dithers
ZONE_SLACK = 1e-3  # a moment within (1 - alpha_scs) Delta / 2 + ZONE_SLACK Delta of Q_b counts as on target


def lattice_point(m: np.ndarray, bits: np.ndarray, dither: np.ndarray, step: float) -> np.ndarray:
    """Q_b(M): the nearest point of Delta Z + d + b Delta / 2 (R4)."""
    off = dither + bits * step / 2.0
    return off + step * np.round((m - off) / step)


def read_bits(m: np.ndarray, dither: np.ndarray, step: float) -> np.ndarray:
    return (np.round((m - dither) / (step / 2.0)).astype(np.int64) % 2).astype(np.int8)


def unit_displacement(u: np.ndarray, cells: Cells, moved: np.ndarray) -> np.ndarray:
    """(len(moved),) sqrt(sum_v (w_v r_v)^2) over each moved cell's vertices: the displacement of
    a unit radial factor (R5), floored at 1e-15 for a cell without movable vertices."""
    r2 = (u[:, 0] ** 2 + u[:, 1] ** 2) * cells.mask ** 2
    slot_of = np.full(cells.n_cells, -1, dtype=np.int64)
    slot_of[moved] = np.arange(len(moved))
    sv = slot_of[cells.vertex_cell]
    energy = np.bincount(sv[sv >= 0], weights=r2[sv >= 0], minlength=len(moved))
    return np.sqrt(np.maximum(energy, 1e-30))


@register_method
class Wang2011(Method):
    name = "wang2011_moments"
    summary = "Wang, Lavoue, Denis, Baskurt 2011: SCS quantisation of cylindrical-patch volume moments (blind)"
    blind = True
    capacity_unit = "bits"  # what n_watermarked counts
    params = (
        Param("alpha", "float", 1e-4, "strength: SCS quantisation step Delta of the patch moments (R4)",
              "share of the mesh volume", low=0, high=0.1, low_open=True),
        Param("alpha_scs", "float", 0.8, "SCS distortion compensation: target M + alpha_scs (Q_b(M) - M)",
              low=0.5, high=1.0, low_open=True),
        Param("n_bits", "int", 64, "payload bits (one per candidate cell)", "bits", low=1, high=4096),
        Param("dither", "str", "anchored",
              "SCS dither: key = uniform in [0, Delta) from the key (R4); anchored = that plus the original "
              "moment mod Delta, kept in the record, so that every cell moves a key-drawn share of Delta "
              "and the distortion grows in proportion to alpha (what calibration needs)",
              choices=("anchored", "key")),
        Param("n_theta", "int", 16, "sectors of the cylindrical domain (R3)", "cells", low=1, high=1024),
        Param("n_z", "int", 8, "slices along the principal axis (R3)", "cells", low=1, high=1024),
        Param("assign", "str", "soft",
              "soft = a face's moment is shared by the 4 cells around its centroid with bilinear weights about the "
              "cell centres; centroid = all to the cell of its centroid (R3); corners = a third to each corner's cell",
              choices=("centroid", "corners", "soft")),
        Param("z_range", "str", "moments",
              "z range of the slices (R3, a reading): moments = centre +- z_sigmas sigma_z of the normalised "
              "volume moments; extent = lowest to highest vertex; fixed = +- z_half; beyond it the end slices",
              choices=Z_RANGES),
        Param("z_sigmas", "float", 2.5, "z_range=moments: half-range in sigma_z (second-order moment along the axis)",
              "sigma_z", low=0.1, high=20, low_open=True),
        Param("z_half", "float", 1.0, "z_range=fixed: half-range in normalised units (volume 1)",
              "normalised length", low=0, high=100, low_open=True),
        Param("quadrature", "int", 2,
              "assign=soft: the weights are averaged over the centroids of the 4^quadrature sub-triangles "
              "of each face (0: its centroid)", low=0, high=4),
        Param("min_faces", "int", 20, "a candidate cell holds at least this many faces (R3)", "faces", low=1),
        Param("min_efficiency", "float", 0.25,
              "a candidate cell's moment moves per unit of vertex displacement at least this share of the median "
              "candidate's (R3, a reading: 0 = the face count only, the rule before issue 38)", "share of the median",
              low=0, high=1),
        Param("axis", "str", "major", "cylinder axis: principal axis of the largest or smallest moment",
              choices=("major", "minor")),
        Param("candidates", "str", "record",
              "bit-carrying cells: kept in the record at embedding, or re-selected on the tested mesh",
              choices=("record", "recompute")),
        Param("mask", "str", "sine", "deformation mask in a cell: sin(pi f_theta) sin(pi f_z), or flat (R5)",
              choices=("sine", "flat")),
        Param("t_max", "float", 0.5, "largest radial factor |t| of a cell (R5)", low=0, high=10, low_open=True),
        Param("solver", "str", "newton",
              "reaching the target moments: joint chord-Newton over the chosen cells, or per-cell bisection (R5)",
              choices=("newton", "bisect")),
        Param("compensation", "str", "constrained",
              "R6: constrained = the Newton system also holds the canonical pose's global moments (every "
              "cell moves); passes = re-embedding passes only", choices=("constrained", "passes")),
        Param("newton_steps", "int", 8, "chord-Newton steps per pass (solver: newton)", low=1, high=100),
        Param("bisection_steps", "int", 30, "bisection steps per pass (solver: bisect)", low=1, high=200),
        Param("max_passes", "int", 30, "most embedding passes (R6 compensation); a converged embedding "
              "stops earlier, so only embeddings that need more passes change with it", low=1, high=1000),
        Param("threshold", "float", 0.5, "detected when rho > threshold (rho = 1 - 2 BER)", low=-1, high=1),
    )

    def select(self, frame, cells: Cells, u: np.ndarray, faces: np.ndarray, key: int, p: dict,
               where: str) -> np.ndarray:
        """(n_bits,) candidate cells in bit order (R3): keyed cell order over ``candidate_cells``."""
        order = key_rng(key, CELL_TAG).permutation(cells.n_cells)
        cand = order[np.isin(order, self.candidate_cells(frame, cells, u, faces, p))]
        if len(cand) < p["n_bits"]:
            raise ParameterError(
                f"method {self.name}: {where} has {len(cand)} of {cells.n_cells} cells with >= "
                f"{p['min_faces']} faces and efficiency >= {p['min_efficiency']} x the median, fewer than "
                f"n_bits={p['n_bits']}; lower n_bits, min_faces or min_efficiency, or change n_theta x n_z")
        return cand[:p["n_bits"]]

    @staticmethod
    def face_counts(cells: Cells, u: np.ndarray, faces: np.ndarray) -> np.ndarray:
        return cells.add_totals(np.zeros(cells.n_cells), u[faces], np.ones(len(faces)))

    def candidate_cells(self, frame, cells: Cells, u: np.ndarray, faces: np.ndarray, p: dict) -> np.ndarray:
        """Sorted ids of the cells that may carry a bit (R3, key-free): at least ``min_faces`` faces
        and, with ``min_efficiency`` > 0, an efficiency (``cell_efficiency``) of at least that share
        of the median over those cells. A reading of ours: the outline has a face count only. A
        cell the radial deformation can barely move (the section of a thin part away from the
        axis: leg, tail, ear; its sides facing and facing away from the axis move out together)
        took most of the least-squares displacement, and the calibration then shrank Delta for all
        bits (``docs/wang2011-method.md``, "Candidate cells"). Where fewer than ``n_bits`` cells pass,
        the ``n_bits`` most efficient are kept (the cow: 66 cells of >= 20 faces, 61 above the
        share; the 2 least efficient are left out), so the rule never refuses a mesh the face
        count accepts."""
        ids = np.flatnonzero(self.face_counts(cells, u, faces) >= p["min_faces"])
        if p["min_efficiency"] > 0 and len(ids):
            eff = self.cell_efficiency(frame, cells, u, faces, ids)
            keep = eff >= p["min_efficiency"] * np.median(eff)
            if keep.sum() < min(p["n_bits"], len(ids)):  # too few left: the n_bits most efficient
                keep = np.zeros(len(ids), dtype=bool)
                keep[np.argsort(-eff, kind="stable")[:p["n_bits"]]] = True
            ids = ids[keep]
        return ids

    @classmethod
    def cell_efficiency(cls, frame, cells: Cells, u: np.ndarray, faces: np.ndarray, ids: np.ndarray) -> np.ndarray:
        """(len(ids),) |dM_j / dt_j| / sqrt(sum_v (w_v r_v)^2): how much cell j's own moment moves
        per unit of vertex displacement when its radial factor t_j moves (R5), the diagonal of the
        Newton system in the units the solver scales it to (``deform``)."""
        jac = cls._jacobian(u, faces, cells, frame, ids, ids, False, 1e-4)
        return np.abs(np.diag(jac)) / unit_displacement(u, cells, ids)

    def effective_dithers(self, key: int, p: dict, offsets) -> np.ndarray:
        """d_j: the key dither (``dither: key``), or the key dither plus the original moment's
        offset in the lattice, mod Delta (``anchored``)."""
        d = self.dithers(key, p["n_bits"], p["alpha"])
        if p["dither"] == "anchored":
            d = np.mod(d + np.asarray(offsets, dtype=np.float64), p["alpha"])
        return d

    @staticmethod
    def dithers(key: int, n_bits: int, step: float) -> np.ndarray:
        return key_rng(key, DITHER_TAG).uniform(0.0, step, size=n_bits)

    def analyse(self, v: np.ndarray, faces: np.ndarray, p: dict):
        """The canonical frame (R1-R2), the positions in it and the cylindrical cells (R3): key-free,
        so the extractor and an attacker who knows the method (``attacks.adversary``) find the same."""
        frame = normalise(v, faces, p["axis"])
        u = frame.to_frame(v)
        cells = cut_cells(u, faces, p["n_theta"], p["n_z"], p["mask"], p["assign"], p["quadrature"],
                          p["z_range"], p["z_sigmas"], p["z_half"])
        return frame, u, cells

    @staticmethod
    def _mover(u, faces, cells, frame, moved_cells, read_cells, with_globals=False, hold_zz=False):
        """f(t) -> (moments of ``read_cells`` [+ the 10 pose moments [+ m_zz]], positions) when the
        vertices of ``moved_cells[k]`` move radially by 1 + t_k w_v (R5). ``hold_zz``: the
        second-order moment along the axis too, which sets the slices of ``z_range: moments``."""
        slot = np.full(cells.n_cells, -1, dtype=np.int64)
        slot[moved_cells] = np.arange(len(moved_cells))
        vs = slot[cells.vertex_cell]
        moving = vs >= 0
        w = np.where(moving, cells.mask, 0.0)
        vs = np.maximum(vs, 0)

        def moments(t):
            f = 1.0 + np.where(moving, t[vs], 0.0) * w
            x = u.copy()
            x[:, 0] *= f
            x[:, 1] *= f
            out = cell_moments(x, faces, cells, frame.sign)[read_cells]
            if with_globals:
                vol, m1, m2 = volume_moments(x, faces)
                fvol = triple_product(x[faces[:, 0]], x[faces[:, 1]], x[faces[:, 2]]) / 6.0
                g = frame.sign * np.r_[vol, m1, m2[0, 1], m2[0, 2], m2[1, 2], third_moments(x, faces, fvol),
                                       [m2[2, 2]] if hold_zz else []]
                out = np.r_[out, g]
            return out, x

        return moments

    @staticmethod
    def _jacobian(u, faces, cells, frame, moved, read, with_globals, eps, hold_zz=False):
        """Forward-difference Jacobian of the read cells' moments (and the 10 pose moments [+ m_zz]) in the
        radial factor of each moved cell. Only the faces with a moving corner in cell j change
        when t_j does, so column j sums the change of their terms alone (about 3 m face
        evaluations for all the columns together, instead of m per column)."""
        n = len(moved)
        slot = np.full(cells.n_cells, -1, dtype=np.int64)
        slot[moved] = np.arange(n)
        corner_slot = np.where(cells.mask[faces] > 0, slot[cells.vertex_cell[faces]], -1)  # (m, 3)
        pairs = np.unique(np.stack([corner_slot.ravel(), np.repeat(np.arange(len(faces)), 3)], axis=1), axis=0)
        pairs = pairs[pairs[:, 0] >= 0]
        starts = np.searchsorted(pairs[:, 0], np.arange(n + 1))
        row_of = np.full(cells.n_cells, -1, dtype=np.int64)
        row_of[read] = np.arange(len(read))
        n_glob = (10 + bool(hold_zz)) if with_globals else 0
        jac = np.zeros((len(read) + n_glob, n))
        grow = 1.0 + eps * cells.mask
        for j in range(n):  # one small evaluation per moved cell (its faces only)
            fj = pairs[starts[j]:starts[j + 1], 1]
            if not len(fj):
                continue
            corners = faces[fj]
            x0 = u[corners]                                   # (k, 3 corners, 3)
            x1 = x0.copy()
            mine = (cells.vertex_cell[corners] == moved[j]) & (cells.mask[corners] > 0)
            factor = np.where(mine, grow[corners], 1.0)
            x1[..., 0] *= factor
            x1[..., 1] *= factor
            t0, t1 = face_terms(x0, with_globals, hold_zz), face_terms(x1, with_globals, hold_zz)
            d = frame.sign * (t1 - t0)
            # the moved faces' terms after, then minus before (the signs are +-1: the same floats
            # as weight x sign x term in either order)
            col = cells.add_totals(np.zeros(cells.n_cells), x1, frame.sign * t1[:, 0], fj)
            col = cells.add_totals(col, x0, -(frame.sign * t0[:, 0]), fj)
            jac[:len(read), j] = col[read]
            if with_globals:
                jac[len(read):, j] = d[:, 1:].sum(axis=0)
        return jac / eps

    def deform(self, u, faces, cells, frame, chosen, targets, p, cache=None):
        """R5: radial factors t so that the moments of the ``chosen`` cells reach ``targets``.

        ``solver: bisect`` bisects every chosen cell's t on its own moment (all cells at once; the
        coupling between neighbouring cells is left to the next pass). ``newton``: chord Newton on
        the joint system M(t) = targets, its Jacobian by forward differences over the faces each
        cell moves (``_jacobian``, computed in the first pass and reused), minimum-displacement
        least squares (neighbouring cells share faces, and soft weights couple their moments).
        With ``compensation: constrained`` every cell that has vertices moves, and the system also
        holds the canonical pose (volume 1, first-order moments 0, off-diagonal second-order
        moments 0, the axial third-order moments at their values): the watermarked mesh then
        normalises to the same pose (R6's "causality problem").
        Returns the new positions and the chosen cells whose target needs |t| >= t_max.
        """
        k = len(chosen)
        t_max = p["t_max"]
        if p["solver"] == "newton":
            constrained = p["compensation"] == "constrained"
            moved = np.unique(cells.vertex_cell) if constrained else chosen
            # z_range moments: the slices follow sigma_z, so m_zz is held too (else every pass moves them)
            hold_zz = constrained and p["z_range"] == "moments"
            moments = self._mover(u, faces, cells, frame, moved, chosen, constrained, hold_zz)
            m = moments(np.zeros(len(moved)))[0]
            # the pose: volume 1, centre 0, off-diagonal second moments 0, third moments (their signs
            # fix the axes; near 0 on a symmetric shape, e.g. the cow's left-right axis) and m_zz kept
            goal = targets
            if constrained:
                goal = m.copy()
                goal[:k] = targets
                goal[k:k + 7] = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            eps = 1e-4
            n = len(moved)
            jac = None if cache is None else cache.get(moved.tobytes())
            if jac is None:  # a chord method: the Jacobian of the first pass serves the later ones
                jac = self._jacobian(u, faces, cells, frame, moved, chosen, constrained, eps, hold_zz)
                if cache is not None:
                    cache[moved.tobytes()] = jac
            # least displacement: the unknowns are scaled by the displacement of a unit factor,
            # sqrt(sum_v (w_v r_v)^2) over the cell's vertices, so the minimum-norm solution is the
            # one of least squared vertex motion
            col = unit_displacement(u, cells, moved)
            t = np.zeros(n)
            x = u
            for _ in range(p["newton_steps"]):
                step_t = np.linalg.lstsq(jac / col[None, :], goal - m, rcond=None)[0] / col
                t = np.clip(t + step_t, -t_max, t_max)
                m, x = moments(t)
            slot = np.searchsorted(moved, chosen) if constrained else np.arange(k)
            return x, np.abs(t[slot]) >= t_max
        moments = self._mover(u, faces, cells, frame, chosen, chosen)
        eps = 1e-3 * t_max
        direction = np.sign(moments(np.full(k, eps))[0] - moments(np.full(k, -eps))[0])
        direction[direction == 0] = 1.0
        lo, hi = np.full(k, -t_max), np.full(k, t_max)
        f_lo = direction * (moments(lo)[0] - targets)
        f_hi = direction * (moments(hi)[0] - targets)
        failed = ~((f_lo <= 0) & (f_hi >= 0))
        for _ in range(p["bisection_steps"]):
            mid = 0.5 * (lo + hi)
            below = direction * (moments(mid)[0] - targets) < 0
            lo = np.where(below, mid, lo)
            hi = np.where(below, hi, mid)
        t = 0.5 * (lo + hi)
        t = np.where(failed, np.where(np.abs(f_lo) < np.abs(f_hi), -t_max, t_max), t)
        return moments(t)[1], failed

    def embed(self, mesh: Mesh, key: int, payload=None, **params):
        p = self.validate(params)
        n_boundary = int(mesh.boundary_vertices.sum())
        if n_boundary:
            raise ParameterError(
                f"method {self.name} needs a closed mesh (volume moments): {mesh.name} has {n_boundary} "
                f"boundary vertices; fill its holes first")
        bits = payload_from_key(key, p["n_bits"]) if payload is None else check_payload(payload, p["n_bits"])
        step = p["alpha"]
        zone = (1.0 - p["alpha_scs"]) * step / 2.0 + ZONE_SLACK * step
        faces = mesh.faces
        v = mesh.vertices.copy()
        f0, u0, cells0 = self.analyse(v, faces, p)
        chosen = self.select(f0, cells0, u0, faces, key, p, mesh.name)
        offsets = None
        if p["dither"] == "anchored":  # the original moments' place in the lattice, kept in the record
            offsets = np.mod(cell_moments(u0, faces, cells0, f0.sign)[chosen], step)
        dither = self.effective_dithers(key, p, offsets)
        converged, passes = False, 0
        failed = np.zeros(p["n_bits"], dtype=bool)
        jacobians: dict = {}
        for passes in range(1, p["max_passes"] + 2):
            frame, u, cells = self.analyse(v, faces, p)
            if p["candidates"] == "recompute":
                chosen = self.select(frame, cells, u, faces, key, p, mesh.name)
            m = cell_moments(u, faces, cells, frame.sign)[chosen]
            q = lattice_point(m, bits, dither, step)
            off = np.abs(m - q) > zone
            if not off.any():
                converged = True
                break
            if passes > p["max_passes"]:
                break
            if p["solver"] == "newton":  # every chosen cell is an unknown: on-target ones keep their moment
                targets = np.where(off, m + p["alpha_scs"] * (q - m), m)
                new_u, bad = self.deform(u, faces, cells, frame, chosen, targets, p, jacobians)
                failed |= bad
            else:
                targets = m + p["alpha_scs"] * (q - m)
                new_u, bad = self.deform(u, faces, cells, frame, chosen[off], targets[off], p)
                failed[np.flatnonzero(off)[bad]] = True
            v = frame.to_world(new_u)
        record = self.new_record(p, key, bits, version=RECORD_VERSION, cells=[int(c) for c in chosen],
                                 offsets=None if offsets is None else [float(o) for o in offsets],
                                 n_vertices=mesh.n_vertices,
                                 # diagnostics only
                                 passes=passes, converged=bool(converged),
                                 failed_bits=[int(i) for i in np.flatnonzero(failed)])
        return mesh.with_vertices(v), record

    def extract(self, tested: Mesh, record: dict, original: Mesh | None = None) -> ExtractionResult:
        if record.get("method") != self.name:
            raise ParameterError(f"record of method {record.get('method')!r} given to {self.name}")
        given = dict(record["params"])
        if int(record.get("version", 1)) < 2:
            given.setdefault("z_range", "extent")  # the only range before version 2
        if int(record.get("version", 1)) < 3:
            given.setdefault("min_efficiency", 0.0)  # the face count alone before version 3
        p = self.validate(given)
        key = int(record["key"])
        embedded = check_payload(record["payload"], p["n_bits"])
        extra = {"closed": not bool(tested.boundary_vertices.any())}
        try:
            frame, u, cells = self.analyse(tested.vertices, tested.faces, p)
        except MeshError:
            bits = np.zeros(p["n_bits"], dtype=np.int8)
            extra["degenerate"] = True
        else:
            if p["candidates"] == "record":
                chosen = np.asarray(record["cells"], dtype=np.int64)
            else:
                try:
                    chosen = self.select(frame, cells, u, tested.faces, key, p, tested.name)
                except ParameterError:
                    order = key_rng(key, CELL_TAG).permutation(cells.n_cells)
                    cand = order[np.isin(order, self.candidate_cells(frame, cells, u, tested.faces, p))]
                    chosen = np.r_[cand, np.setdiff1d(order, cand, assume_unique=True)][:p["n_bits"]]
            m = cell_moments(u, tested.faces, cells, frame.sign)[chosen]
            offsets = record.get("offsets")
            if p["dither"] == "anchored" and (offsets is None or len(offsets) != p["n_bits"]):
                raise ParameterError(f"method {self.name}: dither=anchored needs the record's {p['n_bits']} offsets")
            bits = read_bits(m, self.effective_dithers(key, p, offsets), p["alpha"])
        matches = int((bits == embedded).sum())
        rho = correlation(2.0 * embedded - 1.0, 2.0 * bits - 1.0)
        return ExtractionResult(
            rho=rho, ber=1.0 - matches / p["n_bits"], detected=bool(rho > p["threshold"]),
            n_watermarked=p["n_bits"], p_value=correlation_p_value(rho, p["n_bits"]),
            bits=[int(b) for b in bits], extra=extra,
        )
