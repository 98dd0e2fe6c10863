"""The ``pgse`` command line.

``pgse match MODEL DATA -o result.npz``, ``pgse label --template T --input DIR --output DIR``
and ``pgse demo``. Exit codes: 0 on
success, 2 on bad input (one line on stderr), 1 on any other failure.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

__all__ = ["main", "build_parser"]


def _peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _add_matcher_options(p: argparse.ArgumentParser, markers: int = 100, samples: int = 150):
    p.add_argument("--markers", "-k", type=int, default=markers, help="K, markers on the data mesh (default %(default)s)")
    p.add_argument("--samples", "-l", type=int, default=samples, help="L, round-1 model samples (default %(default)s)")
    p.add_argument("--max-memory", default="1GB", help="LBP working-memory budget, e.g. 512MB (default %(default)s)")
    p.add_argument("--target-vertices", type=int, default=3000,
                   help="simplify meshes with more vertices to this count; 0 keeps them (default %(default)s)")
    p.add_argument("--geodesics", choices=["exact", "dijkstra"], default="exact", help="geodesic backend (default %(default)s)")
    p.add_argument("--kernel", choices=["auto", "native", "compiled", "eager"], default="auto", help="LBP kernel (default %(default)s)")
    p.add_argument("--orientation", choices=["hybrid", "search", "isometry", "modes", "symmetry", "report"], default="hybrid",
                   help="handedness: hybrid (the isometry decision, the search where its answer is not clear); "
                        "search (again when mirrored, then the turn search); isometry (experimental: "
                        "the answer's images under the template's own mirror and turn, judged on their refined maps); "
                        "modes (the same images judged by curvature; about 1.6x faster, less accurate on SCAPE); "
                        "symmetry (the search plus the template's mirror); or report only (default %(default)s)")
    p.add_argument("--turn-search", action=argparse.BooleanOptionalAction, default=True,
                   help="judge the candidates that keep the orientation (the answer and its turn) by surface curvature "
                        "(default on; off, a turned answer stays)")
    p.add_argument("--isometry-fallback", action=argparse.BooleanOptionalAction, default=True,
                   help="with --orientation search: an answer whose refined map scores mirrored is decided again by "
                        "the isometry decision (default on)")
    p.add_argument("--judge-vertices", type=int, default=0,
                   help="faster, an option: the isometry decision judges its candidates on this many vertices of each "
                        "mesh and refines only the one it takes (0: every candidate on the whole meshes, the default)")
    p.add_argument("--polish-twin", action="store_true",
                   help="polish a twin that the isometry decision takes over the first answer (an option under study)")
    p.add_argument("--twin-judge", choices=["residual", "curvature", "trimmed", "median", "rigid"], default="residual",
                   help="what the isometry decision picks among the twins that keep the orientation by: the refined "
                        "map's spectral residual (default), how well it carries the surface curvature, or the residual without the "
                        "10%% of vertices farthest off (holes' rims), or its median on meshes with holes (options under study)")
    p.add_argument("--turn-judge", choices=["curvature", "rigid"], default="curvature",
                   help="what the turn search judges its orientation-keeping candidates by: the curvature their dense maps "
                        "carry over (default) or their patches' misfit to a proper rotation (an option under study)")
    p.add_argument("--fast", action="store_true",
                   help="the fast mode (pgse_torch.FAST): --geodesics dijkstra for the data (the template stays exact), "
                        "--judge-vertices 1000, one polish pass, ZoomOut in steps of 8; under 2 s per 3,000-vertex pair, "
                        "more mirrored answers (README, Cost)")
    p.add_argument("--fill-holes", action=argparse.BooleanOptionalAction, default=True,
                   help="compute the geodesics and spectrum of the data and of the template with their holes closed "
                        "(labels stay on the mesh's own vertices; closed meshes are untouched; default on)")
    p.add_argument("--hole-fill", choices=["fan", "faired"], default="fan",
                   help="how --fill-holes closes a hole: a fan around its centroid (default) or a patch sampled like "
                        "the mesh around it and faired (an option under study)")
    p.add_argument("--geodesic-units", choices=["diameter", "area"], default="diameter",
                   help="the unit of the data's geodesics: its own diameter (default, the paper's) or scaled to the "
                        "template's area (an option)")
    p.add_argument("--turn-check", action=argparse.BooleanOptionalAction, default=True,
                   help="count a candidate whose refined map reverses the orientation at the template's extremities as turned "
                        "in the handedness decision (default on; --no-turn-check: the whole-body criteria alone)")
    p.add_argument("--units-check", action="store_true",
                   help="also match in the other geodesic unit and flag the answer where the two disagree (a second "
                        "opinion without a second template, about 2/3 of a match more; the labels stay this unit's)")
    p.add_argument("--descriptor", choices=["wks", "none"], default="wks",
                   help="local shape descriptor in the unary: wave kernel signature, or none (the paper's unary; default %(default)s)")
    p.add_argument("--refine", action=argparse.BooleanOptionalAction, default=True,
                   help="sharpen the dense labels by ZoomOut in both meshes' Laplace-Beltrami spectra (default on)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache-dir", default=None,
                   help="template cache folder (default: $PGSE_CACHE_DIR, else ~/.cache/pgse_torch)")
    p.add_argument("--no-cache", action="store_true", help="build the template afresh and do not store it")
    p.add_argument("-v", "--verbose", action="store_true")


def _matcher_kwargs(args) -> dict:
    from .settings import FAST

    target = args.target_vertices or None
    kw = dict(
        num_model_samples=args.samples, model_target_vertices=target, template_backend=args.geodesics,
        num_markers=args.markers, target_vertices=target, max_memory=args.max_memory,
        geodesic_backend=args.geodesics, kernel=args.kernel, seed=args.seed, orientation=args.orientation,
        descriptor=args.descriptor, turn_search=args.turn_search, isometry_fallback=args.isometry_fallback,
        judge_vertices=args.judge_vertices, twin_judge=args.twin_judge, polish_twin=args.polish_twin,
        turn_judge=args.turn_judge, hole_fill=args.hole_fill, geodesic_units=args.geodesic_units,
        units_check=args.units_check, turn_check=args.turn_check, fill_holes=args.fill_holes, **({} if args.refine else {"zoomout": ()}),
    )
    if args.fast:  # the data side only: the template keeps --geodesics (exact by default)
        kw.update({k: v for k, v in FAST.items() if args.refine or k != "zoomout"})
    return kw


def _cache_dir(args):
    """The template cache folder of a command: --cache-dir, else the user's cache folder; None with --no-cache."""
    if args.no_cache:
        return None
    if args.cache_dir:
        return args.cache_dir
    from .template_cache import default_cache_dir

    return str(default_cache_dir())


