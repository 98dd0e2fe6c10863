"""PGSE: the matcher module (Tsoli & Black 2011, section 2).

Notation (the paper's, used throughout the package):

* X: the model (template) mesh, ``N_X`` vertices after cleaning/simplification.
* Z: a data mesh, ``N_Z`` vertices; ``B`` data meshes in a batch.
* K: markers on each data mesh (geodesic farthest point samples, paper 75-100).
* L: round-1 states per marker: the model's farthest point samples (paper 150).
* M: the round-2 domain size: model vertices near each marker's round-1 vertex.
* h: geodesic distance normalized by the mesh's maximum geodesic distance.
* g: geodesic signature, the mean of h from a vertex to all vertices.

The pipeline, one module per stage (:meth:`PGSEMatcher.match_prepared`):

1. prepare (:mod:`.markers`): clean and simplify Z, K markers, their geodesics and descriptors;
2. rounds (:mod:`.rounds`): the CRF (:class:`.potentials.CRFBatch`) solved by LBP (:mod:`.lbp`)
   over the L samples, then over each marker's M nearby vertices;
3. handedness (:mod:`.handedness`): polish, orientation search, turn search (or, with
   ``orientation="modes"``, the answer's images under the template's own modes);
4. dense (:mod:`.dense`): a model vertex for every data vertex, trilaterated from the markers;
5. refine (:mod:`.refine`): the dense map sharpened by ZoomOut in both meshes' spectra;
6. result (:mod:`.result`): everything on the caller's original vertex ids.
"""

from __future__ import annotations

import logging
import os
import time

import numpy as np
import torch
from torch import nn

from . import handedness
from .dense import labels_confidence, solution_labels
from .descriptors import Spectrum
from .errors import PGSEError
from .handedness import Context, HandednessSettings
from .handedness.chirality import best_chirality, map_chirality
from .handedness.fallback import isometry_fallback
from .handedness.modes import MODES_VERSION, find_modes, no_modes, symmetry_of
from .handedness.polish import polish_mesh
from .markers import DataPrep, prepare_data
from .mesh import Mesh, as_mesh
from .potentials import CRFBatch, UnaryTerms
from .refine import refine_dense
from .result import MatchResult, labels_on_original, make_result
from .rounds import Rounds, Solution
from .settings import SETTING_NAMES, MatcherSettings
from .template import Template, build_template
from .template_cache import read_state, template_path, write_state

logger = logging.getLogger(__name__)

__all__ = ["PGSEMatcher", "MatchResult", "DataPrep", "match"]


