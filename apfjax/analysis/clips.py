"""The report's Clips section (``report --clips``) and the record it is rebuilt from.

``report --clips`` renders one greedy episode of the best and the worst seed of each
agent beside the figures and records them in ``clips.json``: the window that ranked
the seeds, the training episodes of the policies shown, and per clip its agent, which
one (best / worst), seed id, last-window mean return, the greedy episode's return and
length, and its file name. Every rewrite of report.md (``write_report``, e.g. after a
resume) rebuilds the section from that record, listing the clips whose files are on
disk, so the section stays as long as its clips do.
"""

from __future__ import annotations

import json
import os
from typing import Mapping

FILE = "clips.json"
HEADING = "## Clips"


def write(run_dir: str, record: Mapping) -> None:
    from apfjax.io_utils import write_json

    write_json(os.path.join(run_dir, FILE), dict(record))


def read(run_dir: str) -> dict | None:
    """``clips.json`` with only the clips whose files exist in ``run_dir``; None when
    there is no readable record or none of its clips is on disk."""
    try:
        with open(os.path.join(run_dir, FILE)) as fh:
            record = json.load(fh)
        clips = [c for c in record["clips"] if os.path.isfile(os.path.join(run_dir, c["file"]))]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return {**record, "clips": clips} if clips else None


def section(record: Mapping) -> list[str]:
    """The Clips section's markdown lines."""
    window = record["window"]
    lines = [HEADING, "", f"One greedy episode per clip of the policies after {record['episodes_done']} training "
             f"episodes; best / worst = highest / lowest mean return over their last {window} training episodes.", ""]
    for c in record["clips"]:
        lines.append(f"- {c['agent']} {c['which']} seed {c['seed']} (last-{window} mean return {c['score']:.1f}; "
                     f"greedy episode: return {c['return']:.1f}, {c['length']} steps): [{c['file']}]({c['file']})")
    return lines + [""]


def add_to_report(run_dir: str, record: Mapping) -> None:
    """Record new clips (``record``, as ``policies.render.report_clips`` returns it) and
    put their section into ``run_dir/report.md`` if it exists."""
    from apfjax.io_utils import write_text

    write(run_dir, record)
    md = os.path.join(run_dir, "report.md")
    if os.path.exists(md):
        with open(md) as fh:
            write_text(md, with_section(fh.read(), read(run_dir)))


def with_section(text: str, record: Mapping | None) -> str:
    """report.md ``text`` with its Clips section (the last one) replaced by ``record``'s,
    or removed when ``record`` is None."""
    head = text.split("\n" + HEADING + "\n", 1)[0].rstrip("\n") + "\n"
    return head if record is None else head + "\n" + "\n".join(section(record)).rstrip() + "\n"
