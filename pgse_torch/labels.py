"""Correspondence labels for learning: a per-sample labeller and whole-dataset labelling.

Label format (one ``.npz`` per mesh, what loaders of this field consume):

* ``labels (N,) int64``: template vertex for every vertex of the mesh (dense);
* ``confidence (N,) float32`` in [0, 1]; the validity mask is ``confidence >= threshold``;
* ``markers (K,) int64``, ``model_vertices (K,) int64``, ``marker_confidence (K,) float32``: the
  PGSE markers and their matches; ``orientation ()`` float32: the handedness score;
  ``flagged ()`` bool: the score is under :data:`~pgse_torch.result.MIRRORED_FLAG`, the labels may
  be mirrored (left/right swapped), or, labelled with a hub (:class:`~pgse_torch.hub.HubCheck`),
  the route through the hub disagrees (and no two hubs outvoted the direct answer): check them
  before training on them; also where the orientation at the template's extremities is reversed
  (``chirality ()`` float32 under :data:`~pgse_torch.handedness.chirality.CHIRALITY_FLAG`: the
  labels may be turned, front/back and left/right swapped) or more than
  :data:`~pgse_torch.handedness.chirality.CHIRALITY_GAP` under that of another candidate the
  handedness decision refined (``chirality_best ()`` float32); with ``units_check``, also where the
  match in the other geodesic unit disagrees (``units_disagreement ()`` float32, :class:`~pgse_torch.crosscheck.UnitsCheck`);
* with hubs: ``hub_disagreement ()`` float32 (:attr:`~pgse_torch.hub.HubOpinion.disagreement`),
  ``hub_labels (N,) int64``, the labels through the first hub, ``hub_verdict ()`` str
  (:attr:`~pgse_torch.hub.HubOpinion.verdict`); where two hubs outvoted the direct answer
  ("corrected"), ``labels`` and ``confidence`` are the hubs' and ``direct_labels (N,) int64`` the
  direct answer's.

Optionally the ``.vts`` convention of remeshed correspondence datasets (FAUST_r,
SCAPE_r): one template vertex index per line, 1-based (:func:`write_vts`).

Every file is written atomically (a temporary file in the same folder, then
``os.replace``), so an interrupted run never leaves a half-written label, and
several DataLoader workers may write the same cache entry at once.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import torch

from .errors import PGSEError
from .matcher import PGSEMatcher
from .mesh import Mesh, as_mesh, load_mesh
from .result import MatchResult, is_flagged
from .template_cache import label_key

logger = logging.getLogger(__name__)

__all__ = ["CorrespondenceLabeller", "label_dataset", "write_vts", "read_vts", "save_labels", "load_labels",
           "MESH_SUFFIXES", "template_key"]

MESH_SUFFIXES = (".off", ".ply", ".obj", ".stl", ".glb", ".gltf")


def _atomic_write(path: Path, write) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def label_arrays(result: MatchResult, opinion=None) -> dict:
    """The arrays of a result's label file (the module docstring's format); with the hubs'
    ``opinion`` on it (:class:`~pgse_torch.hub.HubOpinion`), the answer it gives (the direct one, or
    the hubs' where they outvote it), its flag and :meth:`~pgse_torch.hub.HubOpinion.outputs`' other arrays."""
    arrays = {
        "labels": result.dense.astype(np.int64),
        "confidence": result.dense_confidence.astype(np.float32),
        "markers": result.markers.astype(np.int64),
        "model_vertices": result.model_vertices.astype(np.int64),
        "marker_confidence": result.confidence.astype(np.float32),
        "orientation": np.float32(result.orientation),
        "flagged": np.bool_(result.flagged),
    }
    for key in ("chirality", "chirality_best", "units_disagreement"):
        if key in result.info:
            arrays[key] = np.float32(result.info[key])
    if opinion is not None:
        arrays.update(opinion.outputs(result))
    return arrays


def save_labels(path, result: MatchResult, opinion=None) -> None:
    """Write :func:`label_arrays` of a result (and the hubs' ``opinion`` on it) as ``.npz``, atomically."""
    arrays = label_arrays(result, opinion)

    def write(tmp):
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)

    _atomic_write(Path(path), write)


def load_labels(path, threshold: float = 0.5) -> dict:
    """Read labels written by :func:`save_labels`; adds ``valid = confidence >= threshold`` (and
    ``flagged`` from the orientation score for files written before the flag existed)."""
    with np.load(path) as z:
        out = {k: z[k] for k in z.files}
    out["valid"] = out["confidence"] >= threshold
    if "flagged" not in out:
        out["flagged"] = np.bool_(is_flagged(out["orientation"]))
    return out


def write_vts(path, labels: np.ndarray) -> None:
    """``.vts``: one template vertex index per line, 1-based (FAUST_r / SCAPE_r convention)."""
    text = "\n".join(str(int(i) + 1) for i in np.asarray(labels).reshape(-1)) + "\n"
    _atomic_write(Path(path), lambda tmp: Path(tmp).write_text(text))


def read_vts(path) -> np.ndarray:
    """Inverse of :func:`write_vts`: 0-based ``(N,) int64``."""
    return np.loadtxt(path, dtype=np.int64, ndmin=1) - 1


#: the label cache's key of a matcher (:func:`pgse_torch.template_cache.label_key`)
template_key = label_key


class CorrespondenceLabeller:
    """Dense correspondence labels against one template, for ``Dataset.__getitem__`` or a transform.

    Pickles as the matcher's state dict (no recomputation of the template in
    ``DataLoader`` workers). With ``cache_dir``, labels are stored per mesh
    content, template and settings, so a second epoch or run reads them.

    Args:
        matcher: the template's :class:`PGSEMatcher`.
        cache_dir: folder of cached labels (None: no cache).
        threshold: confidence at or above which a label is valid.
        hub: a :class:`PGSEMatcher` of a template in a neutral pose (not the target), or a list of
            them: every answer also gets the first hub's second opinion (:class:`~pgse_torch.hub.HubCheck`;
            one more match per mesh), and is flagged where the two routes disagree; the later hubs
            are asked only there, and where two hubs agree against the direct answer, the labels
            are theirs (``hub_verdict`` "corrected").
        hub_ask: which hubs are asked (:data:`~pgse_torch.hub.ASK`): ``"needed"`` (as above),
            ``"majority"`` (also until most hubs agree with the labels: flagged also where they do not) or
            ``"all"`` (:class:`~pgse_torch.hub.HubCheck`'s ``ask``).

    Calling it with a mesh (path, :class:`~pgse_torch.Mesh`, trimesh, ``(vertices, faces)``)
    returns ``{"labels": (N,) int64, "confidence": (N,) float32, "valid": (N,) bool}`` as torch
    tensors, plus ``"orientation": float`` and ``"flagged": bool`` (possibly mirrored, or the hub
    disagrees) and with a hub ``"hub_disagreement": float`` and ``"hub_verdict": str``.
    """

    def __init__(self, matcher: PGSEMatcher, cache_dir=None, threshold: float = 0.5, hub=None,
                 hub_ask: str = "needed"):
        self.matcher = matcher
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        self.threshold = float(threshold)
        self.hubs = _hub_list(hub)
        self.hub_ask = _ask(hub_ask)
        self._key = (template_key(matcher) + "".join("+hub" + template_key(h) for h in self.hubs)
                     + ("" if hub_ask == "needed" or not self.hubs else f"+ask={hub_ask}"))
        self._check = None

    @property
    def hub(self):
        """The first hub, or None."""
        return self.hubs[0] if self.hubs else None

    @property
    def check(self):
        """The hubs' :class:`~pgse_torch.hub.HubCheck` (built on first use), or None."""
        if self._check is None and self.hubs:
            self._check = _hub_check(self.matcher, self.hubs, ask=self.hub_ask)
        return self._check

    def __getstate__(self):
        # the template's maps onto the hubs go along, computed once here, not in every DataLoader worker
        return {"state": self.matcher.state_dict(), "cache_dir": self.cache_dir, "threshold": self.threshold,
                "key": self._key, "hubs": [h.state_dict() for h in self.hubs],
                "hub_maps": self.check.maps() if self.hubs else None, "hub_ask": self.hub_ask}

    def __setstate__(self, s):
        self.matcher = PGSEMatcher.from_state_dict(s["state"])
        self.cache_dir, self.threshold, self._key = s["cache_dir"], s["threshold"], s["key"]
        hubs = s.get("hubs", [s["hub"]] if s.get("hub") is not None else [])  # "hub": pickled before the vote
        self.hubs = [PGSEMatcher.from_state_dict(h) for h in hubs]
        self.hub_ask = s.get("hub_ask", "needed")
        self._check = (_hub_check(self.matcher, self.hubs, s["hub_maps"], self.hub_ask)
                       if s.get("hub_maps") is not None else None)

    def cache_path(self, mesh) -> Path | None:
        if self.cache_dir is None:
            return None
        h = hashlib.sha1((mesh.content_hash() + self._key).encode()).hexdigest()
        return self.cache_dir / h[:2] / f"{h}.npz"

    def label(self, data) -> dict:
        """Labels as numpy arrays (see the class docstring)."""
        mesh = as_mesh(data)
        path = self.cache_path(mesh)
        if path is not None and path.exists():
            try:
                return load_labels(path, self.threshold)
            except Exception as exc:  # unreadable cache entry: recompute
                logger.warning("ignoring unreadable label cache %s (%s)", path, exc)
        result, opinion = self.check.match(mesh) if self.hubs else (self.matcher(mesh), None)
        if path is not None:
            save_labels(path, result, opinion)
        out = label_arrays(result, opinion)  # what the cache entry holds, so both paths give the same
        out["valid"] = out["confidence"] >= self.threshold
        return out

    def __call__(self, data) -> dict:
        out = self.label(data)
        items = {"labels": torch.from_numpy(np.asarray(out["labels"], np.int64)),
                 "confidence": torch.from_numpy(np.asarray(out["confidence"], np.float32)),
                 "valid": torch.from_numpy(np.asarray(out["valid"], bool)),
                 "orientation": float(out["orientation"]), "flagged": bool(out["flagged"])}
        if "hub_disagreement" in out:
            items["hub_disagreement"] = float(out["hub_disagreement"])
            items["hub_verdict"] = str(out["hub_verdict"])
        return items


# --------------------------------------------------------------------------- dataset labelling


def _list_inputs(inputs) -> list[Path]:
    p = Path(inputs)
    if p.is_dir():
        return sorted(q for q in p.rglob("*") if q.suffix.lower() in MESH_SUFFIXES and q.is_file())
    if p.is_file() and p.suffix.lower() not in MESH_SUFFIXES:  # a manifest: one path per line
        base = p.parent
        lines = [ln.strip() for ln in p.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
        return [Path(ln) if os.path.isabs(ln) else base / ln for ln in lines]
    if p.is_file():
        return [p]
    raise FileNotFoundError(f"{inputs}: neither a folder of meshes nor a manifest file")


def _output_for(src: Path, root: Path | None, out_dir: Path) -> Path:
    rel = src.relative_to(root) if root is not None and src.is_relative_to(root) else Path(src.name)
    return out_dir / rel.with_suffix(".npz")


_W_MATCHER: PGSEMatcher | None = None
_W_CHECK = None  # the worker's HubCheck, with a hub


def _hub_list(hub) -> list:
    """``hub`` as a list: None -> [], a list of hubs -> itself, one hub -> [it]."""
    return [] if hub is None else list(hub) if isinstance(hub, list) else [hub]


def _ask(hub_ask: str) -> str:
    """``hub_ask`` checked (:data:`~pgse_torch.hub.ASK`) before any work is done."""
    from .hub import checked_ask

    return checked_ask(hub_ask, "hub_ask")


def _hub_check(matcher: PGSEMatcher, hubs: list, maps: list | None = None, ask: str = "needed"):
    from .hub import HubCheck

    return HubCheck(matcher, *hubs, maps=maps, ask=ask) if hubs else None


def _saved_hub_maps(template_path: Path, hub_paths: tuple, path: Path) -> Path | None:
    """The template's maps onto its hubs (:meth:`~pgse_torch.hub.HubCheck.maps`), computed once here
    for every worker and saved at ``path`` (kept while the template's and hubs' keys are the same)."""
    if not hub_paths:
        return None
    matcher = PGSEMatcher.load(template_path)
    hubs = [PGSEMatcher.load(h) for h in hub_paths]
    key = [template_key(matcher)] + [template_key(h) for h in hubs]
    if path.exists():
        try:
            if torch.load(path, map_location="cpu", weights_only=True)["key"] == key:
                return path
        except Exception as exc:  # unreadable: computed again
            logger.warning("ignoring unreadable %s (%s)", path, exc)
    maps = _hub_check(matcher, hubs).maps()
    _atomic_write(path, lambda tmp: torch.save({"key": key, "maps": [torch.from_numpy(m) for m in maps]}, tmp))
    return path


def _load_hub_maps(path) -> list | None:
    return None if path is None else [m.numpy() for m in torch.load(path, map_location="cpu", weights_only=True)["maps"]]


def _init_label_worker(template_path: str, threads: int, hub_paths: tuple = (), maps_path: str | None = None,
                       ask: str = "needed"):
    global _W_MATCHER, _W_CHECK
    torch.set_num_threads(threads)
    _W_MATCHER = PGSEMatcher.load(template_path)
    _W_CHECK = _hub_check(_W_MATCHER, [PGSEMatcher.load(h) for h in hub_paths], _load_hub_maps(maps_path), ask)


def _match(matcher: PGSEMatcher, check, mesh) -> tuple:
    """``(result, the hub's opinion or None)``."""
    return check.match(mesh) if check is not None else (matcher(mesh), None)


def _label_one(src: str, out: str, vts: bool) -> dict:
    """Label one mesh in a worker; never raises for bad input (returns a failure record)."""
    t0 = time.perf_counter()
    try:
        return _write_outputs(src, out, vts, *_match(_W_MATCHER, _W_CHECK, as_mesh(src)), t0)
    except (PGSEError, OSError, ValueError) as exc:
        return _failure(src, out, t0, exc)


def _write_outputs(src: str, out: str, vts: bool, result, opinion, t0: float) -> dict:
    save_labels(out, result, opinion)
    if vts:
        write_vts(Path(out).with_suffix(".vts"), result.dense)
    arrays = {"confidence": result.dense_confidence, "flagged": result.flagged} if opinion is None else opinion.outputs(result)
    hub = {} if opinion is None else {"hub_disagreement": round(opinion.disagreement, 5), "hub_flagged": opinion.flagged,
                                      "hub_verdict": opinion.verdict}
    return {"input": src, "output": out, "status": "done", "time_s": round(time.perf_counter() - t0, 3),
            "mean_confidence": float(arrays["confidence"].mean()), "orientation": result.orientation,
            "flagged": bool(arrays["flagged"]), **hub,
            **({"turn_ratio": _finite_or_none(result.info["turn_ratio"])} if "turn_ratio" in result.info else {}),
            **{k: _finite_or_none(result.info[k]) for k in ("chirality", "chirality_best") if k in result.info},
            **({"units_disagreement": result.info["units_disagreement"]} if "units_disagreement" in result.info else {}),
            "vertices": int(result.info["data_vertices"])}


def _finite_or_none(x: float):
    """JSON has no NaN: a ratio that could not be computed is written as null."""
    return float(x) if np.isfinite(x) else None


def _failure(src: str, out: str, t0: float, exc: Exception) -> dict:
    return {"input": src, "output": out, "status": "failed", "time_s": round(time.perf_counter() - t0, 3), "error": str(exc)}


class _RayLabeller:
    """Ray actor body: holds one matcher (rebuilt from the template's tensors in the object store)."""

    def __init__(self, state, threads: int, hub_states=(), maps=None, ask: str = "needed"):
        torch.set_num_threads(threads)
        self.matcher = PGSEMatcher.from_state_dict(state)
        self.check = _hub_check(self.matcher, [PGSEMatcher.from_state_dict(h) for h in hub_states], maps, ask)

    def match(self, vertices, faces, name):
        try:
            return _match(self.matcher, self.check, Mesh(vertices, faces, name))
        except PGSEError as exc:
            return exc


def _run_ray(todo, vts, template_path: Path, workers: int, address, record, hub_paths: tuple = (),
             maps_path: Path | None = None, ask: str = "needed"):
    """Label ``todo`` on Ray: the driver reads each mesh and writes each output (atomically, the
    same files as the local backend); ``workers`` actors, one CPU each, match. Workers need no
    shared file system: meshes go to them as arrays, results come back as ``MatchResult``s."""
    try:
        import ray
    except ImportError as exc:
        raise ImportError("the ray backend needs Ray: pip install 'pgse_torch[ray]'") from exc
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING,
                 **({} if address else {"num_cpus": max(workers, 1)}))
    try:
        state = ray.put(torch.load(template_path, map_location="cpu", weights_only=True))
        hubs = ray.put([torch.load(h, map_location="cpu", weights_only=True) for h in hub_paths])  # one object: refs
        # are resolved only as top-level arguments
        maps = None if maps_path is None else ray.put(_load_hub_maps(maps_path))
        actor_cls = ray.remote(num_cpus=1)(_RayLabeller)
        actors = [actor_cls.remote(state, 1, hubs, maps, ask) for _ in range(max(workers, 1))]
        pending, idle, queue = {}, list(actors), list(todo)
        while queue or pending:
            while queue and idle:
                src, out = queue.pop(0)
                t0 = time.perf_counter()
                try:
                    mesh = load_mesh(src)
                except (PGSEError, OSError, ValueError) as exc:
                    record(_failure(src, out, t0, exc))
                    continue
                actor = idle.pop()
                pending[actor.match.remote(mesh.vertices, mesh.faces, mesh.name)] = (actor, src, out, t0)
            if not pending:
                continue
            ready, _ = ray.wait(list(pending), num_returns=1)
            actor, src, out, t0 = pending.pop(ready[0])
            idle.append(actor)
            try:
                got = ray.get(ready[0])
                if isinstance(got, Exception):
                    raise got
                record(_write_outputs(src, out, vts, *got, t0))
            except (PGSEError, OSError, ValueError) as exc:
                record(_failure(src, out, t0, exc))
    finally:
        if started:
            ray.shutdown()


def label_dataset(template, inputs, output_dir, *, workers: int = 1, vts: bool = False, progress: bool = True,
                  matcher_kwargs: dict | None = None, manifest_name: str = "manifest.jsonl", backend: str = "local",
                  ray_address: str | None = None, hub=None, hub_ask: str = "needed") -> dict:
    """Label every mesh of a folder or manifest against one template.

    Resumable: meshes whose output exists are skipped. Every output is written
    atomically (temporary file, then rename); temporaries left by a killed run are removed
    when the next run starts. A bad mesh is recorded as failed (file and reason) and the run
    goes on. Each run appends one JSON line per mesh to ``output_dir/manifest.jsonl``
    (status done / skipped / failed, time, mean confidence).

    Args:
        template: template mesh (path, Mesh, ...) or a saved matcher (``.pt``) or a :class:`PGSEMatcher`.
        inputs: a folder (searched recursively for mesh files) or a manifest (one path per line).
        output_dir: where the ``.npz`` labels (and ``.vts`` with ``vts=True``) go, mirroring the input tree.
        workers: processes on this machine (each loads the template's tensors, no recomputation);
            with ``backend="ray"``, the number of Ray actors (one CPU each).
        matcher_kwargs: for :meth:`PGSEMatcher.from_mesh` when ``template`` is a mesh.
        backend: "local" (processes on this machine) or "ray" (``pip install 'pgse_torch[ray]'``):
            same outputs, manifest and summary.
        ray_address: Ray cluster to connect to ("auto", "ray://host:10001", ...); None starts a
            local Ray instance (with ``workers`` CPUs) for this run. An already initialized Ray is used as is.
        hub: a template in a neutral pose (the same kinds as ``template``; a mesh is built with
            ``matcher_kwargs``), or a list of them: every mesh also gets the first hub's second
            opinion (:class:`~pgse_torch.hub.HubCheck`, one more match per mesh), written into its
            labels (``hub_disagreement``, ``hub_labels``, ``hub_verdict``) and the manifest, and is
            flagged where the two disagree; the later hubs are asked only there, and where two of
            them agree against the direct answer, the labels are theirs (``hub_verdict`` "corrected",
            the direct ones kept as ``direct_labels``).
        hub_ask: which hubs are asked (:class:`CorrespondenceLabeller`'s ``hub_ask``): with
            ``"majority"`` also until most hubs agree with the labels, flagged also where they do not.

    Returns:
        Summary ``{"done", "skipped", "failed", "failures": [(input, reason)], "flagged": [inputs labelled
        this run whose answer is flagged as possibly mirrored, or that the hub disagrees with], "corrected":
        [inputs whose labels two hubs gave, outvoting the direct answer], "time_s", "manifest"}``.
    """
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    _ask(hub_ask)
    t0 = time.perf_counter()
    out_dir = Path(output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # temporaries of a run that was killed mid-write (the outputs themselves are never partial)
    for stale in out_dir.rglob(".*.tmp*"):
        if stale.is_file():
            stale.unlink()
    template_path = _saved_template(template, out_dir / "template.pt", progress, matcher_kwargs)
    hub_paths = tuple(_saved_template(h, out_dir / ("hub.pt" if k == 0 else f"hub_{k}.pt"), progress, matcher_kwargs)
                      for k, h in enumerate(_hub_list(hub)))
    maps_path = _saved_hub_maps(template_path, hub_paths, out_dir / "hub_maps.pt")
    todo, records = _plan(inputs, out_dir)
    manifest = out_dir / manifest_name
    with _Manifest(manifest, records, len(todo) if progress else None) as record:
        if backend == "ray":
            _run_ray(todo, vts, template_path, workers, ray_address, record, hub_paths, maps_path, hub_ask)
        else:
            _run_local(todo, vts, template_path, workers, record, hub_paths, maps_path, hub_ask)
    return {
        "done": sum(r["status"] == "done" for r in records),
        "skipped": sum(r["status"] == "skipped" for r in records),
        "failed": sum(r["status"] == "failed" for r in records),
        "failures": [(r["input"], r["error"]) for r in records if r["status"] == "failed"],
        "flagged": [r["input"] for r in records if r["status"] == "done" and r.get("flagged")],
        "corrected": [r["input"] for r in records if r["status"] == "done" and r.get("hub_verdict") == "corrected"],
        "time_s": time.perf_counter() - t0,
        "manifest": str(manifest),
    }


class _Manifest:
    """Appends one JSON line per mesh to the manifest as it is recorded (the skipped ones first),
    keeps the records, logs failures and moves the progress bar (``total`` meshes; None: no bar)."""

    def __init__(self, path: Path, records: list, total: int | None):
        self.path, self.records, self.total = path, records, total

    def __enter__(self):
        self.bar = None
        if self.total is not None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.total, unit="mesh", desc="labelling", smoothing=0.1)
        self.file = open(self.path, "a")
        for r in self.records:
            self.file.write(json.dumps(r) + "\n")
        self.file.flush()
        return self.record

    def record(self, r: dict) -> None:
        self.records.append(r)
        self.file.write(json.dumps(r) + "\n")
        self.file.flush()
        if r["status"] == "failed":
            logger.warning("%s", r["error"] if r["input"] in r["error"] else f"{r['input']}: {r['error']}")
        if self.bar is not None:
            self.bar.update(1)

    def __exit__(self, *exc):
        self.file.close()
        if self.bar is not None:
            self.bar.close()


def _saved_template(template, template_path: Path, progress: bool, matcher_kwargs) -> Path:
    """The matcher of ``template`` (a matcher, a saved ``.pt`` or a mesh), saved at ``template_path``
    for the workers (rewritten only if its label key changed)."""
    if isinstance(template, PGSEMatcher):
        matcher = template
    elif isinstance(template, (str, os.PathLike)) and str(template).endswith(".pt"):
        matcher = PGSEMatcher.load(template)
    else:
        matcher = PGSEMatcher.from_mesh(template, progress=progress, **(matcher_kwargs or {}))
    if not template_path.exists() or template_key(PGSEMatcher.load(template_path)) != template_key(matcher):
        matcher.save(template_path)
    return template_path


def _plan(inputs, out_dir: Path):
    """``(todo [(input, output)], records of the inputs whose output exists: skipped)``."""
    srcs = _list_inputs(inputs)
    root = Path(inputs) if Path(inputs).is_dir() else None
    todo, records = [], []
    for s in srcs:
        o = _output_for(s, root, out_dir)
        if o.exists():
            records.append({"input": str(s), "output": str(o), "status": "skipped"})
        else:
            todo.append((str(s), str(o)))
    return todo, records


def _run_local(todo, vts: bool, template_path: Path, workers: int, record, hub_paths: tuple = (),
               maps_path: Path | None = None, ask: str = "needed") -> None:
    """Label ``todo`` in this process (one worker) or in ``workers`` spawned processes, each with
    its share of the cores as torch threads."""
    hub = tuple(str(h) for h in hub_paths)
    maps = None if maps_path is None else str(maps_path)
    if workers <= 1:
        _init_label_worker(str(template_path), torch.get_num_threads(), hub, maps, ask)
        for s, o in todo:
            record(_label_one(s, o, vts))
        return
    import multiprocessing as mp

    threads = max(1, (os.cpu_count() or 1) // workers)
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_label_worker,
                             initargs=(str(template_path), threads, hub, maps, ask)) as pool:
        futures = [pool.submit(_label_one, s, o, vts) for s, o in todo]
        for fut in as_completed(futures):
            record(fut.result())