def _summary(result, template_s: float, total_s: float) -> str:
    from .handedness.chirality import chirality_flagged
    from .result import is_flagged

    t = result.timings
    i = result.info
    lines = [
        f"data {result.name}: {i['data_vertices']} vertices ({i['data_working_vertices']} used), "
        f"model {i['model_working_vertices']} vertices used, K={i['K']} markers, L={i['L']} samples",
        f"time: template {template_s:.2f}s, prepare {t['prepare']:.2f}s, geodesics {t['geodesics']:.2f}s, "
        f"LBP {t['lbp']:.2f}s (round 1 {i['round1_iterations']} sweeps, round 2 {i['round2_iterations']} sweeps), "
        f"descriptor {t.get('descriptor', 0.0):.2f}s, "
        f"handedness{' (turn search)' if i.get('turn_searched') else ''} {t['orientation']:.2f}s"
        f"{' (uncertain: searched again)' if i.get('orientation_searched') else ''}, "
        f"dense {t['dense']:.2f}s, refine {t.get('refine', 0.0):.2f}s, total {total_s:.2f}s",
        f"memory: peak RSS {_peak_rss_mb():.0f} MB, LBP working set {i['lbp_work_bytes'] / 2**20:.0f} MB",
        f"mean confidence {float(result.confidence.mean()):.3f}, orientation score {result.orientation:.2f} "
        "(1: orientation kept, 0: mirrored)" + (" FLAGGED: the labels may be mirrored, check them"
                                                if is_flagged(result.orientation) else ""),
    ]
    if "chirality" in i:
        lines.append(f"orientation at the template's extremities {i['chirality']:.2f} (1: kept, -1: reversed, as a turned "
                     f"answer's; the best candidate's {i.get('chirality_best', float('nan')):.2f})"
                     + (" FLAGGED: the labels may be turned, check them" if chirality_flagged(i) else ""))
    if "handedness_candidates" in i:
        n = i["handedness_candidates"] - 1
        lines.append(f"handedness: the answer and its images under the template's {n} modes; "
                     + (f"took image {i['handedness_choice']}" if i["handedness_switched"] else "kept the answer")
                     + (" (an image was taken, then undone: its polish mirrored it)" if i.get("handedness_reverted") else ""))
    if i.get("turn_searched"):
        lines.append(f"turn search: {i['turn_candidates']} candidates, {'switched' if i['turn_switched'] else 'kept'}; "
                     f"curvature ratio of the best other basin {i['turn_ratio']:.2f} (above 1: the answer fits better; "
                     "near 1: front/back uncertain)")
    return "\n".join(lines)