class PGSEMatcher(nn.Module):
    """Match data meshes to one template with PGSE.

    Build with :meth:`from_mesh` (computes the template's geodesics) or from the tensors of a
    previous build (:meth:`from_state_dict`, :meth:`load`, or the constructor). Calling the
    module matches one mesh or a list (:meth:`forward`).

    Buffers (the expensive state, saved in ``state_dict``):
        geodesics: ``(N_X, N_X)`` normalized all-pairs model geodesics.
        samples: ``(L,) int64`` round-1 model samples (working vertex ids).
        model_index: ``(N_X,) int64`` original model vertex id of each working vertex.
        model_vertices: ``(N_X, 3)`` working model vertex positions.
        model_faces: ``(F_X, 3) int64``.
        model_num_original: ``() int64`` vertex count of the template as given.
        model_holes_filled: ``() int64`` the number of the working template's holes closed for its
            geodesics and spectrum (:meth:`from_mesh` with ``fill_holes``; 0: none closed).
        modes: ``(n, N_X) int64`` the template's near-isometric self-maps (its mirror, its turn;
            n = 0 if it has none). Found by :meth:`ensure_modes` when a setting needs them
            (``orientation="modes"`` or ``"symmetry"``, or :attr:`symmetry` is read), once.
        modes_version: ``() int64`` the version of the modes' search
            (:data:`~pgse_torch.handedness.modes.MODES_VERSION`), -1 while they are not searched;
            other versions' modes are searched again when needed.
        spectrum_values, spectrum_vectors, spectrum_mass: ``(k,)``, ``(N_X + h, k)``, ``(N_X + h,)``
            float64 (h: one fill vertex per closed hole, last), the working template's
            Laplace-Beltrami eigenpairs
            (:func:`~pgse_torch.descriptors.unit_area_spectrum`: the WKS's and the refinement's
            basis); empty until first computed (:meth:`ensure_spectrum`), then kept with the
            template, so a process that loads it does not solve the eigenproblem again (the
            same bits: the eigensolver starts from a fixed vector).

    Settings: the keyword arguments, declared in :class:`~pgse_torch.settings.MatcherSettings`
    (``matcher.config``; each also an attribute, ``matcher.num_markers``); saved as the module's
    extra state.
    """

    geodesics: torch.Tensor
    samples: torch.Tensor
    model_index: torch.Tensor
    model_vertices: torch.Tensor
    model_faces: torch.Tensor
    model_num_original: torch.Tensor
    model_holes_filled: torch.Tensor
    modes: torch.Tensor
    spectrum_values: torch.Tensor
    spectrum_vectors: torch.Tensor
    spectrum_mass: torch.Tensor
    signature: torch.Tensor
    sample_geodesics: torch.Tensor

    def __init__(self, geodesics: torch.Tensor, samples: torch.Tensor, model_index: torch.Tensor,
                 model_vertices: torch.Tensor, model_faces: torch.Tensor, model_num_original: int | None = None,
                 modes: torch.Tensor | None = None, *, spectrum: Spectrum | None = None, holes_filled: int = 0,
                 config: MatcherSettings | None = None, **settings):
        super().__init__()
        geodesics = torch.as_tensor(geodesics)
        n = geodesics.shape[0]
        if geodesics.dim() != 2 or geodesics.shape[1] != n:
            raise ValueError(f"geodesics must be (N_X, N_X), got {tuple(geodesics.shape)}")
        samples = torch.as_tensor(samples, dtype=torch.int64)
        if samples.dim() != 1 or len(samples) < 2 or samples.min() < 0 or samples.max() >= n:
            raise ValueError(f"samples must be (L,) int64 in [0, {n}) with L >= 2, got shape {tuple(samples.shape)}")
        self.config = (config or MatcherSettings()).replace(**settings)
        self.register_buffer("geodesics", geodesics)
        self.register_buffer("samples", samples)
        self.register_buffer("model_index", torch.as_tensor(model_index, dtype=torch.int64))
        self.register_buffer("model_vertices", torch.as_tensor(model_vertices))
        self.register_buffer("model_faces", torch.as_tensor(model_faces, dtype=torch.int64))
        if model_num_original is None:
            model_num_original = int(self.model_index.max()) + 1
        self.register_buffer("model_num_original", torch.tensor(int(model_num_original), dtype=torch.int64))
        self.register_buffer("model_holes_filled", torch.tensor(int(holes_filled), dtype=torch.int64))
        self.register_buffer("spectrum_values", torch.empty(0, dtype=torch.float64))
        self.register_buffer("spectrum_vectors", torch.empty(n, 0, dtype=torch.float64))
        self.register_buffer("spectrum_mass", torch.empty(0, dtype=torch.float64))
        if spectrum is not None:
            self._set_spectrum(spectrum)
        self._build_derived()
        self.register_buffer("modes", no_modes(n))
        self.register_buffer("modes_version", torch.tensor(NOT_SEARCHED, dtype=torch.int64))
        if modes is not None:
            modes = torch.as_tensor(modes, dtype=torch.int64)
            if modes.dim() != 2 or modes.shape[1] != n or (modes.numel() and (modes.min() < 0 or modes.max() >= n)):
                raise ValueError(f"modes must be (n, {n}) int64 vertex ids, got shape {tuple(modes.shape)}")
            self.modes = modes
            self.modes_version.fill_(MODES_VERSION)
        elif self.config.orientation in MODE_USERS:
            self.ensure_modes()

    def _set_spectrum(self, spectrum: Spectrum) -> None:
        n = self.geodesics.shape[0] + int(self.model_holes_filled)
        values, vectors, mass = (torch.as_tensor(np.asarray(x), dtype=torch.float64)
                                 for x in (spectrum.values, spectrum.vectors, spectrum.mass))
        if values.dim() != 1 or vectors.shape != (n, len(values)) or mass.shape != (n,):
            raise ValueError(f"spectrum must be (k,), ({n}, k), ({n},), got {tuple(values.shape)}, "
                             f"{tuple(vectors.shape)}, {tuple(mass.shape)}")
        self.spectrum_values, self.spectrum_vectors, self.spectrum_mass = values, vectors, mass

    def _stored_spectrum(self) -> Spectrum | None:
        if self.spectrum_values.numel() == 0:
            return None
        return Spectrum(self.spectrum_values.numpy(), self.spectrum_vectors.numpy(), self.spectrum_mass.numpy())

    def ensure_spectrum(self) -> Spectrum:
        """The template's eigenpairs at its own vertices, computed now if they are not stored (about
        0.3 s at 3,000 vertices, once), and stored in the buffers (those of the filled mesh where
        holes were closed)."""
        if self.spectrum_values.numel() == 0:
            self._set_spectrum(self.template.full_spectrum())
        return self.template.spectrum()

    @property
    def modes_searched(self) -> bool:
        """Whether :attr:`modes` come from this version's search (else they are searched when needed)."""
        return int(self.modes_version) == MODES_VERSION

    # ------------------------------------------------------------------ state

    def _build_derived(self):
        g = self.geodesics
        self.register_buffer("signature", g.mean(dim=1), persistent=False)
        self.register_buffer("sample_geodesics", g[self.samples][:, self.samples].contiguous(), persistent=False)
        self._template = None
        self._symmetry = None

    @property
    def template(self) -> Template:
        """The model side as the stages read it (rebuilt if the buffers were replaced)."""
        t = self._template
        if t is None or t.geodesics is not self.geodesics or t.samples is not self.samples:
            t = self._template = Template(self.geodesics, self.samples, self.signature, self.sample_geodesics,
                                          self.model_vertices, self.model_faces, self._stored_spectrum(),
                                          int(self.model_holes_filled), self.config.hole_fill)
        return t

    @property
    def symmetry(self) -> torch.Tensor:
        """``(N_X,) int64`` the template's left/right symmetry among its modes, or empty
        (:func:`~pgse_torch.handedness.modes.symmetry_of`)."""
        self.ensure_modes()
        if self._symmetry is None or self._symmetry[0] is not self.modes:
            self._symmetry = (self.modes, symmetry_of(self.template, self.modes, HandednessSettings()))
        return self._symmetry[1]

    @property
    def num_model_samples(self) -> int:
        return int(self.samples.shape[0])

    @property
    def num_model_vertices(self) -> int:
        return int(self.geodesics.shape[0])

    def settings(self) -> dict:
        """The settings as a dict (:class:`~pgse_torch.settings.MatcherSettings`)."""
        return self.config.as_dict()

    def get_extra_state(self):
        return self.settings()

    def set_extra_state(self, state):
        self.config = self.config.replace(**{k: v for k, v in state.items() if k in SETTING_NAMES})

    def _load_from_state_dict(self, state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs):
        key = prefix + "modes"
        if key in state_dict and state_dict[key].shape != self.modes.shape:  # their number varies
            self.modes = torch.empty_like(state_dict[key])
        spectrum = [prefix + k for k in SPECTRUM_KEYS]
        for k in spectrum:  # their size varies (empty while not computed)
            if k in state_dict and state_dict[k].shape != getattr(self, k[len(prefix):]).shape:
                setattr(self, k[len(prefix):], torch.empty_like(state_dict[k]))
        super()._load_from_state_dict(state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs)
        self._build_derived()
        if prefix + "symmetry" in unexpected_keys:  # the symmetry buffer of older versions: now a mode
            unexpected_keys.remove(prefix + "symmetry")
        version = prefix + "modes_version"
        for k in (key, version, *spectrum, prefix + "model_holes_filled"):  # written before these buffers existed
            if k in missing_keys:
                missing_keys.remove(k)
        if any(k not in state_dict for k in spectrum):
            self.spectrum_values = torch.empty(0, dtype=torch.float64)
            self.spectrum_vectors = torch.empty(self.num_model_vertices, 0, dtype=torch.float64)
            self.spectrum_mass = torch.empty(0, dtype=torch.float64)
            self._template = None
        if int(state_dict.get(version, NOT_SEARCHED)) != MODES_VERSION or key not in state_dict:
            # from before the modes, not searched, or from another version of their search
            self.modes = no_modes(self.num_model_vertices)
            self.modes_version = torch.tensor(NOT_SEARCHED, dtype=torch.int64)
            if self.config.orientation in MODE_USERS:
                self.ensure_modes()

    @classmethod
    def from_state_dict(cls, state_dict: dict, **overrides) -> "PGSEMatcher":
        """Rebuild a matcher from ``state_dict()`` without recomputing anything."""
        settings = dict(state_dict.get("_extra_state", {}))
        settings.update(overrides)
        return cls(
            state_dict["geodesics"], state_dict["samples"], state_dict["model_index"], state_dict["model_vertices"],
            state_dict["model_faces"], int(state_dict["model_num_original"]), current_modes(state_dict),
            spectrum=stored_spectrum(state_dict), holes_filled=int(state_dict.get("model_holes_filled", 0)), **settings,
        )

    def save(self, path) -> None:
        """Write the state dict (tensors and settings) to ``path`` (atomically)."""
        write_state(self.state_dict(), path)

    @classmethod
    def load(cls, path, **overrides) -> "PGSEMatcher":
        """Read a matcher written by :meth:`save` (``torch.load(weights_only=True)``)."""
        state = torch.load(os.fspath(path), map_location="cpu", weights_only=True)
        return cls.from_state_dict(state, **overrides)

    def __reduce__(self):  # cheap pickling into DataLoader workers: tensors + settings only
        return (_rebuild_matcher, (self.state_dict(),))

    def extra_repr(self) -> str:
        s = self.settings()
        return (f"N_X={self.num_model_vertices}, L={self.num_model_samples}, K={s['num_markers']}, "
                + ", ".join(f"{k}={s[k]!r}" for k in SETTING_NAMES if k != "num_markers"))

    # ------------------------------------------------------------------ build

    @classmethod
    def from_mesh(cls, model, *, num_model_samples: int = 150, model_target_vertices: int | None = 3000,
                  template_backend: str = "exact", template_seed: int = 0, cache_dir=None, progress: bool = False,
                  workers: int | None = None, dtype: torch.dtype = torch.float32, **settings) -> "PGSEMatcher":
        """Precompute the template (model mesh X) and build a matcher.

        Args:
            model: a :class:`Mesh`, path, trimesh or ``(vertices, faces)``.
            num_model_samples: L, round-1 model samples (paper 150).
            model_target_vertices: simplify the template to this many vertices (None: keep).
            template_backend: geodesic backend for the template's all-pairs distances.
            template_seed: farthest-point start on the template.
            cache_dir: if given, reuse/write the template tensors there, keyed by mesh
                content and these settings (:mod:`pgse_torch.template_cache`).
            progress: tqdm bar over the template's geodesic sources.
            workers: processes for the template's geodesics (default: CPU count).
            dtype: buffer dtype (geodesics are computed in float64).
            **settings: matcher settings (:class:`~pgse_torch.settings.MatcherSettings`). With
                ``fill_holes`` the template's holes are closed for its geodesics and spectrum too
                (:func:`~pgse_torch.template.build_template`), so both sides are alike.
        """
        mesh = as_mesh(model)
        config = (settings.get("config") or MatcherSettings()).replace(
            **{k: v for k, v in settings.items() if k != "config"})
        fill, method = config.fill_holes, config.hole_fill
        key = None
        if cache_dir is not None:
            key = template_path(cache_dir, mesh.content_hash(), num_model_samples, model_target_vertices,
                                template_backend, template_seed, dtype, fill_holes=fill, fill_method=method)
            state = read_state(key)
            if state is not None:
                matcher = cls.from_state_dict(state, **settings)
                missing_spectrum = stored_spectrum(state) is None
                if missing_spectrum:
                    matcher.ensure_spectrum()
                if missing_spectrum or (current_modes(state) is None and matcher.modes_searched):
                    matcher.save(key)  # written without what this matcher computed: add it
                return matcher
        t = build_template(mesh, num_model_samples, model_target_vertices, template_backend, template_seed,
                           progress=progress, workers=workers, dtype=dtype, fill_holes=fill, fill_method=method)
        matcher = cls(t.geodesics, t.samples, t.model_index, t.model_vertices, t.model_faces, t.model_num_original,
                      holes_filled=t.holes_filled, **settings)
        matcher.template_time = t.seconds
        matcher.ensure_spectrum()
        if key is not None:
            os.makedirs(os.fspath(cache_dir), exist_ok=True)
            matcher.save(key)
        return matcher

    # ------------------------------------------------------------------ stages

    def unary_terms(self) -> UnaryTerms:
        """The model side of the unary with this matcher's settings."""
        c = self.config
        return UnaryTerms(self.signature, self.template.wks() if c.descriptor == "wks" else None,
                          c.sigma_k, c.sigma_d, c.descriptor_cap)

    def rounds(self) -> Rounds:
        """The two LBP rounds on this template with this matcher's settings."""
        c = self.config
        return Rounds(self.template, c.lbp_kwargs(), c.refine, c.radius_factor, c.max_domain)

    def handedness_context(self) -> Context:
        settings = HandednessSettings.from_matcher(self.config)
        if settings.mode not in MODE_USERS:
            return self._context(settings, torch.empty(0, dtype=torch.int64), self.modes)
        self.ensure_modes()
        symmetry = self.symmetry if settings.mode == "symmetry" else torch.empty(0, dtype=torch.int64)
        return self._context(settings, symmetry, self.modes)

    def _context(self, settings: HandednessSettings, symmetry: torch.Tensor, modes: torch.Tensor) -> Context:
        refinement = self.config.zoomout or MatcherSettings().zoomout  # isometry decides on refined maps
        return Context(self.template, self.rounds(), settings, symmetry, modes, self.config.dense_tau, refinement)

    def crf_batch(self, preps: list[DataPrep]) -> CRFBatch:
        """The CRF of prepared data meshes against this template (their geodesics in :meth:`in_units`)."""
        c = self.config
        return CRFBatch.from_preps([self.in_units(p) for p in preps], self.unary_terms(), self.geodesics,
                                   c.sigma_ratio, c.sigma_floor)

    def in_units(self, prep: DataPrep) -> DataPrep:
        """``prep`` with its geodesics in the unit this matcher compares with its template's
        (``geodesic_units``): its own (the preparation as made, bit for bit) or, with "area", a
        copy scaled to the template's area. Any preparation of the data mesh will do: one another
        matcher scaled is taken back to its own first."""
        if self.config.geodesic_units == "diameter":
            return prep.in_units((prep.own or prep).unit)
        if not np.isfinite(prep.area):
            raise ValueError(f"{prep.name}: geodesic_units='area' needs the area of the data mesh, "
                             "but the DataPrep has none (made by hand, not by prepare_data)")
        return prep.in_units(float(np.sqrt(prep.area)) * self.template.unit_ratio())

    @torch.no_grad()
    def find_modes(self) -> torch.Tensor:
        """The template's near-isometric self-maps (:func:`pgse_torch.handedness.modes.find_modes`)."""
        ctx = self._context(HandednessSettings.from_matcher(self.config), torch.empty(0, dtype=torch.int64),
                            no_modes(self.num_model_vertices))  # the search needs no modes of its own
        return find_modes(ctx, self.unary_terms(), self.config.sigma_ratio, self.config.sigma_floor)

    def ensure_modes(self) -> torch.Tensor:
        """The template's modes, searched now if they have not been (a few seconds, once)."""
        if not self.modes_searched:
            self.modes = self.find_modes()
            self.modes_version = torch.tensor(MODES_VERSION, dtype=torch.int64)
        return self.modes

    def prepare(self, data, name: str | None = None) -> DataPrep:
        """Clean/simplify a data mesh, sample K markers and compute their geodesics (stage 1)."""
        c = self.config
        return prepare_data(as_mesh(data, name), c.num_markers, c.target_vertices, c.geodesic_backend, c.seed,
                            c.descriptor, spectrum=bool(c.dense and c.zoomout) or c.orientation in ("isometry", "hybrid"),
                            workers=min(torch.get_num_threads(), os.cpu_count() or 1), fill_holes=c.fill_holes,
                            fill_method=c.hole_fill)

    # ------------------------------------------------------------------ inference

    def forward(self, data, errors: str = "raise"):
        """Match one data mesh (returns a :class:`MatchResult`) or a list (returns a list).

        Args:
            data: a mesh (Mesh, path, trimesh, (vertices, faces)), a :class:`DataPrep`, or a list of them.
            errors: for a list: "raise" re-raises the first bad mesh's error; "return"
                puts the exception in that mesh's place and matches the others.
        """
        single = not isinstance(data, (list, tuple)) or (
            isinstance(data, tuple) and len(data) == 2 and not isinstance(data[0], (Mesh, DataPrep, str, os.PathLike))
        )
        items = [data] if single else list(data)
        preps: list = []
        for item in items:
            try:
                preps.append(item if isinstance(item, DataPrep) else self.prepare(item))
            except PGSEError as exc:
                if errors == "raise" or single:
                    raise
                logger.warning("%s", exc)
                preps.append(exc)
        good = [p for p in preps if isinstance(p, DataPrep)]
        results = iter(self.match_prepared(good) if good else [])
        out = [p if isinstance(p, Exception) else next(results) for p in preps]
        return out[0] if single else out

    @torch.no_grad()
    def match_prepared(self, preps: list[DataPrep]) -> list[MatchResult]:
        """Stages 2-5 on a batch of prepared data meshes: rounds, handedness, dense, result."""
        K = self.config.num_markers
        for p in preps:
            if len(p.markers) != K:
                raise ValueError(f"{p.name}: prepared with {len(p.markers)} markers, matcher expects {K}")
        preps = [self.in_units(p) for p in preps]
        batch = self.crf_batch(preps)
        ctx = self.handedness_context()
        t0 = time.perf_counter()
        sol = ctx.rounds.solve(batch)
        polished = [polish_mesh(ctx, sol, i, p, batch) for i, p in enumerate(preps)]
        first = Solution(sol.v1.clone(), sol.v2.clone(), sol.conf.clone(), sol.r1, sol.r2)
        t1 = time.perf_counter()
        scores, infos, decided = handedness.decide(ctx, sol, batch, preps)
        c = self.config
        if c.isometry_fallback and c.orientation == "search" and c.dense and c.zoomout:
            isometry_fallback(ctx, sol, first, batch, preps, scores, infos, decided, self.ensure_modes)
        t2 = time.perf_counter()
        model_index = self.model_index.numpy()
        # the decision's own refined map of the answer, where it made one (ctx.refinement is stage 5's
        # schedule whenever stage 5 refines)
        dense = [self.dense_map(p, sol.v2[i], scores[i], decided[i].labels if decided[i] is not None else None)
                 if self.config.dense else ((None, None), {}, 0.0) for i, p in enumerate(preps)]
        t3 = time.perf_counter()
        B = len(preps)
        out = []
        for i, p in enumerate(preps):
            info = {**self._solution_info(p, sol, i), "polish_moves": int(polished[i]), **infos[i], **dense[i][1],
                    "orientation_markers": float(scores[i])}
            if "chirality" in info:
                info["chirality_best"] = best_chirality(info)
            timings = {**p.timings, "lbp": (t1 - t0) / B, "orientation": (t2 - t1) / B,
                       "dense": (t3 - t2) / B - dense[i][2], "refine": dense[i][2]}
            # the flag's score: the refined map's where stage 5 refined (it separates mirrored answers
            # from right ones better than the markers' own, BENCHMARKS.md), else the answer's
            orientation = dense[i][1].get("refined_orientation", scores[i])
            out.append(make_result(p, model_index, sol.v1[i], sol.v2[i], sol.conf[i], orientation, info, timings,
                                   dense[i][0]))
        if c.units_check and c.dense:
            self._check_units(preps, out)
        return out

    def _check_units(self, preps: list[DataPrep], results: list[MatchResult]) -> None:
        """``units_check``: each answer compared with the match in the other geodesic unit
        (:class:`~pgse_torch.crosscheck.UnitsCheck`), its disagreement and flag in the info
        (``units``, ``units_disagreement``, ``units_flagged``; ``result.flagged``)."""
        from .crosscheck import UnitsCheck

        key = (self.geodesics.data_ptr(), self.modes.data_ptr(), tuple(self.settings().items()))
        check = getattr(self, "_units_check", None)
        if check is None or check[0] != key:  # built once, again only where the tensors or settings changed
            check = self._units_check = (key, UnitsCheck(self))
        check = check[1]
        for p, r in zip(preps, results):
            t0 = time.perf_counter()
            op = check(p, r)
            r.info.update(units=op.units, units_disagreement=round(op.disagreement, 5), units_flagged=op.flagged)
            r.timings["units_check"] = time.perf_counter() - t0

    def dense_map(self, prep: DataPrep, v: torch.Tensor, orientation: float, refined: torch.Tensor | None = None):
        """Stage 5: the dense map of the solution ``v (K,)`` (trilaterated, then refined by ZoomOut
        unless ``zoomout=()``; ``refined``: that ZoomOut's result where the handedness decision made
        it), on original ids: ``((labels, confidence), info, seconds of the refinement)``."""
        c = self.config
        fields = torch.from_numpy(prep.fields)
        labels = conf = None
        if not (c.zoomout and refined is not None):  # else needed only where the guard refuses the refined map
            labels, conf = solution_labels(fields, self.geodesics, v, c.dense_tau)
        info: dict = {"refinement": "off"}
        t0 = time.perf_counter()
        if c.zoomout:
            if prep.spectrum is None:
                raise ValueError(f"{prep.name}: the refinement needs the mesh's spectrum, but the DataPrep has none "
                                 "(prepared with zoomout=() and descriptor='none')")
            r = refine_dense(prep, self.template, labels, c.zoomout, orientation, refined)
            info = {"refinement": "zoomout" if r.taken else "kept: refined map scores mirrored",
                    "refined_orientation": r.orientation}
            if r.taken:
                labels = r.labels
                conf = labels_confidence(fields, self.geodesics[v], labels, c.dense_tau)
            elif labels is None:
                labels, conf = solution_labels(fields, self.geodesics, v, c.dense_tau)
        info["chirality"] = round(map_chirality(prep, self.template, labels), 5)
        return labels_on_original(prep, self.model_index.numpy(), labels, conf), info, time.perf_counter() - t0

    def _solution_info(self, prep: DataPrep, sol, i: int) -> dict:
        """Sizes, LBP iterations and convergence, repairs: the info entries of mesh ``i``."""
        r1, r2 = sol.r1, sol.r2
        return {
            "data_vertices": prep.prepared.num_original,
            "data_working_vertices": prep.prepared.num_vertices,
            "model_working_vertices": self.num_model_vertices,
            "K": self.config.num_markers,
            "L": self.num_model_samples,
            "round1_iterations": int(r1.iterations[i]),
            "round1_converged": bool(r1.converged[i]),
            "round2_iterations": int(r2.iterations[i]) if r2 is not None else 0,
            "round2_converged": bool(r2.converged[i]) if r2 is not None else True,
            "round2_domain": int(sol.domains.shape[2]) if sol.domains is not None else 0,
            "lbp_chunk": r1.chunk_size,
            "lbp_work_bytes": max(r1.work_bytes, r2.work_bytes if r2 is not None else 0),
            "repairs": list(prep.prepared.repairs),
            "template_modes": int(self.modes.shape[0]) if self.modes_searched else None,
        }


