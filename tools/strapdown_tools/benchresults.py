"""build/bench/results.json: one flat JSON object that every benchmark merges into."""

from __future__ import annotations

import json
import os
import sys


def merge(path: str, values: dict) -> dict:
    """Merge `values` into the flat JSON object at `path` (created if absent)."""
    data = {}
    if os.path.exists(path):
        with open(path) as fh:
            try:
                data = json.load(fh)
            except ValueError:
                data = {}
    data.update(values)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=1, sort_keys=True)
        fh.write("\n")
    os.replace(tmp, path)
    return data


def _parse_value(text: str):
    try:
        return json.loads(text)
    except ValueError:
        return text


if __name__ == "__main__":
    # python -m strapdown_tools.benchresults RESULTS.json key=value ... | --from FILE.json
    if len(sys.argv) < 3:
        print(
            "usage: python -m strapdown_tools.benchresults RESULTS.json key=value ... | --from FILE.json",
            file=sys.stderr,
        )
        sys.exit(2)
    target, rest = sys.argv[1], sys.argv[2:]
    vals = {}
    if rest[0] == "--from":
        with open(rest[1]) as fh:
            vals = json.load(fh)
    else:
        for item in rest:
            k, _, v = item.partition("=")
            vals[k] = _parse_value(v)
    merge(target, vals)