def _cmd_match(args) -> int:
    import numpy as np

    from .matcher import PGSEMatcher
    from .mesh import as_mesh

    t0 = time.perf_counter()
    kw = _matcher_kwargs(args)
    matcher = PGSEMatcher.from_mesh(as_mesh(args.model), cache_dir=_cache_dir(args), progress=sys.stderr.isatty(), **kw)
    t1 = time.perf_counter()
    arrays, opinion = {}, None
    if args.hub:
        from .hub import HubCheck

        hubs = [PGSEMatcher.from_mesh(as_mesh(h), cache_dir=_cache_dir(args), progress=sys.stderr.isatty(), **kw)
                for h in args.hub]
        result, opinion = HubCheck(matcher, *hubs, ask=args.hub_ask).match(args.data)
        arrays = opinion.outputs(result)
        arrays["dense"], arrays["dense_confidence"] = arrays.pop("labels"), arrays.pop("confidence")
    else:
        result = matcher(as_mesh(args.data))
    t2 = time.perf_counter()
    out = args.output
    tmp = out + ".tmp.npz"
    np.savez(tmp, **{**result.to_npz_dict(), **arrays})
    import os

    os.replace(tmp, out)
    print(_summary(result, t1 - t0, t2 - t0))
    if "units_disagreement" in result.info:
        print(f"{result.info['units']} units: disagreement {result.info['units_disagreement']:.3f}"
              + (" FLAGGED: the two units' answers disagree, one is wrong; check the labels"
                 if result.info["units_flagged"] else ""))
    if opinion is not None:
        print(f"hub {args.hub[0]}: disagreement {opinion.disagreement:.3f}, verdict {opinion.verdict}"
              + (" FLAGGED: the routes disagree, one is wrong; check the labels" if opinion.flagged else "")
              + (" (the labels are the hubs', which outvoted the direct answer)" if opinion.corrected else ""))
    print(f"wrote {out}")
    return 0


def _cmd_demo(args) -> int:
    import numpy as np

    from .geodesics import GeodesicSolver
    from .matcher import PGSEMatcher
    from .metrics import geodesic_errors
    from .synthetic import bend, ground_truth, hand

    model, rest_x = hand(0.1, name="hand-model")
    data0, rest_z = hand(0.075, jitter=0.3, seed=1, name="hand-data")
    data = bend(data0, rest_z, name="hand-data-curled")
    print(f"demo: a flat hand ({model.num_vertices} vertices) as the model, the same hand re-triangulated "
          f"({data.num_vertices} vertices) with its fingers and thumb curled (an isometry) as the data")
    t0 = time.perf_counter()
    matcher = PGSEMatcher.from_mesh(model, num_model_samples=args.samples, num_markers=args.markers, kernel=args.kernel)
    t1 = time.perf_counter()
    result = matcher(data)
    t2 = time.perf_counter()
    truth = ground_truth(rest_z, rest_x)[result.markers]
    err = geodesic_errors(GeodesicSolver(model.vertices, model.faces), result.model_vertices, truth)
    print(_summary(result, t1 - t0, t2 - t0))
    print(f"geodesic error at the {len(err)} markers (/ sqrt(area)): mean {err.mean():.4f}, "
          f"max {err.max():.4f}, {100 * np.mean(err < 0.05):.0f}% under 0.05")
    if args.output:
        np.savez(args.output, **result.to_npz_dict(), truth=truth)
        print(f"wrote {args.output}")
    if args.picture:
        from .viz import render_pair

        render_pair(args.picture, model.vertices, model.faces, data.vertices, data.faces, result.dense,
                    model_markers=result.model_vertices, data_markers=result.markers, views=(0.0, 60.0))
        print(f"wrote {args.picture} (top: model, bottom: data; corresponding regions share a colour, dots: markers)")
    return 0


