"""Fixed-size trajectory priority queue: the best ``capacity`` episodes by return.

Entries are kept sorted by return, highest first, in static-shape arrays inside the
jitted train state. An entry holds the episode's environment return, its potential
states (integer cell indices, from s0 to the last s') and how many of them are valid.

The good / bad split (``SPLITS``, config ``apf.split``), with n = count · good_fraction:

- ``top_fraction``: the top floor(n) (at least 1) are good; a drawn bad entry stays
  bad; no APF update while the best return equals the worst.
- ``ties_good``: the top ceil(n) (at least 1) and every entry tied with the last of
  them are good; no update while the best return equals the worst.
- ``exact_relabel``: the top floor(n) (at least 1) are good; a drawn bad entry tied
  with the last good return is labelled good; no update while the best return equals
  that of the bad entry at the highest heap position (see below).

``top_fraction`` is the paper's text (the first 50% are good), ``ties_good`` our
choice (ties at the threshold count as good), ``exact_relabel`` the authors' code. Their
queue is a Python ``heapq`` min-heap of trajectories that compare by return alone:
while it is not full a trajectory is pushed; once full, the root (a lowest entry) is
popped and the newcomer pushed if its return is strictly higher, else the popped entry
is pushed back (so the heap's array order changes even when the newcomer is refused).
Updates start once count >= good_batch / good_fraction (``apf.min_trajectories:
auto``); ``heapq.nlargest(int(count * fraction))`` over the array gives the good
entries, the rest in array order the bad ones, and an update is skipped when the best
return equals that of the last bad entry in the array.

So under ``exact_relabel`` the queue also holds ``HeapOrder``: the returns in that
heap's array order, maintained with heapq's own sift rules, and each heap position's
sorted slot; the entry that leaves a full queue is the heap's root. Among entries tied
at the cut the good ones are those at the lowest heap positions. That is the set
``nlargest`` returns whenever no entry above the cut follows, in the array, the point
where its running minimum reaches the cut; in particular whenever every good entry has
the cut's return, which is the only case in which the skip rule depends on the tie
order, so the skip decision is always the authors'. Otherwise ``nlargest``'s own heap
may keep other tied entries: which equal-return trajectories are drawn from the good
group rather than the bad one can differ (drawn either way, they are labelled good).
Under the other splits the entry that leaves is the newest of the lowest returns and
ties at the cut are taken oldest first.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class HeapOrder(NamedTuple):
    """The entries in the array order of Python's ``heapq`` min-heap by return."""

    returns: jax.Array  # (K,) float32, heap array order; -inf past count
    slots: jax.Array  # (K,) int32, the sorted slot of the entry at each heap position (any past count)


class Queue(NamedTuple):
    returns: jax.Array  # (K,) float32, descending; -inf in empty slots
    lengths: jax.Array  # (K,) int32, number of valid states per entry
    states: jax.Array  # (K, T, Z) int32 cell indices
    count: jax.Array  # () int32, filled slots
    heap: HeapOrder | None = None  # tracked only for the splits that need it (``needs_heap``)


SPLITS = ("top_fraction", "ties_good", "exact_relabel")


def needs_heap(rule: str) -> bool:
    """Whether split ``rule`` reads the heap order (``init(..., heap_order=True)``)."""
    if rule not in SPLITS:
        raise ValueError(f"split={rule!r}; allowed values: {list(SPLITS)}")
    return rule == "exact_relabel"


def init(capacity: int, max_states: int, state_dim: int, heap_order: bool = False) -> Queue:
    heap = None
    if heap_order:
        heap = HeapOrder(jnp.full((capacity,), -jnp.inf, jnp.float32), jnp.zeros((capacity,), jnp.int32))
    return Queue(
        returns=jnp.full((capacity,), -jnp.inf, jnp.float32),
        lengths=jnp.zeros((capacity,), jnp.int32),
        states=jnp.zeros((capacity, max_states, state_dim), jnp.int32),
        count=jnp.zeros((), jnp.int32),
        heap=heap,
    )


