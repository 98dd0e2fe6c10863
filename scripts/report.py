"""Write BENCHMARKS.md from the results JSON files of scripts/benchmark.py (and bench_matcher.py).

    P=results/fallback_protocol_bc2fa52   # one run_protocol.sh run (BENCHMARKS.md as it is now):
    python scripts/report.py $P/e2_tosca.json $P/e2_scape.json $P/e4.json $P/e3.json+$P/e3_b.json $P/e5.json+$P/e5_c.json \
        $P/e6.json $P/e7.json $P/e1.json+$P/e1_c.json+$P/e1_b.json+$P/e1_d.json --flags --out BENCHMARKS.md

``a+b`` pools the halves of one experiment (a pair in both is an error; ``a~b``: b's row replaces
a's). The paragraph under the title of BENCHMARKS.md (which run, which commit) is written by hand.

Every figure in the output comes from the named JSON files.
"""

from __future__ import annotations

import argparse
import json
import re
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

ALGS = [("BlendedMap", "Blended Intrinsic Maps"), ("LipmanGMDS", "Moebius voting"), ("BronsteinGMDS", "GMDS"),
        ("Ovsjanikov1", "Heat kernel maps (1 pt)")]


def load_run(spec: str) -> tuple[dict, str, str]:
    """A results JSON, or several of one experiment pooled into one table: joined with ``+``
    (e.g. the thirds of SCAPE run with ``--every 3 --offset 0/1/2``; no pair may be in two parts),
    or with ``~``: the part after it replaces the rows of the same pairs so far and adds the
    others (a rerun of some pairs at a later commit).

    Returns the run (pairs concatenated; commits, dates and durations of the parts kept), the
    label printed above its table, and the stem its plots are named after.
    """
    tokens = re.split(r"([+~])", spec)
    parts = [Path(s) for s in tokens[::2]]
    joins = tokens[1::2]
    runs = [json.loads(p.read_text()) for p in parts]
    label = "".join(f"`{t}`" if i % 2 == 0 else f" {t} " for i, t in enumerate(tokens))
    if len(runs) == 1:
        return runs[0], label, parts[0].stem
    first = runs[0]
    for p, r in zip(parts[1:], runs[1:]):
        if (r["experiment"], r["dataset"]) != (first["experiment"], first["dataset"]):
            raise SystemExit(f"{spec}: {p} is {r['experiment']} {r['dataset']}, not {first['experiment']} {first['dataset']}")
        if r["settings"] != first["settings"]:
            raise SystemExit(f"{spec}: {p} ran with other settings than {parts[0]}: {r['settings']} vs {first['settings']}")
    rows: dict = {}
    for j, (p, r) in enumerate(zip(parts, runs)):
        for row in r["pairs"]:
            key = (row["source"], row["target"], row.get("data_vertices"), row.get("holes"))
            if key in rows and (j == 0 or joins[j - 1] == "+"):
                raise SystemExit(f"{spec}: pair {key[0]} -> {key[1]} is in more than one part ({p}); join with ~ to replace it")
            rows[key] = row
    commits = list(dict.fromkeys(r["machine"]["commit"] for r in runs))  # in part order, once each
    pooled = dict(first, pairs=list(rows.values()), total_s=sum(r.get("total_s", float("nan")) for r in runs),
                  when=", ".join(r["when"] for r in runs), machine=dict(first["machine"], commit=" / ".join(commits)))
    return pooled, label, parts[0].stem + "_pooled"


def _source(d: dict, label: str) -> str:
    m = d["machine"]
    return (f"From {label} (commit {m['commit']}, {m['cores']} cores, {d['when']}; settings {d['settings']}; "
            f"{'runs took' if len(d.get('when', '').split(', ')) > 1 else 'run took'} {d.get('total_s', float('nan')) / 60:.0f} min)")


def _run_tag(d: dict) -> str:
    """What tells tables of the same experiment apart in their headings: commit(s), handedness design."""
    if d["settings"].get("orientation") in ("modes", "isometry", "hybrid"):
        return f" ({d['machine']['commit']}, orientation=\"{d['settings']['orientation']}\")"
    turn = ", turn search" if d["settings"].get("turn_search") else ""
    return f" ({d['machine']['commit']}{turn})"