def _cmd_label(args) -> int:
    from .handedness.chirality import CHIRALITY_FLAG, CHIRALITY_GAP
    from .labels import label_dataset
    from .result import MIRRORED_FLAG

    kw = _matcher_kwargs(args)
    tk = {k: kw.pop(k) for k in ("num_model_samples", "model_target_vertices", "template_backend")}
    summary = label_dataset(args.template, args.input, args.output, workers=args.workers, vts=args.vts,
                            progress=not args.no_progress, matcher_kwargs={**tk, **kw, "cache_dir": _cache_dir(args)},
                            backend=args.backend, ray_address=args.ray_address, hub=args.hub, hub_ask=args.hub_ask)
    hubs = len(args.hub or [])
    print(f"done {summary['done']}, skipped {summary['skipped']}, failed {summary['failed']}, "
          f"flagged {len(summary['flagged'])}" + (f", corrected {len(summary['corrected'])}" if hubs > 1 else "")
          + f", {summary['time_s']:.1f}s; manifest {summary['manifest']}")
    for src, why in summary["failures"]:
        print(f"failed: {src}: {why}")
    several = {"needed": "not every hub asked agrees", "all": "not every hub agrees",
               "majority": "not every hub asked by the vote, or most hubs, agree"}[args.hub_ask]
    why = (f"orientation score under {MIRRORED_FLAG}, or at the extremities under {CHIRALITY_FLAG} or more than "
           f"{CHIRALITY_GAP} under another candidate's"
           + (" or the other geodesic unit's answer disagrees"
                 if args.units_check else "") + (
        "" if not hubs else " or the hub disagrees" if hubs == 1 else f" or {several} with the labels"))
    for src in summary["corrected"]:
        print(f"corrected (two hubs agreed against the direct answer: the labels are theirs, the direct ones "
              f"kept as direct_labels): {src}")
    for src in summary["flagged"]:
        print(f"flagged ({why}: the labels may be mirrored or turned, check them): {src}")
    return 0


def _cmd_render(args) -> int:
    import numpy as np

    from .errors import PGSEError
    from .mesh import as_mesh
    from .viz import export_colored, render_pair

    model, data = as_mesh(args.model), as_mesh(args.data)
    try:
        res = np.load(args.result)
        dense, markers, images = res["dense"], res["markers"], res["model_vertices"]
    except (OSError, KeyError, ValueError) as exc:
        raise PGSEError(f"{args.result}: not a match result with dense labels ({exc}); write one with pgse match") from exc
    if len(dense) != data.num_vertices or dense.max() >= model.num_vertices:
        raise PGSEError(f"{args.result}: labels do not fit {args.data} ({len(dense)} labels, {data.num_vertices} vertices) "
                        f"and {args.model} ({model.num_vertices} vertices)")
    render_pair(args.output, model.vertices, model.faces, data.vertices, data.faces, dense, model_markers=images,
                data_markers=markers, size=args.size)
    print(f"wrote {args.output}")
    if args.ply:
        for p in export_colored(args.ply, Path(args.data).stem, model.vertices, model.faces, data.vertices, data.faces, dense):
            print(f"wrote {p}")
    return 0


def _add_hub_ask(p: argparse.ArgumentParser) -> None:
    from .hub import ASK

    p.add_argument("--hub-ask", choices=ASK, default="needed",
                   help="needed: later hubs asked only where the routes so far disagree; majority: also until most "
                        "hubs agree with the labels, flagged also where they do not (a flag for what the first hub gets "
                        "wrong alike; at least two hub matches per mesh with three hubs); all: every hub on every mesh, flagged "
                        "unless every one agrees (default %(default)s)")