def _setting_property(name: str) -> property:
    def get(self):
        return getattr(self.config, name)

    def set(self, value):
        self.config = self.config.replace(**{name: value})
    return property(get, set, doc=f"The ``{name}`` setting (:class:`~pgse_torch.settings.MatcherSettings`).")


for _name in SETTING_NAMES:
    setattr(PGSEMatcher, _name, _setting_property(_name))


#: orientation settings that use the template's modes
MODE_USERS = ("hybrid", "isometry", "modes", "symmetry")
#: ``modes_version`` of a template whose modes were not searched
NOT_SEARCHED = -1
#: the buffers of the template's stored spectrum
SPECTRUM_KEYS = ("spectrum_values", "spectrum_vectors", "spectrum_mass")


def stored_spectrum(state: dict) -> Spectrum | None:
    """The template spectrum stored in a state dict, or None (not computed, or written before it was kept)."""
    if any(k not in state for k in SPECTRUM_KEYS) or state["spectrum_values"].numel() == 0:
        return None
    return Spectrum(*(state[k].numpy() for k in SPECTRUM_KEYS))


def current_modes(state: dict):
    """The modes stored in a state dict if they come from this version of their search, else None."""
    if "modes" in state and int(state.get("modes_version", -1)) == MODES_VERSION:
        return state["modes"]
    return None


def _rebuild_matcher(state):
    return PGSEMatcher.from_state_dict(state)


def match(model, data, **kwargs) -> MatchResult:
    """One-off PGSE match of ``data`` (Z) to ``model`` (X); same as building a matcher and calling it.

    Keyword arguments go to :meth:`PGSEMatcher.from_mesh`.
    """
    return PGSEMatcher.from_mesh(model, **kwargs)(data)
