#!/usr/bin/env python3
"""Read back what `meshwatch tune --rrd FILE --png DIR` wrote, with Rerun's
own reader and with Pillow, and print what is there as JSON for the Rust
test (tests/tune.rs) to check against the sweep's CSV.

Usage: check_tune_rrd.py SWEEP.rrd [--png DIR]

Prints, for the .rrd: the stores, every entity, the trade-off's points (their
positions and colours), labels and Pareto line, each distribution's bars
(count, sum of the percentages) and bound positions, and the blueprint's
views (class, name, origin); for each PNG in DIR: its size and the number of
distinct colours. Exits 1 with the reason on stderr when a file does not read.
"""

import argparse
import json
import os
import sys

from rerun.experimental import RrdReader


def static_components(reader, store=None):
    """entity -> {component column: its last value}: everything meshwatch
    tune logs is static, and a blueprint's rows are on its own timeline."""
    out = {}
    for chunk in reader.stream(store=store):
        rb = chunk.to_record_batch()
        row = out.setdefault(chunk.entity_path, {})
        for name, col in zip(rb.schema.names, rb.columns):
            if name.startswith("rerun.controls") or name in ("log_time", "log_tick", "blueprint"):
                continue
            values = [v for v in col.to_pylist() if v is not None]
            if values:
                row[name] = values[-1]
    return out


def rrd_summary(path):
    reader = RrdReader(path)
    recordings, blueprints = reader.recordings(), reader.blueprints()
    data = static_components(reader)
    s = {
        "recordings": len(recordings),
        "blueprints": len(blueprints),
        "application_id": recordings[0].application_id if recordings else None,
        "entities": sorted(data),
    }
    settings = data.get("/tradeoff/settings", {})
    s["points"] = settings.get("Points2D:positions", [])
    s["point_colors"] = settings.get("Points2D:colors", [])
    s["labels"] = data.get("/tradeoff/labels", {}).get("Points2D:labels", [])
    s["front"] = data.get("/tradeoff/front", {}).get("LineStrips2D:strips", [])
    s["defaults"] = len(data.get("/tradeoff/defaults", {}).get("Ellipses2D:centers", []))
    s["axis_labels"] = data.get("/tradeoff/axes", {}).get("Points2D:labels", [])
    hist = {}
    for entity, comps in data.items():
        parts = entity.strip("/").split("/")
        if len(parts) != 3 or parts[0] != "alarm_rates":
            continue
        k, leaf = parts[1], parts[2]
        h = hist.setdefault(k, {})
        values = comps.get("BarChart:values")
        abscissa = comps.get("BarChart:abscissa")
        # One tensor per row: [{"shape": [n], "buffer": [...]}].
        flat = lambda t: (t[0].get("buffer") or []) if t else []
        if leaf.startswith("nominal_pairs"):
            v = flat(values)
            h.setdefault("series", []).append({"bars": len(v), "sum": sum(v), "x": flat(abscissa)[:1]})
        else:
            h[leaf] = flat(abscissa)
    s["distributions"] = hist
    views = []
    if blueprints:
        bp = static_components(reader, blueprints[0])
        for entity, comps in bp.items():
            if "ViewBlueprint:class_identifier" in comps:
                one = lambda c: (comps.get(c) or [None])[0]
                views.append({
                    "class": one("ViewBlueprint:class_identifier"),
                    "name": one("ViewBlueprint:display_name"),
                    "origin": one("ViewBlueprint:space_origin"),
                })
    s["views"] = sorted(views, key=lambda v: (v["class"], v["origin"] or ""))
    return s


def png_summary(directory):
    from PIL import Image

    out = {}
    for name in sorted(os.listdir(directory)):
        if not name.endswith(".png"):
            continue
        path = os.path.join(directory, name)
        with Image.open(path) as im:
            im.load()
            rgb = im.convert("RGB")
            colours = rgb.getcolors(maxcolors=1 << 24)
            out[name] = {"format": im.format, "size": list(im.size), "colours": len(colours)}
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rrd")
    ap.add_argument("--png")
    args = ap.parse_args()
    try:
        summary = {"rrd": rrd_summary(args.rrd)}
        if args.png:
            summary["png"] = png_summary(args.png)
    except Exception as e:  # the reason, for the Rust test's message
        print(f"check_tune_rrd.py: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(1)
    json.dump(summary, sys.stdout)


if __name__ == "__main__":
    main()