def insert(queue: Queue, ret: jax.Array, states: jax.Array, length: jax.Array, mask=True) -> Queue:
    """Insert one trajectory, keeping the order; when full, it replaces a lowest entry
    only if its return is strictly higher (the newest of the lowest, or the heap's root
    when the queue tracks ``HeapOrder``). Among equal returns the older entry stays
    first. ``states``: (T, Z); ``length``: valid states in it."""
    capacity = queue.returns.shape[0]
    ret = ret.astype(jnp.float32)
    full = queue.count >= capacity
    accept = jnp.logical_and(mask, jnp.logical_or(~full, ret > queue.returns[-1]))
    filled = jnp.arange(capacity) < queue.count
    pos = jnp.sum(filled & (queue.returns >= ret))
    # the slot that leaves (or the free one): entries in (pos, gone] move down by one
    gone = capacity - 1 if queue.heap is None else jnp.where(full, queue.heap.slots[0], queue.count)
    idx = jnp.arange(capacity)
    src = jnp.where((idx > pos) & (idx <= gone), idx - 1, idx)
    at_pos = (idx == pos) & accept

    def place(old, new):
        shifted = jnp.where(accept, old[src], old)
        cond = at_pos.reshape((-1,) + (1,) * (old.ndim - 1))
        return jnp.where(cond, new, shifted)

    heap = queue.heap
    if heap is not None:  # a refused newcomer still reorders a full heap (pop, push back)
        moved = _heap_insert(heap, queue.count, full, accept, ret, pos, gone)
        heap = jax.tree.map(lambda new, old: jnp.where(mask, new, old), moved, heap)
    return Queue(
        returns=place(queue.returns, ret),
        lengths=place(queue.lengths, length.astype(jnp.int32)),
        states=place(queue.states, states.astype(jnp.int32)),
        count=jnp.minimum(queue.count + accept.astype(jnp.int32), capacity),
        heap=heap,
    )


# ------------------------------------------------------------------ heapq's array order
def _levels(capacity: int) -> int:
    return max(capacity.bit_length(), 1)  # a sift path is at most this long


def _sift_down(r, s, pos, item_r, item_s):
    """CPython's ``heapq._siftdown(heap, 0, pos)`` for ``item`` at ``pos``: move it
    toward the root past every parent that is strictly greater."""

    def step(_, carry):
        r, s, pos, done = carry
        parent = jnp.maximum((pos - 1) >> 1, 0)
        move = ~done & (pos > 0) & (item_r < r[parent])
        r = r.at[pos].set(jnp.where(move, r[parent], r[pos]))
        s = s.at[pos].set(jnp.where(move, s[parent], s[pos]))
        return r, s, jnp.where(move, parent, pos), done | ~move

    r, s, pos, _ = jax.lax.fori_loop(0, _levels(r.shape[0]), step, (r, s, pos, jnp.zeros((), bool)))
    return r.at[pos].set(item_r), s.at[pos].set(item_s)


def _replace_root(r, s, n, item_r, item_s):
    """CPython's ``heapq._siftup(heap, 0)`` after ``heap[0] = item`` (as heappop does
    with the last entry) over ``n`` entries: move the smaller child up (the right one
    when the two are equal) down to a leaf, then sift ``item`` down from that leaf."""
    last = r.shape[0] - 1

    def step(_, carry):
        r, s, pos = carry
        child = 2 * pos + 1
        right = child + 1
        go = child < n
        c, rc = jnp.minimum(child, last), jnp.minimum(right, last)
        pick = jnp.where((right < n) & ~(r[c] < r[rc]), rc, c)
        r = r.at[pos].set(jnp.where(go, r[pick], r[pos]))
        s = s.at[pos].set(jnp.where(go, s[pick], s[pos]))
        return r, s, jnp.where(go, pick, pos)

    r, s, leaf = jax.lax.fori_loop(0, _levels(r.shape[0]), step, (r, s, jnp.zeros((), jnp.int32)))
    return _sift_down(r, s, leaf, item_r, item_s)


def _heap_insert(heap: HeapOrder, count, full, accept, ret, pos, gone) -> HeapOrder:
    """The heap after one insert attempt of ``ret`` (sorted slot ``pos``; if
    ``accept``, the entries in slots [pos, gone) moved down one slot): heappush while
    not full; when full, heappop, then heappush of the newcomer if accepted, else of
    the popped root."""
    capacity = heap.returns.shape[0]
    moves = accept & (heap.slots >= pos) & (heap.slots < gone)
    r, s = heap.returns, jnp.where(moves, heap.slots + 1, heap.slots)
    pushed = _sift_down(r, s, jnp.minimum(count, capacity - 1), ret, pos)
    last = capacity - 1  # heappop: the last entry goes to the root and sifts over the others
    popped = _replace_root(r, s, jnp.int32(last), r[last], s[last])
    item_r, item_s = jnp.where(accept, ret, r[0]), jnp.where(accept, pos, s[0])
    repushed = _sift_down(*popped, jnp.int32(last), item_r, item_s)
    return HeapOrder(*(jnp.where(full, a, b) for a, b in zip(repushed, pushed)))


# ------------------------------------------------------------------ good / bad
def _n_good(queue: Queue, good_fraction, rule: str) -> jax.Array:
    """How many top entries are good: count · good_fraction rounded up (ties_good) or
    down (the others; float32, as ``int(count * fraction)`` wherever the product is not
    within float32 rounding of an integer), at least 1."""
    capacity = queue.returns.shape[0]
    rounding = jnp.ceil if rule == "ties_good" else jnp.floor
    return jnp.clip(rounding(queue.count * good_fraction).astype(jnp.int32), 1, capacity)


