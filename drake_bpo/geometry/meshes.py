"""Convex decomposition of mesh obstacles, cached on disk.

Drake's collision queries need convex geometry; a task's mesh obstacle (for example a 3D-scanned CNC
machine with an open door) is not convex, and its single convex hull would fill the machine's opening
that the robot has to reach into. :func:`convex_pieces` splits the mesh into convex pieces with CoACD
(approximate convex decomposition) and writes each piece as a Wavefront ``.obj`` file that
``pydrake.geometry.Convex(path)`` loads.

Frames and units: the pieces are in the MESH frame, with the scale applied (``vertex * scale``); the
caller welds them at the obstacle's pose, exactly as it would weld the whole mesh.

Cache: one entry (a directory) per key, the key being a sha256 of the mesh file's CONTENT, the scale,
the decomposition parameters and :data:`FORMAT_VERSION`; the path of the mesh file plays no part, so a
moved or copied file hits the same entry and an edited one misses. An entry holds ``index.json`` and
``piece_000.obj``, ``piece_001.obj``, ...; a hit reads only the index. Entries are written into a
temporary directory beside them and renamed into place, so a reader never sees half an entry; two
processes that miss at once both decompose and the first rename wins (the other's work is dropped).

Cache directory: the ``cache_dir`` argument if given (used as is), else ``$DRAKE_BPO_CACHE/meshes``
when that environment variable is set, else ``~/.cache/drake_bpo/meshes``. Deleting it is always safe.

CoACD and trimesh are imported inside the functions: importing this module is cheap.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import tempfile
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from drake_bpo.cache import cache_root
from drake_bpo.errors import InputError

#: Part of every cache key; bump it when the decomposition or the files it writes change.
FORMAT_VERSION = "drake_bpo.meshes/1"  # the cache entries' format (a name, not the module path: it moved, the format did not)

#: CoACD concavity threshold (CoACD's own default). CoACD normalises the mesh to a unit box first, so
#: it is relative to the mesh's size. On the CoBRA machines 0.05 keeps every goal in the opening 0.17 m
#: or more from every piece (the scanned surface is 0.20-0.32 m away); 0.08 brought a piece within
#: 6 cm of a QUASER goal that is 0.23 m from the scanned surface.
DEFAULT_THRESHOLD = 0.05

#: Upper bound on the number of pieces (CoACD merges pieces down to it); -1 = no bound. Merging is what
#: fills an opening (and it is slow), so the bound is loose: the CoBRA machines give 52 and 64 pieces;
#: it only guards the collision checker against a mesh that would shatter into hundreds.
DEFAULT_MAX_PIECES = 128

#: The CoACD parameters that are not arguments of :func:`convex_pieces`; they are part of the cache key.
#: The MCTS search is cut down from CoACD's defaults (150 iterations, depth 3, 2000 samples): on the
#: CoBRA machines that is 2-3x faster (about 25-30 s of CPU each instead of 70-100 s) and changes the
#: pieces' clearance to the goals by under 2 cm. Fewer MCTS nodes than 20 is a trap: with 10, a plain
#: square ring shatters into 54 pieces in 20 s instead of 5 in 0.5 s. Deterministic for a given seed.
COACD_OPTIONS: dict[str, Any] = {
    "preprocess_mode": "auto",  # remesh (manifold) only when the input is not a 2-manifold
    "preprocess_resolution": 50,
    "resolution": 1000,
    "mcts_nodes": 20,
    "mcts_iterations": 40,
    "mcts_max_depth": 2,
    "pca": False,
    "merge": True,
    "decimate": False,
    "max_ch_vertex": 256,
    "extrude": False,
    "apx_mode": "ch",
    "seed": 0,
}

_INDEX = "index.json"


@dataclass(frozen=True)
class ConvexPiece:
    """One convex piece of a decomposed mesh.

    Attributes:
        path: its Wavefront ``.obj`` file (in the cache).
        vertices: (n, 3) vertices [m] in the mesh frame, scale applied.
        faces: (m, 3) triangles, 0-based indices into ``vertices``.
    """

    path: Path
    vertices: np.ndarray
    faces: np.ndarray


@dataclass(frozen=True)
class Decomposition:
    """The result of :func:`decompose`.

    Attributes:
        paths: the pieces' ``.obj`` files, in a fixed order.
        key: the cache key (hex sha256).
        entry: the cache entry's directory (holds ``index.json`` and the pieces).
        cached: True when the entry was already on disk (nothing was decomposed by this call).
        n_triangles: triangles of the input mesh.
        seconds: wall time the decomposition took when the entry was made.
        info: the whole index (parameters, mesh hash, ...).
    """

    paths: list[Path]
    key: str
    entry: Path
    cached: bool
    n_triangles: int
    seconds: float
    info: dict[str, Any]


def default_cache_dir() -> Path:
    """The directory of the mesh cache entries: ``$DRAKE_BPO_CACHE/meshes`` or ``~/.cache/drake_bpo/meshes``."""
    return cache_root() / "meshes"


def convex_pieces(mesh_file: str | Path, scale: tuple[float, float, float] = (1.0, 1.0, 1.0), *,
                  cache_dir: str | Path | None = None, threshold: float = DEFAULT_THRESHOLD,
                  max_pieces: int = DEFAULT_MAX_PIECES, source: str | Path | None = None,
                  field: str = "") -> list[Path]:
    """Convex pieces of a mesh as ``.obj`` files, decomposing (once, then cached) when needed.

    Args:
        mesh_file: the mesh (any format trimesh reads: STL, OBJ, PLY, ...).
        scale: per-axis scale applied to the vertices (for example ``(0.001,)*3`` for a mesh in mm).
        cache_dir: directory of the cache entries; default :func:`default_cache_dir`.
        threshold: CoACD concavity threshold (smaller = more, tighter pieces, slower).
        max_pieces: at most this many pieces (-1 = no bound).
        source: the file that referenced the mesh (a task file), named in errors; default the mesh.
        field: where in ``source`` the mesh is referenced (e.g. ``obstacles[0].collision[0]``).

    Returns:
        The pieces' paths, in the mesh frame with the scale applied; each loads as
        ``pydrake.geometry.Convex(str(path))``.

    Raises:
        InputError: the mesh file is missing, unreadable, not a mesh or empty, or the scale is bad.
    """
    return decompose(mesh_file, scale, cache_dir=cache_dir, threshold=threshold, max_pieces=max_pieces,
                     source=source, field=field).paths


def decompose(mesh_file: str | Path, scale: tuple[float, float, float] = (1.0, 1.0, 1.0), *,
              cache_dir: str | Path | None = None, threshold: float = DEFAULT_THRESHOLD,
              max_pieces: int = DEFAULT_MAX_PIECES, source: str | Path | None = None,
              field: str = "", on_miss: Callable[[], None] | None = None) -> Decomposition:
    """Like :func:`convex_pieces`, with the details: whether it was cached, the time it took, the key.
    ``on_miss()`` is called when the entry is not cached, before the decomposition runs."""
    mesh_file = Path(mesh_file)
    err = _Errors(mesh_file, source, field)
    scale_t = _check_scale(scale, err)
    data = _read_bytes(mesh_file, err)
    params = _params(threshold, max_pieces)
    mesh_sha = hashlib.sha256(data).hexdigest()
    key = _key(mesh_sha, scale_t, params)
    root = (Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()).absolute()
    entry = root / key

    hit = _read_entry(entry, key)
    if hit is not None:
        return hit
    if on_miss is not None:
        on_miss()

    vertices, faces = _load_mesh(mesh_file, err, scale_t)
    t0 = time.perf_counter()
    parts = _run_coacd(vertices, faces, params, err)
    seconds = time.perf_counter() - t0
    index = {
        "format": FORMAT_VERSION,
        "key": key,
        "mesh_sha256": mesh_sha,
        "mesh_name": mesh_file.name,  # for people browsing the cache; not part of the key
        "scale": list(scale_t),
        "params": params,
        "n_vertices": int(len(vertices)),
        "n_triangles": int(len(faces)),
        "seconds": seconds,
        "created": time.time(),
        "pieces": [f"piece_{i:03d}.obj" for i in range(len(parts))],
    }
    _write_entry(root, entry, index, parts)
    hit = _read_entry(entry, key)
    if hit is None:  # pragma: no cover - only if someone deletes the entry between write and read
        raise OSError(f"mesh cache entry {entry} vanished right after it was written")
    return Decomposition(hit.paths, key, entry, False, hit.n_triangles, hit.seconds, hit.info)


def cache_key(mesh_file: str | Path, scale: tuple[float, float, float] = (1.0, 1.0, 1.0), *,
              threshold: float = DEFAULT_THRESHOLD, max_pieces: int = DEFAULT_MAX_PIECES,
              source: str | Path | None = None, field: str = "") -> str:
    """The cache key (hex sha256) of a decomposition, without decomposing: mesh content, scale,
    parameters and :data:`FORMAT_VERSION`. Raises :class:`InputError` like :func:`convex_pieces`."""
    mesh_file = Path(mesh_file)
    err = _Errors(mesh_file, source, field)
    scale_t = _check_scale(scale, err)
    data = _read_bytes(mesh_file, err)
    return _key(hashlib.sha256(data).hexdigest(), scale_t, _params(threshold, max_pieces))


def decomposition_info(mesh_file: str | Path, scale: tuple[float, float, float] = (1.0, 1.0, 1.0),
                       **kwargs: Any) -> dict[str, Any]:
    """Facts about a mesh's decomposition (decomposing it first if it is not cached).

    Returns a dict with ``n_pieces``, ``n_triangles`` (of the input mesh), ``seconds`` (the
    decomposition's wall time when it was made), ``cached`` (whether this call found it on disk),
    ``key``, ``entry`` (the cache directory), ``params`` and ``scale``. Keyword arguments are those of
    :func:`convex_pieces`.
    """
    d = decompose(mesh_file, scale, **kwargs)
    return {
        "n_pieces": len(d.paths),
        "n_triangles": d.n_triangles,
        "seconds": d.seconds,
        "cached": d.cached,
        "key": d.key,
        "entry": str(d.entry),
        "params": d.info["params"],
        "scale": d.info["scale"],
    }


def load_mesh(mesh_file: str | Path, scale: tuple[float, float, float] = (1.0, 1.0, 1.0), *,
              source: str | Path | None = None, field: str = "") -> tuple[np.ndarray, np.ndarray]:
    """The mesh's own triangles, as the decomposition reads them: ((n, 3) vertices [m] in the mesh
    frame with the scale applied, (m, 3) 0-based triangle indices, flipped back under a mirroring
    scale). Raises :class:`InputError` like :func:`convex_pieces`."""
    mesh_file = Path(mesh_file)
    err = _Errors(mesh_file, source, field)
    scale_t = _check_scale(scale, err)
    _read_bytes(mesh_file, err)
    return _load_mesh(mesh_file, err, scale_t)


def load_piece(path: str | Path) -> ConvexPiece:
    """Read a piece written by :func:`convex_pieces` (only ``v`` and triangular ``f`` lines)."""
    path = Path(path)
    verts: list[list[float]] = []
    faces: list[list[int]] = []
    with path.open() as f:
        for line in f:
            if line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                faces.append([int(tok.split("/")[0]) - 1 for tok in line.split()[1:4]])
    return ConvexPiece(path, np.array(verts, dtype=float).reshape(-1, 3),
                       np.array(faces, dtype=np.int64).reshape(-1, 3))


# --- internals ---------------------------------------------------------------------------------------


def _params(threshold: float, max_pieces: int) -> dict[str, Any]:
    threshold = float(threshold)
    if not (math.isfinite(threshold) and 0.0 < threshold <= 1.0):
        raise ValueError(f"threshold must be in (0, 1], got {threshold}")
    max_pieces = int(max_pieces)
    if max_pieces == 0 or max_pieces < -1:
        raise ValueError(f"max_pieces must be positive or -1 (no bound), got {max_pieces}")
    return {"threshold": threshold, "max_convex_hull": max_pieces, **COACD_OPTIONS}


def _key(mesh_sha: str, scale: tuple[float, float, float], params: dict[str, Any]) -> str:
    blob = json.dumps({"format": FORMAT_VERSION, "mesh_sha256": mesh_sha,
                       "scale": [float(s).hex() for s in scale], "params": params},
                      sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


class _Errors:
    """Makes the InputErrors of one mesh reference: names the source file and field when given, and
    always the mesh file."""

    def __init__(self, mesh_file: Path, source: str | Path | None, field: str):
        self.mesh_file, self.source, self.field = mesh_file, source, field

    def __call__(self, what: str) -> InputError:
        if self.source is None:
            return InputError(self.mesh_file, self.field, f"mesh file {what}")
        return InputError(self.source, self.field, f"mesh file {self.mesh_file} {what}")


def _check_scale(scale: Any, err: _Errors) -> tuple[float, float, float]:
    try:
        s = tuple(float(x) for x in scale)
    except (TypeError, ValueError):
        s = ()
    if len(s) != 3 or not all(math.isfinite(x) and x != 0.0 for x in s):
        raise err(f"scale must be 3 finite non-zero numbers, got {scale!r}")
    return s  # type: ignore[return-value]


def _read_bytes(mesh_file: Path, err: _Errors) -> bytes:
    if not mesh_file.exists():
        raise err("does not exist")
    if not mesh_file.is_file():
        raise err("is not a file")
    try:
        data = mesh_file.read_bytes()
    except OSError as e:
        raise err(f"cannot be read: {e}") from e
    if not data:
        raise err("is empty")
    return data


def _load_mesh(mesh_file: Path, err: _Errors,
               scale: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    try:
        mesh = trimesh.load(str(mesh_file), force="mesh")
        vertices = np.asarray(mesh.vertices, dtype=float)
        faces = np.asarray(mesh.faces, dtype=np.int64)
    except Exception as e:  # trimesh raises many kinds for a bad file
        raise err(f"cannot be read as a mesh: {type(e).__name__}: {e}") from e
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0 or len(vertices) < 4:
        raise err("holds no triangles")
    if not np.all(np.isfinite(vertices)):
        raise err("has non-finite vertices")
    vertices = vertices * np.asarray(scale, dtype=float)
    if np.prod(np.sign(scale)) < 0:  # a mirroring scale turns the faces inside out: flip them back
        faces = faces[:, ::-1]
    extent = vertices.max(axis=0) - vertices.min(axis=0)
    if np.count_nonzero(extent > 1e-12 * max(1.0, float(extent.max()))) < 3:
        raise err("is flat (no volume to decompose)")
    return np.ascontiguousarray(vertices), np.ascontiguousarray(faces)


def _run_coacd(vertices: np.ndarray, faces: np.ndarray, params: dict[str, Any],
               err: _Errors) -> list[tuple[np.ndarray, np.ndarray]]:
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(vertices, faces.astype(np.int32)), **params)
    out = []
    for v, f in parts:
        v = np.asarray(v, dtype=float)
        f = np.asarray(f, dtype=np.int64)
        if len(v) >= 4 and len(f) >= 4 and _spans_volume(v):
            out.append((v, f))
    if not out:
        raise err("gives an empty convex decomposition")
    return out


def _spans_volume(v: np.ndarray) -> bool:
    """Whether the points are not (numerically) coplanar: Drake cannot build a hull of a flat piece."""
    c = v - v.mean(axis=0)
    sv = np.linalg.svd(c, compute_uv=False)
    return bool(sv[0] > 0 and sv[-1] > 1e-9 * sv[0])


def _read_entry(entry: Path, key: str) -> Decomposition | None:
    """The cache entry if it is complete and of this key, else None."""
    try:
        info = json.loads((entry / _INDEX).read_text())
        if info.get("format") != FORMAT_VERSION or info.get("key") != key:
            return None
        paths = [entry / name for name in info["pieces"]]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not paths or not all(p.is_file() for p in paths):
        return None
    return Decomposition(paths, key, entry, True, int(info["n_triangles"]), float(info["seconds"]), info)


def _write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    lines = [f"# convex piece written by drake_bpo.geometry.meshes ({FORMAT_VERSION})"]
    lines += [f"v {x:.10g} {y:.10g} {z:.10g}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def _write_entry(root: Path, entry: Path, index: dict[str, Any],
                 parts: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Write the entry into a temporary directory beside it, then rename it into place."""
    root.mkdir(parents=True, exist_ok=True)
    _remove_stale(root)
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{entry.name[:16]}-", dir=root))
    try:
        for name, (v, f) in zip(index["pieces"], parts):
            _write_obj(tmp / name, v, f)
        (tmp / _INDEX).write_text(json.dumps(index, indent=1) + "\n")
        if entry.exists() and _read_entry(entry, index["key"]) is None:
            # a broken entry (pieces deleted, index damaged): move it away first. If another process
            # has just replaced it with a good one, that is moved away too, and ours (the same files
            # under the same names) takes its place a moment later.
            trash = root / f".trash-{uuid.uuid4().hex}"
            try:
                entry.rename(trash)
                shutil.rmtree(trash, ignore_errors=True)
            except OSError:
                pass
        try:
            tmp.rename(entry)
        except OSError:
            # another process renamed its (identical) entry into place first: keep that one
            if _read_entry(entry, index["key"]) is None:
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _remove_stale(root: Path, age: float = 24 * 3600.0) -> None:
    """Remove temporary and trash directories left by processes killed mid-write a day or more ago."""
    now = time.time()
    try:
        names = [p for p in root.iterdir() if p.name.startswith((".tmp-", ".trash-"))]
    except OSError:
        return
    for p in names:
        try:
            if now - p.stat().st_mtime > age:
                shutil.rmtree(p, ignore_errors=True)
        except OSError:
            pass


