#!/usr/bin/env python3
"""The summary of a femo sweep (the Snakefile's summary rule; `femo sweep` copies this file
into the sweep's folder).

    python3 summary.py sweep.json summary.csv summary.html

summary.csv: one row per model: its parameters (the swept axes), the gestational age, the
least distances from the maternal skin to the fetus and to its brain, the fat volume, the
wall margin, each tissue's mass and the total, and the model's time and peak memory (the sum
of its steps' times as they were computed, shared steps included, and the largest step's
peak). summary.html: the table and one figure per measure against GA, one panel per swept
axis coloured by its values (matplotlib, Agg; the pictures inlined, no scripts).
"""
import base64
import csv
import html
import io
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def rows_of(manifest, root):
    """One dict per model, in the sweep's order."""
    rows, tissues = [], []
    for m in manifest["models"]:
        with open(os.path.join(root, m["dir"], "report.json")) as f:
            r = json.load(f)
        row = {"model": m["name"]}
        for k, v in m["params"].items():
            row[k] = v
        row["ga_weeks"] = m.get("ga") or ""
        sd = r.get("skin_distance", {})
        row["skin_to_fetus_mm"] = sd.get("fetal_body", {}).get("mm", "")
        row["skin_to_fetal_brain_mm"] = sd.get("fetal_brain", {}).get("mm", "")
        by_name = {t["tissue"]: t for t in r.get("tissues", [])}
        row["fat_volume_ml"] = by_name.get("maternal_fat", {}).get("volume_ml", 0.0)
        row["least_wall_margin_mm"] = r.get("least_wall_margin_mm", "")
        row["total_mass_kg"] = r.get("total_mass_kg", "")
        for t in r.get("tissues", []):
            if t["tissue"] not in tissues:
                tissues.append(t["tissue"])
        for name, t in by_name.items():
            row["mass_g:" + name] = t.get("mass_g", "")
        row["seconds"] = r.get("seconds_steps", "")
        row["peak_memory_mb"] = r.get("peak_memory_mb", "")
        rows.append(row)
    for row in rows:
        for t in tissues:
            row.setdefault("mass_g:" + t, 0.0)
    return rows, tissues


MEASURES = [
    ("skin_to_fetus_mm", "skin to fetus, mm"),
    ("skin_to_fetal_brain_mm", "skin to fetal brain, mm"),
    ("fat_volume_ml", "fat volume, ml"),
    ("least_wall_margin_mm", "least wall margin, mm"),
    ("total_mass_kg", "total mass, kg"),
    ("seconds", "time, s"),
    ("peak_memory_mb", "peak memory, MB"),
]


def figure(rows, axes, key, label):
    """One measure against GA (or the first axis), a panel per swept axis coloured by it."""
    xkey = "ga_weeks" if any(r["ga_weeks"] != "" for r in rows) else axes[0]
    colour_axes = [a for a in axes if not (xkey == "ga_weeks" and a == "ga")] or axes
    fig, panels = plt.subplots(1, len(colour_axes), figsize=(4.2 * len(colour_axes), 3.2),
                               squeeze=False)
    for panel, axis in zip(panels[0], colour_axes):
        values = []
        for r in rows:
            if r[axis] not in values:
                values.append(r[axis])
        cmap = plt.get_cmap("viridis" if len(values) > 10 else "tab10")
        # A line joins the models that differ in GA only; its colour is this panel's axis.
        others = [a for a in axes if a != axis and not (xkey == "ga_weeks" and a == "ga")
                  and a != xkey]
        lines = {}
        for r in rows:
            if r[key] == "" or r[xkey] == "":
                continue
            lines.setdefault((str(r[axis]),) + tuple(str(r[a]) for a in others), []).append(r)
        labelled = set()
        for line, members in lines.items():
            i = [str(v) for v in values].index(line[0])
            colour = cmap(i / max(1, len(values) - 1)) if len(values) > 10 else cmap(i)
            pts = sorted((float(r[xkey]), float(r[key])) for r in members)
            panel.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color=colour,
                       label=None if line[0] in labelled else line[0], markersize=4,
                       linewidth=1, alpha=0.8)
            labelled.add(line[0])
        panel.set_xlabel("gestational age, weeks" if xkey == "ga_weeks" else xkey)
        panel.set_ylabel(label)
        panel.set_title("by " + axis, fontsize=9)
        panel.grid(True, alpha=0.3)
        if len(values) <= 12:
            panel.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode()


def main(argv):
    if len(argv) != 4:
        sys.stderr.write("usage: summary.py sweep.json summary.csv summary.html\n")
        return 2
    manifest_path, csv_path, html_path = argv[1:]
    with open(manifest_path) as f:
        manifest = json.load(f)
    root = os.path.dirname(os.path.abspath(manifest_path))
    axes = [a["name"] for a in manifest["axes"]]
    rows, tissues = rows_of(manifest, root)
    columns = ["model"] + axes + ["ga_weeks"] + [k for k, _ in MEASURES[:5]]
    columns += ["mass_g:" + t for t in tissues] + ["seconds", "peak_memory_mb"]
    columns = list(dict.fromkeys(columns))
    with open(csv_path + ".tmp", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    os.replace(csv_path + ".tmp", csv_path)

    def cell(v):
        return "%.4g" % v if isinstance(v, float) else html.escape(str(v))

    page = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>%s</title>" %
            html.escape(manifest.get("name") or "femo sweep"),
            "<style>body{font-family:sans-serif;margin:1em}table{border-collapse:collapse;"
            "font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
            "</style></head><body>",
            "<h1>%s</h1>" % html.escape(manifest.get("name") or "femo sweep"),
            "<p>%d models; spec %s; femo %s.</p>" % (
                len(rows), html.escape(manifest.get("spec", "")),
                html.escape(manifest.get("femo_version", "")))]
    for key, label in MEASURES:
        page.append("<h2>%s</h2><img alt='%s' src='data:image/png;base64,%s'>" % (
            html.escape(label), html.escape(key), figure(rows, axes, key, label)))
    shown = [c for c in columns if not c.startswith("mass_g:")] + ["mass_g:" + t for t in tissues]
    page.append("<h2>Models</h2><table><tr>%s</tr>" %
                "".join("<th>%s</th>" % html.escape(c) for c in shown))
    for r in rows:
        page.append("<tr>%s</tr>" % "".join("<td>%s</td>" % cell(r.get(c, "")) for c in shown))
    page.append("</table></body></html>\n")
    with open(html_path + ".tmp", "w") as f:
        f.write("\n".join(page))
    os.replace(html_path + ".tmp", html_path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