def e2_table(d: dict, label: str) -> list[str]:
    rows = d["pairs"]
    if not rows:
        return []
    ours = np.array([r["feature_flip_allowed"]["mean"] for r in rows])
    ours_nf = np.array([r["feature_no_flip"]["mean"] for r in rows])
    pooled = np.concatenate([r["errors_flip_allowed"] for r in rows])
    if d["dataset"] == "e4":
        title = f"### E4: SCAPE mesh000 as the template, {len(rows)} TOSCA michael meshes as the data (36 shared human feature points)"
    elif d["dataset"] == "e6":
        title = f"### E6: TOSCA michael0 as the template, {len(rows)} SCAPE meshes as the data (36 shared human feature points)"
    elif d["dataset"] == "e8":
        title = f"### E8: SCAPE mesh000 as the template, the {len(rows)} other SCAPE meshes as the data (one neutral template)"
    else:
        title = f"### E2, {d['dataset'].upper()}: {len(rows)} published pairs"
    title += _run_tag(d)
    out = [title,
           "",
           f"{_source(d, label)}. Feature points, geodesic error / sqrt(area), mean of per-pair means.",
           "",
           "| method | mean (flip allowed) | pairs < 0.10 | points < 0.05 | points < 0.10 | points < 0.25 |",
           "| --- | --- | --- | --- | --- | --- |",
           f"| **PGSE (ours)** | **{ours.mean():.4f}** | {np.mean(ours < 0.1):.0%} | {np.mean(pooled < 0.05):.1%} | "
           f"{np.mean(pooled < 0.10):.1%} | {np.mean(pooled < 0.25):.1%} |",
           f"| PGSE (ours), no flip allowed | {ours_nf.mean():.4f} | {np.mean(ours_nf < 0.1):.0%} | | | |"]
    for key, label in (("gmds", "GMDS (ours, `pgse_torch.baselines`, same markers)"), ("pyfm", "pyFM (run here, same pairs)")):
        sub = [r[key] for r in rows if key in r]
        if sub:
            fa = np.array([x["feature_flip_allowed"]["mean"] for x in sub])
            nf = np.array([x["feature_no_flip"]["mean"] for x in sub])
            pts = np.concatenate([x["errors_flip_allowed"] for x in sub])
            out.append(f"| {label} | {fa.mean():.4f} | {np.mean(fa < 0.1):.0%} | {np.mean(pts < 0.05):.1%} | {np.mean(pts < 0.10):.1%} | "
                       f"{np.mean(pts < 0.25):.1%} |")
            out.append(f"| {label.split(' (')[0]}, no flip allowed | {nf.mean():.4f} | {np.mean(nf < 0.1):.0%} | | | |")
    un = [r["unrefined"] for r in rows if "unrefined" in r and "feature_flip_allowed" in r["unrefined"]]
    if len(un) == len(rows):  # the same answers before stage 5 (the refinement)
        fa = np.array([x["feature_flip_allowed"]["mean"] for x in un])
        nf = np.array([x["feature_no_flip"]["mean"] for x in un])
        n = np.array([x["feature_flip_allowed"]["n"] for x in un])
        lt = {k: np.sum([x["feature_flip_allowed"][k] for x in un] * n) / n.sum() for k in ("lt_0.05", "lt_0.10", "lt_0.25")}
        out.append(f"| PGSE before the refinement (same answers, stage 5 off) | {fa.mean():.4f} | {np.mean(fa < 0.1):.0%} | "
                   f"{lt['lt_0.05']:.1%} | {lt['lt_0.10']:.1%} | {lt['lt_0.25']:.1%} |")
        out.append(f"| PGSE before the refinement, no flip allowed | {nf.mean():.4f} | {np.mean(nf < 0.1):.0%} | | | |")
    for key, label in ALGS:
        vals = np.array([r["published"].get(key, np.nan) for r in rows])
        if np.all(np.isnan(vals)):
            continue
        out.append(f"| {label} (published, same pairs) | {np.nanmean(vals):.4f} | {np.nanmean(vals < 0.1):.0%} | | | |")
    dense = [r for r in rows if r.get("dense_no_flip")]
    if dense:
        dm = np.array([r["dense_no_flip"]["mean"] for r in dense])
        out.append(f"| PGSE (ours), dense labels at ~1,000 source samples, no flip (Dijkstra distances) | {dm.mean():.4f} | "
                   f"{np.mean(dm < 0.1):.0%} | | | |")
        du = [r["unrefined"]["dense_no_flip"] for r in dense if r.get("unrefined", {}).get("dense_no_flip")]
        if len(du) == len(dense):
            du = np.array([x["mean"] for x in du])
            out.append(f"| PGSE before the refinement, dense labels, no flip | {du.mean():.4f} | {np.mean(du < 0.1):.0%} | | | |")
        for key, label in ALGS[:1]:
            pub = [r.get("published_dense", {}).get(key) for r in dense]
            if all(p is not None for p in pub):
                out.append(f"| {label} (published, dense 1,024 samples, no flip) | {np.mean(pub):.4f} | | | | |")
    gmds = np.array([r["published"].get("BronsteinGMDS", np.nan) for r in rows])
    ok = ~np.isnan(gmds)
    out.append("")
    if ok.sum() >= 5:
        from scipy.stats import wilcoxon

        stat = wilcoxon(ours[ok], gmds[ok])
        wins = int(np.sum(ours[ok] < gmds[ok]))
        out.append(f"Wilcoxon signed-rank test, ours vs published GMDS over {ok.sum()} per-pair means: "
                   f"p = {stat.pvalue:.2g}; ours lower on {wins} of {ok.sum()} pairs.")
    bim = np.array([r["published"].get("BlendedMap", np.nan) for r in rows])
    ok = ~np.isnan(bim)
    if ok.sum() >= 5:
        from scipy.stats import wilcoxon

        stat = wilcoxon(ours[ok], bim[ok])
        out.append(f"Wilcoxon signed-rank test, ours vs published Blended Intrinsic Maps over {ok.sum()} per-pair means: "
                   f"p = {stat.pvalue:.2g}; ours lower on {int(np.sum(ours[ok] < bim[ok]))} of {ok.sum()} pairs.")
    if all("gmds" in r for r in rows) and len(rows) >= 5:
        from scipy.stats import wilcoxon

        g = np.array([r["gmds"]["feature_flip_allowed"]["mean"] for r in rows])
        out.append(f"Wilcoxon signed-rank test, ours vs our GMDS over {len(rows)} per-pair means: p = {wilcoxon(ours, g).pvalue:.2g}; "
                   f"ours lower on {int(np.sum(ours < g))} of {len(rows)}. GMDS markers collapsed onto a shared model vertex: "
                   f"{sum(r['gmds']['collapsed_markers'] for r in rows)} in total, on {sum(r['gmds']['collapsed_markers'] > 0 for r in rows)} "
                   f"of {len(rows)} pairs; "
                   f"GMDS mirrored on {sum(r['gmds']['flipped'] for r in rows)} pairs; GMDS median time per pair "
                   f"{np.median([r['gmds']['time_match_s'] for r in rows]):.1f} s.")
    if any("pyfm" in r for r in rows):
        pr = [r for r in rows if "pyfm" in r]
        t_pyfm = np.median([r["pyfm"]["time_match_s"] for r in pr])
        out.append(f"pyFM: mirrored on {sum(r['pyfm']['flipped'] for r in pr)} of {len(pr)} pairs; median time {t_pyfm:.1f} s "
                   f"per pair; time ratio ours / pyFM, median {np.median([r['time_ratio_ours_pyfm'] for r in pr]):.2f}.")
    mirrored = sum(r["flipped"] for r in rows)
    searched = sum(r["info"].get("orientation_searched", False) for r in rows)
    flips = sum(r["info"].get("orientation_flipped", False) for r in rows)
    omin = d["settings"].get("orientation_min", 0.5)
    first_bad = sum(r["info"].get("orientation_first", 1.0) < omin for r in rows)
    polished = [r["info"]["polish_moves"] for r in rows if "polish_moves" in r["info"]]
    sym_part = f"the template's symmetry turned it around on {flips}, " if any("orientation_flipped" in r["info"] for r in rows) else ""
    if any("hybrid_decision" in r["info"] for r in rows):  # orientation="hybrid" (the default)
        dec = defaultdict(int)
        for r in rows:
            dec[r["info"]["hybrid_decision"]] += 1
        clear = [r["info"] for r in rows if r["info"]["hybrid_decision"] == "isometry"]
        searched_rows = [r["info"] for r in rows if r["info"]["hybrid_decision"] == "search"]
        kept = len(rows) - len(clear) - len(searched_rows)
        twin = sum(i.get("handedness_choice", 0) > 0 for i in clear)
        turned = sum(bool(i.get("search_turn_switched")) for i in searched_rows)
        redo = sum(bool(r["info"].get("orientation_searched") or r["info"].get("search_orientation_searched")) for r in rows)
        search = (f"The isometry decision's answer was clear on {len(clear)} pairs (a twin under the template's modes replaced "
                  f"the first answer on {twin} of them); the search decided on {len(searched_rows)} (its turn search switched "
                  f"on {turned})" + (f", and on {kept} the search's answer scored mirrored and the isometry decision's was kept"
                                    if kept else "") + f". The orientation search ran on {redo} pairs.")
    elif any("handedness_switched" in r["info"] for r in rows):  # orientation="modes"
        first_bad = sum(r["info"].get("orientation_first", 1.0) < 0.5 for r in rows)
        took = [r["info"] for r in rows if r["info"].get("handedness_switched")]
        rev = sum(i["handedness_reversing"][i["handedness_choice"]] for i in took)
        undone = sum(r["info"].get("handedness_reverted", False) for r in rows)
        modes = sorted({r["info"].get("template_modes", 0) for r in rows})
        search = (f"The first solution scored mirrored (under 0.5) on {first_bad} pairs; a template mode's image "
                  f"replaced it on {len(took)} ({rev} of them through an orientation-reversing mode)"
                  + (f", and was undone after its polish on {undone}" if undone else "")
                  + f"; modes per template: {', '.join(map(str, modes))}.")
    else:
        search = f"The orientation test scored the first solution under {omin} on {first_bad} pairs; {sym_part}a new search ran on {searched}."
    out.append(f"Mirrored results (the flipped map is better: left/right swapped): {mirrored} of {len(rows)} pairs. {search}"
               + (f" The polish step moved part of the solution on {sum(x > 0 for x in polished)} of {len(polished)} pairs "
                  f"({sum(polished)} moves)." if polished else ""))
    # per class
    by = defaultdict(list)
    for r in rows:
        by[r["class"]].append(r)
    out += ["", "| class | pairs | ours (flip allowed) | ours (no flip) | BIM | GMDS |", "| --- | --- | --- | --- | --- | --- |"]
    for c, rs in sorted(by.items()):
        def f(key):
            x = [r["published"][key] for r in rs if key in r["published"]]
            return f"{np.mean(x):.4f}" if len(x) == len(rs) else "-"
        out.append(f"| {c} | {len(rs)} | {np.mean([r['feature_flip_allowed']['mean'] for r in rs]):.4f} | "
                   f"{np.mean([r['feature_no_flip']['mean'] for r in rs]):.4f} | {f('BlendedMap')} | {f('BronsteinGMDS')} |")
    t_match = np.array([r["time_match_s"] for r in rows])
    rss = max(r["peak_rss_mb"] for r in rows)
    out += ["", f"Cost per pair (template cached or built separately): match median {np.median(t_match):.1f} s "
            f"(min {t_match.min():.1f}, max {t_match.max():.1f}); peak RSS of the whole run {rss:.0f} MB.", ""]
    return out


