"""A campaign's ``report.html``: its tables, RMSE per row beside the paper's, the spread over seeds,
and a link to every run's own report (one self-contained file in the campaign's ``--out``)."""
from __future__ import annotations

import html
import math
import statistics
from collections.abc import Callable
from pathlib import Path

from tools.run_report import IMAGE_CHECK, PAGE_STYLE, figure_png, img_tag

# The paper's columns, by our case: (estimation+PTAM, estimation+GT, none+GT)
PAPER_COLUMN = {"paper+vo": 0, "paper+gt": 1, "none+gt": 2}


def markdown_to_html(md: str) -> str:
    """The campaign's markdown (paragraphs and pipe tables) as HTML."""
    parts, table = [], []
    for line in md.splitlines() + [""]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if not all(set(c) <= {"-"} for c in cells):
                table.append(cells)
            continue
        if table:
            head, *body = table
            parts.append("<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head) + "</tr>"
                         + "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in body)
                         + "</table>")
            table = []
        if line.strip():
            parts.append(f"<p>{html.escape(line)}</p>")
    return "\n".join(parts)


def rmse_figure(rows: list, cases: list[str], results: list[dict]):
    """Per case: mean ± std over seeds per row, each seed as a dot, the paper's value as a diamond."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(cases), figsize=(3.2 * len(cases), 3.6), sharey=True, squeeze=False)
    for ax, case in zip(axes[0], cases):
        for x, row in enumerate(rows):
            values = [r["rmse_cm"] for r in results if r["row"] == row.label and r["case"] == case
                      and r.get("rmse_cm") is not None and not math.isnan(r["rmse_cm"])]
            if values:
                ax.scatter([x] * len(values), values, s=10, color="tab:blue", alpha=0.5)
                spread = statistics.stdev(values) if len(values) > 1 else 0.0
                ax.errorbar([x + 0.15], [statistics.mean(values)], yerr=[spread], fmt="o", color="tab:blue",
                            capsize=3, label="ours: mean ± std" if x == 0 else None)
            if row.paper and case in PAPER_COLUMN:
                ax.scatter([x - 0.15], [row.paper[PAPER_COLUMN[case]]], marker="D", color="tab:red",
                           label="paper" if x == 0 else None)
        ax.set_xticks(range(len(rows)), [row.label for row in rows], rotation=30, fontsize=8)
        ax.set_title(case)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("RMSE of dots (cm)")
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def write_campaign_report(out: Path, title: str, md: str, rows: list, cases: list[str], results: list[dict],
                          run_folder: Callable[[dict], str]) -> Path:
    links = []
    for r in sorted(results, key=lambda r: (str(r["row"]), r["case"], r["seed"])):
        name = run_folder(r)
        target = f"{name}/report.html" if (out / name / "report.html").exists() else f"{name}/report.json"
        label = html.escape(f"{r['row']} {r['case']} seed {r['seed']}")
        links.append(f"<li><a href='{html.escape(target)}'>{label}</a>: {r.get('rmse_cm', math.nan):.2f} cm, "
                     f"exit {r['exit']}</li>")
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{PAGE_STYLE}</style></head><body><h1>{html.escape(title)}</h1>"
            f"<figure>{img_tag(figure_png(rmse_figure(rows, cases, results)), 'RMSE per row')}<figcaption>RMSE per "
            "row and case: each seed (dots), mean ± std (circle), the paper's value (diamond)</figcaption></figure>"
            f"{markdown_to_html(md)}<h2>Runs</h2><ul>{''.join(links)}</ul>{IMAGE_CHECK}</body></html>\n")
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
