"""What the compiled training loop does per step, read from XLA's optimised HLO text.

A proxy for GPU cost that needs no GPU: the number of top-level operations in the
body of the episode's step loop (each one a kernel launch, or a library call, on a
GPU), by kind, the bytes those operations write, and the copies among them, with the
copies of buffers shaped like a network parameter (a parameter copy per step is
traffic the update does not need). The CPU compiler fuses differently from the GPU's,
so the counts are for comparing two versions of the code on one backend, not GPU
kernel counts.

    stats = loop_stats(compiled.as_text(), param_shapes={(520, 512), ...})  # per run

The step loop is every ``while`` whose metadata names the ``step_loop`` scope (one per
compaction level; see ``compaction.step_until_done``).
"""

from __future__ import annotations

import re
from collections import Counter
from typing import NamedTuple

DTYPE_BYTES = {"pred": 1, "s8": 1, "u8": 1, "s16": 2, "u16": 2, "f16": 2, "bf16": 2, "s32": 4, "u32": 4,
               "f32": 4, "s64": 8, "u64": 8, "f64": 8, "c64": 8, "c128": 16, "token": 0}
# no kernel and no traffic: tuple plumbing, views and literals
FREE = {"parameter", "get-tuple-element", "tuple", "constant", "bitcast", "after-all", "opt-barrier"}
LOOP_SCOPE = "step_loop"  # the jax.named_scope around the step loop (compaction.py)
_ARRAY = re.compile(r"([a-z]+[0-9]*)\[([0-9,]*)\]")
_HEADER = re.compile(r"^(ENTRY )?%(\S+) ")
_INSTR = re.compile(r"^\s*(ROOT )?%(\S+) = ")


class Instr(NamedTuple):
    name: str
    shape: str  # the result type, e.g. "f32[4,520,512]{2,1,0}" or a tuple "(f32[...], s32[])"
    opcode: str
    operands: tuple  # names of the operands
    attrs: str  # everything after the operand list
    root: bool


def arrays(shape: str) -> list:
    """[(dtype, dims)] of the arrays in a result type (one for an array, each element of a tuple)."""
    return [(t, tuple(int(d) for d in dims.split(",") if d)) for t, dims in _ARRAY.findall(shape)]


def nbytes(shape: str) -> int:
    total = 0
    for dtype, dims in arrays(shape):
        n = DTYPE_BYTES.get(dtype, 4)
        for d in dims:
            n *= d
        total += n
    return total


def _split_type(rest: str) -> tuple:
    """'TYPE opcode(...)...' -> (TYPE, 'opcode(...)...'); TYPE may be a parenthesised tuple."""
    if rest.startswith("("):
        depth = 0
        for i, ch in enumerate(rest):
            depth += ch == "("
            depth -= ch == ")"
            if depth == 0:
                return rest[: i + 1], rest[i + 1:].lstrip()
    head, _, tail = rest.partition(" ")
    return head, tail


def _instruction(line: str) -> Instr | None:
    m = _INSTR.match(line)
    if not m:
        return None
    shape, rest = _split_type(line[m.end():])
    opcode, _, rest = rest.partition("(")
    depth, i = 1, 0
    while depth and i < len(rest):
        depth += rest[i] == "("
        depth -= rest[i] == ")"
        i += 1
    operands = tuple(re.findall(r"%([^\s,()]+)", rest[: i - 1]))
    return Instr(m.group(2), shape, opcode, operands, rest[i:], bool(m.group(1)))


def parse(text: str) -> dict:
    """HLO module text -> {computation name: [Instr]}."""
    comps, current = {}, None
    for line in text.splitlines():
        if current is None:
            m = _HEADER.match(line)
            if m and line.rstrip().endswith("{"):
                current = comps.setdefault(m.group(2), [])
            continue
        if line.startswith("}"):
            current = None
            continue
        ins = _instruction(line)
        if ins is not None:
            current.append(ins)
    return comps


def _attr(ins: Instr, key: str) -> str | None:
    m = re.search(key + r"=%?([^\s,}]+)", ins.attrs)
    return m.group(1) if m else None