def _heap_good(queue: Queue, n_good) -> jax.Array:
    """(K,) bool over heap positions: the ``n_good`` highest returns, ties at the cut
    taken from the lowest heap positions."""
    capacity = queue.returns.shape[0]
    h = queue.heap
    filled = jnp.arange(capacity) < queue.count
    cut = queue.returns[n_good - 1]
    above = filled & (h.returns > cut)
    tied = filled & (h.returns == cut)
    return above | (tied & (jnp.cumsum(tied) <= n_good - jnp.sum(above)))


def _checked_heap(queue: Queue, rule: str) -> None:
    if needs_heap(rule) and queue.heap is None:
        raise ValueError(f"split={rule!r} needs a queue made with init(..., heap_order=True)")


def split(queue: Queue, good_fraction, rule: str = "top_fraction") -> tuple[jax.Array, jax.Array]:
    """Good / bad masks (K,) bool over the stored (sorted) entries, by ``rule``:

    - ``"top_fraction"``: exactly the top floor(count · good_fraction) (at least 1);
      ties at the cut are taken oldest first;
    - ``"ties_good"``: the top ceil(count · good_fraction) (at least 1) and every entry
      tied with the last of them;
    - ``"exact_relabel"``: exactly the top floor(count · good_fraction) (at least 1),
      ties at the cut taken from the lowest heap positions; tied entries below the cut
      stay bad here, ``sample`` relabels them once drawn.
    """
    capacity = queue.returns.shape[0]
    _checked_heap(queue, rule)
    filled = jnp.arange(capacity) < queue.count
    n_good = _n_good(queue, good_fraction, rule)
    if rule == "ties_good":
        good = filled & (queue.returns >= queue.returns[n_good - 1])
    elif rule == "top_fraction":
        good = filled & (jnp.arange(capacity) < n_good)
    else:  # heap positions past count hold no entry: their (out of range) slot is dropped
        slots = jnp.where(jnp.arange(capacity) < queue.count, queue.heap.slots, capacity)
        good = jnp.zeros(capacity, bool).at[slots].set(_heap_good(queue, n_good), mode="drop")
    return good, filled & ~good


def sample(queue: Queue, rng: jax.Array, n_good: int, n_bad: int, good_fraction, rule: str = "top_fraction"):
    """Draw ``n_good`` good and ``n_bad`` bad entries without replacement (``split``'s
    groups under ``rule``).

    Returns (idx (n,), valid (n,) bool, is_good (n,) bool) with n = n_good + n_bad.
    If a group has fewer members than asked, the extra draws are marked invalid.
    Only with ``rule="exact_relabel"`` a drawn bad entry whose return equals the last
    good entry's (the floor(count · good_fraction)-th best) is labelled good
    (``is_good`` true), as the authors' code does; under the other rules every bad
    draw is labelled bad.
    """
    good, bad = split(queue, good_fraction, rule)
    key_good, key_bad = jax.random.split(rng)

    def draw(key, members, k):
        score = jnp.where(members, jax.random.uniform(key, members.shape), -1.0)
        _, idx = jax.lax.top_k(score, k)
        return idx, members[idx]

    idx_g, ok_g = draw(key_good, good, n_good)
    idx_b, ok_b = draw(key_bad, bad, n_bad)
    idx = jnp.concatenate([idx_g, idx_b])
    valid = jnp.concatenate([ok_g, ok_b])
    relabel = jnp.zeros(n_bad, bool)
    if rule == "exact_relabel":
        threshold = queue.returns[_n_good(queue, good_fraction, rule) - 1]
        relabel = ok_b & (queue.returns[idx_b] == threshold)
    is_good = jnp.concatenate([jnp.ones(n_good, bool), relabel])
    return idx, valid, is_good


def has_signal(queue: Queue, min_trajectories, good_fraction=None, rule: str = "top_fraction") -> jax.Array:
    """True once the queue holds ``min_trajectories`` (a number, or a traced per-run
    value) and its best return beats a reference return: the worst one (``top_fraction``,
    ``ties_good``), or, with ``"exact_relabel"``, that of the bad entry (``split``'s,
    at ``good_fraction``) at the highest heap position, as in the authors' code
    (false when no entry is bad)."""
    capacity = queue.returns.shape[0]
    _checked_heap(queue, rule)
    enough = queue.count >= min_trajectories
    if rule != "exact_relabel":
        worst = queue.returns[jnp.maximum(queue.count - 1, 0)]
        return enough & (queue.returns[0] > worst)
    bad = (jnp.arange(capacity) < queue.count) & ~_heap_good(queue, _n_good(queue, good_fraction, rule))
    last_bad = jnp.max(jnp.where(bad, jnp.arange(capacity), -1))
    reference = queue.heap.returns[jnp.maximum(last_bad, 0)]
    return enough & (last_bad >= 0) & (queue.returns[0] > reference)