def _mean_sd(x):
    x = np.asarray(x, float)
    return f"{x.mean():.4f} ± {x.std():.4f}"


def e1_table(d: dict, label: str) -> list[str]:
    rows = d["pairs"]
    out = [f"### E1: the paper's TOSCA table, T_e ({len(rows)} pairs: each class's meshes to its mesh 0)" + _run_tag(d), "",
           f"{_source(d, label)}. T_e on the working meshes (data simplified to the settings' vertex count, "
           "template as matched), exact geodesic Voronoi regions; collapsed markers count as error 1.", "",
           "| class | pairs | PGSE (ours) T_e | GMDS (ours) T_e | PGSE feature error (flip allowed) | GMDS feature error |",
           "| --- | --- | --- | --- | --- | --- |"]
    by = defaultdict(list)
    for r in rows:
        by[r["class"]].append(r)
    has_g = all("gmds" in r for r in rows)
    for c, rs in sorted(by.items()) + [("**pooled**", rows)]:
        g = _mean_sd([r["gmds"]["T_e"] for r in rs]) if has_g else "-"
        feat = all("feature_flip_allowed" in r for r in rs)
        gf = f"{np.mean([r['gmds']['feature_flip_allowed']['mean'] for r in rs]):.4f}" if has_g and feat else "-"
        pf = f"{np.mean([r['feature_flip_allowed']['mean'] for r in rs]):.4f}" if feat else "-"
        out.append(f"| {c} | {len(rs)} | {_mean_sd([r['T_e'] for r in rs])} | {g} | {pf} | {gf} |")
    out.append("| the paper (its own TOSCA set) | | 0.1410 ± 0.1059 | 0.2799 ± 0.1564 | | |")
    out.append("")
    if has_g and len(rows) >= 5:
        from scipy.stats import wilcoxon

        a = np.array([r["T_e"] for r in rows])
        b = np.array([r["gmds"]["T_e"] for r in rows])
        out.append(f"Wilcoxon signed-rank test on T_e, PGSE vs GMDS (the paper's Table 4(e)): p = {wilcoxon(a, b).pvalue:.2g}; "
                   f"PGSE lower on {int(np.sum(a < b))} of {len(rows)} pairs. Collapsed markers: PGSE {sum(r['T_e_collapsed'] for r in rows)} "
                   f"(on {sum(r['T_e_collapsed'] > 0 for r in rows)} pairs), GMDS {sum(r['gmds']['T_e_collapsed'] for r in rows)} "
                   f"(on {sum(r['gmds']['T_e_collapsed'] > 0 for r in rows)} pairs).")
    out.append("")
    return out


