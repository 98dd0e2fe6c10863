"""Probe for the template modes' search: settle an answer that fails the tests in its own basin.

    python scripts/probe_settled_modes.py tosca/cat0 --vertices 3000 --cache-dir results/cache
    python scripts/probe_settled_modes.py --hand [--strict]

``find_modes`` (``pgse_torch/handedness/modes.py``) keeps an answer of its LBP searches if it is
nearly isometric and an involution. The searches' constraints (a marker held at a look-alike,
every marker made to move) bend what they find: on TOSCA cat0 at 3,000 vertices the mirror comes
back with involution error 0.064 (> 0.05) and is rejected, so the template has no mirror mode and
every mirrored first answer pays for the orientation search. Here every rejected answer that
moves the template is solved again in its own basin (every marker free within ``mode_basin`` of
its round-1 image) and tested again; the script prints each rejected answer's statistics before
and after, and the modes found with and without the second chance.

Tried as the default at 68f508b (reverted): the whole protocol (results/protocol_68f508b/) kept
556 of 568 rows bit for bit, E1 0.0224 -> 0.0214, E2 TOSCA 0.0264 -> 0.0266, and cat1 -> cat0 at
3,000 vertices went 4.9 -> 3.4 s (results/bench_speed_68f508b.json); but the asymmetric synthetic
hand (``--hand``) gained two spurious orientation-reversing "modes" (settled distortion 0.036-0.038,
just under ``mode_max_distortion``, against 0.021 for the cat's mirror), which changes the
decision on that shape (two tests). ``--strict`` (a settled answer must also be under
``symmetry_max_distortion``) keeps the hand at none and gives cat0 its mirror: that is the
default since fbba981 (``modes._collect``), so this script's plain mode now shows the variant
that was reverted. A study, not part of the product.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pgse_torch import PGSEMatcher, load_mesh  # noqa: E402
from pgse_torch.dense import solution_labels  # noqa: E402
from pgse_torch.handedness import modes as M  # noqa: E402
from pgse_torch.synthetic import hand  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def stats(ctx, A, v) -> str:
    G = ctx.template.geodesics
    ori, dist = M.mode_stats(ctx.template, A, v)
    g, _ = solution_labels(G[A], G, v)
    return f"orientation {ori:.2f} distortion {dist:.4f} displacement {float(G[v, A].mean()):.3f} involution {M.involution_error(G, g):.3f}"


STRICT = False  # --strict: a settled answer must also be under symmetry_max_distortion


def accepted(ctx, A, v, accept, settled: bool = False) -> bool:
    s, G = ctx.settings, ctx.template.geodesics
    ori, dist = M.mode_stats(ctx.template, A, v)
    if dist >= (s.symmetry_max_distortion if settled and STRICT else s.mode_max_distortion) or float(G[v, A].mean()) < s.same_basin or not accept(ori):
        return False
    g, _ = solution_labels(G[A], G, v)
    return M.involution_error(G, g) < s.symmetry_max_involution


def settling_collect(ctx, one, A, masks, found, accept):
    """``modes._collect`` with the second chance (what 68f508b did), printing each settled answer."""
    s, tpl = ctx.settings, ctx.template
    G = tpl.geodesics
    sol = ctx.rounds.solve(one.expand(len(masks)), state_mask=torch.stack(masks))
    vs = [sol.v2[j] for j in range(len(masks))]
    failed = [j for j in range(len(masks)) if not accepted(ctx, A, vs[j], accept[j])
              and float(G[vs[j], A].mean()) >= s.same_basin]
    if failed:
        again = ctx.rounds.solve(one.expand(len(failed)),
                                 state_mask=M.guided_masks(tpl, sol.v1[torch.tensor(failed)], s.mode_basin))
        for r, j in enumerate(failed):
            ok = accepted(ctx, A, again.v2[r], accept[j], settled=True)
            print(f"  answer {j}: {stats(ctx, A, vs[j])}\n    settled: {stats(ctx, A, again.v2[r])}{'  (passes)' if ok else ''}")
            vs[j] = again.v2[r]
    for j, v in enumerate(vs):
        if accepted(ctx, A, v, accept[j], settled=j in failed):
            g, _ = solution_labels(G[A], G, v)
            if all(float(G[g, h].mean()) > s.same_basin for h, _, _ in found):
                ori, dist = M.mode_stats(tpl, A, v)
                found.append((g, ori, dist))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mesh", nargs="?", help="e.g. tosca/cat0 (in ../shared/data)")
    ap.add_argument("--hand", action="store_true", help="the asymmetric synthetic hand (no ../shared)")
    ap.add_argument("--vertices", type=int, default=3000)
    ap.add_argument("--cache-dir", default=None)
    ap.add_argument("--strict", action="store_true", help="a settled answer must also be under symmetry_max_distortion")
    a = ap.parse_args()
    global STRICT
    STRICT = a.strict
    if a.hand:
        m = PGSEMatcher.from_mesh(hand(0.1, name="model")[0], num_model_samples=80, num_markers=40, workers=1)
    else:
        m = PGSEMatcher.from_mesh(load_mesh(SHARED / f"{a.mesh}.off"), model_target_vertices=a.vertices,
                                  cache_dir=a.cache_dir)
    plain = m.find_modes()
    M._collect = settling_collect
    settled = m.find_modes()
    print(f"modes: {len(plain)} as searched, {len(settled)} with the second chance")


if __name__ == "__main__":
    main()