def build_parser() -> argparse.ArgumentParser:
    """The ``pgse`` argument parser (its sub-commands and their options)."""
    parser = argparse.ArgumentParser(prog="pgse", description="PGSE correspondences between non-rigid meshes")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("match", help="match DATA (Z) to MODEL (X) and write an npz")
    p.add_argument("model", help="model (template) mesh file")
    p.add_argument("data", help="data mesh file")
    p.add_argument("-o", "--output", required=True, help="output .npz (markers, model_vertices, confidence)")
    p.add_argument("--hub", action="append", default=None, help="a template in a neutral pose (mesh), not MODEL: "
                   "the hub's second opinion (pgse label --hub), its disagreement printed and written; repeat for "
                   "more hubs, asked where the routes so far disagree (two hubs agreeing outvote the direct answer)")
    _add_hub_ask(p)
    _add_matcher_options(p)
    d = sub.add_parser("demo", help="match a built-in synthetic pair and print its error against the truth")
    d.add_argument("-o", "--output", default=None, help="optional .npz of the result")
    d.add_argument("--picture", default="pgse-demo.png", help="PNG of the correspondence ('' for none; default %(default)s)")
    d.add_argument("--markers", "-k", type=int, default=60)
    d.add_argument("--samples", "-l", type=int, default=120)
    d.add_argument("--kernel", choices=["auto", "native", "compiled", "eager"], default="auto")
    d.add_argument("-v", "--verbose", action="store_true")
    lp = sub.add_parser("label", help="label every mesh of a folder or manifest against a template (resumable)")
    lp.add_argument("--template", required=True, help="template mesh, or a matcher saved as .pt")
    lp.add_argument("--input", required=True, help="folder of meshes (recursive) or manifest (one path per line)")
    lp.add_argument("--output", required=True, help="output folder (npz per mesh, manifest.jsonl)")
    lp.add_argument("--workers", type=int, default=1, help="worker processes, or Ray actors with --backend ray (default %(default)s)")
    lp.add_argument("--backend", choices=["local", "ray"], default="local",
                    help="local processes, or Ray (pip install 'pgse_torch[ray]'; default %(default)s)")
    lp.add_argument("--ray-address", default=None,
                    help="Ray cluster to connect to ('auto', 'ray://HOST:10001'); default: start a local Ray for the run")
    lp.add_argument("--vts", action="store_true", help="also write .vts files (1-based template indices)")
    lp.add_argument("--hub", action="append", default=None,
                    help="a template in a neutral pose (mesh or .pt), not the template itself: every mesh also matched "
                         "onto it and carried to the template, flagged where the two routes disagree (one more match per "
                         "mesh); repeat for more hubs, asked only where the routes so far disagree: two hubs that agree "
                         "against the direct answer give the labels")
    _add_hub_ask(lp)
    lp.add_argument("--no-progress", action="store_true")
    _add_matcher_options(lp)
    rp = sub.add_parser("render", help="picture of a match result: model and data side by side, regions coloured alike")
    rp.add_argument("model", help="model (template) mesh file")
    rp.add_argument("data", help="data mesh file")
    rp.add_argument("result", help="npz written by pgse match")
    rp.add_argument("-o", "--output", default="pgse-render.png", help="PNG (default %(default)s)")
    rp.add_argument("--ply", default=None, help="also write the coloured meshes as PLY into this folder")
    rp.add_argument("--size", type=int, default=320, help="pixels per view (default %(default)s)")
    rp.add_argument("-v", "--verbose", action="store_true")
    return parser


def main(argv=None) -> int:
    """Entry point of ``pgse``; returns the exit code."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")

    from .errors import MeshError, PGSEError, ResourceError

    try:
        return {"match": _cmd_match, "demo": _cmd_demo, "label": _cmd_label, "render": _cmd_render}[args.command](args)
    except (MeshError, ResourceError) as exc:
        print(f"pgse: error: {exc}", file=sys.stderr)
        return 2
    except PGSEError as exc:
        print(f"pgse: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001 - the CLI reports, never tracebacks by default
        if getattr(args, "verbose", False):
            raise
        print(f"pgse: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