def _written(ins: Instr, comps: dict, shapes: dict | None = None) -> int:
    """Bytes an operation writes: its result, except that an in-place update (a
    dynamic-update-slice or scatter, alone or as a fusion's root) writes its update
    only. ``shapes``: {name: result type} of the computation holding ``ins``."""
    def in_place(root: Instr, body: list) -> int | None:
        shapes = {i.name: i.shape for i in body}
        if root.opcode == "dynamic-update-slice":
            return nbytes(shapes.get(root.operands[1], ""))
        if root.opcode == "scatter":
            return nbytes(shapes.get(root.operands[-1], ""))
        return None

    if ins.opcode == "while":  # its body's writes, trip-count times (1 if unknown)
        body = _attr(ins, "body") or ""
        ops, _ = body_ops(comps, body)
        inner = {i.name: i.shape for i in comps.get(body, [])}
        return (_trip_count(ins) or 1) * sum(_written(i, comps, inner) for i in ops)
    if ins.opcode in ("dynamic-update-slice", "scatter"):
        update = ins.operands[1] if ins.opcode == "dynamic-update-slice" else ins.operands[-1]
        return nbytes((shapes or {}).get(update, ""))
    if ins.opcode == "fusion":
        body = comps.get(_attr(ins, "calls") or "", [])
        root = next((i for i in body if i.root), None)
        if root is not None:
            if root.opcode == "tuple":
                by_name = {i.name: i for i in body}
                total = 0
                for op in root.operands:
                    part = by_name.get(op)
                    w = in_place(part, body) if part is not None else None
                    total += w if w is not None else nbytes(part.shape if part is not None else "")
                return total
            w = in_place(root, body)
            if w is not None:
                return w
    return nbytes(ins.shape)


def kind(ins: Instr, comps: dict) -> str:
    """'fusion:kLoop', 'custom-call:__cublas$gemm', 'copy', 'while', ..."""
    if ins.opcode == "fusion":
        return f"fusion:{_attr(ins, 'kind') or '?'}"
    if ins.opcode == "custom-call":
        return f"custom-call:{(_attr(ins, 'custom_call_target') or '?').strip(chr(34))}"
    return ins.opcode


def _trip_count(ins: Instr) -> int | None:
    m = re.search(r'"known_trip_count":\{"n":"(\d+)"\}', ins.attrs)
    return int(m.group(1)) if m else None


def body_ops(comps: dict, body: str) -> tuple:
    """(top-level ops [Instr] of computation ``body``, with ``call``s inlined, nested
    ``while``s kept as one op each) and Counter of ops inside fusions by opcode."""
    ops, inner = [], Counter()
    for ins in comps.get(body, []):
        if ins.opcode in FREE:
            continue
        if ins.opcode == "call":
            sub_ops, sub_inner = body_ops(comps, _attr(ins, "to_apply") or "")
            ops += sub_ops
            inner += sub_inner
            continue
        ops.append(ins)
        if ins.opcode == "fusion":
            inner.update(i.opcode for i in comps.get(_attr(ins, "calls") or "", []))
    return ops, inner


def _called(comps: dict, name: str) -> list:
    """``name`` and the computations its ``call``s inline (whose ops ``body_ops`` returns)."""
    out = [name]
    for ins in comps.get(name, []):
        if ins.opcode == "call":
            out += _called(comps, _attr(ins, "to_apply") or "")
    return out


def loop_whiles(comps: dict) -> list:
    """The step-loop ``while`` instructions (one per compaction level), outermost first."""
    def op_name(i):
        m = re.search(r'op_name="([^"]*)"', i.attrs)
        return m.group(1) if m else ""

    # the loop's own while: its op_name ends in the scope (loops inside its body extend it)
    found = [i for body in comps.values() for i in body
             if i.opcode == "while" and op_name(i).endswith(f"{LOOP_SCOPE}/while")]
    return sorted(found, key=lambda i: -nbytes(i.shape))


def loop_stats(text: str, param_shapes=frozenset()) -> dict:
    """Statistics of each step-loop body in HLO ``text``: top-level ops per loop step
    by kind, the bytes they write, the ops inside fusions that are gathers, scatters or
    slices, nested loops, and the copies (``param_copies``: those whose shape after the
    leading run axis is in ``param_shapes``, tuples of per-run dims)."""
    comps = parse(text)
    levels = []
    for w in loop_whiles(comps):
        body = _attr(w, "body") or ""
        ops, inner = body_ops(comps, body)
        shapes = {i.name: i.shape for c in _called(comps, body) for i in comps.get(c, [])}
        copies = [arrays(i.shape)[0] for i in ops if i.opcode == "copy"]
        nested = [i for i in ops if i.opcode == "while"]
        nested_ops = sum((_trip_count(i) or 1) * len(body_ops(comps, _attr(i, "body") or "")[0]) for i in nested)
        param_copies = [c for c in copies if c[1][1:] in param_shapes]  # any batch size
        copy_bytes = lambda cs: sum(nbytes(f"{t}[{','.join(map(str, d))}]") for t, d in cs)  # noqa: E731
        levels.append({
            "carry_bytes": nbytes(w.shape),
            "ops": len(ops),
            "ops_by_kind": dict(Counter(kind(i, comps) for i in ops).most_common()),
            "bytes_written": sum(_written(i, comps, shapes) for i in ops),
            "inside_fusions": {k: inner[k] for k in ("gather", "scatter", "dynamic-slice", "dynamic-update-slice",
                                                      "concatenate", "slice") if inner[k]},
            "nested_loops": len(nested), "nested_loop_ops_per_step": nested_ops,
            "copies": len(copies), "copy_bytes": copy_bytes(copies),
            "param_copies": len(param_copies), "param_copy_bytes": copy_bytes(param_copies),
        })
    return {"levels": levels}