def variant_table(d: dict, label: str, key: str, title: str, column: str) -> list[str]:
    rows = d["pairs"]
    out = [title, "", f"{_source(d, label)}; {len({(r['source'], r['target']) for r in rows})} pairs. "
           "Feature points, mean of per-pair means.", "",
           f"| {column} | pairs | flip allowed | median (flip allowed) | pairs < 0.10 | no flip | mirrored | dense no flip |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    by = defaultdict(list)
    for r in rows:
        # E7 mixes variants: its rows carry either data_vertices or holes
        v = r[key] if key != "variant" else (f"{r['data_vertices']} vertices" if "data_vertices" in r else f"{r['holes']:.0%} holes")
        by[v].append(r)
    for v, rs in sorted(by.items(), reverse=key == "data_vertices"):
        extra = f" (measured {np.mean([r['removed_area'] for r in rs]):.1%})" if key in ("holes", "variant") and "removed_area" in rs[0] else ""
        dn = [r["dense_no_flip"]["mean"] for r in rs if r.get("dense_no_flip")]
        fa = np.array([r["feature_flip_allowed"]["mean"] for r in rs])
        out.append(f"| {v if isinstance(v, str) else format(v, 'g')}{extra} | {len(rs)} | {fa.mean():.4f} | {np.median(fa):.4f} | {int(np.sum(fa < 0.1))} | "
                   f"{np.mean([r['feature_no_flip']['mean'] for r in rs]):.4f} | {sum(r['flipped'] for r in rs)} | "
                   f"{(f'{np.mean(dn):.4f}') if dn else '-'} |")
    out.append("")
    return out


def plots(results: list[tuple[dict, str, str]], outdir: Path, rel: str = "docs/plots") -> list[str]:
    """PNG plots beside BENCHMARKS.md; returns Markdown image lines (paths ``rel``/name)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir.mkdir(parents=True, exist_ok=True)
    lines = []
    thr = np.linspace(0, 0.25, 101)

    def save(fig, name: str, alt: str):
        fig.tight_layout()
        fig.savefig(outdir / name)
        plt.close(fig)
        lines.append(f"![{alt}]({rel}/{name})")

    for d, _, stem in results:
        rows = d["pairs"]
        exp, ds = d["experiment"], d["dataset"]
        if exp in ("E2", "E4", "E6"):
            pub = {}
            if ds in ("tosca", "scape"):
                pj = json.loads((ROOT.parent / "shared" / "benchmarks" / f"published_bim_{ds}.json").read_text())
                pub = {(p["source"], p["target"]): p["algorithms"] for p in pj["pairs"]}
            fig, ax = plt.subplots(figsize=(5, 3.4), dpi=90)
            curves = [("PGSE (ours)", np.concatenate([r["errors_flip_allowed"] for r in rows]), "k", 2.2)]
            for key, lab, col in (("gmds", "GMDS (ours)", "tab:red"), ("pyfm", "pyFM (run here)", "tab:green")):
                if all(key in r for r in rows):
                    curves.append((lab, np.concatenate([r[key]["errors_flip_allowed"] for r in rows]), col, 1.5))
            for key, lab in ALGS:
                errs = [pub.get((r["source"], r["target"]), {}).get(key, {}).get("feature_errors_flip_allowed") for r in rows]
                if errs and all(e is not None for e in errs):
                    curves.append((lab + " (published)", np.concatenate(errs), None, 1.0))
            for lab, e, col, lw in curves:
                ax.plot(thr, [(e <= t).mean() for t in thr], label=lab, color=col, lw=lw, ls="-" if col else "--")
            ax.set_xlabel("geodesic error / sqrt(area)")
            ax.set_ylabel("fraction of feature points")
            ax.set_title(f"{'E4' if ds == 'e4' else exp} {ds.upper()} ({stem}): {len(rows)} pairs, flip allowed", fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="lower right")
            save(fig, f"curve_{stem}.png", f"{exp} {ds} cumulative error")
        elif exp == "E1":
            by = defaultdict(list)
            for r in rows:
                by[r["class"]].append(r)
            cls = sorted(by)
            fig, ax = plt.subplots(figsize=(5, 3.2), dpi=90)
            x = np.arange(len(cls))
            ax.bar(x - 0.2, [np.mean([r["T_e"] for r in by[c]]) for c in cls], 0.4, label="PGSE (ours)", color="k")
            if all("gmds" in r for r in rows):
                ax.bar(x + 0.2, [np.mean([r["gmds"]["T_e"] for r in by[c]]) for c in cls], 0.4, label="GMDS (ours)", color="tab:red")
            ax.axhline(0.1410, color="k", ls=":", lw=1, label="paper PGSE 0.141")
            ax.axhline(0.2799, color="tab:red", ls=":", lw=1, label="paper GMDS 0.280")
            ax.set_xticks(x, cls, fontsize=8)
            ax.set_ylabel("T_e")
            ax.set_title(f"E1 TOSCA ({stem}): T_e per class ({len(rows)} pairs)", fontsize=9)
            ax.legend(fontsize=7)
            save(fig, f"te_{stem}.png", "E1 T_e per class")
        elif exp in ("E3", "E5"):
            key = "data_vertices" if exp == "E3" else "holes"
            by = defaultdict(list)
            for r in rows:
                by[r[key]].append(r)
            xs = sorted(by)
            fig, ax = plt.subplots(figsize=(4.5, 3.2), dpi=90)
            ax.plot(xs, [np.mean([r["feature_flip_allowed"]["mean"] for r in by[v]]) for v in xs], "o-k", label="flip allowed")
            ax.plot(xs, [np.mean([r["feature_no_flip"]["mean"] for r in by[v]]) for v in xs], "s--", color="tab:blue", label="no flip")
            ax.set_xlabel("data mesh vertices" if exp == "E3" else "fraction of the data's area removed")
            ax.set_ylabel("mean feature error")
            ax.set_ylim(bottom=0)
            ax.set_title(f"{exp} SCAPE ({stem}): error against {'resolution' if exp == 'E3' else 'missing area'}", fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
            save(fig, f"{stem}_scape.png", exp)
    return lines


def _rel(p: Path) -> str:
    """``p`` relative to the repository where it lies inside it (the defaults are absolute)."""
    try:
        return p.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        return p.as_posix()


def labelling_table(labelling: Path | None) -> list[str]:
    """The throughput table of ``scripts/bench_labelling.py`` (empty where the file is absent)."""
    if labelling is None or not labelling.exists():
        return []
    b = json.loads(labelling.read_text())
    mm = b["machine"]
    out = [f"Labelling throughput (`python scripts/bench_labelling.py --meshes {b['meshes']}`, `{_rel(labelling)}`, commit {mm['commit']}, "
           f"{mm['cores']} cores): {b['input']}, template {b['template_vertices']} vertices cached, `label_dataset` "
           "(the code of `pgse label`):", "", "| workers | meshes | wall time | meshes per hour | mean time per mesh in a worker |",
           "| --- | --- | --- | --- | --- |"]
    for r in b["runs"]:
        out.append(f"| {r['workers']} | {r['done']} | {r['wall_s']:.0f} s | {r['meshes_per_hour']:.0f} | {r['mean_time_per_mesh_s']:.1f} s |")
    return out + [""]


def prepare_table(prepare: Path | None) -> list[str]:
    """The table of ``scripts/bench_prepare.py``: reading and preparing data meshes, this checkout
    against a baseline (empty where the file is absent)."""
    if prepare is None or not prepare.exists():
        return []
    b = json.loads(prepare.read_text())
    mm = b["machine"]
    base = next((k for k in b if k.startswith("baseline ")), None)
    runs = len(b["current"]["runs"])
    out = [f"Reading and preparing a data mesh (`python scripts/bench_prepare.py{' --baseline ' + base.split()[1] if base else ''}`, "
           f"`{_rel(prepare)}`, commit {mm['commit']}, {mm['cores']} cores, {b['when']}): `load_mesh` and `prepare_mesh` to "
           f"{b['target_vertices']:,} vertices, each version in a fresh process, {runs} runs interleaved, the median"
           + (f"; the same prepared meshes as the baseline: {sum(b['same_prepared'])} of {len(b['same_prepared'])}" if base else "")
           + ":", "", "| mesh | vertices | load | prepare |" + (f" {base}: load | {base}: prepare |" if base else ""),
           "| --- | --- | --- | --- |" + (" --- | --- |" if base else "")]
    for i, r in enumerate(b["current"]["median"]):
        row = f"| {r['mesh']} | {r['vertices']:,} | {r['load_s']:.2f} s | {r['prepare_s']:.2f} s |"
        if base:
            o = b[base]["median"][i]
            row += f" {o['load_s']:.2f} s | {o['prepare_s']:.2f} s |"
        out.append(row)
    return out + ["", "The first file a process reads also pays for importing its reader (trimesh, about 0.5 s, where "
                  "the fast OFF reader does not take the file).", ""]


def cost_section(bench: Path, labelling: Path | None) -> list[str]:
    d = json.loads(bench.read_text())
    m = d["machine"]
    out = ["## Cost", "", f"From `{_rel(bench)}` (`python scripts/bench_matcher.py`, commit {m['commit']}, {m['cores']} cores, "
           f"torch {m['torch']}, {d['when']}); pair: {d['pair']}, both simplified to 3,000 vertices, K=100, L=150, exact geodesics, "
           "template precomputed (cached).", "",
           "| kernel | whole match | prepare (clean + simplify) | data geodesics | descriptor (WKS) | LBP (both rounds + polish) "
           "| orientation check / search | dense | sweeps (round 1 / 2) |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in d["match"]:
        out.append(f"| {r['kernel']} | {r['total_s']:.1f} s | {r['prepare']:.1f} s | {r['geodesics']:.1f} s | {r.get('descriptor', 0.0):.2f} s | {r['lbp']:.2f} s | "
                   f"{r['orientation']:.2f} s | {r['dense']:.2f} s | {r['round1_sweeps']} / {r['round2_sweeps']} |")
    out += ["", f"Peak RSS of the whole benchmark process: {d['peak_rss_mb']:.0f} MB ({d['rss_before_match_mb']:.0f} MB before the first "
            f"match); LBP working set {d['match'][0]['lbp_work_mb']:.0f} MB under the default 1 GB budget. The paper: about 1 hour and "
            "5 GB per pair.", "",
            ("Template precomputation (clean, simplify, exact all-pairs geodesics in 2 processes, FPS, symmetry search): "
             + ", ".join(f"{t['template_vertices']} vertices {t['template_s']:.0f} s" for t in d["template"]) + "."
             if d.get("template") else "Template precomputation: not timed in this run (`--quick`)."), "",
            "One LBP sweep (sequential, round-1 form) against K and L, seconds, and the working set under a 1 GB budget:", "",
            "| K | L | compiled | eager | working set |", "| --- | --- | --- | --- | --- |"]
    for r in d["lbp_sweep"]:
        out.append(f"| {r['K']} | {r['L']} | {r['compiled_sweep_s']:.3f} | {r['eager_sweep_s']:.3f} | {r['work_mb']:.0f} MB |")
    out += ["", "Data preparation against the working vertex count (K=100 exact geodesic sources):", "",
            "| vertices | clean + simplify | geodesics |", "| --- | --- | --- |"]
    for r in d["data_prep"]:
        out.append(f"| {r['target_vertices']} | {r['prepare_s']:.1f} s | {r['geodesics_s']:.1f} s |")
    out.append("")
    return out + labelling_table(labelling)


def _fnm(rows) -> str:
    """``flip allowed / no flip / mirrored`` of benchmark rows (mean of per-pair means)."""
    fa = np.mean([r["feature_flip_allowed"]["mean"] for r in rows])
    nf = np.mean([r["feature_no_flip"]["mean"] for r in rows])
    return f"{fa:.4f} / {nf:.4f} / {sum(bool(r['flipped']) for r in rows)}"


def ablation_table(entries: list[str]) -> list[str]:
    """One table of earlier variants: each entry ``SETTING=VARIANT_SPEC|REFERENCE_SPEC``; the
    reference is restricted to the variant's pairs, so each row compares like with like."""
    out = ["## Ablations", "", "Each row: a variant that differs from its reference in the one setting named, both run with "
           "`scripts/benchmark.py` at 2,000 working vertices, compared on the same pairs (feature points, flip allowed / no "
           "flip / mirrored pairs, mean of per-pair means). A reference is today's default (the protocol run) or, where the "
           "variant is older than a later default change, the default of its time: the last column says which.", "",
           "| setting that differs | experiment | pairs | variant | reference, same pairs | variant from | reference from |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for e in entries:
        setting, specs = e.split("=", 1)
        vspec, rspec = specs.split("|")
        v, vlabel, _ = load_run(vspec)
        r, rlabel, _ = load_run(rspec)
        keys = {(x["source"], x["target"]) for x in v["pairs"]}
        rrows = [x for x in r["pairs"] if (x["source"], x["target"]) in keys]
        if len(rrows) != len(v["pairs"]):
            raise SystemExit(f"{e}: the reference has {len(rrows)} of the variant's {len(v['pairs'])} pairs")
        exp = "E4" if v["dataset"] == "e4" else (f"E2 {v['dataset'].upper()}" if v["experiment"] == "E2" else v["experiment"])
        out.append(f"| {setting} | {exp} | {len(v['pairs'])} | {_fnm(v['pairs'])} | {_fnm(rrows)} | "
                   f"{vlabel} ({v['machine']['commit']}) | {rlabel} ({r['machine']['commit']}) |")
    return out + [""]


def speed_section(bench: Path, labelling: Path | None) -> list[str]:
    """The cost tables of ``scripts/bench_speed.py`` (this checkout against a baseline, one run)."""
    d = json.loads(bench.read_text())
    m = d["machine"]
    base = next((k for k in d if k.startswith("baseline ")), None)
    out = ["## Cost", "", f"From `{_rel(bench)}` (`python scripts/bench_speed.py{' --baseline ' + base.split()[1] if base else ''}`, "
           f"commit {m['commit']}, {m['cores']} cores, torch {m['torch']}, {d['when']}): each code version in a fresh process, "
           + ("template cached, data simplified to 3,000 vertices in the match, default settings, " if not d.get("input_vertices")
              else f"template cached, data simplified to {d['input_vertices']:,} vertices beforehand (outside the timing: "
                   "3,000-vertex inputs, as in labelling), default settings, ")
           + (f"each version's default run {len(d['current']['default_runs'])} times, interleaved with the other's "
              "(the match column: the median per pair; the stage columns: the first run)."
              if "default_runs" in d["current"] else "each pair matched once.")
           + (f" Same labels as the baseline: {sum(d['same_labels_as_baseline'])} of {len(d['same_labels_as_baseline'])} pairs."
              if "same_labels_as_baseline" in d else ""), "",
           "| pair | match | clean + simplify | data geodesics | WKS | LBP (rounds + polish) | handedness | dense | refinement |"
           + (" baseline match |" if base else "") + (" pyFM |" if d.get("pyfm") else ""),
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |" + (" --- |" if base else "") + (" --- |" if d.get("pyfm") else "")]
    for i, r in enumerate(d["current"].get("default", [])):
        t = r["timings"]
        row = (f"| {d['pairs'][i]} | {r['match_s']:.1f} s | {t['prepare']:.1f} s | {t['geodesics']:.1f} s | {t.get('descriptor', 0):.2f} s "
               f"| {t['lbp']:.2f} s | {t['orientation']:.2f} s | {t['dense']:.2f} s | {t.get('refine', 0):.2f} s |")
        if base:
            row += f" {d[base]['default'][i]['match_s']:.1f} s |"
        if d.get("pyfm"):
            row += f" {d['pyfm'][i]['pyfm_s']:.1f} s |"
        out.append(row)
    options = [("search", "`orientation=\"search\"` (the orientation and turn searches with the fallback; the default before the hybrid)"),
               ("hybrid", "`orientation=\"hybrid\"` (the isometry decision, the search where its answer is not clear)"),
               ("isometry", "`orientation=\"isometry\"` (the modes' images judged on refined maps, no turn search)"),
               ("modes", "`orientation=\"modes\"` (the template's modes judged by curvature, no turn search)"),
               ("subsets", "`judge_vertices=1000` (the default's twins judged on ZoomOuts of 1,000-vertex subsets, the pick refined)")]
    for key, what in options:  # the options timed beside the default (each run names its own)
        rows = d["current"].get(key, [])
        if rows:
            out += ["", f"{what}, the same pairs: "
                    + ", ".join(f"{r['match_s']:.1f} s (handedness {r['timings']['orientation']:.2f} s)" for r in rows) + "."]
    fast = d["current"].get("fast", [])
    if fast:
        fs = d["current"].get("option_settings", {}).get("fast", {"geodesic_backend": "dijkstra"})
        what = ("Fast mode (`pgse_torch.FAST`, `--fast`: Dijkstra data geodesics, the twins judged on 1,000-vertex subsets)"
                if fs.get("judge_vertices") else "Fast mode (`geodesic_backend=\"dijkstra\"`)")
        out += ["", f"{what}, the same pairs: "
                + ", ".join(f"{r['match_s']:.1f} s" for r in fast) + "."]
    out += ["", f"`pgse demo` in a fresh process, template built: {d['current']['demo_wall_s']:.1f} s"
            + (f" ({base}: {d[base]['demo_wall_s']:.1f} s)." if base else ".")]
    sw = d.get("sweep", {})
    if sw:
        out += ["", f"One round-1 LBP sweep at K = {sw['K']}, L = {sw['L']}, {sw['threads']} threads: native {sw['native_sweep_s']:.4f} s, "
                f"eager {sw['eager_sweep_s']:.4f} s"
                + (f"; the ceiling, every message of a sweep as one fused max-plus expression under torch.compile (no schedule), "
                   f"{sw['ceiling_sweep_s']:.4f} s: native / ceiling {sw['native_over_ceiling']:.2f}." if "ceiling_sweep_s" in sw else ".")]
    out.append("")
    return out + labelling_table(labelling) + prepare_table(bench.parent / "bench_prepare.json")


def summary_table(runs: list[tuple[dict, str, str]]) -> list[str]:
    """One compact row per experiment (for the README): flip allowed / no flip / mirrored, and
    the published systems on the same pairs where the experiment has them."""
    out = ["| experiment | pairs | PGSE flip allowed | PGSE no flip | mirrored | points < 0.05 | BIM | GMDS |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for d, _, _ in runs:
        rows = [r for r in d["pairs"] if "feature_flip_allowed" in r]
        if not rows:
            continue
        name = {"E2": f"E2 {d['dataset'].upper()}", "E4": "E4 (SCAPE template, TOSCA michael)",
                "E6": "E6 (TOSCA michael0 template, SCAPE)"}.get(d["experiment"], d["experiment"])
        pooled = np.concatenate([r["errors_flip_allowed"] for r in rows])
        pub = {k: np.mean([r["published"][k] for r in rows]) if all(k in r.get("published", {}) for r in rows) else None
               for k in ("BlendedMap", "BronsteinGMDS")}
        fmt = lambda v: f"{v:.4f}" if v is not None else "-"  # noqa: E731
        out.append(f"| {name} | {len(rows)} | {np.mean([r['feature_flip_allowed']['mean'] for r in rows]):.4f} | "
                   f"{np.mean([r['feature_no_flip']['mean'] for r in rows]):.4f} | {sum(bool(r['flipped']) for r in rows)} | "
                   f"{np.mean(pooled < 0.05):.1%} | {fmt(pub['BlendedMap'])} | {fmt(pub['BronsteinGMDS'])} |")
    return out


def flag_score(p: dict, which: str):
    """An answer's orientation score: ``"result"``, ``result.orientation`` (the refined map's score
    where stage 5 refined, ``info["refined_orientation"]``; rows written before that was
    ``result.orientation`` carry it there too), or ``"markers"``, the PGSE answer's own
    (``info["orientation_markers"]``; before it existed, the row's ``orientation``)."""
    info = p.get("info", {})
    if which == "result":
        return info.get("refined_orientation", p.get("orientation"))
    return info.get("orientation_markers", p.get("orientation"))


def flag_table(runs: list[tuple[dict, str, str]], thresholds=(0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.85),
               which: str = "result", flag: float = 0.5) -> list[str]:
    """Can the orientation score flag the mirrored answers? The score (:func:`flag_score`) of every
    mirrored and every correct answer over all pairs of ``runs``, and the share of each a threshold
    would flag (``flag``: the line ``result.flagged`` uses)."""
    good, bad = [], []
    for d, label, _ in runs:
        for p in d["pairs"]:
            score = flag_score(p, which)
            if "flipped" not in p or score is None:
                continue
            tag = f"{d['experiment']} {p['source']}->{p['target']}" + "".join(
                f" {k}={p[k]}" for k in ("data_vertices", "holes") if k in p)
            (bad if p["flipped"] else good).append((float(score), tag))
    if not good:
        return []
    g = np.array([x for x, _ in good])
    title = ("### `result.orientation` (the refined map's orientation score) as a flag" if which == "result"
             else "### The PGSE answer's own orientation score (`info[\"orientation_markers\"]`) as a flag")
    out = [title, "",
           f"Over {len(good) + len(bad)} answers of the runs above ({len(bad)} mirrored). Correct answers' scores: "
           f"min {g.min():.3f}, 1% {np.quantile(g, 0.01):.3f}, 5% {np.quantile(g, 0.05):.3f}, median {np.median(g):.3f}. "
           "Mirrored answers: " + (", ".join(f"{t} {x:.3f}" for x, t in sorted(bad)) if bad else "none") + ".", "",
           "| flag when orientation < | mirrored answers flagged | correct answers flagged |", "| --- | --- | --- |"]
    for th in thresholds:
        nb = sum(x < th for x, _ in bad)
        mark = " (`result.flagged`)" if which == "result" and th == flag else ""
        out.append(f"| {th}{mark} | {nb} of {len(bad)} | {100 * float(np.mean(g < th)):.1f}% |")
    return out + [""]


def chirality_flag_table(runs: list[tuple[dict, str, str]], thresholds=(-0.4, -0.3, -0.2, -0.1, 0.0, 0.1)) -> list[str]:
    """The orientation at the template's extremities (``info["chirality"]``) as a flag: its values
    on mirrored, other wrong (over 0.15 no flip) and right answers over all pairs of ``runs``, and
    what ``result.flagged`` (orientation under 0.5, chirality under ``CHIRALITY_FLAG`` or more than
    ``CHIRALITY_GAP`` under a refined candidate's) and other lines would flag."""
    from pgse_torch.handedness.chirality import CHIRALITY_FLAG, CHIRALITY_GAP, best_chirality

    rows = [(p, d) for d, _, _ in runs for p in d["pairs"] if "flipped" in p and "chirality" in p.get("info", {})]
    if not rows:
        return []

    def tag(p, d):
        return f"{d['experiment']} {p['source']}->{p['target']}" + "".join(
            f" {k}={p[k]}" for k in ("data_vertices", "holes") if k in p)

    def chir(p):
        x = p["info"]["chirality"]
        return float("nan") if x is None else float(x)

    def orient(p):
        return float(flag_score(p, "result"))

    def best(p):  # what result.flagged reads as info["chirality_best"], recomputed for runs that lack it
        return best_chirality(p["info"])

    mirrored = [(p, d) for p, d in rows if p["flipped"]]
    other = [(p, d) for p, d in rows if not p["flipped"] and p["feature_no_flip"]["mean"] > 0.15]
    right = [(p, d) for p, d in rows if not p["flipped"] and p["feature_no_flip"]["mean"] <= 0.15]
    g = np.array([chir(p) for p, _ in right])
    g = g[np.isfinite(g)]
    out = ["### The orientation at the extremities (`info[\"chirality\"]`) as a flag", "",
           f"Over {len(rows)} answers of the runs above: {len(mirrored)} mirrored, {len(other)} other wrong ones (over 0.15 "
           f"no flip), {len(right)} right. Right answers' values: min {g.min():.3f}, 1% {np.quantile(g, 0.01):.3f}, "
           f"5% {np.quantile(g, 0.05):.3f}, median {np.median(g):.3f} ({len(right) - len(g)} not measurable). "
           "Mirrored: " + (", ".join(f"{tag(p, d)} {chir(p):.3f}" for p, d in sorted(mirrored, key=lambda x: chir(x[0])))
                           if mirrored else "none") + ". Other wrong: "
           + (", ".join(f"{tag(p, d)} {chir(p):.3f}" for p, d in sorted(other, key=lambda x: chir(x[0]))) if other else "none")
           + ".", "",
           "| flag when orientation < 0.5 or chirality < | mirrored flagged | other wrong flagged | right flagged |",
           "| --- | --- | --- | --- |"]
    def line(what, flagged):
        return (f"| {what} | {sum(flagged(p) for p, _ in mirrored)} of {len(mirrored)} | "
                f"{sum(flagged(p) for p, _ in other)} of {len(other)} | "
                f"{sum(flagged(p) for p, _ in right)} of {len(right)} ({100 * np.mean([flagged(p) for p, _ in right]):.1f}%) |")

    for th in thresholds:
        out.append(line(f"{th}", lambda p, th=th: orient(p) < 0.5 or chir(p) < th))
    out += ["", f"| flag when orientation < 0.5, chirality < {CHIRALITY_FLAG} or a refined candidate's is more than "
                "this above it | mirrored flagged | other wrong flagged | right flagged |", "| --- | --- | --- | --- |"]
    for gap in sorted({0.1, 0.15, CHIRALITY_GAP, 0.3}):
        mark = " (`result.flagged`)" if gap == CHIRALITY_GAP else ""
        out.append(line(f"{gap}{mark}", lambda p, gap=gap: orient(p) < 0.5 or chir(p) < CHIRALITY_FLAG
                        or best(p) - chir(p) > gap))
    return out + [""]


def decision_flag_table(runs: list[tuple[dict, str, str]], thresholds=(0.5, 0.7, 0.8, 0.85, 0.9)) -> list[str]:
    """The hybrid's decision as a flag: mirrored and correct answers by how the answer was decided
    (the isometry decision clear, the search, or the isometry answer kept over a mirrored search
    answer), and the flag "not clear, or orientation under t" for a few t."""
    rows = [(p, d) for d, _, _ in runs for p in d["pairs"] if "flipped" in p and "hybrid_decision" in p.get("info", {})]
    if not rows:
        return []
    kinds = [("isometry", "clear: the isometry decision's answer"), ("search", "not clear: the search's answer"),
             ("isometry (the search's answer scored mirrored)", "not clear: the isometry answer, the search's scoring mirrored"),
             ("isometry (the search's answer is turned)",
              "not clear: the isometry answer, the search's turned or out-read at the extremities (`turn_check`)")]
    out = ["### The hybrid's decision as a flag", "",
           f"Over the {len(rows)} answers above decided by `orientation=\"hybrid\"`, by how each was decided "
           "(`info[\"hybrid_decision\"]`):", "",
           "| decided by | answers | mirrored | correct answers' orientation, min / 5% / median |", "| --- | --- | --- | --- |"]
    for key, what in kinds:
        rs = [p for p, _ in rows if p["info"]["hybrid_decision"] == key]
        g = np.array([float(p["orientation"]) for p in rs if not p["flipped"]])
        spread = f"{g.min():.3f} / {np.quantile(g, 0.05):.3f} / {np.median(g):.3f}" if len(g) else "-"
        out.append(f"| {what} | {len(rs)} | {sum(p['flipped'] for p in rs)} | {spread} |")
    bad = [p for p, _ in rows if p["flipped"]]
    good = [p for p, _ in rows if not p["flipped"]]
    out += ["", "| flag when the answer is not clear and its orientation < | mirrored answers flagged | correct answers flagged |",
            "| --- | --- | --- |"]
    for th in (*thresholds, None):
        def flagged(p, th=th):
            return p["info"]["hybrid_decision"] != "isometry" and (th is None or float(p["orientation"]) < th)
        out.append(f"| {th if th is not None else 'any (every answer not clear)'} | {sum(map(flagged, bad))} of {len(bad)} | "
                   f"{100 * np.mean([flagged(p) for p in good]):.1f}% |")
    return out + [""]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+")
    ap.add_argument("--out", default="BENCHMARKS.md")
    ap.add_argument("--keep-from", default="## Geodesic backends", help="keep the existing file's sections from this heading on")
    ap.add_argument("--cost", default="", help="a bench_matcher.py JSON for the cost section (older format)")
    ap.add_argument("--speed", default=str(ROOT / "results" / "bench_speed.json"), help="a bench_speed.py JSON for the cost section")
    ap.add_argument("--labelling", default=str(ROOT / "results" / "bench_labelling.json"))
    ap.add_argument("--note", action="append", default=[], help="FILE=TEXT: a line printed under that file's table")
    ap.add_argument("--summary", action="store_true", help="print the README's compact accuracy table and stop")
    ap.add_argument("--ablation", action="append", default=[], help="SETTING=VARIANT_SPEC|REFERENCE_SPEC: a row of the ablation table")
    ap.add_argument("--flags", action="store_true", help="a table of the orientation score as a flag of mirrored answers")
    args = ap.parse_args(argv)
    out = Path(args.out)
    tail = ""
    if out.exists() and args.keep_from in out.read_text():
        text = out.read_text()
        tail = text[text.index(args.keep_from):]
    lines = ["# Benchmarks", "", "Generated by `scripts/report.py` from the results JSON named above each table; "
             "protocol: `../shared/benchmarks/PROTOCOL.md`.", ""]
    runs = [load_run(spec) for spec in args.results]
    if args.summary:
        print("\n".join(summary_table(runs)))
        return
    notes = dict(n.split("=", 1) for n in args.note)
    for spec, (d, label, _) in zip(args.results, runs):
        exp = d["experiment"]
        if spec in notes:
            lines += [f"*Note on {label}: {notes[spec]}*", ""]
        if exp == "E1":
            lines += e1_table(d, label)
        elif exp == "E3":
            lines += variant_table(d, label, "data_vertices", "### E3: resolution of the data mesh (model at its working resolution)" + _run_tag(d), "data vertices")
        elif exp == "E5":
            lines += variant_table(d, label, "holes", "### E5: missing data (3 holes cut into the data mesh)" + _run_tag(d), "area removed")
        elif exp == "E7":
            lines += variant_table(d, label, "variant", "### E7: SCAPE mesh000 as the template, TOSCA michael as the data, "
                                   "by data resolution and with holes" + _run_tag(d), "data")
        else:
            lines += e2_table(d, label)
    if args.ablation:
        lines += ablation_table(args.ablation)
    if args.flags:
        lines += flag_table(runs, which="result")
        lines += flag_table(runs, which="markers")
        lines += chirality_flag_table(runs)
        lines += decision_flag_table(runs)
    lines += ["## Plots", "", *plots(runs, out.parent / "docs" / "plots"), ""]
    if args.speed and Path(args.speed).exists():
        lines += speed_section(Path(args.speed), Path(args.labelling))
    elif args.cost and Path(args.cost).exists():
        lines += cost_section(Path(args.cost), Path(args.labelling))
    out.write_text("\n".join(lines) + "\n" + (("\n" + tail) if tail else ""))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
