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

import os
from typing import Mapping

from apfjax import run_files

HEADING = "## Clips"


def write(run_dir: str, record: Mapping) -> None:
    run_files.write_clips(run_dir, dict(record))


def read(run_dir: str) -> dict | None:
    """``clips.json`` with only the clips whose files exist in ``run_dir``; None when
    there is no record or none of its clips is on disk."""
    record = run_files.read_clips(run_dir)
    if record is None:
        return None
    clips = [c for c in record["clips"] if isinstance(c, Mapping) and isinstance(c.get("file"), str)
             and os.path.isfile(os.path.join(run_dir, c["file"]))]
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
    put their section into ``run_dir``'s report.md if it exists."""
    write(run_dir, record)
    text = run_files.read_report(run_dir)
    if text is not None:
        run_files.write_report(run_dir, with_section(text, read(run_dir)))


def with_section(text: str, record: Mapping | None) -> str:
    """report.md ``text`` with its Clips section (the last one) replaced by ``record``'s,
    or removed when ``record`` is None."""
    head = text.split("\n" + HEADING + "\n", 1)[0].rstrip("\n") + "\n"
    return head if record is None else head + "\n" + "\n".join(section(record)).rstrip() + "\n"