def mesh_shapes(task) -> list:
    """The mesh shapes of a task's obstacles (:class:`drake_bpo.model.task.Shape` with ``kind == "mesh"``)."""
    return [shape for obstacle in task.obstacles for shape in obstacle.shapes if shape.kind == "mesh"]


def prepare(task, *, say=None, cache_dir: str | Path | None = None) -> list[Decomposition]:
    """Decompose every mesh obstacle of ``task`` that is not in the cache yet (the scene then only reads
    the cache). ``say(line)`` hears one line before each decomposition that has to run (tens of
    seconds for a scanned machine) and one after it. Returns one :class:`Decomposition` per mesh shape.

    The solver's CPU-time budgets start after this (``drake_bpo.run.task_run.solve_task``), so a
    first run on a new mesh task gets the same budget for its search as a cached one."""
    out = []
    for shape in mesh_shapes(task):
        name = Path(shape.mesh_file).name
        on_miss = None if say is None else \
            (lambda: say(f"decomposing mesh {name} into convex pieces (CoACD; once, then cached) …"))
        d = decompose(shape.mesh_file, tuple(shape.scale), cache_dir=cache_dir, on_miss=on_miss)
        if say is not None and not d.cached:
            say(f"{name}: {len(d.paths)} convex pieces from {d.n_triangles} triangles in {d.seconds:.1f} s "
                f"(cached in {d.entry})")
        out.append(d)
    return out
